"""``actimap sweep``: many simulated runs in parallel processes — the instrument for every
closed-loop claim (DESIGN §4.5).

Each run is ``actimap run`` in simulated time (same code, same outputs, scored against the
world's truth), so a sweep's figures are exact: the same seeds on any machine give the same
``correct``/``error_m``; only ``wall_s`` depends on the machine.  Runs go to a pool of
worker processes (``--jobs``, default one per core); each writes its outputs to a folder
of its own under ``--out`` (default: a temporary folder, removed at the end).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import shutil
import statistics
import sys
import tempfile
import time
from typing import Any, NamedTuple

from actimap.host import signals
from actimap.tools.calibration import merge_calibration

HELP = "many simulated runs in parallel processes; totals and per-run scores (--json)"

#: The most runs one sweep takes (a typo like 0..1000000 is an input error, not a week).
MAX_RUNS = 100_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seeds",
        required=True,
        metavar="A..B",
        help="seeds to run, inclusive (e.g. 0..49; a single N is one seed)",
    )
    parser.add_argument(
        "--world",
        action="append",
        metavar="FILE",
        help="world file (repeat for several; default: the paper's apartment)",
    )
    parser.add_argument(
        "--loss", type=float, default=0.0, help="radio frame loss per node, 0..1 (default: 0)"
    )
    parser.add_argument(
        "--faults",
        metavar="FILE",
        help="inject this fault file's faults into every run (docs/faults.md)",
    )
    parser.add_argument(
        "--node-config",
        action="append",
        metavar="KEY=VALUE",
        help="a firmware setting for every node of every run, e.g. "
        "radio_duty=0 (repeatable; docs/firmware.md)",
    )
    parser.add_argument(
        "--jobs", type=int, default=None, help="worker processes (default: one per core)"
    )
    parser.add_argument(
        "--out",
        default=None,
        help="keep each run's outputs in OUT/<world>-<seed>/ (default: discard)",
    )
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.add_argument(
        "--fleet",
        default=None,
        metavar="ENDPOINT",
        help="every run an agent of the fleet at this Zenoh endpoint, home "
        "<world>-<seed> (docs/fleet.md)",
    )


def parse_seeds(text: str) -> list[int]:
    """``"A..B"`` (inclusive) or ``"N"`` → the seeds; InputError naming what to write."""
    from actimap.host.errors import InputError

    try:
        if ".." in text:
            first, last = (int(part) for part in text.split("..", 1))
        else:
            first = last = int(text)
    except ValueError:
        raise InputError(f"--seeds: expected A..B or N (integers), got {text!r}") from None
    if first < 0 or last < first:
        raise InputError(f"--seeds: expected 0 <= A <= B, got {text!r}")
    if last - first + 1 > MAX_RUNS:
        raise InputError(f"--seeds: {last - first + 1} runs is more than {MAX_RUNS}")
    return list(range(first, last + 1))


class RunTask(NamedTuple):
    """One run of a sweep, as a worker receives it."""

    world: str
    seed: int
    loss: float
    faults: str | None
    out: str
    fleet: str | None = None  # the Zenoh endpoint the run's agent joins, if any
    node_config: tuple[str, ...] = ()  # --node-config KEY=VALUE pairs


def _one_run(task: RunTask) -> dict[str, Any]:
    """A worker: one simulated run, scored (DESIGN §4.5's run object)."""
    from actimap.host.commands import run as run_command
    from actimap.tools.emulators.rig import node_config_overrides
    from actimap.tools.emulators.world import World

    world_path, seed, loss, faults, out, fleet, node_config = RunTask(*task)
    parser = argparse.ArgumentParser()
    run_command.add_arguments(parser)
    args = parser.parse_args(
        ["--seed", str(seed), "--out", out, "--quiet", "--no-advertise", "--loss", repr(loss)]
        + (["--faults", faults] if faults else [])
        + (["--fleet", fleet, "--home", os.path.basename(out)] if fleet else [])
        + [arg for pair in node_config for arg in ("--node-config", pair)]
    )
    started = time.monotonic()  # measurement only: the run itself never reads it
    summary = run_command.simulate(args, World.load(world_path), lambda line: None)
    truth = summary["truth"]
    return {
        "world": os.path.basename(world_path),
        "seed": seed,
        "faults": os.path.basename(faults) if faults else None,
        "loss": loss,
        "node_config": node_config_overrides(node_config),
        "correct": truth["correct"],
        "total": truth["total"],
        "world_s": summary["world_s"],
        "wall_s": round(time.monotonic() - started, 2),
        "pieces": truth["pieces"],
        "visits": summary["visits"],
        "tracking": truth.get("tracking"),
    }


def _totals(runs: list[dict[str, Any]], wall_s: float) -> dict[str, Any]:
    correct = sum(r["correct"] for r in runs)
    total = sum(r["total"] for r in runs)
    errors = sorted(p["error_m"] for r in runs for p in r["pieces"] if p["error_m"] is not None)
    if errors:
        p95 = errors[min(len(errors) - 1, int(round(0.95 * (len(errors) - 1))))]
        place = {
            "median": round(statistics.median(errors), 3),
            "p95": round(p95, 3),
            "max": round(errors[-1], 3),
        }
    else:
        place = {"median": None, "p95": None, "max": None}
    lt = [p["location_type_correct"] for r in runs for p in r["pieces"]]
    return {
        "runs": runs,
        "correct": correct,
        "total": total,
        "fraction_correct": round(correct / total, 4) if total else None,
        "place_error_m": place,
        "location_type_correct": sum(lt),
        "unlabelled": sum(1 for r in runs for p in r["pieces"] if p["label"] is None),
        "places_unmapped": sum(
            1 for r in runs for p in r["pieces"] if p.get("in_mapped_space") is False
        ),
        "tracking": merge_calibration(r["tracking"] for r in runs if r["tracking"]),
        "wall_s": round(wall_s, 1),
    }


def run(args: argparse.Namespace) -> int:
    from actimap.host.errors import InputError
    from actimap.tools.emulators.world import DEFAULT_WORLD, World

    seeds = parse_seeds(args.seeds)
    worlds = [os.path.abspath(w) for w in (args.world or [str(DEFAULT_WORLD)])]
    for path in worlds:
        World.load(path)  # every file checked before any run starts
    if not 0.0 <= args.loss < 1.0:
        raise InputError(f"--loss must be in [0, 1), got {args.loss}")
    faults = None
    if args.faults:
        from actimap.tools.simtime.faults import FaultPlan

        FaultPlan.load(args.faults)  # checked before any run starts, as the worlds
        faults = os.path.abspath(args.faults)
    from actimap.tools.emulators.rig import node_config_overrides

    node_config_overrides(args.node_config)  # checked before any run starts
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    keep = args.out is not None
    root = args.out if keep else tempfile.mkdtemp(prefix="actimap-sweep-")
    if args.fleet is not None:
        from actimap.host.fleet.session import check_endpoint

        check_endpoint(args.fleet, "--fleet")
    tasks = [
        RunTask(
            w,
            s,
            args.loss,
            faults,
            os.path.join(root, f"{os.path.splitext(os.path.basename(w))[0]}-{s}"),
            args.fleet,
            tuple(args.node_config or ()),
        )
        for w in worlds
        for s in seeds
    ]
    started = time.monotonic()
    runs = []
    try:
        # spawn: each worker starts clean (no threads or kernels inherited from this process).
        # A SIGTERM unwinds as Ctrl-C does (the process used to end at once, its workers
        # running on to a BrokenPipeError traceback, the temp folder left): the pool sends
        # its workers SIGTERM, a run stops as a stopped run does, and its worker, one task
        # a worker, then exits instead of waiting for work the stopping pool never sends.
        with (
            signals.terminate_as_interrupt(),
            multiprocessing.get_context("spawn").Pool(
                min(jobs, len(tasks)), initializer=signals.ignore_interrupt, maxtasksperchild=1
            ) as pool,
        ):
            for record in pool.imap(_one_run, tasks):
                runs.append(record)
                print(
                    f"sweep: {record['world']} seed {record['seed']}: {record['correct']} of "
                    f"{record['total']} ({record['wall_s']:.1f} s wall) "
                    f"[{len(runs)}/{len(tasks)}]",
                    file=sys.stderr,
                    flush=True,
                )
    finally:
        if not keep:
            shutil.rmtree(root, ignore_errors=True)
    doc = _totals(runs, time.monotonic() - started)
    if args.json:
        print(json.dumps(doc))
    else:
        place = doc["place_error_m"]
        print(
            f"{doc['correct']} of {doc['total']} pieces right "
            f"({doc['fraction_correct']:.1%}) in {len(runs)} runs; place error median "
            f"{place['median']} m, p95 {place['p95']} m, max {place['max']} m; location "
            f"type right {doc['location_type_correct']} of {doc['total']}; "
            f"places in unmapped space {doc['places_unmapped']}; "
            f"tracker fixes inside their 95% ellipse {_fraction(doc['tracking'])}; "
            f"{doc['wall_s']:.0f} s wall"
        )
    return 0


def _fraction(tracking: dict[str, Any]) -> str:
    """``tracking``'s calibration as a person reads it: "93.1% of 8123 fixes"."""
    if not tracking["fixes"]:
        return "(no fixes)"
    return f"{tracking['fraction_inside_95']:.1%} of {tracking['fixes']} fixes"
