"""A serial line in simulated time: two ends, bytes timed by the baud rate.

The emulated rig's cables — each sensor node's UARTs to its VN-100 and XBee, the host's
USB serial to the coordinator, the laser and the base — are :class:`SimLine`\\ s.  A write at
world time t occupies the line: its bytes arrive at the far end when the last of them has
been clocked out, ``10 / baud`` s a byte (start + 8 data + stop) after the line was free.
Both ends read with the blocking-with-timeout semantics their code expects (pyserial's on
the host, a pty's on the emulator), blocking in world time.

``unplug()`` / ``replug()`` model a pulled cable: the host end's reads and writes then
fail as a pty's do when its device goes (pyserial raises ``SerialException``), the device
end drops what it writes, and bytes in flight are lost.  ``corrupt`` (a fault) flips bits
of bytes crossing the line, drawn from a seeded generator.
"""

from __future__ import annotations

import random
from typing import Callable

from actimap.tools.simtime.kernel import Kernel, SimCondition

BITS_PER_BYTE = 10


class LineClosed(OSError):
    """The cable is unplugged (the host end's read or write fails)."""


class _End:
    """One end's receive buffer and the condition its reader waits on."""

    def __init__(self, line: "SimLine") -> None:
        self.line = line
        self.rx = bytearray()
        self.ready = SimCondition(line.kernel)
        self.busy_until = 0.0  # when this end's transmitter is free again
        self.on_data: Callable[[], None] | None = None

    def deliver(self, data: bytes, generation: int) -> None:
        if generation != self.line.generation:  # sent before an unplug
            return
        self.rx += data
        self.ready.notify_all()
        if self.on_data is not None:
            self.on_data()

    def take(self, max_bytes: int) -> bytes:
        data = bytes(self.rx[:max_bytes])
        del self.rx[:max_bytes]
        return data


class SimLine:
    """A cable between a device (``device`` end) and its host (``host`` end)."""

    def __init__(
        self, kernel: Kernel, name: str, baud: int = 115200, order: int = 0, usb: bool = False
    ) -> None:
        self.kernel = kernel
        self.name = name
        self.baud = int(baud)
        #: A USB CDC device (the URG-04LX): bytes move at the bus's rate, ``baud``, whatever
        #: speed the host sets; a UART moves them at the speed the host set.
        self.usb = bool(usb)
        self.order = order
        self.plugged = True
        self.generation = 0
        self.device = _End(self)
        self.host = _End(self)
        #: The speed the host end set (``None`` until it opens): a device at another
        #: speed sees garbage, as a UART does.
        self.host_baud: int | None = None
        self.bytes_sent = 0
        self.bytes_dropped = 0
        self.bytes_corrupted = 0
        self._corrupt_rate = 0.0
        self._rng = random.Random(0)

    @property
    def rate(self) -> int:
        """Bits per second on the wire now."""
        return self.baud if self.usb or not self.host_baud else self.host_baud

    def send(self, sender: _End, data: bytes | bytearray | memoryview) -> int:
        """Clock ``data`` out of ``sender``; it arrives at the other end when done."""
        if not data:
            return 0
        if not self.plugged:
            self.bytes_dropped += len(data)
            return 0
        data = self._maybe_corrupt(bytes(data))
        kernel = self.kernel
        start = max(kernel.now, sender.busy_until)
        done = start + len(data) * BITS_PER_BYTE / self.rate
        sender.busy_until = done
        receiver = self.host if sender is self.device else self.device
        generation = self.generation
        kernel.call_at(done, lambda: receiver.deliver(data, generation), self.order)
        self.bytes_sent += len(data)
        return len(data)

    def set_corruption(self, bytes_per_s: float, seed: int) -> None:
        """Corrupt about ``bytes_per_s`` bytes a second of what crosses (0: off)."""
        self._corrupt_rate = max(0.0, float(bytes_per_s))
        self._rng = random.Random(seed)

    def _maybe_corrupt(self, data: bytes) -> bytes:
        if not self._corrupt_rate:
            return data
        # the chance per byte that gives the asked rate at this line's byte rate
        p = min(1.0, self._corrupt_rate * BITS_PER_BYTE / self.rate)
        out = bytearray(data)
        for i in range(len(out)):
            if self._rng.random() < p:
                out[i] ^= 1 << self._rng.randrange(8)
                self.bytes_corrupted += 1
        return bytes(out)

    def unplug(self) -> None:
        self.plugged = False
        self.generation += 1
        self.device.rx.clear()
        self.host.rx.clear()
        self.host_baud = None
        for end in (self.device, self.host):
            end.ready.notify_all()

    def replug(self) -> None:
        self.plugged = True
        for end in (self.device, self.host):
            end.ready.notify_all()


