"""A discrete-event kernel: world time jumps to the earliest due event (DESIGN §5.1).

Two kinds of work run on it:

- **events** — ``call_at(t, fn, order)``: a plain callback run at world time ``t``;
- **processes** — ``spawn(target, name, order)``: ordinary blocking code (a driver's reader
  loop, an emulator's device loop, the node firmware's main loop, the agent) run on an OS
  thread that executes only while the kernel has handed control to it.  A process gives
  control back whenever it blocks on simulated time — :meth:`Kernel.sleep_until`, a
  :class:`SimCondition` wait, a read on a simulated line — and the kernel resumes it when
  what it waits for is due.  Exactly one process (or the kernel) runs at any moment, so
  the threads never race: the same code that runs threaded on the wall clock runs here in
  lockstep, and a lock it takes is never contended across a yield.

Order of equal-time events (documented contract): by ``order`` (lower first — see
:data:`ORDER`: devices and the world, then the node firmware, then host drivers, then the
agent), then by the sequence in which they were scheduled.  Nothing here reads the wall
clock; the run is a pure function of its inputs.
"""

from __future__ import annotations

import heapq
import itertools
import time
from typing import Callable

import greenlet

#: Equal-time order per component kind (lower runs first).
ORDER = {"world": 0, "device": 10, "firmware": 20, "driver": 30, "agent": 40, "writer": 50}


class SimulationError(RuntimeError):
    """A simulated process failed; carries the process name."""


class _Killed(BaseException):
    """Raised inside a process the kernel is shutting down (not an Exception: not caught
    by the process's own ``except Exception`` handlers)."""


class Timer:
    """One scheduled callback; ``cancel()`` before it is due and it never runs."""

    __slots__ = ("t", "fn", "cancelled")

    def __init__(self, t: float, fn: Callable[[], None]) -> None:
        self.t, self.fn = t, fn
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


