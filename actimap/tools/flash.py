"""``actimap flash``: put the node firmware on a board (Raspberry Pi Pico, MicroPython).

Compiles ``firmware/lib/*.py`` and ``protocol/*.py`` with ``mpy-cross`` (boot.py and
main.py stay source: the interpreter runs those two by name), writes the per-node config
``node_config.json`` (node id, body location, rates, thresholds), copies everything with
``mpremote`` and resets the board.  The unix HAL (``board_unix``) is not copied: the board
uses ``board_rp2``.  ``--dry-run`` prints the file plan and the exact mpremote commands and
touches nothing.  A missing port, a board that does not answer mpremote, or one that stops
answering mid-copy is one line and exit status 1; a flash after that copies everything
again (mpremote skips only files whose hash matches).
"""

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from actimap.host.errors import DeviceError, InputError
from actimap.vocabulary import LOCATIONS

HELP = "compile the node firmware with mpy-cross and copy it to a board with mpremote"

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # the actimap package folder
FIRMWARE = PACKAGE_DIR / "firmware"
PROTOCOL = PACKAGE_DIR / "protocol"
#: unix-only modules that stay off the board
HOST_ONLY = ("board_unix.py",)
MPREMOTE_TIMEOUT_S = 30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", required=True, help="the board's serial port, e.g. /dev/ttyACM0")
    parser.add_argument("--node-id", type=int, required=True, help="node id 1..254 (XBee MY)")
    parser.add_argument("--location", required=True, choices=LOCATIONS, help="body location")
    parser.add_argument("--rate-hz", type=int, default=20, help="VN-100 output rate (20)")
    parser.add_argument(
        "--inactivity-s", type=int, default=60, help="stillness before the node sleeps, s (60)"
    )
    parser.add_argument("--heartbeat-s", type=int, default=10, help="status period, s (10)")
    parser.add_argument(
        "--timeout-s",
        type=float,
        default=MPREMOTE_TIMEOUT_S,
        help="give up on a board that does not answer after this long (%d)" % MPREMOTE_TIMEOUT_S,
    )
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="print the file plan and the mpremote commands; change nothing",
    )


def _tool(name):
    beside = Path(sys.executable).with_name(name)
    return str(beside) if beside.exists() else (shutil.which(name) or name)


def node_config(args: argparse.Namespace) -> dict[str, Any]:
    if not 1 <= args.node_id <= 254:
        raise InputError("--node-id %d is out of range 1..254" % args.node_id)
    if args.rate_hz not in (1, 2, 4, 5, 10, 20, 25, 40, 50, 100, 200):
        raise InputError("--rate-hz %d is not a VN-100 output rate" % args.rate_hz)
    return {
        "node_id": args.node_id,
        "location": args.location,
        "rate_hz": args.rate_hz,
        "inactivity_s": args.inactivity_s,
        "activity_threshold_mg": 150,
        "inactivity_threshold_mg": 100,
        "heartbeat_s": args.heartbeat_s,
        "dest16": 0,
    }


def file_plan(build: Path) -> list[tuple[Path | None, Path, str]]:
    """(source, local file to copy, device path) for every file the board gets."""
    plan: list[tuple[Path | None, Path, str]] = []
    for name in ("boot.py", "main.py"):
        plan.append((FIRMWARE / name, FIRMWARE / name, ":" + name))
    for src in sorted((FIRMWARE / "lib").glob("*.py")):
        if src.name not in HOST_ONLY:
            plan.append((src, build / "lib" / (src.stem + ".mpy"), ":lib/%s.mpy" % src.stem))
    for src in sorted(PROTOCOL.glob("*.py")):
        plan.append(
            (
                src,
                build / "lib" / "protocol" / (src.stem + ".mpy"),
                ":lib/protocol/%s.mpy" % src.stem,
            )
        )
    plan.append((None, build / "node_config.json", ":node_config.json"))
    return plan


