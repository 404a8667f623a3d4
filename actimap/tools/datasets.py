"""Real recordings the recogniser is checked against, read from installed PyPI packages.

No network: each data set ships inside a package of the ``dev`` extra.

- **BasicMotions** (aeon): a smartwatch's accelerometer and gyroscope at 10 Hz, four
  classes (standing, walking, running, badminton).  The body pipeline's feature and network
  stage is retrained on its train split (1 s windows, ``body_features``, a small MLP) and a
  test series' label is the product of its windows' posteriors.
- **watch** (seglearn): a wrist IMU at 50 Hz, seven shoulder exercises, ten subjects.  The
  gesture-HMM path — vector quantisation of short frames, one discrete HMM per exercise by
  Baum–Welch, 1 s sliding windows and a majority vote over the series — under
  leave-subjects-out cross-validation, everything fitted on the training subjects.
- **Daphnet S06R02E0** (aeon < 1.7): thigh ("leg") and trunk accelerometers at 64 Hz
  resampled to 20 Hz and fed sample by sample to the online recogniser with the *shipped*
  synthetic-trained body model — the check that the synthesis transfers to a real gait.
  The recording starts with about 23 s of quiet standing before the walk; its ankle
  sensor, which the recogniser never sees, marks where the walking starts.  With
  ``sensors`` one of the two alone, only that node's samples reach the recogniser (its
  degraded mode); the quiet start is scored as standing for the per-class recall.

Every check returns, besides its ``accuracy``, the ``recall`` of each class and the
``balanced_accuracy`` (their mean), and the ``sensors``/``mode`` it ran with: BasicMotions
and the watch set have one wrist-worn sensor, which stands for the hand node.
"""

from __future__ import annotations

import warnings
from collections.abc import Collection, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from actimap.host.errors import InputError
from actimap.host.recognition.features import (
    G_MPS2,
    body_features,
    hand_frame_vectors,
    short_frame_statistics,
    sliding_windows,
)

if TYPE_CHECKING:  # imported where a check uses one
    from actimap.host.recognition.body import BodyModel
    from actimap.host.recognition.daily import DailyModel
    from actimap.host.recognition.gesture import GestureModel

#: The checks' thresholds (issue 6).
THRESHOLDS = {"basicmotions": 0.95, "watch": 0.87, "daphnet": 0.90}
#: The nodes each set has sensors for (the wrist sensors stand for the hand node).
SENSORS = {"basicmotions": ("hand",), "watch": ("hand",), "daphnet": ("waist", "thigh")}


def recall_scores(
    truth: Sequence[str] | np.ndarray, predicted: Sequence[str] | np.ndarray
) -> dict[str, Any]:
    """{"recall": {class: recall}, "balanced_accuracy": their mean} over the classes
    present in ``truth``."""
    truth_a, predicted_a = np.asarray(truth), np.asarray(predicted)
    recall = {str(c): float(np.mean(predicted_a[truth_a == c] == c)) for c in np.unique(truth_a)}
    return {"recall": recall, "balanced_accuracy": float(np.mean(list(recall.values())))}


def _quiet() -> None:
    warnings.filterwarnings("ignore", category=FutureWarning)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    warnings.filterwarnings("ignore", category=UserWarning)


# --------------------------------------------------------------------- BasicMotions


def load_basic_motions(split: str) -> tuple[np.ndarray, np.ndarray]:
    """(X (n, 6, 100): accel xyz, gyro xyz at 10 Hz; labels (n,)) of aeon's copy."""
    _quiet()
    from aeon.datasets import load_basic_motions as load

    x, y = load(split=split)
    return np.asarray(x, float), np.asarray(y).astype(str)


def basic_motions_windows(
    x: np.ndarray, window: int = 10, hop: int = 5
) -> tuple[np.ndarray, np.ndarray]:
    """Body features of 1 s windows of every series: (features (N, 11), series index (N,))."""
    rows: list[np.ndarray] = []
    owner: list[int] = []
    for i, series in enumerate(x):
        feats = body_features(sliding_windows(series[:3].T, window, hop))
        rows.append(feats)
        owner.extend([i] * len(feats))
    return np.concatenate(rows), np.array(owner)


def check_basic_motions(seed: int = 0) -> dict[str, Any]:
    """BasicMotions' test-split accuracy after retraining the body stage on its train split."""
    from actimap.tools.train import fit_mlp

    x_train, y_train = load_basic_motions("train")
    x_test, y_test = load_basic_motions("test")
    classes = sorted(set(y_train))
    f_train, owner_train = basic_motions_windows(x_train)
    net = fit_mlp(f_train, list(y_train[owner_train]), classes, (16,), seed)
    f_test, owner_test = basic_motions_windows(x_test)
    log_post = np.log(net.predict_proba(f_test) + 1e-9)
    predicted = np.array(
        [classes[int(np.argmax(log_post[owner_test == i].sum(axis=0)))] for i in range(len(x_test))]
    )
    return {
        "dataset": "basicmotions",
        "check": "test-split accuracy after retraining",
        "accuracy": {"body": float(np.mean(predicted == y_test))},
        "series": int(len(y_test)),
        "threshold": THRESHOLDS["basicmotions"],
        **recall_scores(y_test, predicted),
    }


