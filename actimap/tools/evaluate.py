"""``actimap evaluate``: score the recogniser on held-out synthetic subjects or real data.

Synthetic (default): fresh subjects from seeds the training never used, replayed sample by
sample through the online ``ActivityRecognizer`` exactly as the radio delivers them.  Each
record is scored against the truth at the centre of the window it describes.  Prints
per-class precision/recall and the daily-activity confusion matrix in the form the
semantic map uses, ``P(O|A)`` (rows: observed activity O, columns: true activity A, each
column summing to 1); ``--json`` prints one JSON object instead; ``--plot FILE`` draws a
timeline like the paper's Fig. 8.

Real data sets (``--dataset basicmotions|watch|daphnet``) run the checks of
``tools.datasets`` and print their accuracy.

``--sensors waist[,thigh[,hand]]`` evaluates a degraded mode: only those nodes' samples
reach the recogniser, as when the others' batteries ran out, and the confusion matrix is
that mode's ``P(O|A)`` (the semantic model's ``observation_given_activity_by_mode``).
Every result has, besides its accuracy, ``recall`` per class and ``balanced_accuracy``
(the mean recall over the classes present), which a rare class cannot hide behind.

``--bodies real`` draws the held-out subjects with the spread of real wearers
(``MotionConfig.real_bodies``: quick, slow and twisting transitions, a 4x noise floor,
gain and offset errors, sensors turned on the belt, lying on a side) instead of the
paper's tidy bodies: how far the models carry beyond what they were trained on.  The
synthetic result's ``coarse`` scores the body decisions by coarse class (still,
transition, moving), the classes real recordings are labelled in.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.errors import InputError

if TYPE_CHECKING:  # the verbs import these where used: `actimap evaluate --help` stays quick
    from actimap.host.messages import Record
    from actimap.host.recognition.recognizer import ActivityRecognizer
    from actimap.tools.emulators.person import Person
    from actimap.tools.recognition_data import Recording

#: What a replay gives: (host arrival time, record) in arrival order.
Arrivals = list[tuple[float, "Record"]]

HELP = "evaluate the recognition models (held-out synthetic subjects or a real data set)"
DATASETS = ("synthetic", "basicmotions", "watch", "daphnet")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from actimap.tools.train import EVAL_SEED_BASE

    parser.add_argument(
        "--seed",
        type=int,
        default=EVAL_SEED_BASE,
        help=f"first held-out subject seed (default {EVAL_SEED_BASE})",
    )
    parser.add_argument("--subjects", type=int, default=5, help="held-out subjects (default 5)")
    parser.add_argument("--dataset", choices=DATASETS, default="synthetic")
    parser.add_argument("--models", default=None, help="model folder (default: the shipped models)")
    parser.add_argument(
        "--plot",
        default=None,
        metavar="FILE",
        help="draw a Fig. 8 style timeline of the first subject (PNG)",
    )
    parser.add_argument(
        "--sensors",
        default=None,
        metavar="NODES",
        help="the nodes that deliver, comma-separated of waist, thigh, hand "
        "(default: every node the data set has)",
    )
    parser.add_argument(
        "--bodies",
        choices=("tidy", "real"),
        default="tidy",
        help="synthetic subjects' bodies: the paper's tidy ones (default) or "
        "the spread of real wearers",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def parse_sensors(text: str) -> tuple[str, ...]:
    """The locations (``LOCATIONS`` order) of a ``--sensors`` list; InputError if bad."""
    from actimap.host.recognition.vocabulary import mode_locations

    names = [n.strip() for n in text.split(",") if n.strip()]
    try:
        locations = mode_locations("+".join(names)) if names else ()
    except ValueError as err:
        raise InputError(f"--sensors {text!r}: {err}") from None
    if not locations:
        raise InputError("--sensors: name at least one of waist, thigh, hand")
    return locations


def replay(
    recognizer: ActivityRecognizer,
    rec: Recording,
    lost: np.ndarray | None = None,
    locations: Collection[str] | None = None,
) -> Arrivals:
    """Feed a recording sample by sample; returns [(arrival time, record), ...].

    ``lost`` (n,) marks sample instants the radio lost at every node: the host clock still
    ticks then (``advance``), as the agent's timer does.  ``locations``: the nodes that
    send (default all; the others are silent throughout).
    """
    from actimap.tools.recognition_data import samples_at
    from actimap.vocabulary import LOCATIONS

    locations = LOCATIONS if locations is None else locations
    out: Arrivals = []
    for k, t in enumerate(rec.t):
        if lost is not None and lost[k]:
            out.extend((float(t), r) for r in recognizer.advance(t))
            continue
        for sample in samples_at(rec, k, locations):
            out.extend((sample.t, r) for r in recognizer.push(sample))
    out.extend((float(rec.t[-1]), r) for r in recognizer.flush())
    return out


def replay_nodes(
    recognizer: ActivityRecognizer, rec: Recording, asleep: Mapping[str, np.ndarray] | None = None
) -> Arrivals:
    """Feed a recording as power-managed nodes send it: ``asleep`` {location: (n,) bool}
    marks samples a sleeping node does not send; the host clock ticks (``advance``) at every
    sample instant, as the agent's timer does.  Returns [(arrival time, record), ...]."""
    from actimap.tools.recognition_data import samples_at
    from actimap.vocabulary import LOCATIONS

    asleep = asleep or {}
    out: Arrivals = []
    for k, t in enumerate(rec.t):
        awake = [loc for loc in LOCATIONS if loc not in asleep or not asleep[loc][k]]
        for sample in samples_at(rec, k, awake):
            out.extend((sample.t, r) for r in recognizer.push(sample))
        out.extend((float(t), r) for r in recognizer.advance(t))
    out.extend((float(rec.t[-1]), r) for r in recognizer.flush())
    return out


