"""XBee coordinator driver over real ptys against the network emulator (no mocks).

Test nodes write real TX16 frames with actimap payloads into their radios' ptys, as the
firmware does; the driver reads the coordinator's pty.
"""

import io
import math
import os
import random
import tempfile
import time
from array import array

import pytest
import serial

from actimap.host.drivers.xbee import ClockAlignment, XBeeCoordinator, probe
from actimap.host.errors import DeviceError
from actimap.host.messages import ImuSample, NodeStatus
from actimap.protocol import motion, xbee as codec
from scripted_person import scripted_simulation
from actimap.tools.emulators.xbee import XBeeNetworkEmulator

#: Emulators on the wall clock over ptys: alone under pytest-xdist (tests/parallel.py).
pytestmark = pytest.mark.wall_clock

SPEED = 20.0
LEVEL_SAMPLE = (3000, 150, -200, 0, 0, -1961, 10, -20, 30, 2100, 500, 4200)  # at rest, NED


class TestNode:
    """A sensor node's radio UART: sends motion batches with its own clock and sequence."""

    __test__ = False

    def __init__(self, network, node_id, location=0, clock_offset_s=100.0, drift_ppm=0.0):
        self.port = serial.Serial(network.radios[node_id].endpoint, 115200, timeout=0)
        self.sim = network.sim
        self.node_id = node_id
        self.location = location
        self.seq = 0
        self.frame_id = 0
        self.offset_s = clock_offset_s
        self.drift = drift_ppm * 1e-6

    def node_ms(self, t):
        return int(round((t * (1 + self.drift) + self.offset_s) * 1000)) & 0xFFFFFFFF

    def send_batch(self, samples=(LEVEL_SAMPLE,) * 3, period_ms=50, node_id=None):
        """One batch whose last sample is 'now'; returns the world time of its last sample."""
        t = self.sim.clock.now()
        first_ms = self.node_ms(t) - period_ms * (len(samples) - 1)
        values = array("h", [v for s in samples for v in s])
        batch = motion.MotionBatch(node_id or self.node_id, self.location, 0, self.seq,
                                   first_ms & 0xFFFFFFFF, period_ms, values)
        self.seq = (self.seq + 1) & 0xFFFF
        self.send(batch.encode())
        return t

    def send(self, payload):
        self.frame_id = self.frame_id % 255 + 1
        self.port.write(codec.encode(codec.tx16(self.frame_id, 0x0000, payload)))

    def close(self):
        self.port.close()


def radio(node_id):
    return {"node_id": node_id, "AP": 2, "MY": node_id}


@pytest.fixture
def rig():
    sim = scripted_simulation(speed=SPEED)
    link_dir = tempfile.mkdtemp(prefix="xbee-drv-")
    link = os.path.join(link_dir, "ttyCOORD")
    network = XBeeNetworkEmulator(sim, nodes=[radio(1), radio(2), radio(3), radio(9)],
                                  coordinator_link=link, latency_s=0.004, seed=1).start()
    log = []
    driver = XBeeCoordinator(link, 115200, nodes={1: "waist", 2: "thigh", 3: "hand"},
                             clock=sim.clock.now, log=log.append, backoff_s=(0.02, 0.2))
    yield sim, network, driver, log
    driver.close()
    network.stop()
    sim.stop()
    os.rmdir(link_dir)


def collect(driver, until, wall_s=3.0):
    """Poll the driver until ``until(records)`` holds or the wall deadline passes."""
    records = []
    deadline = time.monotonic() + wall_s
    while time.monotonic() < deadline and not until(records):
        records += driver.poll()
    return records


def test_open_reads_the_module_identity(rig):
    _, network, driver, _ = rig
    driver.open()
    ident = driver.identity
    assert ident["address64"] == "%016X" % network.coordinator.address64
    assert (ident["MY"], ident["NP"], ident["AP"]) == (0, 100, 2)
    assert (ident["VR"], ident["HV"]) == (0x10EF, 0x1746)


