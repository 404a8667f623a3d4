"""pyserial's ``sim://NAME`` URL: a host driver's port on a simulated line.

pyserial's ``serial_for_url`` finds a URL scheme's handler as the module
``<package>.protocol_<scheme>`` in ``serial.protocol_handler_packages``;
:func:`actimap.tools.simtime.install` adds this package there.  So in simulated time a
driver opens its port exactly as it does on a robot (``open_port`` → ``serial_for_url``),
and its reads block in world time: ``read(n)`` returns when ``n`` bytes have arrived or the
port's timeout (world seconds) has passed, as pyserial's does.  A pulled cable makes reads
and writes raise ``SerialException``, as a vanished USB serial device does, and a port
that is unplugged cannot be opened.
"""

from __future__ import annotations

import numbers
import urllib.parse as urlparse

from serial import SerialBase, SerialException

from actimap.tools.simtime.kernel import Kernel
from actimap.tools.simtime.line import LineClosed, SimLine, read_blocking


class Serial(SerialBase):
    """A pyserial port whose far end is an emulator in simulated time."""

    is_open: bool

    def open(self) -> None:
        if self.is_open:
            raise SerialException("Port is already open.")
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        self._line = self._lookup(self._port)
        if not self._line.plugged:
            raise SerialException(
                f"could not open port {self._port}: [Errno 2] No such file or directory"
            )
        self._reconfigure_port()
        self.is_open = True
        self._line.host.rx.clear()

    @staticmethod
    def _lookup(url: str) -> SimLine:
        parts = urlparse.urlsplit(url)
        if parts.scheme != "sim":
            raise SerialException(f"expected sim://NAME, got {url!r}")
        kernel = Kernel.active
        line = kernel.lines.get(parts.netloc + parts.path) if kernel is not None else None
        if not isinstance(line, SimLine):
            raise SerialException(f"could not open port {url}: [Errno 2] No such file or directory")
        return line

    def _reconfigure_port(self) -> None:
        if not isinstance(self._baudrate, numbers.Integral) or not 0 < int(self._baudrate) < 2**32:
            raise ValueError(f"invalid baudrate: {self._baudrate!r}")
        line = getattr(self, "_line", None)
        if line is not None:
            line.host_baud = int(self._baudrate)

    def close(self) -> None:
        # (not io's close: it flushes first, and a port whose cable is gone cannot)
        self.is_open = False

    def _check(self) -> SimLine:
        if not self.is_open:
            raise SerialException("port not open")
        if not self._line.plugged:
            raise SerialException(
                "device reports readiness to read but returned no data "
                "(device disconnected or multiple access on port?)"
            )
        return self._line

    @property
    def in_waiting(self) -> int:
        return len(self._check().host.rx)

    def read(self, size: int = 1) -> bytes:
        line = self._check()
        try:
            return read_blocking(line.host, size, self._timeout, want=size)
        except LineClosed as err:
            raise SerialException(str(err)) from err

    def write(self, data: bytes) -> int:
        line = self._check()
        return line.send(line.host, bytes(data))

    def reset_input_buffer(self) -> None:
        self._check().host.rx.clear()

    def reset_output_buffer(self) -> None:
        self._check()

    def flush(self) -> None:
        if self.is_open:
            self._check()
