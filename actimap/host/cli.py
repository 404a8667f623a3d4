"""The ``actimap`` command line: one entry point, one verb per job (DESIGN §4.1).

Each verb lives in its own module exposing ``HELP`` (one line), ``add_arguments(parser)``
and ``run(args) -> int``.  The table below maps verbs to modules; modules are imported only
to build the parser, so their top-level imports stay light (heavy imports go inside
``run``).  Verbs from ``tools`` (emulators, flashing, training, paper tables, benchmarks)
are reached only from here, which is the one place ``host`` may import ``tools``.

Whatever a verb raises, the user sees one line on stderr: an
:class:`~actimap.host.errors.ActimapError` as its message (exit 2 for bad input, 1 for a
device), anything else — a defect — as "internal error ... please report" with the path of
a file holding the traceback (exit 1).  A traceback is for the report, not the terminal: one
raised in a thread of the verb's (a driver's reader, the output writer) is saved and shown
as that one line too, naming the thread.

Crash reports go to ``$ACTIMAP_CRASH_DIR`` when it is set (the test suite points it at its
own temporary folder), else to ``$XDG_STATE_HOME/actimap/crashes`` (``~/.local/state/...``
when unset: the XDG place for logs that outlive a run but are nobody's output; the output
folder is not it, since many verbs have none and a report must not be taken for a result),
else — when that cannot be written — the temp folder (docs/troubleshooting.md).
"""

import argparse
import importlib
import os
import select
import signal
import sys
import tempfile
import threading
import traceback
from collections.abc import Sequence
from pathlib import Path

from actimap.host import __version__
from actimap.host.errors import ActimapError

#: verb -> module implementing it, in the order ``--help`` lists them.
COMMANDS = {
    "run": "actimap.host.commands.run",
    "emulate": "actimap.tools.emulators.cli",
    "flash": "actimap.tools.flash",
    "paper": "actimap.tools.paper",
    "train": "actimap.tools.train",
    "evaluate": "actimap.tools.evaluate",
    "map": "actimap.host.commands.map",
    "probe": "actimap.host.commands.probe",
    "power": "actimap.tools.power",
    "replay": "actimap.host.commands.replay",
    "export": "actimap.host.commands.export",
    "bench": "actimap.tools.bench",
    "discover": "actimap.host.commands.discover",
    "sweep": "actimap.tools.sweep",
    "world": "actimap.tools.world_cli",
    "fleet": "actimap.tools.fleet_cli",
}


def _available_commands():
    """Yield (verb, module) for every verb whose module is installed.

    A verb whose module has not been written yet is left out of the parser rather than
    offered and then failing; any other import error is a real defect and propagates.
    """
    for verb, module_name in COMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if err.name and module_name.startswith(err.name):
                continue
            raise
        yield verb, module


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="actimap",
        description="Robot semantic mapping through wearable-sensor activity recognition.",
    )
    parser.add_argument("--version", action="version", version=f"actimap {__version__}")
    verbs = parser.add_subparsers(dest="command", metavar="COMMAND")
    for verb, module in _available_commands():
        sub = verbs.add_parser(verb, help=module.HELP, description=module.HELP)
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    previous_hook = threading.excepthook
    threading.excepthook = lambda hook: _thread_crash(args.command, argv, hook)
    try:
        status = args._run(args)
        sys.stdout.flush()  # here, not at exit, where a closed pipe would be a traceback
    except ActimapError as err:
        print(f"actimap {args.command}: {_one_line(err)}", file=sys.stderr)
        return err.exit_status
    except KeyboardInterrupt:
        return 0
    except Exception as err:  # noqa: BLE001 - the last resort: a defect, no traceback on screen
        if isinstance(err, BrokenPipeError) and _stdout_gone():
            return 128 + signal.SIGPIPE  # as a C tool killed by SIGPIPE, and as quietly
        print(
            f"actimap {args.command}: internal error ({type(err).__name__}: "
            f"{_one_line(err)[:200]}); please report it with "
            f"{_save_traceback(argv, traceback.format_exc())}",
            file=sys.stderr,
        )
        return 1
    finally:
        threading.excepthook = previous_hook
    return 0 if status is None else int(status)


def _stdout_gone() -> bool:
    """True if standard output's reader has left (``actimap paper table5 | head``): the
    rest of the output has nowhere to go, which is no defect.  Standard output then points
    at the null device, so the interpreter's own flush at exit does not fail again."""
    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        gone = any(events & select.POLLERR for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):  # no real file behind it
        return False
    if gone:  # a pipe whose read end is closed reports an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)
    return gone


def _thread_crash(command: str, argv, hook) -> None:
    """``threading.excepthook`` while a verb runs: a defect in one of its threads is the
    same one line and saved traceback as one in the verb itself (the verb goes on: the
    thread's owner reports what its loss costs)."""
    if issubclass(hook.exc_type, SystemExit):
        return
    text = "".join(traceback.format_exception(hook.exc_type, hook.exc_value, hook.exc_traceback))
    name = hook.thread.name if hook.thread is not None else "?"
    print(
        f"actimap {command}: internal error in thread {name} ({hook.exc_type.__name__}: "
        f"{_one_line(hook.exc_value)[:200]}); please report it with "
        f"{_save_traceback(argv, text)}",
        file=sys.stderr,
        flush=True,
    )


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).splitlines()) or type(err).__name__


#: The environment variable naming the folder crash reports go to.
CRASH_DIR_ENV = "ACTIMAP_CRASH_DIR"


def crash_folders() -> list[Path]:
    """Where a crash report may go, in order of preference (see the module docstring)."""
    chosen = os.environ.get(CRASH_DIR_ENV)
    if chosen:
        return [Path(chosen)]
    state = os.environ.get("XDG_STATE_HOME") or os.path.join(
        os.path.expanduser("~"), ".local", "state"
    )
    return [Path(state) / "actimap" / "crashes", Path(tempfile.gettempdir())]


def _save_traceback(argv, text: str) -> str:
    """Write the traceback ``text`` to a new file in the first crash folder that takes
    it; its path, or why it could not be written (a full or read-only disk must not raise
    again here)."""
    arguments = sys.argv[1:] if argv is None else list(argv)
    failure: OSError | None = None
    for folder in crash_folders():
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(
                "w",
                dir=folder,
                prefix="actimap-crash-",
                suffix=".txt",
                delete=False,
                encoding="utf-8",
            ) as report:
                report.write(f"actimap {__version__}\narguments: {arguments}\n\n")
                report.write(text)
            return report.name
        except OSError as err:
            failure = err
    reason = (failure.strerror or failure) if failure is not None else "no folder to write to"
    return f"this line (the traceback could not be saved: {reason})"


if __name__ == "__main__":
    sys.exit(main())
