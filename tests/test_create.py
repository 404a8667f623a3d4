"""The Create emulator: pycreate2 and raw Open Interface bytes over a real pty."""

import functools
import gc
import math
import struct
import time

import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from pycreate2 import Create2
from actimap.tools.emulators.create import FULL, OFF, PASSIVE, SAFE, CreateEmulator, OpenInterface

from actimap.tools.emulators.robot import Robot
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World


def read_exactly(port, count, timeout_s=2.0):
    data = b""
    end = time.monotonic() + timeout_s
    while len(data) < count and time.monotonic() < end:
        data += port.read(count - len(data))
    return data


@pytest.fixture
def create2(tmp_path):
    sim = Simulation(seed=2)
    with CreateEmulator(sim, "create2", link=str(tmp_path / "ttyUSB0")) as emu:
        port = serial.Serial(emu.endpoint, 115200, timeout=0.5)
        yield sim, emu, port
        port.close()


def test_pycreate2_drives_the_robot_and_reads_it_back(tmp_path):
    sim = Simulation(seed=2, slip=0.0)  # no wheel slip: encoders must match the true travel
    with CreateEmulator(sim, "create2", link=str(tmp_path / "ttyUSB0")) as emu:
        bot = Create2(emu.endpoint)
        bot.start()
        bot.safe()
        before = bot.get_sensors()
        assert before.open_interface_mode == SAFE
        x0, y0, yaw0 = sim.robot.pose
        bot.drive_direct(200, 200)
        time.sleep(1.0)
        bot.drive_direct(0, 0)
        after = bot.get_sensors()
        x1, y1, _ = sim.robot.pose
        moved_m = math.hypot(x1 - x0, y1 - y0)
        assert 0.17 < moved_m < 0.26
        counts = (after.encoder_counts_left - before.encoder_counts_left) & 0xFFFF
        assert counts * math.pi * 72 / 508.8 == pytest.approx(moved_m * 1000, abs=5)
        assert after.distance == pytest.approx(moved_m * 1000, abs=5)
        assert after.encoder_counts_right == after.encoder_counts_left  # straight
        assert after.voltage > 12000 and after.battery_capacity == 2696
        assert emu.oi.songs[3] == bytes([70, 0])  # pycreate2's song-clearing sequence parsed
        del bot  # pycreate2's __del__: stop, LEDs, digits, songs, Stop (173)
        gc.collect()
        assert emu.oi.mode == OFF
        assert emu._thread.is_alive()


def test_drive_arc_and_spin_set_the_wheels_like_the_spec(create2):
    sim, emu, port = create2
    port.write(bytes([128, 132]) + bytes([137]) + struct.pack(">hh", 200, 500))
    time.sleep(0.1)
    assert emu.oi.wheels_mm_s == (247, 153)  # right, left on a 500 mm arc (235 mm axle)
    port.write(bytes([137]) + struct.pack(">hh", 100, 1))
    time.sleep(0.1)
    assert emu.oi.wheels_mm_s == (100, -100)  # spin counter-clockwise
    port.write(bytes([137]) + struct.pack(">hH", 100, 0x8000))
    time.sleep(0.1)
    assert emu.oi.wheels_mm_s == (100, 100)
    port.write(bytes([146]) + struct.pack(">hh", 255, -255))
    time.sleep(0.1)
    assert emu.oi.wheels_mm_s == (500, -500)
    port.write(bytes([128]))  # back to Passive: the wheels stop
    time.sleep(0.1)
    assert emu.oi.wheels_mm_s == (0, 0) and emu.oi.mode == PASSIVE


def test_drive_is_ignored_outside_safe_and_full(create2):
    sim, emu, port = create2
    port.write(bytes([145, 0, 100, 0, 100]))  # Off
    port.write(bytes([128, 145, 0, 100, 0, 100]))  # Passive
    time.sleep(0.1)
    assert emu.oi.wheels_mm_s == (0, 0)


def test_stream_frames_every_15_ms_with_a_zero_sum(create2):
    sim, emu, port = create2
    port.write(bytes([128, 131, 148, 3, 7, 43, 44]))
    time.sleep(0.35)
    port.write(bytes([150, 0]))  # pause
    time.sleep(0.05)
    data = port.read(4096)
    frame_len = 3 + 1 + 1 + 1 + 2 + 1 + 2
    frames = [data[i:i + frame_len] for i in range(0, len(data) - frame_len + 1, frame_len)]
    assert 18 <= len(frames) <= 27
    for frame in frames:
        assert frame[0] == 19 and frame[1] == frame_len - 3
        assert sum(frame) & 0xFF == 0
        assert (frame[2], frame[4], frame[7]) == (7, 43, 44)
    assert port.read(100) == b""  # paused