def score_steps(person: Person, records: Arrivals) -> list[dict[str, Any]]:
    """Per script step of ``person``: the last DailyActivity emitted inside [t_start, t_end]
    and the last emission of that record's bout (same ``t_start``: what the agent uses).

    Returns a list of dicts (activity, label, p_true, p_label, bout_label, bout_p_true,
    emissions) — label None when nothing was emitted inside the step.
    """
    from actimap.host.messages import DailyActivity

    daily = [r for _, r in records if isinstance(r, DailyActivity)]
    out = []
    for step in person.steps:
        inside = [d for d in daily if step.t_start <= d.t <= step.t_end]
        row = {
            "activity": step.activity,
            "t_start": step.t_start,
            "t_end": step.t_end,
            "emissions": len(inside),
            "label": None,
            "p_true": 0.0,
            "p_label": 0.0,
            "bout_label": None,
            "bout_p_true": 0.0,
        }
        if inside:
            last = inside[-1]
            bout = [d for d in daily if abs(d.t_start - last.t_start) < 1e-6][-1]
            row.update(
                label=last.label,
                p_true=last.posterior[step.activity],
                p_label=last.posterior[last.label],
                bout_label=bout.label,
                bout_p_true=bout.posterior[step.activity],
            )
        out.append(row)
    return out


def evaluate_worlds(
    worlds: Sequence[Any],
    seeds: Iterable[int],
    models_dir: str | None = None,
    sleep: bool = True,
    tail_s: float = 15.0,
) -> list[dict[str, Any]]:
    """Per-step results of every (world, seed): a person follows the world's script while
    the three nodes (sleeping when still, if ``sleep``) feed the online recogniser."""
    from actimap.host.recognition import ActivityRecognizer
    from actimap.host.recognition.recognizer import load_models
    from actimap.tools.emulators.person import Person
    from actimap.tools.emulators.world import World
    from actimap.tools.recognition_data import node_asleep, record_person
    from actimap.vocabulary import LOCATIONS

    models = load_models(models_dir) if models_dir else (None, None, None)
    rows = []
    for path in worlds:
        world = World.load(path)
        for seed in seeds:
            person = Person(world, seed)
            rec = record_person(person, tail_s)
            asleep = {loc: node_asleep(rec.accel[loc]) for loc in LOCATIONS} if sleep else None
            records = replay_nodes(ActivityRecognizer(*models), rec, asleep)
            for row in score_steps(person, records):
                row.update(world=str(path), seed=int(seed))
                rows.append(row)
    return rows


def truth_at(rec: Recording, labels: np.ndarray, times: ArrayLike) -> np.ndarray:
    idx = np.clip(
        np.round(np.asarray(times) / (rec.t[1] - rec.t[0])).astype(int), 0, len(rec.t) - 1
    )
    return labels[idx]


