"""The unchanged node firmware on the real ``micropython`` binary, end to end.

VN-100, ADXL362 and XBee emulators on the real Simulation; the firmware's unix HAL reaches
them over ptys and sockets; the host side reads the coordinator's pty with the real
``XBeeCoordinator`` (``tools.emulators.node.CoordinatorTap``).  Times are world seconds.
"""

import math
import threading

import numpy as np
import pytest

from actimap.protocol import motion
from tests.mpy import micropython_binary
from tests.scripted_person import scripted_simulation
from actimap.tools.emulators.node import CoordinatorTap, FirmwareNode
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import ScriptStep, World
from actimap.tools.emulators.xbee import XBeeNetworkEmulator
from actimap.host.messages import ImuSample, NodeStatus

#: On the wall clock (emulators on ptys, racing it): alone under pytest-xdist
#: (tests/parallel.py).
pytestmark = pytest.mark.wall_clock

SPEED = 20.0
#: world seconds a node may take to stream: its device process starts in 0.5-1.5 s of wall
#: time (10-30 world s at 20x, on a busy machine), then the firmware sets up in ~13
STARTUP_WORLD_S = 120.0
LSB = np.array(motion.SAMPLE_LSB_MICRO, dtype=float) * 1e-6


def _expected_ints(person, times, location):
    rows = []
    for t in times:
        r = person.imu(t, location)
        rows.append([r.yaw_deg, r.pitch_deg, r.roll_deg, *r.accel_mps2, *r.gyro_rps,
                     *r.mag_gauss])
    return np.round(np.array(rows) / LSB)


def _check_values(person, batches, location):
    """Every sample equals the person's motion at one moment shortly before it was stamped.

    Returns, for the samples taken while moving, how long before its node time the moment
    was (emulator output lateness + the firmware's reading delay), world seconds.
    """
    grid_s = 0.0005
    lags = []
    for _, batch in batches:
        for i in range(batch.count):
            got = np.array(batch.sample(i), dtype=float)
            t_node = (batch.node_t_ms + i * batch.period_ms) / 1000.0
            times = np.arange(t_node - 0.6, t_node + 0.06, grid_s)
            expected = _expected_ints(person, times, location)
            err = np.abs(expected - got)
            # exact fields (pitch, roll, magnetometer) within 1 LSB; moving ones within the
            # change over one grid step
            tol = np.array([12, 1, 1, 12, 12, 12, 3, 3, 3, 1, 1, 1])
            ok = np.all(err <= tol, axis=1)
            assert ok.any(), "sample %r at node t %.3f matches no emulated moment: best %r" % (
                got, t_node, expected[np.argmin(err.sum(axis=1))])
            if ok.sum() * grid_s < 0.05:    # a moving sample: its moment is unambiguous
                lags.append(t_node - times[ok].mean())
    return lags


@pytest.fixture
def rig():
    made = []

    def build(sim, nodes=(1,), loss=0.0, **node_kw):
        net = XBeeNetworkEmulator(sim, nodes=list(nodes), sleep_sockets=True, loss=loss).start()
        tap = CoordinatorTap(sim, net)
        fw = [FirmwareNode(sim, n, loc, net, **node_kw).start()
              for n, loc in zip(nodes, ("waist", "thigh", "hand"))]
        made.append((sim, net, tap, fw))
        return net, tap, fw

    yield build
    for sim, net, tap, fw in made:
        for node in fw:
            node.stop()
        tap.close()
        net.stop()
        sim.stop()


