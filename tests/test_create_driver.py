"""The Create driver against the Create emulator over a real pty."""

import math
import threading
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from actimap.host.cli import main
from actimap.host.drivers.create import CreateDriver, Reading, StreamParser
from actimap.tools.emulators.create import SAFE, CreateEmulator
from actimap.tools.emulators.pty_link import PtyLink

from actimap.tools.emulators.sim import Simulation

#: Emulators on the wall clock over ptys: alone under pytest-xdist (tests/parallel.py).
pytestmark = pytest.mark.wall_clock


def wait_for(condition, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return False


def drive_for(driver, sim, v_mps, w_rps, world_s):
    """Keep commanding (v, w) every 0.1 s of world time, as a controller would."""
    end = sim.clock.now() + world_s
    while sim.clock.now() < end:
        driver.drive(v_mps, w_rps)
        sim.clock.sleep(0.1)
    driver.stop()
    sim.clock.sleep(0.2)


@pytest.fixture(params=["create2", "create1"])
def rig(request, tmp_path):
    sim = Simulation(seed=3, speed=2.0, model=request.param)
    emu = CreateEmulator(sim, request.param, link=str(tmp_path / "ttyUSB0")).start()
    driver = CreateDriver(emu.endpoint, model=request.param, clock=sim.clock.now)
    yield sim, emu, driver
    driver.close()
    emu.stop()


def test_odometry_follows_the_robot_straight_and_turning(rig):
    sim, emu, driver = rig
    driver.open().start()
    assert wait_for(lambda: driver.latest is not None)
    assert emu.oi.mode == SAFE
    x0, y0, yaw0 = sim.robot.pose
    drive_for(driver, sim, 0.2, 0.0, 1.0)
    x1, y1, yaw1 = sim.robot.pose
    moved = math.hypot(x1 - x0, y1 - y0)
    assert 0.15 < moved < 0.25
    odom = driver.latest
    assert odom.x == pytest.approx(moved, abs=0.01)
    assert abs(odom.y) < 0.01 and abs(odom.yaw) < 0.02
    drive_for(driver, sim, 0.0, 1.0, 1.0)
    turned = sim.robot.pose[2] - yaw1
    assert 0.7 < turned < 1.3
    assert driver.latest.yaw == pytest.approx(turned, abs=math.radians(2))
    assert driver.latest.t == pytest.approx(sim.clock.now(), abs=0.1)
    assert driver.garbage_bytes == 0 and driver.bad_frames == 0


def test_velocity_is_reported_in_si(rig):
    sim, emu, driver = rig
    driver.open().start()
    end = sim.clock.now() + 0.8
    seen = []
    while sim.clock.now() < end:
        driver.drive(0.3, 0.0)
        sim.clock.sleep(0.1)
        seen.append(driver.latest.v_mps)
    assert seen[-1] == pytest.approx(0.3, abs=0.03)
    assert emu.oi.wheels_mm_s == (300, 300)


def test_watchdog_stops_the_wheels_when_commands_stop(rig):
    sim, emu, driver = rig
    driver.open().start()
    driver.drive(0.2, 0.0)
    start = sim.robot.pose
    assert wait_for(lambda: emu.oi.wheels_mm_s == (200, 200))
    assert wait_for(lambda: emu.oi.wheels_mm_s == (0, 0), timeout_s=3.0)
    assert driver.watchdog_stops == 1
    moved = math.hypot(sim.robot.pose[0] - start[0], sim.robot.pose[1] - start[1])
    assert 0.08 < moved < 0.14  # 0.5 s at 0.2 m/s, and a frame or two


def test_bump_stops_the_robot_and_refuses_forward_motion(tmp_path):
    sim = Simulation(seed=3, speed=2.0, robot_start=(3.6, 0.45, -math.pi / 2))
    with CreateEmulator(sim, "create2", link=str(tmp_path / "tty")) as emu:
        driver = CreateDriver(emu.endpoint, clock=sim.clock.now)
        driver.open().start()
        end = sim.clock.now() + 2.0
        while sim.clock.now() < end and not driver.safety_stops:
            driver.drive(0.3, 0.0)  # towards the south wall
            sim.clock.sleep(0.05)
        assert driver.safety_stops == 1
        assert wait_for(lambda: driver.latest.bumped)
        assert wait_for(lambda: emu.oi.wheels_mm_s == (0, 0))
        driver.drive(0.3, 0.0)
        sim.clock.sleep(0.1)
        assert emu.oi.wheels_mm_s == (0, 0)
        driver.drive(-0.1, 0.0)  # backing away is allowed
        assert wait_for(lambda: emu.oi.wheels_mm_s == (-100, -100))
        driver.close()


def test_wheel_drop_stops_the_robot(tmp_path):
    sim = Simulation(seed=3, speed=2.0)
    with CreateEmulator(sim, "create2", link=str(tmp_path / "tty")) as emu:
        driver = CreateDriver(emu.endpoint, clock=sim.clock.now, mode="full")
        driver.open().start()
        driver.drive(0.1, 0.5)
        assert wait_for(lambda: emu.oi.wheels_mm_s != (0, 0))
        emu.lift()  # in Full mode the OI keeps driving; the driver must stop it
        assert wait_for(lambda: emu.oi.wheels_mm_s == (0, 0))
        assert driver.safety_stops == 1
        driver.drive(0.0, 0.5)
        sim.clock.sleep(0.1)
        assert emu.oi.wheels_mm_s == (0, 0)
        emu.lift(False)
        assert wait_for(lambda: driver.latest is not None and not driver._dropped)
        driver.drive(0.0, 0.5)
        assert wait_for(lambda: emu.oi.wheels_mm_s != (0, 0))
        driver.close()


def test_pycreate2_bump_labels_are_corrected():
    right_bump_and_left_drop = bytes([0b1001]) + bytes(79)
    reading = Reading.create2(right_bump_and_left_drop)
    assert reading.bump_right and not reading.bump_left
    assert reading.drop_left and not reading.drop_right


def frame(payload, packet_id=100):
    body = bytes([19, len(payload) + 1, packet_id]) + payload
    return body + bytes([(-sum(body)) & 0xFF])


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.binary(min_size=80, max_size=80),
                          st.binary(max_size=60).filter(lambda b: 19 not in b)),
                min_size=1, max_size=6),
       st.integers(1, 97))
