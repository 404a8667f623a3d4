"""The URG-04LX emulator: real SCIP 2.0 clients (hokuyolx, raw pyserial) over TCP and ptys."""

import functools
import math
import socket
import time

import numpy as np
import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from hokuyolx import HokuyoLX
from actimap.tools.emulators.hokuyo import NO_RETURN, UrgEmulator, range_sigma_mm
from actimap.tools.emulators.sim import Simulation
from actimap.tools.emulators.world import World

BOX = """
name = "box"
[room]
width = 4.0
depth = 4.0
[robot]
start = { x = 2.0, y = 2.0, yaw = 0 }
[person]
start = { x = 3.0, y = 3.0 }
[[furniture]]
type = "bed"
x = 0.4
y = 0.4
width = 0.6
depth = 0.6
[[script]]
activity = "lying"
furniture = 0
duration_s = 10
"""

STEP_ANGLES = (np.arange(44, 726) - 384) * 2 * math.pi / 1024


@functools.lru_cache(maxsize=None)
def apartment():
    """One simulated apartment for the whole module (the laser never moves its robot)."""
    return Simulation(World.default(), seed=3)


def sim_for(world=None):
    return apartment() if world is None else Simulation(world, seed=3)


def truth_mm(sim, emu, timestamp_ms):
    """What the rays meet (walls, furniture, the person's legs) in the scan stamped
    ``timestamp_ms``: step k passes k/1024 of a 100 ms revolution after the stamp."""
    t0 = emu.sensor.boot_t + timestamp_ms / 1000.0
    return sim.scan(STEP_ANGLES, 5.6, t0 + 44 * 0.1 / 1024, time_increment_s=0.1 / 1024) * 1000


def read_reply(read, deadline_s=2.0):
    """Bytes up to and including the LF LF that ends one SCIP reply."""
    data = b""
    end = time.monotonic() + deadline_s
    while not data.endswith(b"\n\n"):
        assert time.monotonic() < end, f"no complete reply, got {data!r}"
        data += read()
    return data


@pytest.fixture
def tcp_urg():
    emu = UrgEmulator(sim_for(), port=0, seed=5).start()
    host, port = emu.endpoint.split(":")
    sock = socket.create_connection((host, int(port)), timeout=2)
    yield emu, sock
    sock.close()
    emu.stop()


def ask(sock, line):
    sock.sendall(line + b"\n")
    return read_reply(lambda: sock.recv(4096))


def test_hokuyolx_gets_682_point_scans_that_match_ray_casting():
    sim = sim_for()
    with UrgEmulator(sim, port=0, seed=11) as emu:
        host, port = emu.endpoint.split(":")
        laser = HokuyoLX(addr=(host, int(port)), tsync=False, convert_time=False)
        scans = [laser.get_dist()] + [(ts, scan) for scan, ts, _ in laser.iter_dist(scans=3)]
        laser.close()
    for timestamp, scan in scans:
        truth = truth_mm(sim, emu, timestamp)
        assert scan.shape == (682,)
        hit = np.isfinite(truth)
        measured = scan >= 20
        assert measured.sum() >= 0.98 * hit.sum()  # dropouts are rare
        assert np.all(scan[~hit] == NO_RETURN)
        both = hit & measured
        error = np.abs(scan[both] - truth[both])
        assert np.all(error <= 5 * range_sigma_mm(truth[both]) + 1)
        assert np.std(scan[both] - truth[both]) > 1.0  # there is noise at all


def test_ranges_from_a_known_pose_equal_geometry():
    """Centre of a 4 m box facing +x: each ray meets a wall at 2 / max(|cos|, |sin|) m."""
    sim = sim_for(World.loads(BOX))
    with UrgEmulator(sim, port=0, seed=2, dropout=0.0) as emu:
        host, port = emu.endpoint.split(":")
        laser = HokuyoLX(addr=(host, int(port)), tsync=False, convert_time=False)
        timestamp, scan = laser.get_dist()
        laser.close()
    expected_mm = 2000.0 / np.maximum(np.abs(np.cos(STEP_ANGLES)), np.abs(np.sin(STEP_ANGLES)))
    walls = np.isclose(truth_mm(sim, emu, timestamp), expected_mm)  # not the person's legs
    assert walls.sum() > 600
    error = np.abs(scan - expected_mm)[walls]
    assert np.all(error <= 5 * range_sigma_mm(expected_mm[walls]) + 1)
    assert abs(int(scan[384 - 44]) - 2000) <= 5 * 20  # straight ahead: the east wall