def test_end_to_end_stream_sleep_heartbeat_wake(rig):
    """Streams 10 s from when the node is up, still 16 s (sleeps after 5), moves 10 s.

    The schedule starts once the node streams (start-up takes 13 world s, more on a busy
    machine), so the device emulators run in this process, sharing the person."""
    sim = scripted_simulation(speed=SPEED, moving=[(0.0, math.inf)])
    net, tap, (node,) = rig(sim, devices_process=False,
                            config={"inactivity_s": 5, "heartbeat_s": 2})
    assert node.interpreter_name == "micropython"
    while node.alive and not tap.batches(1) and sim.now() < 120.0:
        tap.poll()
    still = sim.now() + 10.0
    woke = still + 16.0
    sim.person.moving = ((0.0, still), (woke, woke + 10.0))
    tap.run_until(woke + 18.0, node)
    assert node.alive, node.stderr_tail

    batches = tap.batches(1)
    statuses = tap.statuses(1)
    assert len(batches) > 100
    # continuous sequence numbers over the whole run, sleep included (VN-100 batches and
    # the accelerometer-only ones of the wake share them)
    seqs = [b.seq for _, b in tap.data_batches(1)]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert tap.coordinator.stats()["nodes"][1]["lost_batches"] == 0
    # values are the emulated motion (still and shaking parts)
    lags = _check_values(sim.person, batches, "waist")
    assert len(lags) > 50 and 0.0 <= np.median(lags) < 0.35

    # the power states, in order: active ... sleep ... waking, active ... sleep
    states = [s.power_state for _, s in statuses]
    first_sleep = states.index(motion.POWER_SLEEP)
    waking = states.index(motion.POWER_WAKING)
    assert first_sleep < waking and states[waking + 1] == motion.POWER_ACTIVE
    sleep_t = statuses[first_sleep][1].node_t_ms / 1000.0
    wake_t = statuses[waking][1].node_t_ms / 1000.0
    # slept once the person had been still for inactivity_s, woke when they moved
    # (upper bounds leave room for a busy machine: at 20x, 1 s of world is 50 ms)
    assert still + 5.0 - 0.5 <= sleep_t <= still + 5.0 + 3.0
    assert woke <= wake_t <= woke + 1.5
    # asleep: heartbeats present (gravity from the ADXL362, level: about -1 g on z, NED)
    beats = [s for _, s in statuses[first_sleep:waking] if s.power_state == motion.POWER_SLEEP]
    assert len(beats) >= 4
    # (a heartbeat due in the few ms between the onset and the interrupt reads the shake)
    for s in [b for b in beats if b.node_t_ms / 1000.0 < woke]:
        gx, gy, gz = s.gravity_mg
        assert abs(gx) < 50 and abs(gy) < 50 and abs(gz + 1000) < 50
    assert statuses[first_sleep][1].last_attitude[0] == pytest.approx(3000, abs=30)
    # ... and no VN-100 samples between falling asleep and waking; the ADXL362 FIFO's
    # reach back from the wake to before the motion began
    stamps = np.array([b.node_t_ms / 1000.0 for _, b in batches])
    assert not np.any((stamps > sleep_t) & (stamps < wake_t))
    assert np.any(stamps > wake_t)
    accel = tap.accel_batches(1)
    assert accel and min(b.node_t_ms for _, b in accel) / 1000.0 < woke
    assert all(b.power_state == motion.POWER_WAKING for _, b in accel)
    # wake latency reported: interrupt -> first VN-100 sample (boot of the sensor: 1 s)
    active = statuses[waking + 1][1]
    assert 900 <= active.wake_latency_ms <= 2000
    assert active.prev_power_state == motion.POWER_WAKING
    # the host driver saw the same: samples in SI and the status records
    imu = [r for r in tap.records if isinstance(r, ImuSample)]
    assert len(imu) == sum(b.count for _, b in tap.data_batches(1))
    assert sum(r.accel_only for r in imu) == sum(b.count for _, b in accel)
    assert abs(imu[0].accel_mps2[2]) > 5.0          # z up after REP-103 conversion
    host_states = [r.power_state for r in tap.records if isinstance(r, NodeStatus)]
    assert "sleep" in host_states and "waking" in host_states
    assert any(r.wake_latency_ms == active.wake_latency_ms for r in tap.records
               if isinstance(r, NodeStatus))


