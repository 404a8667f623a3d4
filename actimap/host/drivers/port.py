"""Opening serial ports with clear errors, and keeping them open across unplugs.

Every driver opens its device through :func:`open_port`, so ``/dev/ttyUSB0``,
``socket://host:port`` and ``loop://`` all work (pyserial's ``serial_for_url``), and a
missing port becomes one line naming the port and what to check.  :class:`ReconnectingPort`
wraps a port for a driver that must survive a cable being pulled: a failed read or write
closes it, and later reads retry opening with exponential backoff, telling the driver
(``on_reconnect``) so it can run its device's init sequence again.

Only reads reopen the port.  A driver writes from other threads (the follower's drive
command, a watchdog) while holding its own write lock, and its init sequence takes that lock
too: a reopen triggered by a write would run the init sequence under the caller's lock and
deadlock a non-reentrant one (it stopped the Create driver, and so the robot, in shutdown).
Every driver here has a reader thread, so the reader is where the port comes back.
"""

from __future__ import annotations

import termios
from collections.abc import Callable
from typing import Any

import serial

from actimap.host.errors import DeviceError
from actimap.host.runtime import WALL, Runtime


def open_port(
    url: str,
    baudrate: int = 115200,
    timeout: float | None = 0.1,
    device: str = "device",
    **kwargs: Any,
) -> Any:
    """Open ``url`` with pyserial, raising :class:`DeviceError` that says what to check."""
    try:
        return serial.serial_for_url(url, baudrate=baudrate, timeout=timeout, **kwargs)
    except (serial.SerialException, OSError, ValueError) as err:
        hint = _hint(url)
        raise DeviceError(f"{device}: cannot open port {url!r} ({_reason(err)}); {hint}") from err


#: What a port raises when the device goes away under an open port (a pulled cable, a
#: hang-up): pyserial's SerialException, the OSError of a read or write, or the
#: termios.error of a flush or a baud change (not an OSError).
LINE_LOST = (serial.SerialException, OSError, termios.error)


def hung_up(device: str, url: str, err: BaseException) -> DeviceError:
    """The one-line DeviceError for a line that went away part-way through a probe."""
    return DeviceError(
        f"{device}: {url} hung up mid-probe ({_reason(err)}); check the cable "
        "and the device's power, then probe again"
    )


def _reason(err: BaseException) -> str:
    text = str(err)
    return text.split(": ", 1)[-1] if text else type(err).__name__


def _hint(url: str) -> str:
    if url.startswith("socket://"):
        return "check the device is powered, on the network, and the host:port is right"
    return (
        "check the cable is plugged in, the path is right (ls /dev/tty*), "
        "and you may open it (dialout group)"
    )


class ReconnectingPort:
    """A serial port that reopens itself with backoff after the device goes away.

    ``read``/``write`` never raise for a lost device: they return ``b""``/0 while it is
    gone, and count ``disconnects``, ``reconnects`` and ``writes_dropped`` (writes while
    the port was closed).  ``on_reconnect(port)`` runs after every successful (re)open,
    before data flows, so the driver can re-initialise; it runs on the thread that called
    :meth:`open` or a read, never inside :meth:`write`.
    """

    def __init__(
        self,
        url: str,
        baudrate: int = 115200,
        timeout: float | None = 0.1,
        device: str = "device",
        on_reconnect: Callable[[Any], None] | None = None,
        backoff_s: tuple[float, float] = (0.1, 5.0),
        clock: Callable[[], float] | None = None,
        log: Callable[[str], None] | None = None,
        runtime: Runtime | None = None,
    ) -> None:
        self.url = url
        self.baudrate = baudrate
        self.timeout = timeout
        self.device = device
        self.on_reconnect = on_reconnect
        self.backoff_min_s, self.backoff_max_s = backoff_s
        self._runtime = runtime or WALL
        self._clock = clock or self._runtime.monotonic
        self._log = log or (lambda message: None)
        self._port: Any = None
        self._backoff_s = self.backoff_min_s
        self._next_try = 0.0
        self.disconnects = 0
        self.reconnects = 0
        self.writes_dropped = 0
        self.last_error: str | None = None

    @property
    def connected(self) -> bool:
        return self._port is not None

    def open(self) -> ReconnectingPort:
        """Open now, raising :class:`DeviceError` if the port is missing (first open)."""
        self._port = open_port(self.url, self.baudrate, self.timeout, self.device)
        self._after_open()
        return self

    def _after_open(self) -> None:
        self._backoff_s = self.backoff_min_s
        if self.on_reconnect:
            self.on_reconnect(self._port)

    def _ensure(self) -> bool:
        if self._port is not None:
            return True
        now = self._clock()
        if now < self._next_try:
            return False
        try:
            self._port = open_port(self.url, self.baudrate, self.timeout, self.device)
            self.reconnects += 1
            self._log(f"{self.device}: reconnected on {self.url}")
            self._after_open()
            return True
        except DeviceError as err:
            self.last_error = str(err)
            self._next_try = now + self._backoff_s
            self._backoff_s = min(self._backoff_s * 2, self.backoff_max_s)
            return False
        except (serial.SerialException, OSError) as err:
            self._lost(self._port, err)
            return False

    def _lost(self, port: Any, err: BaseException) -> None:
        """``port`` failed: close it and schedule a reopen (once, if two threads saw it)."""
        if port is None or port is not self._port:
            return
        self._port = None
        self.last_error = f"{self.device}: lost {self.url} ({_reason(err)})"
        self._log(self.last_error + "; retrying with backoff")
        self.disconnects += 1
        try:
            port.close()
        except Exception:
            pass
        self._next_try = self._clock() + self._backoff_s

    def read(self, size: int = 1) -> bytes:
        if not self._ensure():
            self._runtime.sleep(min(self.timeout or 0.01, 0.05))
            return b""
        port = self._port
        try:
            return port.read(size)
        except (serial.SerialException, OSError) as err:
            self._lost(port, err)
            return b""

    def read_available(self, max_bytes: int = 65536) -> bytes:
        """Whatever has arrived (waiting up to the timeout for the first byte)."""
        first = self.read(1)
        port = self._port
        if not first or port is None:
            return first
        try:
            waiting = port.in_waiting
            return first + (port.read(min(waiting, max_bytes)) if waiting else b"")
        except (serial.SerialException, OSError) as err:
            self._lost(port, err)
            return first

    def write(self, data: bytes) -> int:
        """Write ``data``; 0 (counted in ``writes_dropped``) while the port is closed."""
        port = self._port
        if port is None:
            self.writes_dropped += 1
            return 0
        try:
            return port.write(data)
        except (serial.SerialException, OSError) as err:
            self._lost(port, err)
            return 0

    def reset_input_buffer(self) -> None:
        port = self._port
        if port is not None:
            try:
                port.reset_input_buffer()
            except (serial.SerialException, OSError) as err:
                self._lost(port, err)

    @property
    def raw(self) -> Any:
        """The underlying pyserial object (None while disconnected)."""
        return self._port

    def close(self) -> None:
        if self._port is not None:
            try:
                self._port.close()
            finally:
                self._port = None