def test_samples_from_three_nodes_in_si_and_rep103(rig):
    sim, network, driver, _ = rig
    records = []
    driver.on_message = records.append
    driver.open().start()  # the reader thread stamps frames as they arrive
    nodes = [TestNode(network, n, location=n - 1) for n in (1, 2, 3)]
    try:
        for _ in range(5):
            for node in nodes:
                node.send_batch()
            time.sleep(0.01)
        deadline = time.monotonic() + 3.0
        while len(records) < 45 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(records) == 45 and all(isinstance(r, ImuSample) for r in records)
        by_node = {n: [r for r in records if r.node_id == n] for n in (1, 2, 3)}
        assert {n: len(v) for n, v in by_node.items()} == {1: 15, 2: 15, 3: 15}
        sample = by_node[2][0]
        assert sample.location == "thigh"
        assert sample.accel_mps2 == pytest.approx((0.0, 0.0, 9.805), abs=0.01)  # z up
        assert sample.gyro_rps == pytest.approx((0.02, 0.04, -0.06), abs=1e-9)  # y, z flip
        assert sample.mag_t == pytest.approx((0.21e-4, -0.05e-4, -0.42e-4))  # tesla
        roll, pitch, yaw = sample.attitude_rad
        assert roll == pytest.approx(math.radians(-2.0))
        assert pitch == pytest.approx(math.radians(-1.5))
        assert yaw == pytest.approx(math.radians(90.0 - 30.0))  # NED yaw 30° → ENU 60°
        stats = driver.stats()["nodes"]
        assert stats[1]["samples"] == 15 and stats[1]["lost_batches"] == 0
        assert -65 <= stats[3]["rssi_dbm"] <= -40
        times = [r.t for r in by_node[1]]
        assert all(b > a for a, b in zip(times, times[1:]))
    finally:
        for node in nodes:
            node.close()


def test_garbage_on_the_link_is_skipped_and_no_valid_frame_after_it_is_lost(rig):
    _, network, driver, _ = rig
    driver.open()
    node = TestNode(network, 1)
    rng = random.Random(5)
    try:
        for i in range(30):
            node.send_batch()
            time.sleep(0.004)
            junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 40)))
            network.coordinator.link.write(junk + b"\x7e\x00\x20half a frame")
        records = collect(driver, lambda r: len(r) >= 90)
        assert len(records) == 90
        stats = driver.stats()
        assert stats["nodes"][1]["lost_batches"] == 0
        assert stats["garbage_bytes"] > 30 * 10
        assert stats["truncated"] + stats["bad_length"] + stats["bad_checksum"] >= 25
    finally:
        node.close()


def test_unplug_is_reported_and_the_port_reconnects_after_replug(rig):
    sim, network, driver, log = rig
    driver.open()
    node = TestNode(network, 1)
    try:
        node.send_batch()
        assert len(collect(driver, lambda r: len(r) >= 3)) == 3
        network.coordinator.link.unplug()
        collect(driver, lambda r: driver.port.disconnects > 0, wall_s=2.0)
        assert not driver.connected and driver.port.disconnects == 1
        assert any("lost" in line for line in log)
        node.send_batch()  # sent while the cable is out: lost on the floor
        time.sleep(0.2)
        driver.identity = {}
        network.coordinator.link.replug()
        collect(driver, lambda r: driver.port.reconnects > 0 and driver.identity, wall_s=3.0)
        assert driver.connected and driver.identity["AP"] == 2
        node.send_batch()
        records = collect(driver, lambda r: len(r) >= 3)
        assert len(records) == 3
        assert driver.stats()["nodes"][1]["lost_batches"] == 1  # the one sent while unplugged
    finally:
        node.close()


def test_loss_statistics_match_the_configured_loss():
    sim = scripted_simulation(speed=SPEED)
    with XBeeNetworkEmulator(sim, nodes=[radio(1)], loss=0.25, seed=11) as network:
        driver = XBeeCoordinator(network.endpoint, nodes=[1], clock=sim.clock.now).open()
        node = TestNode(network, 1)
        n = 300
        for i in range(n):
            node.send_batch(samples=(LEVEL_SAMPLE,))
            if i % 20 == 19:
                driver.poll()
        time.sleep(0.1)
        collect(driver, lambda r: False, wall_s=0.5)
        seqs = sorted({r.seq for r in driver.drain()})
        stats = driver.stats()["nodes"][1]
        lost_by_air = network.stats["lost"]
        assert stats["batches"] == len(seqs) == n - lost_by_air
        # a gap shows only between two received batches: losses before the first or after
        # the last received one cannot be seen by sequence numbers
        assert stats["lost_batches"] == seqs[-1] - seqs[0] + 1 - len(seqs)
        assert stats["lost_batches"] == lost_by_air - seqs[0] - (n - 1 - seqs[-1])
        assert 0.18 < lost_by_air / n < 0.32
        node.close()
        driver.close()
    sim.stop()


def test_unknown_node_ids_are_counted_and_ignored(rig):
    _, network, driver, _ = rig
    driver.open()
    stranger = TestNode(network, 9)
    known = TestNode(network, 1)
    try:
        for _ in range(4):
            stranger.send_batch()
        known.send_batch()
        records = collect(driver, lambda r: len(r) >= 3)
        time.sleep(0.05)
        records += driver.poll()
        assert {r.node_id for r in records} == {1}
        assert driver.unknown_senders == 4 and driver.unknown_ids == {9}
        assert 9 not in driver.nodes
    finally:
        stranger.close()
        known.close()


