"""``actimap emulate``: ready lines, real clients on the printed endpoints, clean Ctrl-C.

Each run is the installed ``actimap`` command in its own process, interrupted the way a
user would (SIGINT, or SIGTERM from a supervisor), which must exit 0.
"""

import os
import queue
import signal
import socket
import subprocess
import threading
import time

import cv2
import pytest
import serial

from actimap.host.cli import main


def _as_in_a_terminal():
    """Ctrl-C reaches the command as it does in a terminal, even when this test run was
    started in the background by a shell without job control (which ignores SIGINT for
    it and, through inheritance, for every process it starts)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def launch(*args, ready=1, timeout_s=30.0):
    """Start ``actimap emulate ARGS``; return the process and its first ``ready`` lines."""
    proc = subprocess.Popen(["actimap", "emulate", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_as_in_a_terminal)
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line.rstrip("\n")) for line in proc.stdout],
                     daemon=True).start()
    got = []
    deadline = time.monotonic() + timeout_s
    while len(got) < ready:
        try:
            got.append(lines.get(timeout=max(deadline - time.monotonic(), 0.01)))
        except queue.Empty:
            proc.kill()
            raise AssertionError(f"ready lines {got}; stderr: {proc.stderr.read()}") from None
    return proc, got


def interrupt(proc, sig=signal.SIGINT):
    proc.send_signal(sig)
    try:
        return proc.wait(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()


def endpoint(line, label):
    prefix = f"{label} ready: "
    assert line.startswith(prefix), line
    return line[len(prefix):]


def test_camera_serves_mjpeg_on_a_free_port_and_ctrl_c_exits_0():
    proc, (line,) = launch("camera", "--port", "0", "--speed", "4")
    try:
        host, port = endpoint(line, "camera").split(":")
        assert host == "127.0.0.1" and int(port) > 0
        cap = cv2.VideoCapture(f"http://{host}:{port}/stream.mjpg")
        ok, frame = cap.read()
        cap.release()
        assert ok and frame.shape == (480, 640, 3)
    finally:
        assert interrupt(proc) == 0


def test_create_on_a_symlinked_pty_answers_the_open_interface(tmp_path):
    link = tmp_path / "create"
    proc, (line,) = launch("create", "--link", str(link))
    try:
        assert endpoint(line, "create") == str(link)
        assert os.path.islink(link)
        with serial.Serial(str(link), 115200, timeout=2) as port:
            port.write(bytes([128]))          # Start (Passive)
            time.sleep(0.1)
            port.reset_input_buffer()
            port.write(bytes([142, 35]))      # Sensors: OI mode
            assert port.read(1) == bytes([1])  # Passive
    finally:
        assert interrupt(proc) == 0
    assert not os.path.lexists(link)  # the symlink goes with the emulator


def test_hokuyo_as_an_ethernet_model_speaks_scip():
    proc, (line,) = launch("hokuyo", "--port", "0")
    try:
        host, port = endpoint(line, "hokuyo").split(":")
        with socket.create_connection((host, int(port)), timeout=5) as conn:
            conn.sendall(b"VV\n")
            reply = b""
            while not reply.endswith(b"\n\n"):
                chunk = conn.recv(4096)
                assert chunk
                reply += chunk
        assert reply.startswith(b"VV\n00P\n")
        assert b"URG-04LX" in reply
    finally:
        assert interrupt(proc, signal.SIGTERM) == 0


def test_vn100_sends_async_output_on_its_pty():
    proc, (line,) = launch("vn100", "--location", "thigh")
    try:
        path = endpoint(line, "vn100")
        with serial.Serial(path, 115200, timeout=3) as port:
            port.reset_input_buffer()
            port.readline()                    # maybe a partial sentence
            sentence = port.readline()
        assert sentence.startswith(b"$VN") and sentence.endswith(b"\r\n")
    finally:
        assert interrupt(proc) == 0


def test_rig_prints_one_ready_line_per_endpoint_with_symlinks(tmp_path):
    expected = ["vn100 waist", "vn100 thigh", "vn100 hand", "adxl362 waist", "adxl362 thigh",
                "adxl362 hand", "xbee", "xbee node 1", "xbee node 2", "xbee node 3", "hokuyo",
                "create", "camera"]
    proc, lines = launch("rig", "--link", str(tmp_path), "--speed", "2", ready=len(expected))
    try:
        labels = [line.split(" ready: ")[0] for line in lines]
        assert labels == expected
        points = dict(line.split(" ready: ") for line in lines)
        for name in ("hokuyo", "create", "xbee"):
            assert points[name] == str(tmp_path / name) and os.path.islink(points[name])
        assert points["vn100 waist"] == str(tmp_path / "vn100-waist")
        assert points["xbee node 2"] == str(tmp_path / "xbee-node2")
        assert points["camera"].startswith("127.0.0.1:")
        assert all(os.path.exists(points[f"adxl362 {where}"]) for where in ("waist", "hand"))
    finally:
        assert interrupt(proc) == 0


def test_duration_ends_the_run_by_itself():
    done = subprocess.run(["actimap", "emulate", "create", "--duration", "1", "--speed", "5"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0
    assert done.stdout.startswith("create ready: /dev/")


def test_invalid_world_exits_2_naming_file_and_item(tmp_path, capsys):
    world = tmp_path / "bad.toml"
    world.write_text('[room]\nwidth = 4.0\ndepth = 3.0\ncolour = "red"\n'
                     '[[furniture]]\ntype = "bed"\nx = 1\ny = 1\nwidth = 1\ndepth = 1\n'
                     '[[script]]\nactivity = "lying"\nfurniture = 0\nduration_s = 5\n')
    assert main(["emulate", "camera", "--world", str(world)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert str(world) in err and "[room]" in err and "colour" in err


def test_missing_world_file_exits_2(tmp_path, capsys):
    assert main(["emulate", "rig", "--world", str(tmp_path / "nowhere.toml")]) == 2
    assert "nowhere.toml" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["create", "--port", "5000"], "--port is for"),
    (["camera", "--speed", "0"], "--speed must be > 0"),
    (["rig", "--link", "/nonexistent/dir"], "existing directory"),
    (["camera", "--link", "/tmp/cam"], "--link is for serial devices"),
    (["camera", "--camera", "99999x99999@15"], "at most 4096 x 4096 pixels"),
    (["camera", "--camera", "640x480@1e9"], "240 frames per second"),
    (["rig", "--camera", "640x480@inf"], "240 frames per second"),
])
def test_bad_usage_exits_2_with_a_reason(argv, words, capsys):
    assert main(["emulate", *argv]) == 2
    assert words in capsys.readouterr().err


@pytest.mark.parametrize("device", ["xbee", "vn100", "create", "hokuyo"])
@pytest.mark.parametrize("kind", ["file", "directory"])
def test_link_refuses_a_path_that_is_not_a_symlink(tmp_path, capsys, device, kind):
    victim = tmp_path / "victim"
    if kind == "file":
        victim.write_text("mine")
    else:
        victim.mkdir()
    assert main(["emulate", device, "--link", str(victim)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"actimap emulate: {victim} exists and is not a symlink; choose another --link"
    assert sorted(os.listdir(tmp_path)) == ["victim"]        # no link, no temporary link
    if kind == "file":
        assert victim.read_text() == "mine"
    else:
        assert os.listdir(victim) == []


def test_xbee_node_link_in_the_way_leaves_no_other_link(tmp_path, capsys):
    (tmp_path / "xb-node2").write_text("mine")
    assert main(["emulate", "xbee", "--link", str(tmp_path / "xb")]) == 2
    assert "xb-node2 exists and is not a symlink" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["xb-node2"]


def test_link_replaces_a_symlink_and_removes_only_its_own(tmp_path):
    link = tmp_path / "create"
    os.symlink("/nonexistent/old-device", link)           # stale: replaced
    done = subprocess.run(["actimap", "emulate", "create", "--link", str(link),
                           "--duration", "1", "--speed", "5"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.startswith(f"create ready: {link}")
    assert not os.path.lexists(link) and os.listdir(tmp_path) == []
    proc, lines = launch("create", "--link", str(link))
    os.unlink(link)
    os.symlink("/dev/null", link)                           # someone else's now: kept
    assert interrupt(proc, signal.SIGTERM) == 0
    assert os.readlink(link) == "/dev/null"
