"""``actimap train``: train every recognition model from synthetic subjects.

Subjects come from the emulator's motion synthesis (``tools.recognition_data``), one per
seed.  The stages are trained in the order the recogniser runs them, each on the outputs
of the stages before it, so what a later stage learns from is what it will see:

1. per-sensor coarse networks (waist, thigh) and one fusion network per set of body nodes
   (waist + thigh, waist alone, thigh alone: the degraded modes) — scikit-learn
   ``MLPClassifier`` (Adam, early stopping), exported to numpy weights;
2. the body HMM's transition probabilities — counted from the label sequences;
3. the gesture stage: spotter network, k-means codebook (scikit-learn ``KMeans``) and one
   discrete HMM per gesture by Baum–Welch (hmmlearn ``CategoricalHMM``);
4. one daily network per recognition mode (``DAILY_MODES``: each body-node set with and
   without the hand), on the outputs the body decoder and gesture tracker give *in that
   mode*, each with its own output calibration.

The full mode's networks are trained exactly as before the degraded modes (same seeds and
inputs), so the same arguments still give the same full-mode models.

Writes ``body.npz``, ``gesture.npz`` and ``daily.npz`` (format ``modelfile.FORMAT_VERSION``)
to ``--out`` (default: the package's shipped models folder).

``--bodies real`` trains on the spread of real wearers (``MotionConfig.real_bodies``)
instead of the paper's tidy bodies, and ``--features invariant`` trains the body networks
on features that do not see a constant offset, a few-percent gain error or a turn about
the sensor's vertical (``features.invariant_body_features``; the body file records which).
The defaults (tidy, raw) give the shipped models.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import warnings
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from actimap.host.recognition.body import BODY_SUBSETS
from actimap.host.recognition.vocabulary import BODY_LOCATIONS, mode_locations, mode_name

if TYPE_CHECKING:  # the models and their pieces are imported where a stage trains them
    from actimap.host.recognition.body import BodyModel
    from actimap.host.recognition.daily import DailyModel
    from actimap.host.recognition.gesture import GestureModel
    from actimap.host.recognition.hmm import DiscreteHmmBank
    from actimap.host.recognition.mlp import Mlp
    from actimap.host.recognition.vq import Codebook
    from actimap.tools.recognition_data import Recording

HELP = "train the activity recognition models from synthetic subjects"

#: Seeds of the training subjects; evaluation uses seeds from EVAL_SEED_BASE up.
TRAIN_SEED_BASE = 1000
EVAL_SEED_BASE = 90000
#: The recogniser's shipped window and hop (20 and 5 samples at 20 Hz).
WINDOW_S = 1.0
HOP_S = 0.25
#: The recognition modes a daily network is trained for: each body-node set, with and
#: without the hand (the full mode first).
DAILY_MODES = tuple(mode_name(subset + hand) for subset in BODY_SUBSETS for hand in (("hand",), ()))

#: One recording's window table (``recognition_data.window_table``): column -> (W, ...).
Table = dict[str, Any]
#: A body-node subset (a ``BODY_SUBSETS`` entry).
Subset = tuple[str, ...]
#: The gesture stage over one recording: (spot probabilities (W,), posteriors (W, G)).
Trace = tuple[np.ndarray, np.ndarray]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--subjects", type=int, default=24, help="training subjects (default 24)")
    parser.add_argument(
        "--seed",
        type=int,
        default=TRAIN_SEED_BASE,
        help=f"first subject seed (default {TRAIN_SEED_BASE})",
    )
    parser.add_argument(
        "--steps", type=int, default=12, help="script steps (activities) per subject (default 12)"
    )
    parser.add_argument(
        "--augment",
        type=int,
        default=2,
        help="re-mounted (rotated) copies of each subject (default 2)",
    )
    parser.add_argument(
        "--bodies",
        choices=("tidy", "real"),
        default="tidy",
        help="training subjects' bodies: the paper's tidy ones (default) or "
        "the spread of real wearers",
    )
    parser.add_argument(
        "--features",
        choices=("raw", "invariant"),
        default="raw",
        help="body network features (default raw; invariant: calibration-free)",
    )
    parser.add_argument("--out", default=None, help="model folder (default: the shipped models)")


# --------------------------------------------------------------------- exporters


def mlp_from_sklearn(clf: Any, scaler_mean: np.ndarray, scaler_scale: np.ndarray) -> Mlp:
    """Our numpy ``Mlp`` from a fitted ``MLPClassifier`` (or ``LogisticRegression``)."""
    from actimap.host.recognition.mlp import Mlp

    if hasattr(clf, "coefs_"):
        weights = [np.array(w) for w in clf.coefs_]
        biases = [np.array(b) for b in clf.intercepts_]
    else:
        weights, biases = [clf.coef_.T.copy()], [clf.intercept_.copy()]
    if weights[-1].shape[1] == 1:  # binary: one logistic unit == softmax over [0, z]
        weights[-1] = np.concatenate([np.zeros_like(weights[-1]), weights[-1]], axis=1)
        biases[-1] = np.concatenate([np.zeros(1), biases[-1]])
    return Mlp(scaler_mean, scaler_scale, weights, biases, [str(c) for c in clf.classes_])


def fit_mlp(
    x: Any,
    y: Sequence[str] | np.ndarray,
    classes: Sequence[str],
    hidden: tuple[int, ...],
    seed: int,
    balance: bool = False,
    alpha: float = 1e-4,
) -> Mlp:
    """Fit a small network on rows x (N, F) with labels y (names); returns our ``Mlp``."""
    from sklearn.neural_network import MLPClassifier

    from actimap.host.recognition.mlp import Mlp

    x = np.asarray(x, float)
    mean, scale = x.mean(axis=0), x.std(axis=0) + 1e-6
    idx = np.array([classes.index(v) for v in y])
    weight = None
    if balance:
        counts = np.bincount(idx, minlength=len(classes)).astype(float)
        weight = (counts.sum() / np.maximum(counts, 1) / len(classes))[idx]
        weight = np.sqrt(weight)  # half-way to balanced: rare classes count, priors survive
    clf = MLPClassifier(
        hidden_layer_sizes=hidden,
        max_iter=200,
        early_stopping=True,
        random_state=seed,
        alpha=alpha,
        n_iter_no_change=8,
    )
    clf.fit((x - mean) / scale, idx, sample_weight=weight)
    net = mlp_from_sklearn(clf, mean, scale)
    # Put the outputs in vocabulary order even if a class never occurred.
    present = list(clf.classes_)
    w = np.full((net.weights[-1].shape[0], len(classes)), 0.0)
    b = np.full(len(classes), -30.0)
    for col, c in enumerate(present):
        w[:, c] = net.weights[-1][:, col]
        b[c] = net.biases[-1][col]
    return Mlp(mean, scale, net.weights[:-1] + [w], net.biases[:-1] + [b], classes)


# --------------------------------------------------------------------- stages


def train_body(
    tables: Sequence[Table], seed: int, max_delay: int = 2, features: str = "raw"
) -> BodyModel:
    from actimap.host.recognition.body import BodyModel, fusion_inputs
    from actimap.host.recognition.features import BODY_FEATURE_SETS
    from actimap.host.recognition.vocabulary import BODY_TO_COARSE, COARSE_CLASSES
    from actimap.vocabulary import BODY_ACTIVITIES

    transform = BODY_FEATURE_SETS[features][0]
    feats = {loc: transform(np.concatenate([t[loc] for t in tables])) for loc in BODY_LOCATIONS}
    body = np.concatenate([t["body"] for t in tables])
    coarse_labels = [BODY_TO_COARSE[b] for b in body]
    nets = {
        loc: fit_mlp(feats[loc], coarse_labels, COARSE_CLASSES, (16,), seed + i, balance=True)
        for i, loc in enumerate(BODY_LOCATIONS)
    }
    coarse = {loc: nets[loc].predict_proba(feats[loc]) for loc in BODY_LOCATIONS}
    fusions, effective = {}, {}
    for i, subset in enumerate(BODY_SUBSETS):
        x = fusion_inputs(coarse, feats, subset, features)
        fusions[subset] = fit_mlp(
            x, list(body), list(BODY_ACTIVITIES), (24,), seed + 2 + i, balance=True
        )
        # Fitted under (partly) balanced weights: the network's effective prior.
        effective[subset] = fusions[subset].predict_proba(x).mean(axis=0)
    idx = np.array([BODY_ACTIVITIES.index(b) for b in body])
    prior = np.bincount(idx, minlength=6) / len(idx)
    counts = np.full((6, 6), 0.5)
    for t in tables:
        s = np.array([BODY_ACTIVITIES.index(b) for b in t["body"]])
        np.add.at(counts, (s[:-1], s[1:]), 1.0)
    trans = counts / counts.sum(axis=1, keepdims=True)
    meta: dict[str, Any] = {"windows": int(len(body))}
    if features != "raw":  # raw: the files as they always were
        meta["features"] = features
    return BodyModel(
        nets["waist"], nets["thigh"], fusions, prior, trans, effective, max_delay, meta
    )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the True runs of a boolean array."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def train_gesture(
    recordings: Sequence[Recording],
    tables: Sequence[Table],
    filtered: Sequence[np.ndarray],
    seed: int,
    n_symbols: int = 32,
    n_states: int = 5,
) -> GestureModel:
    from actimap.host.recognition.features import hand_frame_vectors
    from actimap.host.recognition.gesture import GestureModel
    from actimap.host.recognition.vocabulary import ACTIVITY_GESTURE, GESTURES, STATIONARY

    # Per-gesture sample runs: chunks of 10 s of the hand-bound activities' holds.
    chunks: dict[str, list[np.ndarray]] = {g: [] for g in GESTURES}
    for rec in recordings:
        vectors = hand_frame_vectors(rec.accel["hand"], rec.gyro["hand"])
        for activity, gesture in ACTIVITY_GESTURE.items():
            for a, b in _runs(rec.daily == activity):
                for s in range(a, b - 40, 200):
                    chunks[gesture].append(vectors[s : min(s + 200, b)])
    missing = [g for g in GESTURES if not chunks[g]]
    if missing:  # hmmlearn was given nothing to fit: ValueError, an internal error
        from actimap.host.errors import InputError

        raise InputError(
            f"the subjects' days hold no {', '.join(missing)} gesture to train "
            "from (too few activities); give more --steps or --subjects"
        )
    # Spotting: a window is a gesture when its centre lies in a hand-bound activity.
    hand = np.concatenate([t["hand"] for t in tables])
    post = np.concatenate(filtered)
    daily = np.concatenate([t["daily"] for t in tables])
    body = np.concatenate([t["body"] for t in tables])
    is_gesture = np.array([d in ACTIVITY_GESTURE and b in STATIONARY for d, b in zip(daily, body)])
    spotter = fit_mlp(
        np.concatenate([hand, post], axis=1),
        np.where(is_gesture, "gesture", "none"),
        ["none", "gesture"],
        (16,),
        seed,
    )
    codebook, hmms = fit_codebook_and_hmms([chunks[g] for g in GESTURES], n_symbols, n_states, seed)
    return GestureModel(
        spotter, codebook, hmms, GESTURES, meta={"n_states": n_states, "n_symbols": n_symbols}
    )


def fit_codebook(
    vectors: np.ndarray,
    n_symbols: int,
    rng: np.random.Generator,
    seed: int,
    max_vectors: int,
    n_init: int,
) -> Codebook:
    """A k-means ``Codebook`` of ``n_symbols`` over a sample of at most ``max_vectors`` of
    ``vectors`` (n, d), drawn with ``rng``, standardised by that sample's mean and spread."""
    from sklearn.cluster import KMeans

    from actimap.host.recognition.vq import Codebook

    sample = vectors[rng.choice(len(vectors), min(len(vectors), max_vectors), replace=False)]
    mean, scale = sample.mean(axis=0), sample.std(axis=0) + 1e-6
    km = KMeans(n_symbols, n_init=n_init, random_state=seed).fit((sample - mean) / scale)
    return Codebook(km.cluster_centers_, mean, scale)