def test_parser_finds_every_frame_between_garbage_in_any_chunking(items, chunk):
    parser = StreamParser(100, 80)
    stream = b"".join(junk + frame(payload) for payload, junk in items)
    got = []
    for i in range(0, len(stream), chunk):
        got += parser.feed(stream[i:i + chunk])
    assert got == [payload for payload, _ in items]
    assert parser.garbage_bytes == sum(len(junk) for _, junk in items)


def test_garbage_on_the_link_is_skipped_and_no_frame_is_lost(rig):
    sim, emu, driver = rig
    driver.open().start()
    assert wait_for(lambda: driver.frames > 5)
    size = 80 if driver.model == "create2" else 52
    group = 100 if driver.model == "create2" else 6
    junk = [b"2015-08-24 debug: battery ok\r\n", bytes([19, size + 1, group]) + bytes(20),
            bytes([19, 19, 19, 0, 255]), bytes(range(256))]
    time.sleep(0.05)
    before_sent, before_got = emu.frames_sent, driver.frames
    for data in junk * 3:
        emu.inject(data)
        time.sleep(0.03)
    sent = emu.frames_sent
    assert wait_for(lambda: driver.frames >= before_got + (sent - before_sent))
    sim.clock.sleep(0.1)
    assert driver.garbage_bytes > 800
    assert driver.bad_frames >= 1
    lost = (emu.frames_sent - before_sent) - (driver.frames - before_got)
    assert lost <= 1  # at most the frame in flight when we looked


def test_unplug_is_reported_and_the_robot_is_set_up_again_on_replug(rig):
    sim, emu, driver = rig
    lines = []
    driver.port._log = lines.append
    driver.open().start()
    assert wait_for(lambda: driver.frames > 3)
    emu.unplug()
    assert wait_for(lambda: driver.port.disconnects == 1)
    assert any("lost" in line for line in lines)
    emu.oi.mode = 1  # the robot fell back to Passive meanwhile
    time.sleep(0.3)
    frames = driver.frames
    emu.replug()
    assert wait_for(lambda: driver.frames > frames + 3, timeout_s=10)
    assert driver.port.reconnects >= 1 and emu.oi.mode == SAFE


def run_probe(capsys, *argv):
    status = main(["probe", "create", *argv])
    out = capsys.readouterr()
    return status, out.out, out.err


def test_probe_names_the_model_and_reads_the_battery(capsys, tmp_path):
    sim = Simulation(seed=3)
    with CreateEmulator(sim, "create2", link=str(tmp_path / "c2")) as emu:
        status, out, _ = run_probe(capsys, emu.endpoint)
    assert status == 0 and "Create 2" in out and "15.40 V" in out and "encoders" in out
    with CreateEmulator(sim, "create1", link=str(tmp_path / "c1")) as emu:
        status, out, _ = run_probe(capsys, emu.endpoint, "--baud", "57600")
    assert status == 0 and "Create 1" in out and "57600" in out


def test_probe_at_the_wrong_baud_says_so(capsys, tmp_path):
    sim = Simulation(seed=3)
    with CreateEmulator(sim, "create1", link=str(tmp_path / "c1")) as emu:
        status, _, err = run_probe(capsys, emu.endpoint)  # 115200 to a 57600 robot
    assert status == 1 and len(err.strip().splitlines()) == 1
    assert "115200 baud" in err and "57600" in err


def test_probe_of_a_missing_port_or_silent_robot_is_one_line_and_exit_1(capsys, tmp_path):
    status, _, err = run_probe(capsys, str(tmp_path / "ttyUSB7"))
    assert status == 1 and len(err.strip().splitlines()) == 1 and "ttyUSB7" in err
    with PtyLink(str(tmp_path / "off")) as silent:
        status, _, err = run_probe(capsys, silent.name)
    assert status == 1 and len(err.strip().splitlines()) == 1
    assert "no reply" in err and "baud" in err


def test_a_drive_command_after_a_replug_never_deadlocks_on_the_reconnect(rig):
    """A wheel command while the port is down must not reopen it under the write lock.

    The reopen runs the robot's set-up (Start, Safe, stream), which takes the driver's write
    lock; a drive command that triggered it while holding that lock hung the caller for good
    (the agent's shutdown, and so the robot's stop).  Without the reader thread nothing
    else reopens the port, so the command itself is what would.
    """
    sim, emu, driver = rig
    driver.port.open()
    emu.unplug()
    assert wait_for(lambda: driver.port.read_available() == b"" and driver.port.disconnects == 1)
    emu.oi.mode = 1                       # the robot fell back to Passive meanwhile
    emu.replug()
    time.sleep(2 * driver.port.backoff_min_s)
    commander = threading.Thread(target=driver.drive, args=(0.1, 0.0), daemon=True)
    commander.start()
    commander.join(timeout=3.0)
    assert not commander.is_alive(), "drive() deadlocked reopening the port under its lock"
    assert driver.port.writes_dropped >= 1 and driver.port.reconnects == 0
    driver.port.read_available()          # the reader's side reopens and sets the robot up
    assert driver.port.reconnects == 1
    assert wait_for(lambda: emu.oi.mode == SAFE)
