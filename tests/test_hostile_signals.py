"""``actimap sweep`` stopped by a supervisor (issue 19: every temp folder removed on SIGTERM,
never a traceback, never a hang).

A SIGTERM ended the sweep's process where it stood: its temp folder stayed, and its pool
worker ran its simulated run to the end, then printed a BrokenPipeError traceback.  With
SIGTERM unwinding as Ctrl-C does, the pool's own SIGTERM to a worker stopped its run
gracefully and the worker then waited for work the stopping pool never sends: a hang.
"""

import os
import signal
import subprocess
import time


def _children(pid):
    """The pids whose parent is ``pid``."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as stat:
                    fields = stat.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry))
    return found


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_a_sweep_stopped_by_sigterm_leaves_nothing_and_no_worker(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.Popen(["actimap", "sweep", "--seeds", "0..1", "--jobs", "1"],
                            env=dict(os.environ, TMPDIR=str(tmp)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while not any(tmp.glob("actimap-sweep-*/apartment-0/status.json")):  # the run is under way
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.2)
    workers = _children(proc.pid)
    assert workers
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "Traceback" not in err, err
    for pid in workers:                 # the pool's worker and its resource tracker
        for _ in range(50):
            if not _alive(pid):
                break
            time.sleep(0.1)
        assert not _alive(pid), pid
    assert list(tmp.iterdir()) == []
