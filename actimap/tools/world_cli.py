"""``actimap world random``: write a generated home as a world file (docs/worlds.md).

The file is what ``--world`` reads; it is written atomically, and only after the generator
has checked it loads and the person can reach every piece, so a file that exists is one
``actimap run --world FILE`` accepts.
"""

from __future__ import annotations

import argparse
import os
import sys

from actimap.host.errors import InputError

HELP = "write a generated home (a world file for --world)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from actimap.tools import worldgen

    kinds = parser.add_subparsers(dest="kind", metavar="KIND", required=True)
    random = kinds.add_parser(
        "random",
        help="a random home from a seed",
        description="a random home from a seed (docs/worlds.md)",
    )
    random.add_argument(
        "--seed",
        type=int,
        required=True,
        metavar="N",
        help="the home's seed (the same seed gives the same file)",
    )
    random.add_argument(
        "--rooms",
        type=int,
        default=3,
        metavar="K",
        help=f"rooms, {worldgen.MIN_ROOMS}-{worldgen.MAX_ROOMS} "
        "(default 3: living area and kitchen, bedroom, bathroom)",
    )
    random.add_argument(
        "--habits",
        default="default",
        choices=sorted(worldgen.HABITS),
        help="what the person does at each kind of furniture (default: its typical activity)",
    )
    random.add_argument("--out", required=True, metavar="FILE", help="world file to write")


def run(args: argparse.Namespace) -> int:
    from actimap.host.atomic import write_text
    from actimap.tools import worldgen

    if os.path.isdir(args.out) or args.out.endswith(os.sep):
        raise InputError(f"--out {args.out}: is a directory; name the world file to write")
    text = worldgen.generate(args.seed, args.rooms, args.habits).text
    try:
        write_text(args.out, text)
    except OSError as err:
        raise InputError(f"--out {args.out}: cannot write it ({err.strerror or err})") from None
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
