"""``actimap fleet``: the fleet service, its status, and the offline learning check.

- ``fleet serve [--connect E]... [--listen E]... [--state DIR]`` — the service of
  :mod:`host.fleet.service` until Ctrl-C (default: listen on tcp/127.0.0.1:7447).
- ``fleet status [--connect E] [--json]`` — homes, agents, places, model version and the
  learned tables beside the prior, asked of a running service.
- ``fleet evaluate SWEEP.json --out DIR --train N [--habits NAME]`` — learn from the first N
  runs of a kept sweep (``actimap sweep --out DIR --json``) with no ground truth and score
  the others with the shipped and the fleet model (:mod:`tools.fleet_eval`).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys

HELP = "the fleet over Zenoh: serve (learn models from many homes), status, evaluate"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from actimap.host.fleet.session import DEFAULT_ENDPOINT

    verbs = parser.add_subparsers(dest="fleet_command", metavar="ACTION", required=True)
    serve = verbs.add_parser(
        "serve", help="learn P(A|F) and P(LT|F) from every home; publish versioned models"
    )
    serve.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="a Zenoh router or peer to join (repeatable)",
    )
    serve.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help=f"where agents connect (repeatable; default {DEFAULT_ENDPOINT} "
        "unless --connect is given)",
    )
    serve.add_argument(
        "--state", metavar="DIR", help="keep evidence, counts and models here; a restart resumes"
    )
    serve.add_argument(
        "--learn-period",
        type=float,
        default=None,
        metavar="S",
        help="wall seconds between learning passes (default 2)",
    )
    status = verbs.add_parser("status", help="what a running fleet service holds")
    status.add_argument(
        "--connect",
        default=DEFAULT_ENDPOINT,
        metavar="ENDPOINT",
        help=f"the service's endpoint (default {DEFAULT_ENDPOINT})",
    )
    status.add_argument("--json", action="store_true", help="the whole document as JSON")
    evaluate = verbs.add_parser(
        "evaluate", help="learn from some runs of a kept sweep, score the others (offline)"
    )
    evaluate.add_argument(
        "sweep", metavar="SWEEP.json", help="the output of actimap sweep --out DIR --json"
    )
    evaluate.add_argument("--out", required=True, metavar="DIR", help="the sweep's --out")
    evaluate.add_argument(
        "--train",
        type=int,
        required=True,
        metavar="N",
        help="learn from the first N runs, score the rest",
    )
    evaluate.add_argument(
        "--habits",
        default=None,
        metavar="NAME",
        help="the worldgen population the homes were drawn from, to "
        "compare the learned P(A|F) with",
    )


def run(args: argparse.Namespace) -> int:
    return {"serve": _serve, "status": _status, "evaluate": _evaluate}[args.fleet_command](args)


def _serve(args: argparse.Namespace) -> int:
    from actimap.host.errors import InputError
    from actimap.host.fleet.service import LEARN_PERIOD_S, FleetService, FleetState
    from actimap.host.fleet.session import DEFAULT_ENDPOINT, check_endpoint
    from actimap.host.mapping.semantic import SemanticModel

    listen = (
        args.listen if args.listen is not None else ([] if args.connect else [DEFAULT_ENDPOINT])
    )
    for endpoint in listen:
        check_endpoint(endpoint, "--listen")
    for endpoint in args.connect:
        check_endpoint(endpoint, "--connect")
    period = LEARN_PERIOD_S if args.learn_period is None else args.learn_period
    if not period > 0:
        raise InputError(f"--learn-period must be positive, got {period}")
    state = FleetState(SemanticModel.household(), args.state)
    service = FleetService(
        state,
        connect=args.connect,
        listen=listen,
        learn_period_s=period,
        log=lambda line: print(line, file=sys.stderr, flush=True),
    )
    service.start()
    latest = state.latest_model()
    print(
        f"fleet: serving on {', '.join(listen + args.connect)}; model "
        f"{latest['model_version'] if latest else 'none yet'}, "
        f"{len(state.sources)} agent runs held",
        file=sys.stderr,
        flush=True,
    )
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: service.stop())
    try:
        service.serve()
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        service.close()
    return 0


def _status(args: argparse.Namespace) -> int:
    from actimap.host.errors import ActimapError
    from actimap.host.fleet.service import STATUS_KEY
    from actimap.host.fleet.session import check_endpoint, open_session

    check_endpoint(args.connect, "--connect")
    try:
        session = open_session(connect=[args.connect], mode="client")
    except ActimapError:
        raise ActimapError(f"no fleet service answered at {args.connect}") from None
    try:
        replies = [
            r.ok.payload.to_bytes()
            for r in session.get(STATUS_KEY, timeout=3.0)
            if r.ok is not None
        ]
    finally:
        session.close()
    if not replies:
        raise ActimapError(f"no fleet service answered at {args.connect}")
    doc = json.loads(replies[0])
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(_status_text(doc))
    return 0


def _status_text(doc: dict) -> str:
    counts = doc["counts"]
    lines = [
        f"model version {doc['model_version']}; messages {counts['received']} "
        f"(accepted {counts['accepted']}, stale {counts['stale']}, malformed "
        f"{counts['malformed']})"
    ]
    for home, held in sorted(doc["homes"].items()):
        lines.append(f"  home {home}: {len(held['agents'])} agents, {held['places']} places")
    learned = doc.get("learned")
    if learned:
        prior = doc["prior"]["activity_given_furniture"]
        lines.append("P(A|F): the most likely activities per furniture type, learned (prior)")
        for furniture, column in learned["activity_given_furniture"].items():
            top = sorted(column.items(), key=lambda item: -item[1])[:3]
            lines.append(
                f"  {furniture:<16} "
                + ", ".join(f"{a} {p:.2f} ({prior[furniture][a]:.2f})" for a, p in top)
            )
    return "\n".join(lines)


def _evaluate(args: argparse.Namespace) -> int:
    from actimap.host.errors import InputError
    from actimap.host.mapping.semantic import SemanticModel
    from actimap.tools import fleet_eval, worldgen

    model = SemanticModel.household()
    population = None
    if args.habits is not None:
        if args.habits not in worldgen.HABITS:
            raise InputError(
                f"--habits {args.habits!r} is not known (known: "
                f"{', '.join(sorted(worldgen.HABITS))})"
            )
        population = fleet_eval.population_table(worldgen.HABITS[args.habits], model)
    runs = fleet_eval.load_runs(args.sweep, args.out)
    print(json.dumps(fleet_eval.evaluate(runs, args.train, model, population)))
    return 0
