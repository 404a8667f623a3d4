"""ADXL362 emulator: register-level behaviour over its unix-socket SPI framing."""

import math
import select
import socket
import struct

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from scripted_person import scripted_simulation
from actimap.tools.emulators import adxl362 as a
from actimap.tools.emulators.adxl362 import Adxl362, Adxl362Emulator
from actimap.tools.emulators.sim import Simulation


class SpiClient:
    """The host side of the socket framing, as the firmware's unix HAL speaks it."""

    def __init__(self, path):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.settimeout(2.0)
        self.sock.connect(path)
        self.edges = []

    def _recv_exact(self, n):
        data = b""
        while len(data) < n:
            chunk = self.sock.recv(n - len(data))
            assert chunk, "emulator closed the socket"
            data += chunk
        return data

    def _reply(self, kind):
        while True:
            head = self._recv_exact(1)
            if head == b"E":
                self.edges.append(self._recv_exact(1)[0])
                continue
            assert head == kind
            return

    def transfer(self, mosi):
        self.sock.sendall(b"T" + struct.pack("<H", len(mosi)) + bytes(mosi))
        self._reply(b"T")
        return self._recv_exact(len(mosi))

    def read(self, addr, n=1):
        return self.transfer(bytes([a.CMD_READ, addr]) + bytes(n))[2:]

    def write(self, addr, *values):
        self.transfer(bytes([a.CMD_WRITE, addr, *values]))

    def lines(self):
        self.sock.sendall(b"L")
        self._reply(b"L")
        return self._recv_exact(1)[0]

    def subscribe(self):
        self.sock.sendall(b"N\x01")
        self._reply(b"N")
        assert self._recv_exact(1) == b"\x01"

    def wait_edge(self, timeout_s):
        """Block until an 'E' notification arrives (a light sleep on INT1)."""
        if self.edges:
            return self.edges.pop(0)
        ready, _, _ = select.select([self.sock], [], [], timeout_s)
        if not ready:
            return None
        assert self._recv_exact(1) == b"E"
        return self._recv_exact(1)[0]

    def close(self):
        self.sock.close()


@pytest.fixture
def rig(request):
    speed, moving = getattr(request, "param", (1.0, ()))
    sim = scripted_simulation(speed=speed, moving=moving)
    emulator = Adxl362Emulator(sim, "waist", seed=3).start()
    client = SpiClient(emulator.endpoint)
    yield sim, emulator, client
    client.close()
    emulator.stop()
    sim.stop()


def motion_switch(client, time_inact_samples, thresh_mg=250):
    """The datasheet's motion-switch recipe (hardware.md §5), AWAKE on INT1."""
    client.write(a.SOFT_RESET, a.SOFT_RESET_KEY)
    client.write(a.THRESH_ACT_L, thresh_mg & 0xFF, thresh_mg >> 8, 1)
    client.write(a.THRESH_INACT_L, 150, 0, time_inact_samples & 0xFF, time_inact_samples >> 8)
    client.write(a.ACT_INACT_CTL, 0x3F)
    client.write(a.INTMAP1, a.AWAKE)
    client.write(a.POWER_CTL, a.WAKEUP | a.AUTOSLEEP | a.MEASURE_ON)


def test_identity_registers_and_auto_increment(rig):
    _, _, client = rig
    assert client.read(a.DEVID_AD, 4) == bytes([0xAD, 0x1D, 0xF2, 0x02])
    # the 0x0B command and address bytes clock out zeros
    assert client.transfer(bytes([a.CMD_READ, 0x00, 0, 0]))[:2] == b"\x00\x00"


def test_writes_land_read_only_registers_ignore_them_and_soft_reset_restores(rig):
    _, _, client = rig
    client.write(a.THRESH_ACT_L, 0x34, 0x07, 0x09)
    assert client.read(a.THRESH_ACT_L, 3) == bytes([0x34, 0x07, 0x09])
    client.write(a.DEVID_AD, 0x00)
    assert client.read(a.DEVID_AD) == b"\xAD"
    assert client.read(a.FILTER_CTL) == b"\x13"  # reset value: ±2 g, half BW, 100 Hz
    client.write(a.SOFT_RESET, 0x11)  # wrong key: nothing happens
    assert client.read(a.THRESH_ACT_L) == b"\x34"
    client.write(a.SOFT_RESET, a.SOFT_RESET_KEY)
    assert client.read(a.THRESH_ACT_L, 3) == b"\x00\x00\x00"
    assert client.read(a.FIFO_SAMPLES) == b"\x80"