def fit_codebook_and_hmms(
    sequences_by_class: Sequence[Sequence[np.ndarray]],
    n_symbols: int,
    n_states: int,
    seed: int,
    max_sequences: int = 80,
    max_vectors: int = 40000,
) -> tuple[Codebook, DiscreteHmmBank]:
    """k-means codebook over all vectors, then one Baum–Welch HMM per class.

    ``sequences_by_class[c]`` is a list of vector sequences (n_i, d) of class c.  Returns
    (``Codebook``, ``DiscreteHmmBank``).  Emission probabilities get a small floor so a
    symbol a class never produced in training lowers its score instead of vetoing it.
    """
    from hmmlearn.hmm import CategoricalHMM

    from actimap.host.recognition.hmm import DiscreteHmmBank

    logging.getLogger("hmmlearn").setLevel(logging.ERROR)
    rng = np.random.default_rng(seed)
    every = np.concatenate([q for seqs in sequences_by_class for q in seqs])
    codebook = fit_codebook(every, n_symbols, rng, seed, max_vectors, n_init=2)
    start_rows: list[np.ndarray] = []
    trans_rows: list[np.ndarray] = []
    emit_rows: list[np.ndarray] = []
    for seqs in sequences_by_class:
        if len(seqs) > max_sequences:
            seqs = [seqs[i] for i in rng.choice(len(seqs), max_sequences, replace=False)]
        symbols = [codebook.encode(q) for q in seqs]
        hmm = CategoricalHMM(
            n_components=n_states, n_iter=30, random_state=seed, n_features=n_symbols
        )
        hmm.fit(np.concatenate(symbols)[:, None], [len(q) for q in symbols])
        start_rows.append(hmm.startprob_ + 1e-6)
        trans_rows.append(hmm.transmat_ + 1e-6)
        emit_rows.append(hmm.emissionprob_ + 1e-3)
    starts, transs, emits = np.array(start_rows), np.array(trans_rows), np.array(emit_rows)
    return codebook, DiscreteHmmBank(
        starts / starts.sum(axis=1, keepdims=True),
        transs / transs.sum(axis=2, keepdims=True),
        emits / emits.sum(axis=2, keepdims=True),
    )