def score_subject(
    rec: Recording, records: Arrivals, window_s: float
) -> tuple[dict[str, tuple[list[str], list[str]]], float]:
    """Per-level (truth, predicted) label lists and the worst decision latency."""
    from actimap.host.messages import BodyActivity, DailyActivity, Gesture
    from actimap.host.recognition.vocabulary import ACTIVITY_GESTURE

    pairs: dict[str, tuple[list[str], list[str]]] = {
        "body": ([], []),
        "gesture": ([], []),
        "daily": ([], []),
    }
    latency = 0.0
    for arrived, r in records:
        latency = max(latency, arrived - r.t)
        centre = r.t - window_s / 2
        if isinstance(r, BodyActivity):
            level, truth = "body", truth_at(rec, rec.body, [centre])[0]
        elif isinstance(r, Gesture):
            daily = truth_at(rec, rec.daily, [centre])[0]
            if daily not in ACTIVITY_GESTURE:
                continue
            level, truth = "gesture", ACTIVITY_GESTURE[daily]
        elif isinstance(r, DailyActivity):
            level, truth = "daily", truth_at(rec, rec.daily, [centre])[0]
            if truth == "":
                continue
        else:
            continue
        pairs[level][0].append(str(truth))
        pairs[level][1].append(r.label)
    return pairs, latency


def confusion(
    truth: Sequence[str], predicted: Sequence[str], names: Sequence[str]
) -> tuple[np.ndarray, np.ndarray]:
    """P(O|A): rows observed, columns true; columns with no samples stay uniform."""
    counts = np.zeros((len(names), len(names)))
    for t, p in zip(truth, predicted):
        counts[names.index(p), names.index(t)] += 1
    totals = counts.sum(axis=0, keepdims=True)
    return np.where(totals > 0, counts / np.maximum(totals, 1), 1.0 / len(names)), counts


def precision_recall(
    truth: Sequence[str], predicted: Sequence[str], names: Sequence[str]
) -> dict[str, dict[str, float]]:
    out = {}
    t, p = np.array(truth), np.array(predicted)
    for n in names:
        tp = float(((t == n) & (p == n)).sum())
        out[n] = {
            "precision": tp / max((p == n).sum(), 1),
            "recall": tp / max((t == n).sum(), 1),
            "support": int((t == n).sum()),
        }
    return out


def recall_summary(
    truth: Sequence[str], predicted: Sequence[str], names: Sequence[str]
) -> tuple[dict[str, float], float]:
    """(recall per class present in ``truth``, balanced accuracy: their mean; nan if none)."""
    table = precision_recall(truth, predicted, names)
    recall = {n: row["recall"] for n, row in table.items() if row["support"]}
    return recall, float(np.mean(list(recall.values()))) if recall else float("nan")


def evaluate_synthetic(
    seed: int,
    subjects: int,
    models_dir: str | None = None,
    plot: str | None = None,
    sensors: Collection[str] | None = None,
    bodies: str = "tidy",
) -> dict[str, Any]:
    """Held-out subjects ``seed``.. with ``bodies`` (``recognition_data.BODIES``) replayed
    with only the nodes ``sensors`` sending (default all three); see the module docstring
    for the result's keys."""
    from actimap.host.recognition import ActivityRecognizer
    from actimap.host.recognition.recognizer import load_models
    from actimap.host.recognition.vocabulary import (
        BODY_TO_COARSE,
        COARSE_CLASSES,
        GESTURES,
        mode_name,
    )
    from actimap.tools.recognition_data import record_subject
    from actimap.vocabulary import BODY_ACTIVITIES, DAILY_ACTIVITIES, LOCATIONS

    models = load_models(models_dir) if models_dir else (None, None, None)
    sensors = LOCATIONS if sensors is None else tuple(sensors)
    # per level: (truth labels, predicted labels)
    all_pairs: dict[str, tuple[list[str], list[str]]] = {
        "body": ([], []),
        "gesture": ([], []),
        "daily": ([], []),
    }
    latency = 0.0
    seeds = list(range(seed, seed + subjects))
    for i, s in enumerate(seeds):
        rec = record_subject(s, bodies=bodies)
        recognizer = ActivityRecognizer(*models)
        records = replay(recognizer, rec, locations=sensors)
        pairs, lat = score_subject(rec, records, recognizer.config.window_s)
        latency = max(latency, lat)
        for level in all_pairs:
            all_pairs[level][0].extend(pairs[level][0])
            all_pairs[level][1].extend(pairs[level][1])
        if plot and i == 0:
            from actimap.tools.recognition_plot import draw_timeline

            draw_timeline(plot, rec, records)
    accuracy = {
        level: float(np.mean(np.array(t) == np.array(p))) if t else float("nan")
        for level, (t, p) in all_pairs.items()
    }
    names = list(DAILY_ACTIVITIES)
    p_o_a, counts = confusion(*all_pairs["daily"], names)
    vocabularies = {"body": list(BODY_ACTIVITIES), "gesture": list(GESTURES), "daily": names}
    summaries = {
        level: recall_summary(*all_pairs[level], vocabularies[level]) for level in all_pairs
    }
    coarse = [[BODY_TO_COARSE[b] for b in labels] for labels in all_pairs["body"]]
    coarse_recall, coarse_balanced = recall_summary(coarse[0], coarse[1], list(COARSE_CLASSES))
    return {
        "dataset": "synthetic",
        "seeds": seeds,
        "bodies": bodies,
        "accuracy": accuracy,
        "coarse": {
            "accuracy": float(np.mean(np.array(coarse[0]) == np.array(coarse[1]))),
            "balanced_accuracy": coarse_balanced,
            "recall": coarse_recall,
        },
        "sensors": list(sensors),
        "mode": mode_name(sensors),
        "balanced_accuracy": {level: b for level, (_, b) in summaries.items()},
        "recall": {level: r for level, (r, _) in summaries.items()},
        "decisions": {level: len(t) for level, (t, _) in all_pairs.items()},
        "max_latency_s": latency,
        "activities": names,
        "confusion": p_o_a.round(4).tolist(),
        "confusion_counts": counts.astype(int).tolist(),
        "per_class": {
            level: precision_recall(*all_pairs[level], vocabularies[level]) for level in all_pairs
        },
    }