def test_node_status_becomes_a_host_record(rig):
    _, network, driver, _ = rig
    driver.open()
    node = TestNode(network, 3, location=2)
    try:
        node.send_batch()
        status = motion.NodeStatus(node_id=3, location=2, power_state=motion.POWER_SLEEP,
                                   seq=1, node_t_ms=node.node_ms(network.sim.clock.now()),
                                   battery_mv=3900, wake_latency_ms=120,
                                   last_attitude=(9000, 0, 0), gravity_mg=(0, 0, -1000))
        node.send(status.encode())
        records = collect(driver, lambda r: any(isinstance(x, NodeStatus) for x in r))
        record = [r for r in records if isinstance(r, NodeStatus)][0]
        assert (record.node_id, record.location, record.power_state) == (3, "hand", "sleep")
        assert (record.battery_mv, record.wake_latency_ms) == (3900, 120)
        assert record.attitude_rad[2] == pytest.approx(0.0, abs=1e-6)  # NED 90° = ENU 0
        assert record.gravity_mps2 == pytest.approx((0, 0, 9.80665), abs=0.01)
        assert driver.nodes[3].power_state == "sleep"
    finally:
        node.close()


def test_a_wakes_accelerometer_batches_become_flagged_samples_in_one_sequence(rig):
    """A node wakes: status (waking), then its ADXL362 backlog reaching 1 s back, then
    VN-100 batches.  The backlog is no node restart, and the samples it carries are
    ImuSamples with ``accel_only`` set, accelerations in SI / REP-103 and the rest zero."""
    sim, network, driver, _ = rig
    driver.open()
    node = TestNode(network, 1)
    try:
        for _ in range(3):
            node.send_batch()
        now_ms = node.node_ms(sim.clock.now())
        node.send(motion.NodeStatus(node_id=1, power_state=motion.POWER_WAKING, seq=1,
                                    node_t_ms=now_ms).encode())
        backlog = array("h", [0, 0, -1000] * 13 + [500, 250, -1000])
        node.send(motion.AccelBatch(1, 0, motion.POWER_WAKING, node.seq, now_ms - 1050, 50,
                                    backlog).encode())
        node.seq += 1
        node.send_batch()
        records = collect(driver, lambda r: len(r) >= 9 + 14 + 3)
        accel = [r for r in records if isinstance(r, ImuSample) and r.accel_only]
        assert len(accel) == 14
        assert accel[0].accel_mps2 == pytest.approx((0.0, 0.0, 9.80665))
        assert accel[-1].accel_mps2 == pytest.approx((4.903325, -2.4516625, 9.80665))
        assert all(r.gyro_rps == r.mag_t == r.attitude_rad == (0.0, 0.0, 0.0) for r in accel)
        assert [r.node_t_ms for r in accel] == [now_ms - 1050 + 50 * i for i in range(14)]
        vn = [r for r in records if isinstance(r, ImuSample) and not r.accel_only]
        assert len(vn) == 12
        stats = driver.stats()["nodes"][1]
        assert stats["restarts"] == 0 and stats["lost_batches"] == 0
        assert (stats["samples"], stats["accel_samples"]) == (26, 14)
        # a clock really going back (a reboot) is still one
        node.offset_s -= 5.0
        node.seq = 0
        node.send_batch()
        collect(driver, lambda r: len(r) >= 3)
        assert driver.stats()["nodes"][1]["restarts"] == 1
    finally:
        node.close()


def test_clock_alignment_through_the_jittery_link():
    # 5x, not the file's speed: a loaded machine's reader wake-ups, multiplied by the speed
    # into world time, must stay small beside the 4 ms of air this measures down to
    sim = scripted_simulation(speed=5.0)
    with XBeeNetworkEmulator(sim, nodes=[radio(1)], latency_s=0.004, jitter_s=0.03,
                             seed=3) as network:
        driver = XBeeCoordinator(network.endpoint, nodes=[1], clock=sim.clock.now).open()
        # an MCU on its internal RC oscillator can run 0.3 % fast
        node = TestNode(network, 1, clock_offset_s=5000.0, drift_ppm=3000.0)
        sent = []
        end = sim.clock.now() + 40.0
        while sim.clock.now() < end:
            sent.append(node.send_batch(samples=(LEVEL_SAMPLE,)))
            driver.poll()
            sim.clock.sleep(0.15)
        time.sleep(0.1)
        driver.poll()
        clock = driver.nodes[1].clock
        errors = [clock.to_host(node.node_ms(t) * 1e-3) - t for t in sent[-60:]]
        # the estimate keeps the smallest delay seen (4 ms of air plus the reader's wake-up,
        # 5x longer in world time at this speed), well under the 4..34 ms of the link
        assert all(0.0 <= e < 0.02 for e in errors), (min(errors), max(errors))
        assert clock.drift_ppm == pytest.approx(-3000.0 / 1.003, abs=300.0)
        node.close()
        driver.close()
    sim.stop()


