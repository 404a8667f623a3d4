"""``actimap flash`` onto ``actimap emulate board`` with the real mpremote and micropython.

The board is the installed CLI in its own process (a pty REPL, a folder as its flash, the
VN-100, ADXL362 and XBee emulators on its pins); the host end is the real
``XBeeCoordinator`` on the board's coordinator pty, so a test sees what the agent would.
"""

import os
import queue
import signal
import subprocess
import sys
import threading
import time

import pytest
import serial

from actimap.host.drivers.xbee import XBeeCoordinator
from actimap.host.messages import ImuSample, NodeStatus
from tests.mpy import REPO

#: An emulated board (micropython over a pty, the device emulators) on the wall clock:
#: alone under pytest-xdist (tests/parallel.py).
pytestmark = pytest.mark.wall_clock

ACTIMAP = [sys.executable, "-m", "actimap.host.cli"]
#: 2 s of a 20 Hz stream
ENOUGH_SAMPLES = 40


def _as_in_a_terminal():
    """SIGINT reaches the command even when the suite runs in a shell's background."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _lines(stream):
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line.rstrip("\n")) for line in stream],
                     daemon=True).start()
    return lines


class Board:
    """``actimap emulate board`` worn on the thigh; ``ready``: label -> endpoint."""

    def __init__(self, tmp_path, fs=True, timeout_s=30.0):
        self.link = str(tmp_path / "board")
        self.fs = tmp_path / "fs" if fs else None
        argv = ["emulate", "board", "--link", self.link, "--location", "thigh"]
        if fs:
            argv += ["--fs", str(self.fs)]
        self.proc = subprocess.Popen(ACTIMAP + argv, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, cwd=REPO,
                                     preexec_fn=_as_in_a_terminal)
        self.stdout, self.stderr = _lines(self.proc.stdout), _lines(self.proc.stderr)
        self.ready = {}
        deadline = time.monotonic() + timeout_s
        while len(self.ready) < 2:
            try:
                line = self.stdout.get(timeout=max(deadline - time.monotonic(), 0.01))
            except queue.Empty:
                self.proc.kill()
                raise AssertionError("no ready lines: %r" % self.ready) from None
            label, _, endpoint = line.partition(" ready: ")
            self.ready[label] = endpoint
        assert self.ready["board"] == self.link

    def stop(self, sig=signal.SIGTERM):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=15)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def board(tmp_path):
    board = Board(tmp_path)
    yield board
    assert board.stop() == 0


def flash(port, node_id, location, timeout=60):
    return subprocess.run(ACTIMAP + ["flash", "--port", port, "--node-id", str(node_id),
                                     "--location", location], capture_output=True, text=True,
                          cwd=REPO, timeout=timeout)


def listen(board):
    """The host's coordinator on the board's network, reading in its own thread."""
    return XBeeCoordinator(board.ready["xbee"]).open().start()


def samples_from(coordinator, node_id, n=ENOUGH_SAMPLES, timeout_s=30.0, after=0.0):
    """Every record that arrived after ``after`` until ``n`` IMU samples of ``node_id``."""
    records = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        records += [r for r in coordinator.drain() if r.t > after]
        if sum(isinstance(r, ImuSample) and r.node_id == node_id for r in records) >= n:
            return records
        time.sleep(0.1)
    raise AssertionError("node %d sent %d records, %d samples within %.0f s" % (
        node_id, len(records), sum(isinstance(r, ImuSample) for r in records), timeout_s))


def _assert_streams(records, node_id, location):
    samples = [r for r in records if isinstance(r, ImuSample)]
    assert {(s.node_id, s.location) for s in samples} == {(node_id, location)}
    statuses = [r for r in records if isinstance(r, NodeStatus)]
    assert {(s.node_id, s.location) for s in statuses} <= {(node_id, location)}
    # real VN-100 data: gravity and the wearer's motion, about 1 g on average
    full = [s for s in samples if not s.accel_only]
    g = sum(sum(a * a for a in s.accel_mps2) ** 0.5 for s in full) / len(full)
    assert 7.0 < g < 13.0, g


def test_flashed_node_joins_the_coordinator_and_streams_thigh_samples_as_node_2(board):
    coordinator = listen(board)
    try:
        done = flash(board.link, 2, "thigh")
        assert done.returncode == 0, done.stderr
        assert "flashed node 2 (thigh)" in done.stdout
        _assert_streams(samples_from(coordinator, 2), 2, "thigh")
    finally:
        coordinator.close()
    assert (board.fs / "lib" / "node.mpy").exists()          # compiled, as on a Pico
    assert not (board.fs / "lib" / "board_unix.mpy").exists()


def test_a_second_flash_with_another_config_changes_what_the_node_sends(board):
    coordinator = listen(board)
    try:
        assert flash(board.link, 2, "thigh").returncode == 0
        samples_from(coordinator, 2)
        done = flash(board.link, 1, "waist")
        assert done.returncode == 0, done.stderr
        flashed = time.monotonic()
        # node 2's firmware stopped when mpremote interrupted it; after the reset only the
        # new config's node is on the air
        _assert_streams(samples_from(coordinator, 1, after=flashed), 1, "waist")
    finally:
        coordinator.close()


def test_a_board_killed_mid_copy_is_one_line_and_exit_1_and_the_next_flash_succeeds(
        tmp_path):
    board = Board(tmp_path)
    first = tmp_path / "fs" / "lib" / "adxl362_drv.mpy"      # mpremote copies in order
    flashing = subprocess.Popen(ACTIMAP + ["flash", "--port", board.link, "--node-id", "1",
                                           "--location", "waist"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        deadline = time.monotonic() + 30
        while not first.exists() and time.monotonic() < deadline:
            time.sleep(0.005)
        assert first.exists(), "the copy never started"
        assert board.stop() == 0                            # the board goes away
        out, err = flashing.communicate(timeout=60)
    finally:
        if flashing.poll() is None:
            flashing.kill()
    assert flashing.returncode == 1, out + err
    assert len(err.strip().splitlines()) == 1, err
    assert "stopped answering mid-copy" in err and board.link in err
    assert not (tmp_path / "fs" / "node_config.json").exists()   # it did stop mid-copy

    board = Board(tmp_path)                                  # same flash folder, same port
    try:
        coordinator = listen(board)
        try:
            done = flash(board.link, 1, "waist")
            assert done.returncode == 0, done.stderr
            _assert_streams(samples_from(coordinator, 1), 1, "waist")
        finally:
            coordinator.close()
    finally:
        assert board.stop() == 0


class Repl:
    """The board's USB serial port as a terminal would read it: ``until(marker)``."""

    def __init__(self, path):
        self.port = serial.Serial(path, 115200, timeout=0.05)
        self.pending = b""

    def write(self, data):
        self.port.write(data)

    def until(self, marker, timeout_s=10.0):
        """What arrived up to and including ``marker``; the rest waits for the next call."""
        deadline = time.monotonic() + timeout_s
        while marker not in self.pending and time.monotonic() < deadline:
            self.pending += self.port.read(4096)
        assert marker in self.pending, self.pending
        end = self.pending.index(marker) + len(marker)
        out, self.pending = self.pending[:end], self.pending[end:]
        return out

    def close(self):
        self.port.close()