class Kernel:
    """World time, the event queue and the processes of one simulated rig."""

    #: The kernel whose ``run`` is executing (one at a time per thread): what ``sim://``
    #: URLs resolve in.
    active: "Kernel | None" = None

    def __init__(self, start_s: float = 0.0, measure: bool = False) -> None:
        self.now = float(start_s)
        #: (t, order, seq, timer): the tuple orders the heap (seq breaks every tie)
        self._heap: list[tuple[float, int, int, Timer]] = []
        #: time each process's CPU (``SimProcess.cpu_s``; ``actimap bench sim``)
        self.measure = bool(measure)
        self._seq = itertools.count()
        self._current: SimProcess | None = None
        self._greenlet = greenlet.getcurrent()  # the kernel's own (the caller's)
        self._processes: list[SimProcess] = []
        self._failure: tuple[str, BaseException] | None = None
        self._closing = False
        #: this rig's simulated lines by name (actimap.tools.simtime.line.register)
        self.lines: dict[str, object] = {}
        self.events_run = 0
        self.switches = 0

    # -- scheduling ----------------------------------------------------------------------

    def call_at(self, t: float, fn: Callable[[], None], order: int = ORDER["world"]) -> Timer:
        """Run ``fn()`` at world time ``t`` (not before now)."""
        t = max(float(t), self.now)
        timer = Timer(t, fn)
        heapq.heappush(self._heap, (t, order, next(self._seq), timer))
        return timer

    def call_later(
        self, delay_s: float, fn: Callable[[], None], order: int = ORDER["world"]
    ) -> Timer:
        return self.call_at(self.now + max(0.0, delay_s), fn, order)

    def run(self, until_s: float | None = None, stop: Callable[[], bool] | None = None) -> None:
        """Run events in order until none is left, the next is after ``until_s``, or
        ``stop()`` says so (checked after every event).  A failed process is re-raised
        here as :class:`SimulationError`."""
        previous, Kernel.active = Kernel.active, self
        try:
            self._run(until_s, stop)
        finally:
            Kernel.active = previous

    def _run(self, until_s: float | None, stop: Callable[[], bool] | None) -> None:
        heap = self._heap
        while heap:
            if until_s is not None and heap[0][0] > until_s:
                break
            timer = heapq.heappop(heap)[3]
            if timer.cancelled:
                continue
            self.now = timer.t
            self.events_run += 1
            timer.fn()
            if self._failure is not None:
                name, err = self._failure
                self._failure = None
                raise SimulationError(
                    f"simulated process {name!r} failed: {type(err).__name__}: {err}"
                ) from err
            if stop is not None and stop():
                break
        if until_s is not None and self.now < until_s and not heap:
            self.now = float(until_s)

    # -- processes -----------------------------------------------------------------------

    def spawn(
        self, target: Callable[[], None], name: str, order: int = ORDER["world"]
    ) -> "SimProcess":
        """Start ``target`` as a process; it first runs at the current world time."""
        process = SimProcess(self, target, name, order)
        self._processes.append(process)
        return process

    @property
    def current(self) -> "SimProcess":
        """The process running now; a blocking call outside any process is a bug."""
        process = self._current
        if process is None or greenlet.getcurrent() is not process._greenlet:
            raise RuntimeError(
                "a simulated-time wait was called outside a simulated "
                "process (start the code with Kernel.spawn)"
            )
        return process

    def in_process(self) -> bool:
        process = self._current
        return process is not None and greenlet.getcurrent() is process._greenlet

    def sleep_until(self, t: float) -> None:
        """Block the calling process until world time ``t``."""
        process = self.current
        process._wake = self.call_at(t, process._step, process.order)
        process._yield()

    def sleep(self, seconds: float) -> None:
        self.sleep_until(self.now + max(0.0, seconds))

    def cpu_by_process(self) -> dict[str, float]:
        """CPU seconds per process name (processes of one name summed)."""
        out: dict[str, float] = {}
        for process in self._processes:
            out[process.name] = out.get(process.name, 0.0) + process.cpu_s
        return out

    def close(self) -> None:
        """End every process still blocked (each gets an exception that unwinds it)."""
        self._closing = True
        for process in self._processes:
            if not process.done:
                process._greenlet.switch()
        self._heap.clear()  # the processes stay listed: their CPU times are read after


class SimProcess:
    """Blocking code on a stack of its own that runs only when the kernel resumes it."""

    def __init__(self, kernel: Kernel, target: Callable[[], None], name: str, order: int) -> None:
        self.kernel = kernel
        self.name = name
        self.order = order
        self.done = False
        #: CPU seconds this process has run (between resume and yield): measurement for
        #: ``actimap bench sim``, never an input to the simulation
        self.cpu_s = 0.0
        self._cpu0 = 0.0
        self._target = target
        # its parent is the kernel's: when it ends, control goes back to the kernel, whoever
        # spawned it
        self._greenlet = greenlet.greenlet(self._main, parent=kernel._greenlet)
        self._wake: Timer | None = kernel.call_at(kernel.now, self._step, order)

    def _main(self) -> None:
        try:
            if not self.kernel._closing:
                self._target()
        except _Killed:
            pass
        except BaseException as err:  # handed to the kernel, which raises it in run()
            self.kernel._failure = (self.name, err)
        finally:
            self.done = True

    def _step(self) -> None:
        """Kernel side: run the process until it blocks again or ends."""
        if self.done:
            return
        self._wake = None
        kernel = self.kernel
        kernel._current = self
        kernel.switches += 1
        if kernel.measure:
            self._cpu0 = time.thread_time()
            self._greenlet.switch()
            self.cpu_s += time.thread_time() - self._cpu0
        else:
            self._greenlet.switch()
        kernel._current = None

    def _yield(self) -> None:
        """Process side: give control back to the kernel until resumed."""
        kernel = self.kernel
        kernel._current = None
        kernel._greenlet.switch()
        if kernel._closing:
            raise _Killed()
        kernel._current = self

    def wake_at(self, t: float) -> None:
        """Resume this (blocked) process at ``t`` instead of whenever it was due."""
        if self._wake is not None:
            self._wake.cancel()
        self._wake = self.kernel.call_at(t, self._step, self.order)

    # Task protocol (actimap.host.runtime)
    def join(self, timeout: float | None = None) -> None:
        """Wait (in simulated time) for the process to end, at most ``timeout`` s."""
        kernel = self.kernel
        deadline = None if timeout is None else kernel.now + timeout
        while not self.done and (deadline is None or kernel.now < deadline):
            if not kernel.in_process():
                return
            kernel.sleep_until(
                kernel.now + 0.01 if deadline is None else min(deadline, kernel.now + 0.01)
            )

    def is_alive(self) -> bool:
        return not self.done