# --------------------------------------------------------------------- watch

#: The watch set's left-wrist recordings are mirror images of right-wrist ones (x flips;
#: angular rates, being axial vectors, flip on y and z).  Mirroring them gives one hand.
WATCH_MIRROR = np.array([-1.0, 1.0, 1.0, 1.0, -1.0, -1.0])


def resample(values: np.ndarray, rate_in_hz: float, rate_out_hz: float) -> np.ndarray:
    """Linear resampling of a regular series (n, k)."""
    t_in = np.arange(len(values)) / rate_in_hz
    t_out = np.arange(0.0, t_in[-1], 1.0 / rate_out_hz)
    return np.stack([np.interp(t_out, t_in, values[:, i]) for i in range(values.shape[1])], 1)


def load_watch(
    rate_hz: float = 20.0,
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, list[str]]:
    """(series of hand vectors (n_i, 6) at ``rate_hz``, labels (140,), subjects (140,), names)."""
    _quiet()
    from seglearn.datasets import load_watch as load

    data = load()
    series: list[np.ndarray] = []
    for x, side in zip(data["X"], data["side"]):
        x = np.asarray(x, float) * (WATCH_MIRROR if side == 1 else 1.0)
        x = resample(x, 50.0, rate_hz)
        # accel is in g already; hand vectors are (g, rad/s).
        series.append(hand_frame_vectors(x[:, :3] * G_MPS2, x[:, 3:]))
    return series, np.asarray(data["y"]), np.asarray(data["subject"]), list(data["y_labels"])


def fit_watch_models(
    by_class: Sequence[Sequence[np.ndarray]],
    names: Sequence[str],
    n_symbols: int,
    n_states: int,
    frame_samples: int,
    seed: int,
    max_vectors: int = 10000,
) -> GestureModel:
    """A gesture model (its spotter None: it classifies segments only) fitted on the training folds' series ``by_class[c]``.

    The standardisation and the k-means codebook see a sample of the training frames only,
    then one HMM per exercise by Baum–Welch (:meth:`DiscreteHmmBank.fit`, numpy: hmmlearn's
    per-sequence loop would make five folds take over a minute).
    """
    from actimap.host.recognition.gesture import GestureModel
    from actimap.host.recognition.hmm import DiscreteHmmBank
    from actimap.tools.train import fit_codebook

    frames = [[short_frame_statistics(q, frame_samples) for q in seqs] for seqs in by_class]
    every = np.concatenate([f for seqs in frames for f in seqs])
    codebook = fit_codebook(
        every, n_symbols, np.random.default_rng(seed), seed, max_vectors, n_init=1
    )
    hmms = DiscreteHmmBank.fit(
        [[codebook.encode(f) for f in seqs] for seqs in frames], n_states, n_symbols, seed
    )
    return GestureModel(None, codebook, hmms, names, frame_samples=frame_samples)


def check_watch(
    folds: int = 5,
    seed: int = 0,
    n_symbols: int = 192,
    n_states: int = 3,
    frame_samples: int = 8,
    window: int = 20,
    hop: int = 5,
) -> dict[str, Any]:
    """Leave-subjects-out accuracy of the gesture-HMM path (folds of held-out subjects).

    Windows are 1 s (20 samples at 20 Hz), votes every 0.25 s.  The codebook quantises
    0.4 s frames (mean and variance of each axis, :func:`short_frame_statistics`) into 192
    symbols: over seeds 0-9 frames gave 0.89-0.92, single samples 0.85-0.90; the earlier
    setting (48 symbols of single samples) gave 0.864.  Most remaining errors take flexion
    for abduction and internal for external rotation.
    """
    series, labels, subjects, names = load_watch()
    people = np.unique(subjects)
    correct = 0
    confusion = np.zeros((len(names), len(names)), int)
    truth: list[str] = []
    predicted: list[str] = []
    for k in range(folds):
        held_out = people[k::folds]
        train = ~np.isin(subjects, held_out)
        by_class = [
            [series[i] for i in np.flatnonzero(train & (labels == c))] for c in range(len(names))
        ]
        model = fit_watch_models(by_class, names, n_symbols, n_states, frame_samples, seed)
        for i in np.flatnonzero(~train):
            label, _ = model.classify_segment(series[i], window, hop)
            confusion[label, labels[i]] += 1
            correct += label == labels[i]
            truth.append(names[labels[i]])
            predicted.append(names[label])
    return {
        "dataset": "watch",
        "check": f"leave-subjects-out ({folds} folds) accuracy",
        "accuracy": {"gesture": correct / len(series)},
        "classes": names,
        "confusion": confusion.tolist(),
        "threshold": THRESHOLDS["watch"],
        **recall_scores(truth, predicted),
    }