def read_blocking(end: _End, max_bytes: int, timeout: float | None, want: int = 1) -> bytes:
    """Up to ``max_bytes`` once ``want`` have arrived, or what there is at the timeout."""
    kernel = end.line.kernel
    deadline = None if timeout is None else kernel.now + timeout
    while len(end.rx) < want:
        if not end.line.plugged and end is end.line.host:
            raise LineClosed(f"{end.line.name}: unplugged")
        if deadline is not None and kernel.now >= deadline:
            break
        end.ready.wait(None if deadline is None else deadline - kernel.now)
        if not end.line.plugged and end is end.line.host:
            raise LineClosed(f"{end.line.name}: unplugged")
    return end.take(max_bytes)


class DeviceEnd:
    """The emulator's side of a :class:`SimLine`, with :class:`PtyLink`'s interface
    (``read(max_bytes, timeout)``, ``write``, ``plugged``, ``baudrate``, ``unplug``,
    ``replug``, ``name``), so a device loop written for a pty runs on it unchanged."""

    def __init__(self, line: SimLine) -> None:
        self.line = line

    @property
    def name(self) -> str:
        return "sim://" + self.line.name

    path = name

    @property
    def plugged(self) -> bool:
        return self.line.plugged

    @property
    def baudrate(self) -> int | None:
        return self.line.host_baud

    @property
    def bytes_dropped(self) -> int:
        return self.line.bytes_dropped

    def read(self, max_bytes: int = 4096, timeout: float | None = 0.05) -> bytes:
        """Bytes the host sent, waiting up to ``timeout`` world seconds; b'' if none."""
        end = self.line.device
        if not self.line.plugged:
            if timeout:
                end.ready.wait(timeout)
            return b""
        return read_blocking(end, max_bytes, timeout)

    def write(self, data: bytes) -> int:
        return self.line.send(self.line.device, data)

    def unplug(self) -> None:
        self.line.unplug()

    def replug(self) -> None:
        self.line.replug()

    def close(self) -> None:
        pass


class HostEnd:
    """A non-blocking view of the host side for code that polls (the firmware's HAL)."""

    def __init__(self, line: SimLine) -> None:
        self.line = line

    def available(self) -> int:
        return len(self.line.host.rx)

    def read_into(self, buf: bytearray | memoryview, n: int) -> int:
        """Copy up to ``n`` waiting bytes into ``buf`` (a bytearray/memoryview); the count."""
        rx = self.line.host.rx
        k = min(n, len(rx))
        if k:
            buf[:k] = rx[:k]
            del rx[:k]
        return k

    def write(self, data: bytes | bytearray | memoryview) -> int:
        return self.line.send(self.line.host, data)


def register(kernel: Kernel, stem: str, baud: int = 115200, usb: bool = False) -> SimLine:
    """A new line of ``kernel`` named ``stem`` + its number among that kernel's lines.

    Lines are numbered per kernel, not per process: a name is part of the bytes on some
    wires (the camera's HTTP ``Host:``), so a rig's bytes must not depend on how many rigs
    this process built before it.  ``sim://NAME`` resolves in the kernel that is running.
    """
    name = f"{stem}{len(kernel.lines) + 1}"
    line = SimLine(kernel, name, baud=baud, usb=usb)
    kernel.lines[name] = line
    return line
