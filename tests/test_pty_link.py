"""The emulators' serial port: a real pty a pyserial client reads and writes."""

import os

import serial

from actimap.tools.emulators.pty_link import PtyLink


def test_bytes_cross_in_both_directions(tmp_path):
    link = tmp_path / "ttyEMU"
    with PtyLink(str(link)) as pty:
        port = serial.Serial(str(link), 115200, timeout=1)
        pty.write(b"hello\r\n")
        assert port.read(7) == b"hello\r\n"
        port.write(b"$VNRRG,01*72\r\n")
        got = b""
        while len(got) < 14:
            chunk = pty.read(timeout=1)
            assert chunk, "driver bytes never reached the device end"
            got += chunk
        assert got == b"$VNRRG,01*72\r\n"
        port.close()


def test_unplug_fails_the_driver_and_replug_follows_the_symlink(tmp_path):
    link = tmp_path / "ttyEMU"
    pty = PtyLink(str(link))
    first = pty.path
    port = serial.Serial(str(link), 115200, timeout=0.2)
    pty.unplug()
    try:
        failed = False
        try:
            data = port.read(1)
            failed = data == b""
        except serial.SerialException:
            failed = True
        assert failed
    finally:
        port.close()
    pty.replug()
    assert os.path.realpath(link) == pty.path
    port = serial.Serial(str(link), 115200, timeout=1)
    pty.write(b"back")
    assert port.read(4) == b"back"
    port.close()
    pty.close()
    assert not os.path.lexists(link)
    assert first  # the first pty had a real name