def test_world_person_lying_in_bed_puts_the_waist_node_to_sleep(rig):
    """The apartment person walks to bed, lies for a minute, then goes to the sink."""
    world = World.default()
    bed = [f.name for f in world.furniture].index("bed")
    sink = [f.name for f in world.furniture].index("bath_sink")
    from actimap.tools.emulators.person import Person
    person = Person(world, seed=3, script=[ScriptStep("lying", bed, 60.0),
                                           ScriptStep("using_sink", sink, 20.0)])
    lying = person.steps[0]
    sim = Simulation(world=world, seed=3, speed=40.0, person=person)
    # device emulators in this process: a child process takes ~40 world s to start at 40x
    # on a busy machine, and the lying starts at a fixed time
    net, tap, (node,) = rig(sim, devices_process=False,
                            config={"inactivity_s": 15, "heartbeat_s": 5})
    tap.run_until(lying.t_end + 12.0, node)
    assert node.alive, node.stderr_tail
    statuses = tap.statuses(1)
    # each sleep is named by the time it began (the announcement and its heartbeats share
    # it; the announcement's own stamp is read a tick later on a busy machine)
    sleeps = sorted({s.state_change_t_ms / 1000.0 for _, s in statuses
                     if s.power_state == motion.POWER_SLEEP
                     and s.prev_power_state == motion.POWER_ACTIVE})
    assert sleeps, [(s.power_state, s.node_t_ms) for _, s in statuses]
    assert lying.t_start < sleeps[0] < lying.t_end
    wakes = [s.node_t_ms / 1000.0 for _, s in statuses if s.power_state == motion.POWER_WAKING]
    assert wakes and wakes[-1] > sleeps[0]
    assert any(b.node_t_ms / 1000.0 > wakes[-1] for _, b in tap.batches(1))
    # the heartbeats while lying carry the waist's gravity vector: lying, not upright
    beats = [s for _, s in statuses if s.power_state == motion.POWER_SLEEP]
    gz = [s.gravity_mg[2] for s in beats]
    assert all(abs(z) < 700 for z in gz), gz


def test_firmware_runs_under_cpython_when_no_micropython(rig):
    import sys
    sim = scripted_simulation(speed=SPEED, moving=[(0.0, 100.0)])
    net, tap, (node,) = rig(sim, interpreter=sys.executable,
                            config={"inactivity_s": 5, "heartbeat_s": 2})
    assert node.interpreter_name == "cpython"
    while sim.now() < STARTUP_WORLD_S and node.alive and not tap.batches(1):
        tap.poll()
    tap.run_until(sim.now() + 6.0, node)
    assert node.alive, node.stderr_tail
    batches = tap.batches(1)
    assert len(batches) > 20
    _check_values(sim.person, batches[-10:], "waist")


def test_a_dead_firmware_is_reported_not_restarted(rig, tmp_path):
    sim = scripted_simulation(speed=SPEED)
    bad = tmp_path / "crash.py"
    bad.write_text("import hal\nraise RuntimeError('wiring test crash')\n")
    net, tap, (node,) = rig(sim, entry=bad)
    node.process.wait(timeout=20)
    assert not node.alive
    assert node.returncode != 0
    assert "wiring test crash" in node.stderr_tail


def test_micropython_is_installed():
    assert micropython_binary()


def test_host_config_changes_rate_and_is_acknowledged(rig):
    sim = scripted_simulation(speed=SPEED, moving=[(0.0, 1e6)])
    net, tap, (node,) = rig(sim, config={"inactivity_s": 600, "heartbeat_s": 2})
    while sim.now() < STARTUP_WORLD_S and node.alive and not tap.batches(1):
        tap.poll()
    assert tap.batches(1), node.stderr_tail
    tap.coordinator.port.open()
    tap.coordinator.send_config(motion.NodeConfig(node_id=1, seq=7, sample_rate_hz=10,
                                                  inactivity_s=600, heartbeat_s=2), dest16=1)
    t_sent = sim.now()
    tap.run_until(t_sent + 6.0, node)
    assert node.alive, node.stderr_tail
    acked = [s for t, s in tap.statuses(1) if t > t_sent and s.config_seq == 7]
    assert acked
    late = [b for t, b in tap.batches(1) if t > acked[0].node_t_ms / 1000.0 + 1.0]
    assert late and all(b.period_ms == 100 for b in late)
    # 10 Hz: about 10 samples per world second now
    span = (late[-1].node_t_ms - late[0].node_t_ms) / 1000.0
    assert 8.0 < sum(b.count for b in late[:-1]) / span < 12.0