def mpremote_commands(port: str, build: Path) -> list[list[str]]:
    """One mpremote session: copy lib/ (compiled), boot.py, main.py, the config; reset."""
    return [
        [
            _tool("mpremote"),
            "connect",
            port,
            "fs",
            "cp",
            "-r",
            str(build / "lib"),
            ":",
            "+",
            "fs",
            "cp",
            str(FIRMWARE / "boot.py"),
            str(FIRMWARE / "main.py"),
            str(build / "node_config.json"),
            ":",
            "+",
            "reset",
        ]
    ]


def _compile(plan):
    mpy_cross = _tool("mpy-cross")
    for src, out, _ in plan:
        if src is None or out == src:
            continue
        out.parent.mkdir(parents=True, exist_ok=True)
        try:
            done = subprocess.run(
                [mpy_cross, "-o", str(out), str(src)], capture_output=True, text=True
            )
        except FileNotFoundError:
            raise DeviceError(
                "mpy-cross not found; install the dev extra (mpy-cross) or put it on PATH"
            ) from None
        if done.returncode != 0:
            raise DeviceError(
                "mpy-cross failed on %s: %s" % (src, done.stderr.strip().splitlines()[-1:])
            )


def _no_answer(port: str, stdout: str, detail: str) -> DeviceError:
    """The one line for an mpremote session that failed: before the copy (the board never
    answered) or during it, which mpremote's ``cp SRC DEST`` lines on stdout tell."""
    copies = [line.split()[1] for line in stdout.splitlines() if line.startswith("cp ")]
    if copies:
        return DeviceError(
            "the board at %s stopped answering mid-copy, at %s (%s); check "
            "the cable and flash again" % (port, os.path.basename(copies[-1]), detail)
        )
    return DeviceError(
        "the board at %s does not answer mpremote (%s); check it runs MicroPython" % (port, detail)
    )


def run(args: argparse.Namespace) -> int:
    config = node_config(args)
    if args.dry_run:
        build = Path(tempfile.gettempdir()) / ("actimap-flash-node%d" % args.node_id)
        print("node config (%s):" % (build / "node_config.json"))
        print("  " + json.dumps(config, sort_keys=True))
        print("files:")
        for src, local, device in file_plan(build):
            what = (
                "written"
                if src is None
                else (
                    "source" if local == src else "mpy-cross " + str(src.relative_to(PACKAGE_DIR))
                )
            )
            print("  %-28s <- %s (%s)" % (device, local, what))
        print("commands:")
        for command in mpremote_commands(args.port, build):
            print("  " + shlex.join(command))
        return 0
    if not os.path.exists(args.port):
        raise DeviceError(
            "no board at %s; check the USB cable and the port name (ls /dev/ttyACM*)" % args.port
        )
    with tempfile.TemporaryDirectory(prefix="actimap-flash-") as tmp:
        build = Path(tmp)
        plan = file_plan(build)
        _compile(plan)
        (build / "node_config.json").write_text(json.dumps(config, sort_keys=True) + "\n")
        commands = mpremote_commands(args.port, build)
        for command in commands:
            try:
                done = subprocess.run(
                    command, capture_output=True, text=True, timeout=args.timeout_s
                )
            except subprocess.TimeoutExpired as err:
                # captured output comes as bytes here whatever text= says
                out = (err.stdout or b"").decode(errors="replace")
                raise _no_answer(args.port, out, "timed out after %g s" % args.timeout_s) from None
            except FileNotFoundError:
                raise DeviceError("mpremote not found; install the dev extra") from None
            if done.returncode != 0:
                text = (done.stdout + done.stderr).strip()
                last = text.splitlines()[-1] if text else "exit %d" % done.returncode
                raise _no_answer(args.port, done.stdout, last)
        print(
            "flashed node %d (%s) on %s: %d files"
            % (args.node_id, args.location, args.port, len(plan))
        )
    return 0
