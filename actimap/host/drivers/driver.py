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
from typing import Any, TypeVar

D = TypeVar("D", bound="Driver")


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

    def __exit__(self, *exc: object) -> bool:
        self.close()
        return False