def print_report(result: dict[str, Any], out: TextIO = sys.stdout) -> None:
    print(
        f"held-out synthetic subjects ({result['bodies']} bodies), seeds "
        f"{result['seeds'][0]}..{result['seeds'][-1]}, nodes {result['mode']}",
        file=out,
    )
    for level, acc in result["accuracy"].items():
        print(
            f"  {level:<8} accuracy {acc:.3f}  balanced {result['balanced_accuracy'][level]:.3f}"
            f"  ({result['decisions'][level]} decisions)",
            file=out,
        )
    coarse = result["coarse"]
    print(
        f"  coarse   accuracy {coarse['accuracy']:.3f}  balanced "
        f"{coarse['balanced_accuracy']:.3f}  (still / transition / moving: "
        + " / ".join(
            f"{coarse['recall'].get(c, float('nan')):.3f}"
            for c in ("zero_displacement", "transitional", "strong_displacement")
        )
        + ")",
        file=out,
    )
    print(f"  worst decision latency {result['max_latency_s']:.2f} s", file=out)
    for level, table in result["per_class"].items():
        print(f"\n{level}: class              precision  recall  support", file=out)
        for name, row in table.items():
            print(
                f"  {name:<22} {row['precision']:>8.3f} {row['recall']:>7.3f} {row['support']:>8}",
                file=out,
            )
    names = result["activities"]
    short = [n[:8] for n in names]
    print("\nP(O|A): rows observed O, columns true A (each column sums to 1)", file=out)
    print(" " * 18 + " ".join(f"{s:>8}" for s in short), file=out)
    for name, row in zip(names, result["confusion"]):
        print(f"  {name:<16}" + " ".join(f"{v:>8.3f}" for v in row), file=out)


def run(args: argparse.Namespace) -> int:
    if args.subjects < 1:
        raise InputError("--subjects: need at least one subject")
    sensors = None if args.sensors is None else parse_sensors(args.sensors)
    if args.dataset != "synthetic" and args.bodies != "tidy":
        raise InputError(
            f"--bodies: {args.dataset} is a real recording; --bodies draws synthetic subjects only"
        )
    if args.dataset != "synthetic":
        from actimap.tools import datasets

        result = datasets.evaluate(args.dataset, models_dir=args.models, sensors=sensors)
        if args.json:
            print(json.dumps(result))
        else:
            ((level, acc),) = result["accuracy"].items()
            print(
                f"{args.dataset} ({result['mode']}): {result['check']}: accuracy {acc:.3f}"
                f" (threshold {result['threshold']}), balanced accuracy "
                f"{result['balanced_accuracy']:.3f}; recall "
                + ", ".join(f"{n} {r:.3f}" for n, r in result["recall"].items())
            )
        return 0
    result = evaluate_synthetic(
        args.seed, args.subjects, args.models, args.plot, sensors, args.bodies
    )
    if args.json:
        print(json.dumps(result))
    else:
        print_report(result)
        if args.plot:
            print(f"\ntimeline written to {args.plot}")
    return 0