@pytest.mark.parametrize("rig", [(20.0, ())], indirect=True)
def test_data_registers_show_gravity_in_the_selected_range(rig):
    sim, _, client = rig
    client.write(a.POWER_CTL, a.MEASURE_ON)
    sim.clock.sleep(0.2)
    x, y, z = struct.unpack("<hhh", client.read(a.XDATA_L, 6))
    assert abs(x) < 15 and abs(y) < 15 and abs(z - 1000) < 15  # 1 mg/LSB at ±2 g
    assert abs(struct.unpack("b", client.read(a.ZDATA))[0] - 1000 // 16) <= 1  # 8 MSBs
    client.write(a.FILTER_CTL, 0x40 | 0x03)  # ±4 g: 2 mg/LSB
    sim.clock.sleep(0.2)
    z4 = struct.unpack("<h", client.read(a.XDATA_L + 4, 2))[0]
    assert abs(z4 - 500) < 10
    temp = struct.unpack("<h", client.read(a.TEMP_L, 2))[0]
    assert temp == a.TEMP_BIAS_LSB  # 25 °C


@pytest.mark.parametrize("rig", [(20.0, ((8.0, 14.0),))], indirect=True)
def test_motion_switch_sleeps_when_still_and_wakes_on_motion(rig):
    sim, emulator, client = rig
    motion_switch(client, time_inact_samples=12)  # 12 samples at ~6 Hz = 2 s
    client.subscribe()
    assert client.lines() & 1  # starts awake: AWAKE high on INT1
    edge = client.wait_edge(timeout_s=sim.clock.wall_seconds(6.0))
    assert edge is not None and not edge & 1, "still for 2 s: AWAKE should drop"
    t_sleep = sim.clock.now()
    assert t_sleep < 8.0
    status = client.read(a.STATUS)[0]
    assert status & a.INACT and not status & a.AWAKE
    edge = client.wait_edge(timeout_s=sim.clock.wall_seconds(10.0))
    assert edge is not None and edge & 1, "moving: AWAKE should rise"
    t_wake = sim.clock.now()
    assert 8.0 <= t_wake < 8.0 + 1.0  # within a few samples at 6 Hz of motion onset
    assert client.read(a.STATUS)[0] & (a.ACT | a.AWAKE) == a.ACT | a.AWAKE
    assert emulator.device.sample_rate_hz == a.WAKEUP_RATE_HZ


@pytest.mark.parametrize("rig", [(20.0, ())], indirect=True)
def test_absolute_activity_below_one_g_fires_on_gravity_alone(rig):
    """CN-0274: in absolute mode a threshold under 1 g is exceeded by gravity at rest."""
    sim, _, client = rig
    client.write(a.THRESH_ACT_L, 0xF4, 0x01, 2)  # 500 mg, 2 samples
    client.write(a.ACT_INACT_CTL, a.ACT_EN)  # absolute, default mode
    client.write(a.POWER_CTL, a.MEASURE_ON)
    sim.clock.sleep(0.1)
    assert client.read(a.STATUS)[0] & a.ACT
    client.write(a.ACT_INACT_CTL, a.ACT_EN | a.ACT_REF)  # referenced: gravity removed
    client.read(a.STATUS)  # clears ACT
    sim.clock.sleep(0.5)
    assert not client.read(a.STATUS)[0] & a.ACT


def still_then(moves):
    """An accel function for the pure model: gravity on z, shaking at 5 Hz inside ``moves``."""
    def accel(t):
        for start, end in moves:
            if start <= t < end:
                return (0.8 * math.cos(2 * math.pi * 5.0 * (t - start)), 0.0, 1.0)
        return (0.0, 0.0, 1.0)
    return accel


def run_to(device, t_end, step=0.05, t0=0.0):
    steps = int(round((t_end - t0) / step))
    for i in range(1, steps + 1):
        device.advance(t0 + i * step)


def setup_detection(device, ctl, power=a.MEASURE_ON, time_inact=10):
    for addr, value in ((a.THRESH_ACT_L, 200), (a.TIME_ACT, 1), (a.THRESH_INACT_L, 100),
                        (a.TIME_INACT_L, time_inact), (a.ACT_INACT_CTL, ctl),
                        (a.INTMAP1, a.AWAKE | a.INACT), (a.POWER_CTL, power)):
        device.transfer(bytes([a.CMD_WRITE, addr, value]), 0.0)


def test_linked_mode_waits_for_status_read_loop_mode_does_not():
    linked = Adxl362(still_then([(2.0, 2.5)]))
    setup_detection(linked, ctl=0x10 | a.ACT_EN | a.ACT_REF | a.INACT_EN | a.INACT_REF)
    run_to(linked, 1.0)  # 100 Hz, 10 still samples: inactive
    assert not linked.awake and linked.line_levels() & 1  # INACT mapped: INT1 asserted
    run_to(linked, 3.0, t0=1.0)  # moved, but the INACT event was never acknowledged
    assert not linked.awake
    linked.transfer(bytes([a.CMD_READ, a.STATUS, 0]), 3.0)  # host acknowledges
    linked._accel_g = still_then([(3.2, 3.5)])
    run_to(linked, 3.6, t0=3.0)
    assert linked.awake

    loop = Adxl362(still_then([(2.0, 2.5)]))
    setup_detection(loop, ctl=0x30 | a.ACT_EN | a.ACT_REF | a.INACT_EN | a.INACT_REF)
    run_to(loop, 1.0)
    assert not loop.awake
    run_to(loop, 2.2, t0=1.0)
    assert loop.awake  # no acknowledgement needed
    status = loop.transfer(bytes([a.CMD_READ, a.STATUS, 0]), 2.2)[2]
    assert status & a.ACT and not status & a.INACT  # loop mode clears the other event


def test_default_mode_runs_both_detectors_and_keeps_awake_high():
    device = Adxl362(still_then([(2.0, 2.5)]))
    setup_detection(device, ctl=a.ACT_EN | a.ACT_REF | a.INACT_EN | a.INACT_REF)
    run_to(device, 1.0)
    status = device.transfer(bytes([a.CMD_READ, a.STATUS, 0]), 1.0)[2]
    assert status & a.INACT and status & a.AWAKE  # AWAKE "defaults to 1" in default mode
    run_to(device, 2.3, t0=1.0)
    assert device.transfer(bytes([a.CMD_READ, a.STATUS, 0]), 2.3)[2] & a.ACT


def test_autosleep_drops_to_wakeup_rate_only_while_inactive():
    device = Adxl362(still_then([(2.0, 2.5)]))
    setup_detection(device, ctl=0x30 | 0x0F, power=a.MEASURE_ON | a.AUTOSLEEP)
    assert device.sample_rate_hz == 100.0
    run_to(device, 1.0)
    assert not device.awake and device.sample_rate_hz == a.WAKEUP_RATE_HZ
    run_to(device, 2.55, t0=1.0)    # moving 2.0-2.5 s; inactive again 10 samples later
    assert device.awake and device.sample_rate_hz == 100.0
    run_to(device, 2.7, t0=2.55)
    assert not device.awake and device.sample_rate_hz == a.WAKEUP_RATE_HZ


def test_int_low_inverts_the_pin():
    device = Adxl362(still_then([]))
    setup_detection(device, ctl=0x30 | 0x0F)
    device.transfer(bytes([a.CMD_WRITE, a.INTMAP1, a.AWAKE | a.INT_LOW]), 0.0)
    assert device.line_levels() & 1 == 0  # awake, active-low
    run_to(device, 1.0)
    assert device.line_levels() & 1 == 1


def test_fifo_stream_tags_axes_and_counts_entries():
    device = Adxl362(still_then([]), seed=1)
    device.transfer(bytes([a.CMD_WRITE, a.FIFO_CTL, 0x02]), 0.0)  # stream
    device.transfer(bytes([a.CMD_WRITE, a.POWER_CTL, a.MEASURE_ON]), 0.0)
    run_to(device, 0.1, step=0.01)  # 10 samples at 100 Hz → 30 entries
    count = struct.unpack("<H", device.transfer(bytes([a.CMD_READ, a.FIFO_ENTRIES_L, 0, 0]),
                                                0.1)[2:])[0]
    assert count == 30
    raw = device.transfer(bytes([a.CMD_FIFO]) + bytes(2 * 6), 0.1)[1:]
    entries = struct.unpack("<6H", raw)
    assert [e >> 14 for e in entries] == [0, 1, 2, 0, 1, 2]
    z = entries[2] & 0x3FFF
    assert abs(z - 1000) < 15
    assert len(device.fifo) == 24


def test_fifo_oldest_saved_stops_when_full_and_flags_overrun():
    device = Adxl362(still_then([]))
    device.transfer(bytes([a.CMD_WRITE, a.FIFO_CTL, 0x01]), 0.0)
    device.transfer(bytes([a.CMD_WRITE, a.POWER_CTL, a.MEASURE_ON]), 0.0)
    run_to(device, 2.0, step=0.1)  # 200 samples = 600 entries > 512
    assert len(device.fifo) == a.FIFO_CAPACITY
    assert device.fifo[0] >> 14 == 0  # the oldest x entry is kept
    assert device.transfer(bytes([a.CMD_READ, a.STATUS, 0]), 2.0)[2] & a.FIFO_OVERRUN


def _fifo_words(device, t, entries):
    raw = device.transfer(bytes([a.CMD_FIFO]) + bytes(2 * entries), t)[1:]
    return struct.unpack("<%dH" % entries, raw)


def _signed14(word):
    value = word & 0x3FFF
    return value - 0x4000 if value & 0x2000 else value


@pytest.mark.parametrize("odr_code,odr_hz", [(0, 12.5), (1, 25.0), (3, 100.0)])
def test_fifo_stream_keeps_the_newest_512_entries_at_the_odr(odr_code, odr_hz):
    """A ramp of 0.1 g/s on x (inside +-2 g for the whole run): after an overflow the FIFO
    holds the latest entries, its head mid-set, its newest set the latest sample, one set
    per ODR period."""
    device = Adxl362(lambda t: (0.1 * t, 0.0, 1.0), seed=2)
    device.transfer(bytes([a.CMD_WRITE, a.FILTER_CTL, odr_code]), 0.0)   # +-2 g
    device.transfer(bytes([a.CMD_WRITE, a.FIFO_CTL, 0x02]), 0.0)          # stream
    device.transfer(bytes([a.CMD_WRITE, a.POWER_CTL, a.MEASURE_ON]), 0.0)
    t_end = 171 / odr_hz + 1.0                   # more than 171 sets: overflowed
    run_to(device, t_end, step=0.01)
    count = struct.unpack("<H", device.transfer(
        bytes([a.CMD_READ, a.FIFO_ENTRIES_L, 0, 0]), t_end)[2:])[0]
    assert count == a.FIFO_CAPACITY
    assert device.transfer(bytes([a.CMD_READ, a.STATUS, 0]), t_end)[2] & a.FIFO_OVERRUN
    newest_x = struct.unpack("<h", device.transfer(
        bytes([a.CMD_READ, a.XDATA_L, 0, 0]), t_end)[2:])[0]
    words = _fifo_words(device, t_end, count)
    taken = device.samples_taken
    assert [w >> 14 for w in words[-3:]] == [0, 1, 2]
    # 512 = 170 sets + 2: the head is where whole sets were pushed past it
    dropped = 3 * taken - count
    assert words[0] >> 14 == dropped % 3
    first_x = (3 - dropped % 3) % 3
    xs = [_signed14(w) for w in words[first_x::3]]
    assert len(xs) == 170 and xs[-1] == newest_x
    per_set = np.polyfit(np.arange(len(xs)), xs, 1)[0]      # mg per set
    assert per_set == pytest.approx(100.0 / odr_hz, rel=0.03)
    assert xs[-1] == pytest.approx(100.0 * t_end, abs=100.0 / odr_hz + 10)
    assert struct.unpack("<H", device.transfer(
        bytes([a.CMD_READ, a.FIFO_ENTRIES_L, 0, 0]), t_end)[2:])[0] == 0


def test_fifo_read_keeps_a_half_read_entry_for_the_next_transaction():
    device = Adxl362(still_then([]), seed=4)
    device.transfer(bytes([a.CMD_WRITE, a.FIFO_CTL, 0x02]), 0.0)
    device.transfer(bytes([a.CMD_WRITE, a.POWER_CTL, a.MEASURE_ON]), 0.0)
    run_to(device, 0.05, step=0.01)                       # 5 sets, 15 entries
    whole = list(device.fifo)
    first = device.transfer(bytes([a.CMD_FIFO]) + bytes(3), 0.05)[1:]   # 1.5 entries
    second = device.transfer(bytes([a.CMD_FIFO]) + bytes(3), 0.05)[1:]
    assert struct.unpack("<HH", first + second[:1]) == tuple(whole[:2])
    assert second[1:] == struct.pack("<H", whole[2])
    assert len(device.fifo) == len(whole) - 3


def test_blocks_from_accel_g_at_match_samples_from_accel_g():
    """The vectorised path (a person's ``accel_g_at``) gives the same codes as asking the
    person sample by sample, noise included (same seed)."""
    accel = still_then([(0.3, 0.9)])

    def accel_at(times):
        return np.array([accel(t) for t in times])

    devices = [Adxl362(accel, seed=7), Adxl362(accel, seed=7, accel_g_at=accel_at)]
    for device in devices:
        device.transfer(bytes([a.CMD_WRITE, a.FIFO_CTL, 0x02]), 0.0)
        device.transfer(bytes([a.CMD_WRITE, a.POWER_CTL, a.MEASURE_ON]), 0.0)
        run_to(device, 2.0, step=0.037)      # 199 samples: overflowed
    assert list(devices[0].fifo) == list(devices[1].fifo)
    assert len(devices[0].fifo) == a.FIFO_CAPACITY


def test_wake_up_mode_has_no_activity_timer():
    """TIME_ACT = 5: at the ODR a 30 ms bump (3 samples) is not activity; in wake-up mode
    (~6 Hz) one sample above the threshold is, whatever TIME_ACT says."""
    def bump(start, length):
        return lambda t: (0.6 if start <= t < start + length else 0.0, 0.0, 1.0)

    for power, length, woke in ((a.MEASURE_ON, 0.03, False),
                                (a.MEASURE_ON | a.WAKEUP, 0.17, True)):
        device = Adxl362(bump(0.5, length), seed=1)
        for addr, value in ((a.THRESH_ACT_L, 200), (a.TIME_ACT, 5),
                            (a.ACT_INACT_CTL, a.ACT_EN | a.ACT_REF), (a.POWER_CTL, power)):
            device.transfer(bytes([a.CMD_WRITE, addr, value]), 0.0)
        run_to(device, 1.0, step=0.01)
        assert bool(device.transfer(bytes([a.CMD_READ, a.STATUS, 0]), 1.0)[2] & a.ACT) == woke


def test_garbage_on_the_socket_is_skipped_and_counted(rig):
    _, emulator, client = rig
    client.sock.sendall(b"\x00\xff\x7e garbage \x13")
    assert client.read(a.PARTID) == b"\xF2"
    assert emulator.framing_errors == 13
    client.close()
    # a client that vanishes mid-message does not take the emulator down
    broken = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    broken.connect(emulator.endpoint)
    broken.sendall(b"T\xff\xff\x0b")
    broken.close()
    again = SpiClient(emulator.endpoint)
    assert again.read(a.DEVID_AD) == b"\xAD"
    again.close()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=40), max_size=20))
