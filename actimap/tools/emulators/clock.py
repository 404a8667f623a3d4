"""World time for one emulated rig: real time scaled by ``speed``.

Every emulator of a rig reads the same clock, so a rig running at 20× has every period,
timeout and delay 20× shorter in wall time and unchanged in world time.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class WorldClock(Protocol):
    """What an emulator reads world time through: a :class:`SimClock` on the wall clock, or
    a kernel's clock in simulated time (``simtime.kernel.KernelClock``)."""

    def now(self) -> float: ...
    def sleep(self, world_s: float) -> bool: ...
    def sleep_until(self, world_t: float) -> bool: ...
    def wall_seconds(self, world_s: float) -> float: ...
    def stop(self) -> None: ...
    @property
    def stopped(self) -> bool: ...


class SimClock:
    """World seconds since the clock started, advancing ``speed`` times faster than wall time."""

    def __init__(self, speed: float = 1.0, start_s: float = 0.0) -> None:
        if not speed > 0:
            raise ValueError(f"clock speed must be > 0, got {speed!r}")
        self.speed = float(speed)
        self._wall0 = time.monotonic()
        self._world0 = float(start_s)
        self._stopped = threading.Event()

    def now(self) -> float:
        """Current world time in seconds."""
        return self._world0 + (time.monotonic() - self._wall0) * self.speed

    def sleep(self, world_s: float) -> bool:
        """Sleep ``world_s`` world seconds; returns early (False) once :meth:`stop` is called."""
        if world_s <= 0:
            return not self._stopped.is_set()
        return not self._stopped.wait(world_s / self.speed)

    def sleep_until(self, world_t: float) -> bool:
        """Sleep until world time ``world_t``; False if the clock was stopped meanwhile."""
        return self.sleep(world_t - self.now())

    @classmethod
    def from_mapping(cls, wall0_s: float, world0_s: float, speed: float) -> SimClock:
        """A clock in another process that shows the same world time as the one whose
        :meth:`mapping` gave these values (both read ``time.monotonic``)."""
        clock = cls(speed=speed, start_s=world0_s)
        clock._wall0 = float(wall0_s)
        return clock

    def mapping(self) -> tuple[float, float, float]:
        """``(wall0_s, world0_s, speed)``: world = world0_s + (time.monotonic() - wall0_s) * speed.

        For a process outside this one that must follow the same world time (the sensor
        node firmware's unix HAL reads ``CLOCK_MONOTONIC`` itself, as ``time.monotonic``
        does here).
        """
        return self._wall0, self._world0, self.speed

    def wall_seconds(self, world_s: float) -> float:
        """How long ``world_s`` world seconds last in wall time."""
        return world_s / self.speed

    def stop(self) -> None:
        """Wake every sleeper; used when the rig shuts down."""
        self._stopped.set()

    @property
    def stopped(self) -> bool:
        return self._stopped.is_set()