def test_query_list_and_group_sizes(create2):
    sim, emu, port = create2
    port.write(bytes([128, 149, 3, 35, 22, 26]))
    reply = read_exactly(port, 5)
    assert struct.unpack(">BHH", reply) == (PASSIVE, 15400, 2696)
    for group, size in ((0, 26), (1, 10), (2, 6), (3, 10), (4, 14), (5, 12), (6, 52),
                        (100, 80), (101, 28), (106, 12), (107, 9)):
        port.write(bytes([142, group]))
        assert len(read_exactly(port, size)) == size
    port.write(bytes([142, 99]))  # no such packet: the robot stays silent
    assert port.read(10) == b""


def test_create1_model_has_groups_0_to_6_only(tmp_path):
    sim = Simulation(seed=2)
    with CreateEmulator(sim, "create1", link=str(tmp_path / "ttyUSB0")) as emu:
        port = serial.Serial(emu.endpoint, 57600, timeout=0.3)
        port.write(bytes([128, 130, 142, 6]))
        assert len(read_exactly(port, 52)) == 52
        assert emu.oi.mode == SAFE
        port.write(bytes([142, 100, 142, 43]))
        assert port.read(10) == b""
        port.write(bytes([145, 0, 100, 0, 100]))
        time.sleep(0.5)
        port.write(bytes([145, 0, 0, 0, 0, 142, 19, 142, 20]))
        distance, angle = struct.unpack(">hh", read_exactly(port, 4))
        assert 35 < distance < 65 and angle == 0
        port.close()


def test_safe_mode_drops_to_passive_when_the_robot_is_lifted(create2):
    sim, emu, port = create2
    port.write(bytes([128, 131, 145, 0, 100, 0, 100]))
    time.sleep(0.1)
    assert emu.oi.wheels_mm_s == (100, 100)
    emu.lift()
    time.sleep(0.1)
    assert emu.oi.mode == PASSIVE and emu.oi.wheels_mm_s == (0, 0)
    port.write(bytes([142, 7]))
    assert read_exactly(port, 1) == bytes([0b1100])


def test_bumps_are_reported_when_driving_into_a_wall(tmp_path):
    sim = Simulation(seed=2, speed=8.0, robot_start=(3.6, 1.0, -math.pi / 2))
    with CreateEmulator(sim, "create2", link=str(tmp_path / "tty")) as emu:
        port = serial.Serial(emu.endpoint, 115200, timeout=0.5)
        port.write(bytes([128, 132, 145, 1, 244, 1, 244]))  # full speed at the south wall
        time.sleep(0.5)
        port.write(bytes([142, 7]))
        assert read_exactly(port, 1)[0] & 0b11 == 0b11
        port.close()
    assert sim.robot.pose[1] > 0.1


def test_reset_prints_boot_text_and_song_play_is_reported(create2):
    sim, emu, port = create2
    port.write(bytes([128, 140, 1, 2, 60, 32, 62, 32, 141, 1, 142, 37]))
    assert read_exactly(port, 1) == b"\x01"
    port.write(bytes([164]) + b"ABCD" + bytes([139, 4, 128, 255]))
    time.sleep(0.1)
    assert emu.oi.digits == b"ABCD" and emu.oi.leds == (4, 128, 255)
    port.write(bytes([7]))
    assert b"bl-start" in read_exactly(port, 20)
    assert emu.oi.mode == OFF


@functools.cache
def _world():
    return World.default()


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=400))
def test_any_bytes_are_parsed_or_ignored_never_a_crash(garbage):
    # a fresh robot per example, in a world loaded once (planning a person's day for each of
    # 200 examples took half a minute and the OI never reads the person)
    oi = OpenInterface("create2", Robot(_world(), seed=2))
    oi.feed(bytes([128]) + garbage, 0.0)
    oi.tick(0.1)
    oi.stream_frame()
    oi.feed(bytes(520), 0.2)  # completes whatever command the garbage began
    assert len(oi.feed(bytes([128, 142, 100]), 0.3)) == 80


def test_garbage_over_the_pty_leaves_the_robot_answering(create2):
    sim, emu, port = create2
    port.write(bytes(range(256)) + bytes(520))
    port.write(bytes([128, 142, 35]))
    reply = read_exactly(port, 200, timeout_s=1.0)
    assert reply.endswith(bytes([PASSIVE]))
    assert emu._thread.is_alive() and emu.oi.ignored_bytes > 0


def test_baud_opcode_switches_the_robot_and_a_wrong_speed_garbles_the_line(create2):
    sim, emu, port = create2
    port.write(bytes([128, 142, 35]))
    assert read_exactly(port, 1) == bytes([PASSIVE])
    port.write(bytes([129, 10]))  # 57600 from now on
    time.sleep(0.1)
    assert emu.oi.baud == 57600
    port.write(bytes([142, 35]))
    assert port.read(1) == b""  # the robot heard noise, not a Sensors command
    port.baudrate = 57600
    port.write(bytes([142, 35]))
    assert read_exactly(port, 1) == bytes([PASSIVE])
