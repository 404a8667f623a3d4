"""The suite on two workers (pytest-xdist, ``-n 2`` in pyproject.toml), with what each
kind of test needs from the machine.

Wall-clock tests (marker ``wall_clock``: an emulated rig on ptys, emulator threads, the
firmware on the real ``micropython``, racing the wall clock) run **alone**: while one runs,
the other worker waits between its tests, so the live test has both cores as it would in a
one-process run.  Everything else (simulated time, pure code) runs side by side.  This is a
readers-writer lock over ``flock``: an ordinary test holds the room shared, a wall-clock
test exclusive; a turnstile in front of the room lets a waiting wall-clock test in before
the next ordinary one, so it is not starved.  One lock pair per session, in the session's
temporary folder, so two engineers' runs on one machine do not wait for each other.
Outside xdist there is nothing to share and no lock.

Scheduling (``--dist loadgroup``): a module's tests stay on one worker (they share
module-scoped fixtures, often a simulated run), but for modules whose tests share nothing
and each cost a closed-loop run (``SPLIT``); the heaviest are handed out first
(``HEAVIEST``, the longest-first rule), so the run does not end waiting on one long module.
"""

import contextlib
import fcntl
from pathlib import Path

import pytest

#: Modules whose tests share no fixture and each cost a closed-loop run: one group each.
SPLIT = ("test_experiments_simulated",)

#: Test modules by cost, the dearest first: CPU seconds per module (user + sys of each
#: test and its child processes; 63 s for the experiments down to 11 s for the simulated
#: node, 2026-12-20), the board flash moved up for its wall time (it waits on the
#: board's REPL).  Unlisted modules (a few seconds each) follow in file order.
HEAVIEST = (
    "test_experiments_simulated", "test_worldgen", "test_recognition_models",
    "test_board_flash", "test_slam", "test_agent", "test_faults", "test_ros2_bag", "test_run",
    "test_recognition_worlds", "test_simulated_run", "test_recognition_datasets",
    "test_firmware", "test_cleanup_on_exit", "test_simtime_node", "test_emulate_cli",
)


#: The session's lock folder: the folder above this worker's basetemp, which xdist gives
#: each worker inside the session's own (so it goes when pytest prunes old sessions).
_LOCKS: Path | None = None


def pytest_configure(config: pytest.Config) -> None:
    global _LOCKS
    if hasattr(config, "workerinput"):      # an xdist worker (not a pytest it started)
        _LOCKS = Path(config.option.basetemp).parent
    config.addinivalue_line(
        "markers", "wall_clock: races the wall clock (live rig, ptys, emulator threads); "
                   "runs with no other test beside it under pytest-xdist")


def _group(item: pytest.Item) -> str:
    module = Path(str(item.fspath)).stem
    return item.nodeid if module in SPLIT else module


def _rank(group: str) -> int:
    name = group.split("::")[0].removesuffix(".py").rsplit("/", 1)[-1]
    return HEAVIEST.index(name) if name in HEAVIEST else len(HEAVIEST)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if _LOCKS is None:      # one process: the files' own order
        return
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_group(item)))
    items.sort(key=lambda item: _rank(_group(item)))    # stable: file order within a rank


@contextlib.contextmanager
def _room(exclusive: bool):
    """Hold the session's room: shared for an ordinary test, exclusive for a wall-clock one."""
    with open(_LOCKS / "wall-clock.turnstile", "a") as turnstile, \
            open(_LOCKS / "wall-clock.room", "a") as room:
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        if not exclusive:
            fcntl.flock(turnstile, fcntl.LOCK_UN)
        fcntl.flock(room, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(room, fcntl.LOCK_UN)
            if exclusive:
                fcntl.flock(turnstile, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    """Setup, call and teardown under the room: a module fixture's live rig is inside it."""
    if _LOCKS is None:
        yield
        return
    with _room(item.get_closest_marker("wall_clock") is not None):
        yield