def test_clock_alignment_follows_the_lower_envelope():
    rng = random.Random(0)
    clock = ClockAlignment(window_s=60.0, bucket_s=2.0)
    for k in range(2000):
        node_s = 1000.0 + 0.05 * k
        host_s = 3.0 + node_s * (1 - 50e-6) + 0.003 + rng.expovariate(1 / 0.02)
        clock.add(node_s, host_s)
    node_s = 1000.0 + 0.05 * 1999
    assert clock.to_host(node_s) - (3.0 + node_s * (1 - 50e-6)) == pytest.approx(0.003, abs=0.002)
    assert clock.drift_ppm == pytest.approx(-50.0, abs=30.0)


def test_probe_prints_identity_and_nodes_and_names_a_missing_port(rig):
    _, network, _, _ = rig
    node = TestNode(network, 2, location=1)
    out = io.StringIO()
    node.send_batch()
    probe(network.endpoint, out, listen_s=0.5)
    text = out.getvalue()
    assert "0013A20040B00000" in text and "AP=2" in text
    node.close()
    with pytest.raises(DeviceError) as err:
        probe("/dev/does-not-exist-xbee", io.StringIO())
    assert "/dev/does-not-exist-xbee" in str(err.value)


def test_probe_finds_a_coordinator_at_another_baud():
    sim = scripted_simulation(speed=SPEED)
    with XBeeNetworkEmulator(sim, nodes=[], coordinator={"BD": 3}) as network:
        out = io.StringIO()
        probe(network.endpoint, out, listen_s=0.2)
        assert "at 9600 baud" in out.getvalue() and "no node heard" in out.getvalue()
        with pytest.raises(DeviceError) as err:
            probe(network.endpoint, io.StringIO(), baudrate=115200)
        assert "115200" in str(err.value)
    sim.stop()


def test_a_late_retry_is_told_from_a_copy_and_from_a_loss():
    from actimap.host.drivers.xbee import NodeStats

    stats = NodeStats(1)
    delivered = [stats.track_sequence(seq) for seq in (65534, 65535, 1, 0, 0, 2, 5)]
    # 0 skipped then arrives after 1 (late: not lost, not delivered); the second 0 is a
    # copy; 3 and 4 never come.  The sequence wraps at 2^16 on the way.
    assert delivered == [True, True, True, False, False, True, True]
    assert (stats.lost_batches, stats.late_batches, stats.duplicates) == (2, 1, 1)


def test_the_node_clock_wraps_at_2_to_the_30_without_a_restart():
    """The firmware's clock wraps at 2**30 ms (12.4 days): a wrap is time going on, a
    jump back of seconds is a reboot."""
    from actimap.host.drivers.xbee import NodeStats

    stats = NodeStats(1)
    period = 1 << 30
    times = [stats.unwrap_node_ms(ms) for ms in (period - 400, period - 200, 0, 200)]
    assert times == [period - 400, period - 200, period, period + 200]
    assert stats.restarts == 0
    assert stats.unwrap_node_ms(60000) == period + 60000
    assert stats.unwrap_node_ms(500) == 500       # back from 60 s to 0.5 s: a reboot
    assert stats.unwrap_node_ms(700) == 700       # and its new clock goes on from there
    assert stats.restarts == 1


def test_an_api_frame_sent_as_data_is_named_as_a_radio_in_transparent_mode():
    """A factory node radio (AP=0) sends the firmware's API-mode probe over the air as it
    is: the coordinator says what that is, skips it and counts it; other junk is still a
    bad payload."""
    from actimap.protocol import xbee as xbee_codec

    lines = []
    coordinator = XBeeCoordinator("loop://", nodes=[1], log=lines.append)
    probe = xbee_codec.encode(xbee_codec.at_command(1, "AP"))
    assert coordinator.feed(xbee_codec.encode(xbee_codec.rx16(0x0000, -40, probe)), 1.0) == []
    assert lines == ["xbee: radio 0 sent an API frame as data (a radio in transparent mode, "
                     "e.g. a node being set up); skipped"]
    assert coordinator.bad_payloads == 1
    garbage = bytes([9, 9, 9, 9])
    assert coordinator.feed(xbee_codec.encode(xbee_codec.rx16(0x0000, -40, garbage)), 1.1) == []
    assert lines[1].startswith("xbee: bad payload from 0: ")
    assert coordinator.bad_payloads == 2
