"""The ``actimap`` command line: one entry point, one verb per job (DESIGN §4.1).

Each verb lives in its own module exposing ``HELP`` (one line), ``add_arguments(parser)``
and ``run(args) -> int``.  The table below maps verbs to modules; modules are imported only
to build the parser, so their top-level imports stay light (heavy imports go inside
``run``).  Verbs from ``tools`` (emulators, flashing, training, paper tables, benchmarks)
are reached only from here, which is the one place ``host`` may import ``tools``.
"""

import argparse
import importlib
import sys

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
    "bench": "actimap.tools.bench",
    "discover": "actimap.host.commands.discover",
    "sweep": "actimap.tools.sweep",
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


def build_parser():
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


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        status = args._run(args)
    except ActimapError as err:
        print(f"actimap {args.command}: {err}", file=sys.stderr)
        return err.exit_status
    except KeyboardInterrupt:
        return 0
    return 0 if status is None else int(status)


if __name__ == "__main__":
    sys.exit(main())