def test_board_runs_boot_then_main_ctrl_c_interrupts_it_and_resets_reboot_it(tmp_path):
    fs = tmp_path / "fs"
    fs.mkdir()
    (fs / "boot.py").write_text("print('boot ran')\n")
    (fs / "main.py").write_text("import time\nwith open('runs.txt', 'a') as f:\n"
                                "    f.write('x')\nprint('main ran')\nwhile True:\n"
                                "    time.sleep_ms(10)\n")
    board = Board(tmp_path)
    try:
        repl = Repl(board.link)
        try:
            repl.write(b"\x03")         # the power-on run may have printed before we opened
            repl.until(b"KeyboardInterrupt")
            repl.until(b">>> ")
            repl.write(b"\x04")         # Ctrl-D at the REPL: soft reset, boot.py and main.py
            out = repl.until(b"main ran")
            assert out.index(b"MPY: soft reboot") < out.index(b"boot ran")
            repl.write(b"\x03")
            repl.until(b">>> ")
            repl.write(b"import machine; machine.reset()\r")    # hard reset: both again
            out = repl.until(b"main ran")
            assert b"boot ran" in out and b"soft reboot" not in out
        finally:
            repl.close()
    finally:
        assert board.stop() == 0
    assert (fs / "runs.txt").read_text() == "xxx"
    # mpremote interrupts main.py and soft-resets in the raw REPL, which skips main.py
    # (a main.py that runs forever would keep it out otherwise)
    board = Board(tmp_path)
    try:
        done = subprocess.run([os.path.join(os.path.dirname(sys.executable), "mpremote"),
                               "connect", board.link, "exec", "print(1 + 1)"],
                              capture_output=True, text=True, timeout=30)
        assert done.returncode == 0 and done.stdout.strip() == "2", done.stdout + done.stderr
    finally:
        assert board.stop() == 0
    assert (fs / "runs.txt").read_text() == "xxxx"             # power-on only


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_stopping_removes_the_link_and_the_temporary_filesystem(tmp_path, sig):
    board = Board(tmp_path, fs=False)
    line = board.stderr.get(timeout=10)
    assert line.startswith("board fs: ")
    fs = line[len("board fs: "):]
    assert os.path.isdir(fs) and os.path.islink(board.link)
    assert board.stop(sig) == 0
    assert not os.path.exists(fs) and not os.path.lexists(board.link)
    assert not os.path.lexists(board.link + "-xbee")


def test_link_refuses_a_file_in_the_way(tmp_path):
    path = tmp_path / "board"
    path.write_text("mine")
    done = subprocess.run(ACTIMAP + ["emulate", "board", "--link", str(path)],
                          capture_output=True, text=True, cwd=REPO, timeout=30)
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and str(path) in done.stderr
    assert path.read_text() == "mine"