class SimCondition:
    """``threading.Condition`` for cooperative processes: ``wait`` blocks in world time
    until :meth:`notify` or the timeout; the lock is a no-op, since only one process runs
    at a time and none yields inside a critical section except by waiting here."""

    def __init__(self, kernel: Kernel) -> None:
        self.kernel = kernel
        self._waiters: list[SimProcess] = []

    def __enter__(self) -> "SimCondition":
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def wait(self, timeout: float | None = None) -> bool:
        """Block until notified (True) or ``timeout`` world seconds passed (False)."""
        kernel = self.kernel
        process = kernel.current
        self._waiters.append(process)
        if timeout is not None:
            process._wake = kernel.call_at(
                kernel.now + max(0.0, timeout), process._step, process.order
            )
        process._yield()
        if process in self._waiters:  # resumed by the timeout
            self._waiters.remove(process)
            return False
        return True

    def notify(self, n: int = 1) -> None:
        for _ in range(min(n, len(self._waiters))):
            self._waiters.pop(0).wake_at(self.kernel.now)

    def notify_all(self) -> None:
        self.notify(len(self._waiters))


class SimRuntime:
    """:class:`actimap.host.runtime.Runtime` on a kernel: world time, cooperative threads."""

    simulated = True

    def __init__(self, kernel: Kernel, order: int = ORDER["driver"]) -> None:
        self.kernel = kernel
        self.order = order

    def monotonic(self) -> float:
        return self.kernel.now

    def sleep(self, seconds: float) -> None:
        self.kernel.sleep(seconds)

    def spawn(self, target: Callable[[], None], name: str) -> SimProcess:
        return self.kernel.spawn(target, name, self.order)

    def condition(self) -> SimCondition:
        return SimCondition(self.kernel)

    def with_order(self, order: int) -> "SimRuntime":
        """The same kernel, for a component that runs at another equal-time order."""
        return SimRuntime(self.kernel, order)


class KernelClock:
    """:class:`actimap.tools.emulators.clock.SimClock`'s interface on a kernel, for the
    emulators and the world: ``now``, ``sleep`` (in a process), ``wall_seconds`` (world
    seconds are the only seconds here), ``stop``."""

    speed = 1.0

    def __init__(self, kernel: Kernel) -> None:
        self.kernel = kernel
        self._stopped = False

    def now(self) -> float:
        return self.kernel.now

    def sleep(self, world_s: float) -> bool:
        if self._stopped:
            return False
        self.kernel.sleep(world_s)
        return not self._stopped

    def sleep_until(self, world_t: float) -> bool:
        return self.sleep(world_t - self.kernel.now)

    def wall_seconds(self, world_s: float) -> float:
        return world_s

    def stop(self) -> None:
        self._stopped = True

    @property
    def stopped(self) -> bool:
        return self._stopped


class SimEvent:
    """``threading.Event`` in world time, for emulator loops that wait on one."""

    def __init__(self, kernel: Kernel) -> None:
        self._flag = False
        self._condition = SimCondition(kernel)

    def set(self) -> None:
        self._flag = True
        self._condition.notify_all()

    def clear(self) -> None:
        self._flag = False

    def is_set(self) -> bool:
        return self._flag

    def wait(self, timeout: float | None = None) -> bool:
        if not self._flag:
            self._condition.wait(timeout)
        return self._flag