def test_any_transactions_leave_the_model_consistent(transactions):
    device = Adxl362(still_then([(0.5, 1.0)]))
    t = 0.0
    for mosi in transactions:
        t += 0.03
        miso = device.transfer(mosi, t)
        assert len(miso) == len(mosi)
    assert device.transfer(bytes([a.CMD_READ, a.DEVID_AD, 0, 0, 0]), t)[2:] == b"\xAD\x1D\xF2"


def test_motion_switch_follows_the_real_persons_day():
    """The apartment's person lies on the bed from about 15 s to 75 s of the day."""
    sim = Simulation(seed=0, speed=40.0)
    lying = [t for t in range(0, 100) if sim.person.state(t).body_activity == "lying"]
    emulator = Adxl362Emulator(sim, "waist", seed=1).start()
    client = SpiClient(emulator.endpoint)
    try:
        motion_switch(client, time_inact_samples=30)  # 5 s still at ~6 Hz
        client.subscribe()
        edge = client.wait_edge(timeout_s=sim.clock.wall_seconds(lying[0] + 20.0))
        t_sleep = sim.clock.now()
        assert edge is not None and not edge & 1
        assert lying[0] + 4.0 < t_sleep < lying[-1]  # asleep only after 5 s of lying still
        edge = client.wait_edge(timeout_s=sim.clock.wall_seconds(lying[-1] + 10.0 - t_sleep))
        t_wake = sim.clock.now()
        assert edge is not None and edge & 1
        assert lying[-1] - 1.0 < t_wake < lying[-1] + 3.0  # awake as the person gets up
    finally:
        client.close()
        emulator.stop()
        sim.stop()
