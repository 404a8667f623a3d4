"""``actimap probe create|vn100`` on lines that misbehave with valid bytes: a line that hangs
up mid-probe, a line that echoes what it is sent.  Each is one line on stderr, exit 1, in
bounded time (never a traceback, never a hang)."""

import threading
import time

import pytest

from actimap.host.cli import main
from actimap.tools.emulators.pty_link import PtyLink


def _serve(link, behaviour, stop):
    """The device end: ``"echo"`` sends back every byte; ``"hang-up"`` unplugs the line
    as soon as the host has sent its first bytes."""
    while not stop.is_set():
        data = link.read(timeout=0.02)
        if not data:
            continue
        if behaviour == "echo":
            link.write(data)
        else:
            link.unplug()
            return


def _probe(device, behaviour, capsys):
    stop = threading.Event()
    with PtyLink() as link:
        path = link.path
        thread = threading.Thread(target=_serve, args=(link, behaviour, stop), daemon=True)
        thread.start()
        start = time.monotonic()
        try:
            status = main(["probe", device, path])
        finally:
            stop.set()
            thread.join(timeout=2)
        took = time.monotonic() - start
    return status, capsys.readouterr().err.strip(), path, took


@pytest.mark.parametrize("device", ["create", "vn100"])
def test_a_line_that_hangs_up_mid_probe_is_one_line_exit_1(device, capsys):
    status, err, path, took = _probe(device, "hang-up", capsys)
    assert status == 1 and took < 10
    assert len(err.splitlines()) == 1 and path in err and "hung up" in err
    assert "Traceback" not in err and "internal error" not in err


def test_vn100_probe_on_an_echoing_line_is_one_line_exit_1(capsys):
    status, err, path, took = _probe("vn100", "echo", capsys)
    assert status == 1 and took < 10
    assert len(err.splitlines()) == 1 and path in err and "echo" in err
    assert "internal error" not in err