def run_body_decoder(
    body_model: BodyModel, table: Table, subset: Collection[str] = BODY_LOCATIONS
) -> np.ndarray:
    """Filtered posteriors (W, 6) of the body decoder over one recording's windows, decided
    from the body nodes ``subset`` only."""
    lik = body_model.likelihood(*(table[loc] if loc in subset else None for loc in BODY_LOCATIONS))
    viterbi = body_model.decoder()
    out = np.empty_like(lik)
    for i, row in enumerate(lik):
        viterbi.step(row)
        out[i] = viterbi.filtered
    return out


def gesture_trace(
    gesture_model: GestureModel, table: Table, filtered: np.ndarray, window_s: float, hop_s: float
) -> Trace:
    """(spot probabilities (W,), tracker posteriors (W, G)) over one recording's windows."""
    spot = gesture_model.spot_probability(table["hand"], filtered)
    tracker = gesture_model.tracker(window_s, hop_s)
    post = np.empty((len(spot), len(gesture_model.classes)))
    for i, (end, p, vectors) in enumerate(zip(table["end"], spot, table["hand_vectors"])):
        tracker.step(end, p, gesture_model.classify_window(vectors))
        post[i] = tracker.posterior
    return spot, post


def daily_windows(
    table: Table, filtered: np.ndarray, trace: Trace, mode: str
) -> tuple[np.ndarray, np.ndarray]:
    """Per-window daily inputs (W, F) of one recording in recognition ``mode`` and their
    postures, exactly as the online tracker builds them (``filtered`` and ``trace``: the body
    decoder's and gesture tracker's outputs in that mode)."""
    from actimap.host.recognition.daily import bout_postures, contexts, daily_inputs, tilts
    from actimap.host.recognition.vocabulary import GESTURES

    locations = mode_locations(mode)
    feats = {loc: table[loc] for loc in BODY_LOCATIONS if loc in locations}
    postures = bout_postures(filtered)
    hand = None
    if "hand" in locations:
        spot, gpost = trace
        ctx = contexts(postures, spot, gpost, table["hand"], len(GESTURES))
        hand = (table["hand"], gpost, spot, ctx)
    return daily_inputs(filtered, feats, tilts(filtered, feats), hand), postures


