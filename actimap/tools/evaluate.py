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
"""

import json
import sys

import numpy as np

from actimap.host.errors import InputError

HELP = "evaluate the recognition models (held-out synthetic subjects or a real data set)"
DATASETS = ("synthetic", "basicmotions", "watch", "daphnet")


def add_arguments(parser):
    from actimap.tools.train import EVAL_SEED_BASE
    parser.add_argument("--seed", type=int, default=EVAL_SEED_BASE,
                        help=f"first held-out subject seed (default {EVAL_SEED_BASE})")
    parser.add_argument("--subjects", type=int, default=5, help="held-out subjects (default 5)")
    parser.add_argument("--dataset", choices=DATASETS, default="synthetic")
    parser.add_argument("--models", default=None, help="model folder (default: the shipped models)")
    parser.add_argument("--plot", default=None, metavar="FILE",
                        help="draw a Fig. 8 style timeline of the first subject (PNG)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def load_models(folder):
    from actimap.host.recognition import modelfile
    from actimap.host.recognition.body import BodyModel
    from actimap.host.recognition.daily import DailyModel
    from actimap.host.recognition.gesture import GestureModel
    return (BodyModel.load(modelfile.model_path("body", folder)),
            GestureModel.load(modelfile.model_path("gesture", folder)),
            DailyModel.load(modelfile.model_path("daily", folder)))


def replay(recognizer, rec, lost=None):
    """Feed a recording sample by sample; returns [(arrival time, record), ...].

    ``lost`` (n,) marks sample instants the radio lost at every node: the host clock still
    ticks then (``advance``), as the agent's timer does.
    """
    from actimap.tools.recognition_data import samples_at
    out = []
    for k, t in enumerate(rec.t):
        if lost is not None and lost[k]:
            out.extend((float(t), r) for r in recognizer.advance(t))
            continue
        for sample in samples_at(rec, k):
            out.extend((sample.t, r) for r in recognizer.push(sample))
    out.extend((float(rec.t[-1]), r) for r in recognizer.flush())
    return out


def replay_nodes(recognizer, rec, asleep=None):
    """Feed a recording as power-managed nodes send it: ``asleep`` {location: (n,) bool}
    marks samples a sleeping node does not send; the host clock ticks (``advance``) at every
    sample instant, as the agent's timer does.  Returns [(arrival time, record), ...]."""
    from actimap.tools.recognition_data import LOCATIONS, samples_at
    asleep = asleep or {}
    out = []
    for k, t in enumerate(rec.t):
        awake = [loc for loc in LOCATIONS if loc not in asleep or not asleep[loc][k]]
        for sample in samples_at(rec, k, awake):
            out.extend((sample.t, r) for r in recognizer.push(sample))
        out.extend((float(t), r) for r in recognizer.advance(t))
    out.extend((float(rec.t[-1]), r) for r in recognizer.flush())
    return out


def score_steps(person, records):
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
        row = {"activity": step.activity, "t_start": step.t_start, "t_end": step.t_end,
               "emissions": len(inside), "label": None, "p_true": 0.0, "p_label": 0.0,
               "bout_label": None, "bout_p_true": 0.0}
        if inside:
            last = inside[-1]
            bout = [d for d in daily if abs(d.t_start - last.t_start) < 1e-6][-1]
            row.update(label=last.label, p_true=last.posterior[step.activity],
                       p_label=last.posterior[last.label], bout_label=bout.label,
                       bout_p_true=bout.posterior[step.activity])
        out.append(row)
    return out


def evaluate_worlds(worlds, seeds, models_dir=None, sleep=True, tail_s=15.0):
    """Per-step results of every (world, seed): a person follows the world's script while
    the three nodes (sleeping when still, if ``sleep``) feed the online recogniser."""
    from actimap.host.recognition import ActivityRecognizer
    from actimap.tools.emulators.person import Person
    from actimap.tools.emulators.world import World
    from actimap.tools.recognition_data import LOCATIONS, node_asleep, record_person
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


def truth_at(rec, labels, times):
    idx = np.clip(np.round(np.asarray(times) / (rec.t[1] - rec.t[0])).astype(int), 0, len(rec.t) - 1)
    return labels[idx]


def score_subject(rec, records, window_s):
    """Per-level (truth, predicted) label lists and the worst decision latency."""
    from actimap.host.messages import BodyActivity, DailyActivity, Gesture
    from actimap.host.recognition.vocabulary import ACTIVITY_GESTURE
    pairs = {"body": ([], []), "gesture": ([], []), "daily": ([], [])}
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


