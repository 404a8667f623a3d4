"""No temp folder or pty link outlives ``actimap emulate rig`` or ``actimap run --live``,
stopped by SIGINT, by a SIGTERM to the whole process group (as a supervisor or a shell
sends it) or by ``--duration``: each run gets a fresh TMPDIR, empty afterwards.  The narrow
windows — a signal while a link is being placed, or while the rig is being stopped — are
reproduced in-process by landing the signal exactly there."""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from actimap.host.signals import uninterrupted
from actimap.tools.emulators import pty_link
from actimap.tools.emulators.rig import EmulatedRig


@pytest.fixture(autouse=True)
def ctrl_c_raises():
    """Ctrl-C raises KeyboardInterrupt in this process, as in the terminal the code under
    test runs in: a pytest-xdist worker ignores SIGINT (its controller takes Ctrl-C)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _as_in_a_terminal():
    """Ctrl-C reaches the command as in a terminal even under a shell that ignores it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _left(folder):
    return sorted(os.path.join(d, name) for d, dirs, files in os.walk(folder)
                  for name in dirs + files)


def _start(argv, tmp, ready):
    proc = subprocess.Popen(["actimap", *argv], env=dict(os.environ, TMPDIR=str(tmp)),
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True, preexec_fn=_as_in_a_terminal)
    for line in proc.stdout:
        if line.startswith(ready):
            return proc
    proc.wait(timeout=30)
    raise AssertionError(f"{argv} exited {proc.returncode} before {ready!r}")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_emulate_rig_leaves_nothing(tmp_path, sig):
    tmp, links = tmp_path / "tmp", tmp_path / "links"
    tmp.mkdir()
    links.mkdir()
    proc = _start(["emulate", "rig", "--link", str(links)], tmp, "camera ready")
    assert os.listdir(links)
    os.killpg(proc.pid, sig) if sig == signal.SIGTERM else proc.send_signal(sig)
    assert proc.wait(timeout=30) == 0
    time.sleep(0.5)         # the worn child may still be removing its folders
    assert _left(tmp) == [] and _left(links) == []


@pytest.mark.parametrize("stop", ["duration", signal.SIGINT, signal.SIGTERM])
def test_live_run_leaves_nothing(tmp_path, stop):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    argv = ["run", "--live", "--duration", "5", "--out", str(tmp_path / "out")]
    proc = subprocess.Popen(["actimap", *argv], env=dict(os.environ, TMPDIR=str(tmp)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, preexec_fn=_as_in_a_terminal)
    if stop != "duration":
        time.sleep(3)                   # the rig is up and the nodes are running
        os.killpg(proc.pid, stop)       # as a terminal (Ctrl-C) or a supervisor does
    assert proc.wait(timeout=60) == 0
    time.sleep(0.5)
    assert _left(tmp) == []


# -- the narrow windows, reproduced in-process: a signal landing exactly there -----------

def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


def test_a_signal_in_an_uninterrupted_block_is_acted_on_after_it(monkeypatch):
    done = []
    previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        with pytest.raises(KeyboardInterrupt):
            with uninterrupted():
                os.kill(os.getpid(), signal.SIGTERM)
                os.kill(os.getpid(), signal.SIGINT)
                done.append("the rest of the clean-up")
        assert done == ["the rest of the clean-up"]
        assert signal.getsignal(signal.SIGTERM) is _raise_keyboard_interrupt
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_a_ctrl_c_while_the_live_rig_stops_leaves_no_folder_nor_child(tmp_path):
    """A second Ctrl-C (or a supervisor's SIGTERM) while ``EmulatedRig.stop`` waits for its
    child used to escape from the wait and leave the actimap-rig- folder."""
    rig = EmulatedRig()
    folder = rig._folder = str(tmp_path / "actimap-rig-x")
    os.mkdir(folder)
    # a child that takes a moment to stop once its stdin closes, as the rig's does
    child = subprocess.Popen([sys.executable, "-c",
                              "import sys, time; sys.stdin.read(); time.sleep(0.5)"],
                             stdin=subprocess.PIPE)
    rig._process = child
    threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)).start()
    with pytest.raises(KeyboardInterrupt):
        rig.stop()
    assert not os.path.exists(folder)
    assert child.returncode == 0                       # it stopped on its own, and was reaped


def test_a_signal_while_a_link_is_placed_leaves_no_link(tmp_path, monkeypatch):
    """Between making the temporary link and renaming it into place: held back until the
    link is placed, then the pty (and its link) is taken down as the signal unwinds."""
    link = tmp_path / "ttyEMU"
    real_replace = os.replace

    def replace_after_a_ctrl_c(src, dst):
        os.kill(os.getpid(), signal.SIGINT)
        real_replace(src, dst)

    monkeypatch.setattr(pty_link.os, "replace", replace_after_a_ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        pty_link.PtyLink(str(link))
    assert os.listdir(tmp_path) == []


def test_a_signal_while_emulate_builds_its_devices_stops_every_one(monkeypatch):
    """A group SIGTERM while ``emulate rig`` was still building (its worn child starting)
    killed it outright and left the child's adxl362- and actimap-worn- folders: now it is
    acted on once every device is built, and every one is stopped."""
    from actimap.host.cli import build_parser
    from actimap.tools.emulators import cli as emulate_cli

    stopped = []

    class Device:
        endpoint = "/dev/pts/x"

        def start(self):
            return self

        def stop(self):
            stopped.append(self)

    def build(args, sim):
        first = Device()
        os.kill(os.getpid(), signal.SIGTERM)      # lands between two devices
        return [("first", first), ("second", Device())]

    monkeypatch.setattr(emulate_cli, "build", build)
    args = build_parser().parse_args(["emulate", "rig", "--duration", "1"])
    before = signal.getsignal(signal.SIGTERM)
    assert emulate_cli.run(args) == 0
    assert len(stopped) == 2
    assert signal.getsignal(signal.SIGTERM) is before
