"""The device end of an emulated serial port: a pseudo-terminal, optionally symlinked.

The driver opens ``link.path`` (or the symlink) exactly as it would open ``/dev/ttyUSB0``;
the emulator reads and writes the pty master.  ``unplug()`` closes the master, which makes
the driver's reads fail as when a USB cable is pulled; ``replug()`` makes a fresh pty and
points the symlink at it, as a re-enumerated USB device would appear again.

The emulator keeps its own descriptor on the slave side open so the master never reports a
hang-up while no driver has the port open; bytes written then are kept by the kernel up to
its buffer size and dropped beyond it, like a device talking to an unopened port.

A link never destroys anything: :func:`place_link` refuses a path that holds anything but
a symlink (a file, a directory), and :func:`remove_link` removes the link only while it
still points at the pty it was made for (another emulator may have taken the name since).
"""

from __future__ import annotations

import errno
import os
import select
import termios
import threading
import tty

from actimap.host.errors import InputError
from actimap.host.signals import uninterrupted

#: termios speed constant -> bit/s.
_SPEEDS = {
    getattr(termios, name): int(name[1:])
    for name in dir(termios)
    if name[:1] == "B" and name[1:].isdigit()
}


def check_link(path: str) -> None:
    """InputError unless ``path`` is free or a symlink: a link only ever replaces a link."""
    if os.path.lexists(path) and not os.path.islink(path):
        raise InputError(f"{path} exists and is not a symlink; choose another --link")


def place_link(target: str, path: str) -> None:
    """Point the symlink ``path`` at ``target`` atomically (a driver never sees it missing),
    after :func:`check_link`; a failure leaves no temporary link behind, nor does a Ctrl-C
    or SIGTERM (held back until the link is in place)."""
    check_link(path)
    tmp = f"{path}.tmp{os.getpid()}"
    with uninterrupted():
        if os.path.islink(tmp):
            os.unlink(tmp)
        os.symlink(target, tmp)
        try:
            os.replace(tmp, path)
        except OSError:
            os.unlink(tmp)
            raise


def remove_link(path: str, target: str) -> None:
    """Remove the symlink ``path`` if it still points at ``target``; leave anything else."""
    try:
        if os.path.islink(path) and os.readlink(path) == target:
            os.unlink(path)
    except OSError:
        pass


class PtyLink:
    """A pty whose slave is the device node a driver opens; the master is the device."""

    def __init__(self, link: str | None = None) -> None:
        self.link = link
        self._lock = threading.Lock()
        self._master: int | None = None
        self._slave: int | None = None
        self.path: str | None = None
        self.bytes_dropped = 0
        self._open()

    def _open(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave, termios.TCSANOW)
        attrs = termios.tcgetattr(slave)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.path = os.ttyname(slave)
        if self.link:
            try:
                place_link(self.path, self.link)
            except BaseException:  # a refusal, or a Ctrl-C acted on once the link was made
                remove_link(self.link, self.path)
                self.unplug()
                raise

    @property
    def name(self) -> str:
        """What a driver should open: the symlink if there is one, else the pty path."""
        name = self.link or self.path
        assert name is not None, "the pty was opened in __init__"
        return name

    @property
    def plugged(self) -> bool:
        return self._master is not None

    @property
    def baudrate(self) -> int | None:
        """The line speed the driver set on its end (bit/s; None while unplugged).

        A pty carries bytes at any speed, but its termios settings are shared by both ends,
        so an emulator can tell which speed the driver chose and treat a mismatch the way a
        real UART does (garbled bytes).
        """
        master = self._master
        if master is None:
            return None
        try:
            speed = termios.tcgetattr(master)[5]
        except (OSError, termios.error):
            return None
        return _SPEEDS.get(speed)

    def read(self, max_bytes: int = 4096, timeout: float | None = 0.05) -> bytes:
        """Bytes the driver sent, waiting up to ``timeout`` wall seconds; b'' if none."""
        master = self._master
        if master is None:
            return b""
        try:
            ready, _, _ = select.select([master], [], [], timeout)
            if not ready:
                return b""
            return os.read(master, max_bytes)
        except (OSError, ValueError):
            return b""

    def wait(self, timeout: float | None = 0.05) -> bool:
        """True once the driver has sent bytes (up to ``timeout`` wall seconds), leaving
        them unread: a device whose other inputs arrive on other threads (a pin socket)
        reads them under its own lock, in order with those."""
        master = self._master
        if master is None:
            return False
        try:
            return bool(select.select([master], [], [], timeout)[0])
        except (OSError, ValueError):
            return False

    def write(self, data: bytes | bytearray | memoryview) -> int:
        """Send ``data`` to the driver; bytes the kernel cannot take are dropped and counted."""
        with self._lock:
            master = self._master
            if master is None:
                self.bytes_dropped += len(data)
                return 0
            sent = 0
            view = memoryview(data)
            while sent < len(view):
                try:
                    sent += os.write(master, view[sent:])
                except BlockingIOError:
                    break
                except OSError as err:
                    if err.errno in (errno.EIO, errno.EBADF):
                        break
                    raise
            self.bytes_dropped += len(view) - sent
            return sent

    def unplug(self) -> None:
        """Close the device end: the driver's next read or write fails."""
        with self._lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._master = self._slave = None

    def replug(self) -> None:
        """Come back as a fresh pty (the symlink, if any, follows it)."""
        self.unplug()
        with self._lock:
            self._open()

    def close(self) -> None:
        """Unplug and remove the symlink, if it is still this pty's."""
        self.unplug()
        if self.link and self.path:
            remove_link(self.link, self.path)

    def __enter__(self) -> PtyLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