def confusion(truth, predicted, names):
    """P(O|A): rows observed, columns true; columns with no samples stay uniform."""
    counts = np.zeros((len(names), len(names)))
    for t, p in zip(truth, predicted):
        counts[names.index(p), names.index(t)] += 1
    totals = counts.sum(axis=0, keepdims=True)
    return np.where(totals > 0, counts / np.maximum(totals, 1), 1.0 / len(names)), counts


def precision_recall(truth, predicted, names):
    out = {}
    t, p = np.array(truth), np.array(predicted)
    for n in names:
        tp = float(((t == n) & (p == n)).sum())
        out[n] = {"precision": tp / max((p == n).sum(), 1), "recall": tp / max((t == n).sum(), 1),
                  "support": int((t == n).sum())}
    return out


def evaluate_synthetic(seed, subjects, models_dir=None, plot=None):
    from actimap.host.recognition import ActivityRecognizer
    from actimap.host.recognition.vocabulary import BODY_ACTIVITIES, DAILY_ACTIVITIES, GESTURES
    from actimap.tools.recognition_data import record_subject
    models = load_models(models_dir) if models_dir else (None, None, None)
    all_pairs = {"body": ([], []), "gesture": ([], []), "daily": ([], [])}
    latency = 0.0
    seeds = list(range(seed, seed + subjects))
    for i, s in enumerate(seeds):
        rec = record_subject(s)
        recognizer = ActivityRecognizer(*models)
        records = replay(recognizer, rec)
        pairs, lat = score_subject(rec, records, recognizer.window_s)
        latency = max(latency, lat)
        for level in all_pairs:
            all_pairs[level][0].extend(pairs[level][0])
            all_pairs[level][1].extend(pairs[level][1])
        if plot and i == 0:
            from actimap.tools.recognition_plot import draw_timeline
            draw_timeline(plot, rec, records)
    accuracy = {level: float(np.mean(np.array(t) == np.array(p))) if t else float("nan")
                for level, (t, p) in all_pairs.items()}
    names = list(DAILY_ACTIVITIES)
    p_o_a, counts = confusion(*all_pairs["daily"], names)
    return {
        "dataset": "synthetic", "seeds": seeds, "accuracy": accuracy,
        "decisions": {level: len(t) for level, (t, _) in all_pairs.items()},
        "max_latency_s": latency,
        "activities": names, "confusion": p_o_a.round(4).tolist(),
        "confusion_counts": counts.astype(int).tolist(),
        "per_class": {
            "body": precision_recall(*all_pairs["body"], list(BODY_ACTIVITIES)),
            "gesture": precision_recall(*all_pairs["gesture"], list(GESTURES)),
            "daily": precision_recall(*all_pairs["daily"], names)},
    }


def print_report(result, out=sys.stdout):
    print(f"held-out synthetic subjects, seeds {result['seeds'][0]}..{result['seeds'][-1]}", file=out)
    for level, acc in result["accuracy"].items():
        print(f"  {level:<8} accuracy {acc:.3f}  ({result['decisions'][level]} decisions)", file=out)
    print(f"  worst decision latency {result['max_latency_s']:.2f} s", file=out)
    for level, table in result["per_class"].items():
        print(f"\n{level}: class              precision  recall  support", file=out)
        for name, row in table.items():
            print(f"  {name:<22} {row['precision']:>8.3f} {row['recall']:>7.3f} {row['support']:>8}",
                  file=out)
    names = result["activities"]
    short = [n[:8] for n in names]
    print("\nP(O|A): rows observed O, columns true A (each column sums to 1)", file=out)
    print(" " * 18 + " ".join(f"{s:>8}" for s in short), file=out)
    for name, row in zip(names, result["confusion"]):
        print(f"  {name:<16}" + " ".join(f"{v:>8.3f}" for v in row), file=out)


def run(args):
    if args.subjects < 1:
        raise InputError("--subjects: need at least one subject")
    if args.dataset != "synthetic":
        from actimap.tools import datasets
        result = datasets.evaluate(args.dataset, models_dir=args.models)
        if args.json:
            print(json.dumps(result))
        else:
            print(f"{args.dataset}: {result['check']}: accuracy {result['accuracy']['body' if 'body' in result['accuracy'] else 'gesture']:.3f}"
                  f" (threshold {result['threshold']})")
        return 0
    result = evaluate_synthetic(args.seed, args.subjects, args.models, args.plot)
    if args.json:
        print(json.dumps(result))
    else:
        print_report(result)
        if args.plot:
            print(f"\ntimeline written to {args.plot}")
    return 0
