"""The few things the host's drivers and agent ask of time and threads, behind one object.

A driver waits for a reply until a deadline, backs off before reopening a port, and reads
its device on a thread of its own; the agent waits for messages and hands snapshots to a
writer thread.  On a real robot those are the wall clock and OS threads (:data:`WALL`).
On the emulated rig in simulated time (DESIGN §5.1) the same code runs unchanged on a
discrete-event kernel (``actimap.tools.simtime``): its runtime's clock is world time, a
sleep or a wait hands control to the kernel until the world time it waits for, and a
"thread" is a cooperative process that runs only when the kernel resumes it — one at a
time, in a fixed order, so a run is the same run on any machine under any load.

So a driver or the agent never calls ``time.monotonic``, ``time.sleep`` or
``threading.Thread`` for its timing and threads itself: it asks its runtime.  Locks stay
``threading.Lock``: a cooperative process never yields while it holds one (writes never
block; only reads, sleeps and waits do, and none of them is made under a lock).
"""

from __future__ import annotations

import threading
import time
from types import TracebackType
from typing import Any, Callable, Protocol


class Task(Protocol):
    """A started thread or simulated process."""

    name: str

    def join(self, timeout: float | None = None) -> None: ...

    def is_alive(self) -> bool: ...


class Waitable(Protocol):
    """``threading.Condition``'s subset the agent uses (a context manager as well)."""

    def wait(self, timeout: float | None = None) -> bool: ...

    def notify(self, n: int = 1) -> None: ...

    def notify_all(self) -> None: ...

    def __enter__(self) -> Any: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
        /,
    ) -> Any: ...


class Runtime(Protocol):
    """Clock, sleep, threads and conditions for host code (see the module docstring)."""

    #: True when time is simulated: nothing may then read the wall clock.
    simulated: bool

    def monotonic(self) -> float:
        """Seconds on this runtime's monotonic clock (world seconds when simulated)."""
        ...

    def sleep(self, seconds: float) -> None: ...

    def spawn(self, target: Callable[[], None], name: str) -> Task:
        """Start ``target`` on a thread (a simulated process) and return it."""
        ...

    def condition(self) -> Waitable: ...


class WallRuntime:
    """The wall clock and OS threads: a real robot, and the live emulated rig."""

    simulated = False

    def monotonic(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        time.sleep(seconds)

    def spawn(self, target: Callable[[], None], name: str) -> Task:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        return thread

    def condition(self) -> Waitable:
        return threading.Condition()


#: The runtime every driver and the agent use unless given another.
WALL: Runtime = WallRuntime()
