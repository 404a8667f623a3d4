"""The one interface every host driver has, so the agent handles its devices in a loop.

A robot's devices differ in what they carry (motion samples, scans, odometry, frames) but
not in their life: open the port and bring the device up (a missing device is a
:class:`~actimap.host.errors.DeviceError` naming its port), read it on a thread of its own
(a process of the kernel in simulated time) that posts records to the callback it was
given, report counters for the status document, and close.  :class:`RobotDevices
<actimap.host.devices.RobotDevices>` opens and starts each in turn and closes them in
reverse; a driver used on its own is a context manager that closes on leaving::

    with ScipDriver(url, on_scan=handle).open() as laser:
        laser.start()
        ...
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Callable, Protocol, TypeVar

D = TypeVar("D", bound="Driver")

#: How long ``close`` waits for a driver's reader before naming it and closing the port
#: under it (a reader is at most one read timeout, 0.1 s on a robot, from seeing the stop).
CLOSE_TIMEOUT_S = 2.0


class _Joinable(Protocol):
    def join(self, timeout: float | None = None) -> None: ...
    def is_alive(self) -> bool: ...


def join_reader(
    reader: _Joinable | None, timeout_s: float, log: Callable[[str], None], what: str
) -> bool:
    """Wait at most ``timeout_s`` for a driver's reader to end; True when it did.

    A reader stuck in a read (a device that stopped answering mid-frame, a port the kernel
    will not release) must not hold up the agent's shutdown, so close waits a bounded time
    and then says which reader it left behind, one line naming the device and its port,
    before closing the port under it (which ends the blocked read on a robot).
    """
    if reader is None:
        return True
    reader.join(timeout=timeout_s)
    if reader.is_alive():
        log(f"{what} did not stop within {timeout_s:g} s; closing its port under it")
        return False
    return True


class Driver(ABC):
    """``open`` / ``start`` / ``close`` / ``stats``, and ``with`` to close."""

    #: The key of this driver's counters in the status document (``devices`` section).
    name: str = ""

    @abstractmethod
    def open(self: D) -> D:
        """Open the port and bring the device up; DeviceError if it is missing or silent."""

    @abstractmethod
    def start(self: D) -> D:
        """Read the device in the background (after ``open``), posting every record."""

    @abstractmethod
    def close(self) -> None:
        """Stop the reader, leave the device idle and close the port."""

    @abstractmethod
    def stats(self) -> dict[str, Any]:
        """Counters as plain data for the status document."""

    def __enter__(self: D) -> D:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