def body_subset(mode: str) -> Subset:
    """The body-node set (a ``BODY_SUBSETS`` entry) of a recognition mode."""
    return tuple(loc for loc in BODY_LOCATIONS if loc in mode_locations(mode))


def train_daily(
    tables: Sequence[Table],
    filtered: Mapping[Subset, Sequence[np.ndarray]],
    traces: Mapping[Subset, Sequence[Trace]],
    seed: int,
    calibration: Collection[int] = (),
    modes: Sequence[str] = DAILY_MODES,
) -> DailyModel:
    """One daily head per mode on every table but those indexed in ``calibration``, whose
    filtered emissions then fit each head's output calibration (temperature, floor).
    ``filtered``/``traces``: body-node subset -> per-table body posteriors / gesture traces
    in that subset's mode."""
    from actimap.host.recognition.daily import DailyHead, DailyModel
    from actimap.host.recognition.vocabulary import STATIONARY
    from actimap.vocabulary import DAILY_ACTIVITIES

    heads, windows = {}, {}
    for k, mode in enumerate(modes):
        subset = body_subset(mode)
        xs, ys = [], []
        for i, (table, post, trace) in enumerate(zip(tables, filtered[subset], traces[subset])):
            if i in calibration:
                continue
            x, postures = daily_windows(table, post, trace, mode)
            keep = np.array(
                [d != "" and b in STATIONARY for d, b in zip(table["daily"], table["body"])]
            )
            keep &= postures >= 0
            xs.append(x[keep])
            ys.extend(table["daily"][keep])
        net = fit_mlp(np.concatenate(xs), ys, list(DAILY_ACTIVITIES), (32,), seed + k, alpha=1e-2)
        idx = np.array([DAILY_ACTIVITIES.index(y) for y in ys])
        heads[mode] = DailyHead(
            net, np.bincount(idx, minlength=len(DAILY_ACTIVITIES)) / len(idx), floor=DEFAULT_FLOOR
        )
        windows[mode] = int(len(ys))
    model = DailyModel(heads, meta={"windows": windows})
    if calibration:
        for mode in modes:
            subset = body_subset(mode)
            beliefs, truth = [], []
            for i in calibration:
                b, t = filter_beliefs(
                    model, tables[i], filtered[subset][i], traces[subset][i], mode
                )
                beliefs.append(b)
                truth.append(t)
            fit_calibration(model, mode, np.concatenate(beliefs), np.concatenate(truth))
    return model