def test_hokuyolx_default_constructor_with_time_sync_works():
    with UrgEmulator(sim_for(), port=0) as emu:
        host, port = emu.endpoint.split(":")
        laser = HokuyoLX(addr=(host, int(port)))  # %ST, TM0, 10x TM1, TM2, PP, BM
        assert (laser.amin, laser.amax, laser.aforw, laser.ares) == (44, 725, 384, 1024)
        assert laser.scan_freq == 10 and laser.model == "URG-04LX"
        assert laser.laser_state()[0] == 3  # laser on after BM
        timestamp, scan = laser.get_dist()
        assert scan.shape == (682,)
        assert abs(timestamp - time.time() * 1000) < 300
        assert laser.version()["PROT"] == "SCIP 2.0"
        laser.close()


def test_info_lines_carry_the_spec_sums(tcp_urg):
    """PP and VV sums as printed in the SCIP 2.0 spec and a real capture (hardware.md §2)."""
    _, sock = tcp_urg
    pp = ask(sock, b"PP")
    for line in (b"DMIN:20;4", b"DMAX:5600;_", b"AMIN:44;7", b"AMAX:725;o", b"AFRT:384;6",
                 b"SCAN:600;e"):
        assert b"\n" + line + b"\n" in pp
    assert pp.startswith(b"PP\n00P\n")
    vv = ask(sock, b"VV")
    for line in (b"VEND:Hokuyo Automatic Co.,Ltd.;[", b"PROT:SCIP 2.0;N",
                 b"FIRM:3.4.03(17/Dec./2012);T"):
        assert b"\n" + line + b"\n" in vv


def test_gd_reply_is_laid_out_like_the_real_sensor(tcp_urg):
    _, sock = tcp_urg
    assert ask(sock, b"GD0044072501") == b"GD0044072501\n10Q\n\n"  # laser off
    assert ask(sock, b"BM") == b"BM\n00P\n\n"
    assert ask(sock, b"BM") == b"BM\n02R\n\n"
    reply = ask(sock, b"GD0044072501")
    assert len(reply) == 2134  # 682 x 3 chars in 31 lines of 64 + one of 62
    lines = reply.split(b"\n")
    assert lines[:2] == [b"GD0044072501", b"00P"]
    assert [len(line) for line in lines[3:-2]] == [65] * 31 + [63]


def test_md_stream_counts_remaining_scans_then_stops(tcp_urg):
    _, sock = tcp_urg
    assert ask(sock, b"MD0044072500003") == b"MD0044072500003\n00P\n\n"
    echoes = []
    for _ in range(3):
        lines = read_reply(lambda: sock.recv(4096)).split(b"\n")
        echoes.append(lines[0])
        assert lines[1] == b"99b"
    assert echoes == [b"MD0044072500002", b"MD0044072500001", b"MD0044072500000"]
    assert ask(sock, b"%ST") == b"%ST\n00P\n000@\n\n"  # laser off again: standby


def test_ms_two_char_stream_with_cluster_and_skip(tcp_urg):
    _, sock = tcp_urg
    ask(sock, b"MS0100020003102")
    lines = read_reply(lambda: sock.recv(4096)).split(b"\n")
    assert lines[0] == b"MS0100020003101" and lines[1] == b"99b"
    payload = b"".join(line[:-1] for line in lines[3:-2])
    assert len(payload) == 2 * 34  # ceil(101 / 3) clusters, 2 chars each


@pytest.mark.parametrize("line, status", [
    (b"XX", b"0Ee"), (b"GD004407250", b"0C"), (b"GDa04407250 1", b"0C"),
    (b"GD00x4072501", b"01"), (b"GD0044x72501", b"02"),
    (b"GD004407250x", b"03"), (b"GD0044080001", b"04"), (b"GD0700060001", b"05"),
    (b"MD0044072500x01", b"06"), (b"MD00440725000x1", b"07"), (b"TM1", b"04"),
    (b"TM2", b"03"), (b"TM7", b"01"), (b"SCIP2.0", b"0Ee"), (b"VV;abcdefghijklmnopq", b"0G"),
    (b"VV;bad!chars", b"0H"),
])
def test_bad_commands_get_their_error_status(tcp_urg, line, status):
    _, sock = tcp_urg
    reply = ask(sock, line)
    assert reply.split(b"\n")[0] == line
    assert reply.split(b"\n")[1][:2] == status[:2]
    assert reply.endswith(b"\n\n")


