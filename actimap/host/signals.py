"""Clean-up that Ctrl-C or a SIGTERM cannot cut short.

A run's start-up makes things that must not outlive it (a temp folder, a child process,
pty links) and its shutdown removes them.  A signal handled by raising KeyboardInterrupt
(Python's SIGINT, ``actimap run``'s SIGTERM) can land between making a thing and noting
it, or half-way through removing them — a second Ctrl-C, or a supervisor's SIGTERM after
the shell's SIGINT — and then the rest is never removed.  :func:`uninterrupted` holds
those signals back for a block and acts on them, as their handlers would have, once the
block is done.
"""

import contextlib
import os
import signal
import threading
from typing import Iterator

#: The signals a user or a supervisor stops a run with.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def uninterrupted() -> Iterator[None]:
    """Run the block with SIGINT and SIGTERM held back; one that came meanwhile is then
    handled as it would have been (its handler called, or the default action taken).

    Only the main thread receives Python signal handlers, so elsewhere this does nothing.
    The block must be short or bounded: it cannot be stopped while it runs.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {
        sig: signal.signal(sig, lambda signum, frame: caught.append(signum)) for sig in STOP_SIGNALS
    }
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if caught:
        _deliver(caught[0], previous[signal.Signals(caught[0])])


def _deliver(signum: int, handler) -> None:
    """Act on ``signum`` as ``handler`` (what ``signal.signal`` returned) would."""
    if callable(handler):
        handler(signum, None)
    elif handler == signal.SIG_DFL:
        os.kill(os.getpid(), signum)  # the default action: the process ends as signalled
    # SIG_IGN, or a handler installed outside Python (None): nothing to do


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Run the block with SIGTERM raising KeyboardInterrupt, as Python's SIGINT does: a
    supervisor's stop then unwinds through the same ``finally`` blocks as Ctrl-C (temp
    folders removed, child processes stopped) instead of ending the process where it
    stands and leaving them."""
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def ignore_interrupt() -> None:
    """For a worker process its parent stops (a pool's initializer): Ctrl-C at a terminal
    reaches the whole process group, and a worker waiting for work would print a
    KeyboardInterrupt traceback; the parent, which holds the pool, stops its workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