#: The emitted posterior's floor when no calibration subjects are held out.
DEFAULT_FLOOR = 0.01


def filter_beliefs(
    model: DailyModel, table: Table, filtered: np.ndarray, trace: Trace, mode: str
) -> tuple[np.ndarray, np.ndarray]:
    """Raw filter beliefs (E, A) at the emissions of one recording in ``mode`` and the true
    activity index (E,) at each (emissions outside an activity are left out)."""
    from actimap.vocabulary import DAILY_ACTIVITIES

    x, postures = daily_windows(table, filtered, trace, mode)
    lik = model.likelihood(x, mode)
    tracker = model.tracker(WINDOW_S)
    beliefs, truth = [], []
    for i, (end, posture) in enumerate(zip(table["end"], postures)):
        # The tracker's own filter, fed the likelihood computed above for this window.
        if tracker.step_likelihood(end, int(posture), lik[i], mode) and table["daily"][i] != "":
            assert tracker.belief is not None, "a step that emits has a belief"
            beliefs.append(tracker.belief.copy())
            truth.append(DAILY_ACTIVITIES.index(table["daily"][i]))
    return np.array(beliefs).reshape(-1, len(DAILY_ACTIVITIES)), np.array(truth, int)


def fit_calibration(model: DailyModel, mode: str, beliefs: np.ndarray, truth: np.ndarray) -> None:
    """The mode head's temperature and floor minimising its emissions' negative
    log-likelihood."""
    best: tuple[float, float, float] | None = None  # (nll, temperature, floor)
    for temperature in (1.0, 2.0, 4.0, 8.0, 16.0, 32.0):
        for floor in (0.002, 0.005, 0.01, 0.02, 0.05, 0.1):
            p = model.calibrate(beliefs, mode, temperature, floor)[np.arange(len(truth)), truth]
            nll = -np.log(p).mean()
            if best is None or nll < best[0]:
                best = (nll, temperature, floor)
    head = model.heads[mode]
    assert best is not None  # the grid above is not empty
    _, head.temperature, head.floor = best
    model.meta.setdefault("calibration", {})[mode] = {
        "emissions": int(len(truth)),
        "nll": float(best[0]),
    }