def test_time_adjust_mode_refuses_other_commands(tcp_urg):
    _, sock = tcp_urg
    assert ask(sock, b"TM0") == b"TM0\n00P\n\n"
    assert ask(sock, b"TM0") == b"TM0\n02R\n\n"
    assert ask(sock, b"QT") == b"QT\n0Ee\n\n"  # urg_library reads this as "in TM mode"
    first = ask(sock, b"TM1").split(b"\n")[2]
    time.sleep(0.05)
    second = ask(sock, b"TM1").split(b"\n")[2]
    ms = [sum((c - 0x30) << (6 * (3 - i)) for i, c in enumerate(s[:4])) for s in (first, second)]
    assert 40 <= ms[1] - ms[0] <= 150
    assert ask(sock, b"TM2") == b"TM2\n00P\n\n"
    assert ask(sock, b"QT") == b"QT\n00P\n\n"


def test_scip11_boot_needs_the_switch_command():
    with UrgEmulator(sim_for(), port=0, boot_scip1=True) as emu:
        host, port = emu.endpoint.split(":")
        with socket.create_connection((host, int(port)), timeout=2) as sock:
            assert ask(sock, b"QT") == b"QT\nE\n\n"
            assert ask(sock, b"SCIP2.0") == b"SCIP2.0\n0\n\n"
            assert ask(sock, b"QT") == b"QT\n00P\n\n"


def test_pty_model_answers_over_a_real_serial_port(tmp_path):
    with UrgEmulator(sim_for(), link=str(tmp_path / "ttyACM0")) as emu:
        port = serial.Serial(emu.endpoint, 115200, timeout=0.2)
        port.write(b"\nQT\r\nVV\r")  # LF to flush, CRLF and CR terminators
        replies = read_reply(lambda: port.read(4096))
        while replies.count(b"\n\n") < 2:
            replies += read_reply(lambda: port.read(4096))
        assert replies.startswith(b"QT\n00P\n\nVV\n00P\n")
        port.close()


def test_garbage_over_tcp_gets_errors_and_the_sensor_keeps_working(tcp_urg):
    emu, sock = tcp_urg
    sock.sendall(bytes(range(256)) * 3 + b"\n")  # includes LF/CR: several garbage lines
    sock.sendall(b"x" * 200 + b"\n")  # overflows the receive buffer: dropped, no reply
    sock.sendall(b"VV\n")
    reply = b""
    while not reply.endswith(b"SERI:H0904213;H\n\n"):
        reply += read_reply(lambda: sock.recv(4096))
    assert reply.count(b"0Ee\n") >= 1
    assert b"VV\n00P\nVEND:" in reply
    assert emu.overflows >= 1


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_any_bytes_get_a_status_or_silence_never_a_crash(garbage):
    emu = idle_emulator()
    reply = emu.feed(garbage + b"\n")
    for block in reply.split(b"\n\n")[:-1]:
        status = block.split(b"\n")[1]
        assert len(status) in (1, 3)
    emu.feed(b"QT\nTM2\n")
    assert emu.feed(b"PP\n").startswith(b"PP\n00P\n")


@functools.lru_cache(maxsize=None)
def idle_emulator():
    """An emulator fed directly (no thread): the line splitter and the sensor, no transport."""
    return UrgEmulator(sim_for(), link=None)


def test_unplug_and_replug_reboot_the_sensor(tmp_path):
    with UrgEmulator(sim_for(), link=str(tmp_path / "ttyACM0")) as emu:
        port = serial.Serial(emu.endpoint, 115200, timeout=0.2)
        port.write(b"BM\n")
        assert read_reply(lambda: port.read(64)) == b"BM\n00P\n\n"
        emu.unplug()
        with pytest.raises(serial.SerialException):
            for _ in range(5):
                port.read(1)
        port.close()
        emu.replug()
        port = serial.Serial(emu.endpoint, 115200, timeout=0.2)
        port.write(b"BM\n")
        assert read_reply(lambda: port.read(64)) == b"BM\n00P\n\n"  # laser was off again
        port.close()