def test_device_emulators_in_their_own_process(rig):
    """devices_process=True: the node's VN-100 and ADXL362 run in a child process on the
    same world clock and person; the samples are the same motion, sleep still works."""
    sim = scripted_simulation(speed=SPEED, moving=[(0.0, 30.0)])   # the child starts slowly
    net, tap, (node,) = rig(sim, devices_process=True,
                            config={"inactivity_s": 4, "heartbeat_s": 2})
    assert node.vn100 is None and node.devices.poll() is None
    tap.run_until(42.0, node)
    assert node.alive, node.stderr_tail
    batches = tap.batches(1)
    assert len(batches) > 20
    _check_values(sim.person, batches, "waist")
    assert any(s.power_state == motion.POWER_SLEEP for _, s in tap.statuses(1))
    counters = node.vn100_counters()
    assert counters["async_sent"] >= sum(b.count for _, b in batches)
    node.stop()
    assert node.devices is None


def test_three_nodes_on_one_network_all_stream():
    """waist=1, thigh=2, hand=3 on one XBee network; thigh and hand set up their factory
    radios while the waist node already sends to address 0 — the coordinator's, and the
    factory address of every radio not yet configured, so they hear it all."""
    sim = scripted_simulation(speed=SPEED, moving=[(0.0, 1e6)])
    net = XBeeNetworkEmulator(sim, nodes=[1, 2, 3], sleep_sockets=True).start()
    tap = CoordinatorTap(sim, net)
    config = {"inactivity_s": 600, "heartbeat_s": 5}       # the default duty-cycled radio
    nodes = [FirmwareNode(sim, 1, "waist", net, config=config)]
    try:
        nodes[0].start()
        while sim.now() < STARTUP_WORLD_S and nodes[0].alive and not tap.batches(1):
            tap.poll()
        assert tap.batches(1), nodes[0].stderr_tail
        # Keep reading while they start (a second of wall time, tens of world seconds):
        # the coordinator's UART has no flow control, so a host that stops reading loses
        # bytes once the pty is full, as a real one would (how this test lost node 1's
        # batches before: the test itself stopped reading).
        more = [FirmwareNode(sim, 2, "thigh", net, config=config),
                FirmwareNode(sim, 3, "hand", net, config=config)]
        nodes += more
        starter = threading.Thread(target=lambda: [node.start() for node in more])
        starter.start()
        while starter.is_alive():
            tap.poll()
        # each sets up its factory radio (13 world s, more on a busy machine) while the
        # others stream; then all three stream together for 20 s
        up_by = sim.now() + STARTUP_WORLD_S
        while sim.now() < up_by and not (tap.batches(2) and tap.batches(3)):
            tap.poll()
        tap.run_until(sim.now() + 20.0)
        assert tap.coordinator.stats()["garbage_bytes"] == 0
        assert all(n.alive for n in nodes), [n.stderr_tail for n in nodes]
        for node_id, location in ((1, 0), (2, 1), (3, 2)):
            batches = tap.batches(node_id)
            assert len(batches) > 30, node_id
            assert all(b.location == location for _, b in batches)
            # One sequence counter numbers both kinds of batch: a node whose VN-100 goes
            # quiet (its emulator starved while two more nodes boot on a busy machine)
            # sends accelerometer-only batches until it is back, and those fill the gaps.
            sent = sorted(batches + tap.accel_batches(node_id), key=lambda tb: tb[0])
            seqs = [b.seq for _, b in sent]
            assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), (
                node_id, len(batches), len(sent) - len(batches))
        assert {r.settings["MY"] for r in net.radios.values()} == {1, 2, 3}
    finally:
        for node in nodes:
            node.stop()
        tap.close()
        net.stop()
        sim.stop()