# --------------------------------------------------------------------- Daphnet

DAPHNET_RATE_HZ = 64.0
#: Columns of aeon's Daphnet frame: ankle, leg (thigh), trunk — each (fwd, vert, lateral), mg.
DAPHNET_LEG = (3, 4, 5)
DAPHNET_TRUNK = (6, 7, 8)
DAPHNET_ANKLE = (0, 1, 2)


def load_daphnet(rate_hz: float = 20.0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """{location: REP-103 accel (n, 3) m/s²} at ``rate_hz`` plus the ankle's, and times (n,).

    Daphnet axes are (horizontal forward, vertical, horizontal lateral) in milli-g with the
    vertical reading +1 g upright: x forward, z up as REP-103; lateral becomes y.
    """
    _quiet()
    from aeon.datasets import load_daphnet_s06r02e0

    x, _ = load_daphnet_s06r02e0()
    x = resample(np.asarray(x, float) * G_MPS2 / 1000.0, DAPHNET_RATE_HZ, rate_hz)

    def axes(cols: tuple[int, int, int]) -> np.ndarray:
        fwd, vert, lat = cols
        return np.column_stack([x[:, fwd], x[:, lat], x[:, vert]])

    t = np.arange(len(x)) / rate_hz
    return {
        "waist": axes(DAPHNET_TRUNK),
        "thigh": axes(DAPHNET_LEG),
        "ankle": axes(DAPHNET_ANKLE),
    }, t


def walking_onset(
    ankle: np.ndarray, rate_hz: float = 20.0, log_var_threshold: float = -1.0
) -> float:
    """Time (s) from which the ankle shows steps: the first 1 s window whose acceleration
    magnitude log10-variance exceeds ``log_var_threshold`` and stays above it for most of
    the following 5 s."""
    feats = body_features(sliding_windows(ankle, int(rate_hz), int(rate_hz) // 4))[:, 7]
    active = feats > log_var_threshold
    span = int(5 * 4)
    for i in range(len(active) - span):
        if active[i] and active[i : i + span].mean() > 0.7:
            return i * 0.25
    return float("inf")


def check_daphnet(
    models_dir: str | None = None, sensors: Collection[str] = SENSORS["daphnet"]
) -> dict[str, Any]:
    """The shipped (or ``models_dir``'s) body model on Daphnet's real gait, online."""
    from actimap.host.messages import BodyActivity, ImuSample
    from actimap.host.recognition import ActivityRecognizer

    accel, t = load_daphnet()
    models: tuple[BodyModel | None, GestureModel | None, DailyModel | None] = (None, None, None)
    if models_dir:
        from actimap.host.recognition.recognizer import load_models

        models = load_models(models_dir)
    recognizer = ActivityRecognizer(*models)
    zero = (0.0, 0.0, 0.0)
    records = []
    for k, tk in enumerate(t):
        for node, loc in ((1, "waist"), (2, "thigh")):
            if loc not in sensors:
                continue
            records += recognizer.push(
                ImuSample(
                    t=float(tk),
                    node_id=node,
                    location=loc,
                    accel_mps2=tuple(accel[loc][k]),
                    gyro_rps=zero,
                    mag_t=zero,
                    attitude_rad=zero,
                    seq=k,
                )
            )
    records += recognizer.flush()
    body = [r for r in records if isinstance(r, BodyActivity)]
    onset = walking_onset(accel["ankle"])
    walk = [r.label == "walking" for r in body if r.t - recognizer.config.window_s >= onset]
    # The quiet start (windows ending before the onset) is standing; the walk is walking.
    scored = [
        ("standing" if r.t <= onset else "walking", r.label)
        for r in body
        if r.t <= onset or r.t - recognizer.config.window_s >= onset
    ]
    return {
        "dataset": "daphnet",
        "check": "shipped model: windows labelled walking during the walk",
        "accuracy": {"body": float(np.mean(walk))},
        "all_windows_walking": float(np.mean([r.label == "walking" for r in body])),
        "walk_onset_s": onset,
        "windows": len(walk),
        "threshold": THRESHOLDS["daphnet"],
        **recall_scores(*zip(*scored)),
    }


def evaluate(
    name: str, models_dir: str | None = None, sensors: Collection[str] | None = None
) -> dict[str, Any]:
    """The check of data set ``name`` with the nodes ``sensors`` (default: all it has);
    InputError when the set has no sensor for one of them."""
    from actimap.host.recognition.vocabulary import mode_name

    have = SENSORS[name]
    sensors = have if sensors is None else tuple(sensors)
    if not set(sensors) <= set(have):
        raise InputError(f"--sensors: {name} has sensors for {', '.join(have)} only")
    if name == "basicmotions":
        result = check_basic_motions()
    elif name == "watch":
        result = check_watch()
    else:
        result = check_daphnet(models_dir, sensors)
    return dict(result, sensors=list(sensors), mode=mode_name(sensors))
