"""No temp folder or pty link outlives ``actimap emulate rig`` or ``actimap run --live``,
stopped by SIGINT, by a SIGTERM to the whole process group (as a supervisor or a shell
sends it) or by ``--duration``: each run gets a fresh TMPDIR, empty afterwards."""

import os
import signal
import subprocess
import time

import pytest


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