def train_all(
    seeds: Sequence[int],
    out_dir: str | None,
    steps: int = 12,
    augment: int = 2,
    log: Callable[[str], None] = print,
    bodies: str = "tidy",
    features: str = "raw",
) -> tuple[BodyModel, GestureModel, DailyModel]:
    """Every model from the subjects ``seeds`` with ``bodies`` (``recognition_data.BODIES``);
    ``augment`` re-mounted copies of each; body networks on the feature set ``features``."""
    from actimap.host.recognition import modelfile
    from actimap.tools.recognition_data import record_subject, rotate_recording, window_table

    warnings.filterwarnings("ignore", category=UserWarning)
    t0 = time.perf_counter()
    seed = int(seeds[0])
    rng = np.random.default_rng([seed, len(seeds), 0xA11])
    originals = [record_subject(s, steps=steps, bodies=bodies) for s in seeds]
    recordings, owner = [], []
    for i, rec in enumerate(originals):
        for copy in range(augment + 1):
            recordings.append(rec if copy == 0 else rotate_recording(rec, rng))
            owner.append(i)
    tables = [window_table(r) for r in recordings]
    log(
        f"synthesised {len(seeds)} subjects x {augment + 1} mountings, "
        f"{sum(len(t['end']) for t in tables)} windows ({time.perf_counter() - t0:.0f} s)"
    )
    body = train_body(tables, seed, features=features)
    filtered: dict[Subset, list[np.ndarray]] = {
        s: [run_body_decoder(body, t, s) for t in tables] for s in BODY_SUBSETS
    }
    log(f"body model trained ({time.perf_counter() - t0:.0f} s)")
    gesture = train_gesture(recordings, tables, filtered[BODY_LOCATIONS], seed)
    traces: dict[Subset, list[Trace]] = {
        s: [gesture_trace(gesture, t, f, WINDOW_S, HOP_S) for t, f in zip(tables, posts)]
        for s, posts in filtered.items()
    }
    log(f"gesture model trained ({time.perf_counter() - t0:.0f} s)")
    # Every sixth subject (all its mountings) calibrates the daily output instead.
    held = {i for i, o in enumerate(owner) if len(seeds) >= 6 and o % 6 == 5}
    daily = train_daily(tables, filtered, traces, seed, calibration=held)
    calibration = ", ".join(
        f"{mode} {head.temperature:g}/{head.floor:g}" for mode, head in daily.heads.items()
    )
    log(f"daily model trained ({time.perf_counter() - t0:.0f} s): temperature/floor {calibration}")
    provenance = {
        "model_version": 2,
        "train_seeds": [int(seeds[0]), int(seeds[-1])],
        "subjects": len(seeds),
        "steps": int(steps),
        "augment": int(augment),
    }
    if bodies != "tidy":
        provenance["bodies"] = bodies
    for model in (body, gesture, daily):
        model.meta.update(provenance)
        model.save(modelfile.model_path(model.kind, out_dir))
    return body, gesture, daily


def run(args: argparse.Namespace) -> int:
    from actimap.host.errors import InputError

    if args.subjects < 2:
        raise InputError("--subjects: need at least 2 training subjects")
    seeds = list(range(args.seed, args.seed + args.subjects))
    if args.seed + args.subjects > EVAL_SEED_BASE:
        print(
            f"warning: training seeds reach the evaluation seeds ({EVAL_SEED_BASE}+)",
            file=sys.stderr,
        )
    if args.steps < 1:
        raise InputError("--steps: need at least one activity per subject")
    if args.augment < 0:
        raise InputError("--augment: cannot be negative")
    started = time.perf_counter()
    train_all(
        seeds,
        args.out,
        steps=args.steps,
        augment=args.augment,
        bodies=args.bodies,
        features=args.features,
    )
    print(f"trained in {time.perf_counter() - started:.0f} s")
    from actimap.host.recognition import modelfile

    print(f"models written to {args.out or modelfile.MODEL_DIR}")
    return 0
