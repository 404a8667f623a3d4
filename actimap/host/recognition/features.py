"""Windowed features of one sensor: what the networks, the spotter and the codebook see.

All functions take a batch of windows ``(W, n, 3)`` (REP-103 body axes, SI) so training
computes thousands of windows in one call and the online recogniser computes one
(``W = 1``) with however many samples arrived (``n`` may be short after radio loss; means
and variances of fewer samples are noisier, not wrong).  Variances enter as logarithms so
a network sees still sitting (~1e-4 (m/s²)²) and walking (~1 (m/s²)²) on one scale.
"""

import numpy as np
from numpy.typing import ArrayLike

G_MPS2 = 9.80665
#: Column layout of ``body_features``: the posture (mean g) and its change (drift).
BODY_MEAN = slice(0, 3)
BODY_DRIFT = slice(8, 11)
#: Column layout of ``hand_features``: the hand's attitude (mean g).
HAND_MEAN = slice(0, 3)
#: Floor under variances (m/s²)² or (rad/s)² before the logarithm: the sensor noise level.
VAR_FLOOR = 1e-4


# The online recogniser computes these for one short window several times a second, where
# numpy's ``mean``/``var``/``linalg.norm`` wrappers cost more than their arithmetic: the
# helpers are the same sums as raw reductions (equal to them to rounding).


def _mean(x, axis):
    return np.add.reduce(x, axis=axis) / x.shape[axis]


def _log_var(x, axis):
    centred = x - np.add.reduce(x, axis=axis, keepdims=True) / x.shape[axis]
    return np.log10(np.add.reduce(centred * centred, axis=axis) / x.shape[axis] + VAR_FLOOR)


def _norm(x):
    """Euclidean norm over the last axis."""
    return np.sqrt(np.add.reduce(x * x, axis=-1))


def body_features(accel: ArrayLike) -> np.ndarray:
    """Per-window body-sensor features (W, 11) from accelerations (W, n, 3) m/s².

    Mean specific force in g (the gravity direction: the posture), log variance per axis
    and of the magnitude (how much the segment moves), mean magnitude, and the change of
    the mean from the window's first half to its second (a posture *changing*: the
    transitions).  Accelerometer only, so a model also applies to recordings without gyros.
    """
    a = np.asarray(accel, float)
    half = max(a.shape[1] // 2, 1)
    norm = _norm(a)
    drift = (
        (_mean(a[:, half:], 1) - _mean(a[:, :half], 1)) / G_MPS2
        if a.shape[1] > 1
        else np.zeros((a.shape[0], 3))
    )
    return np.concatenate(
        [
            _mean(a, 1) / G_MPS2,
            _log_var(a, 1),
            _mean(norm, 1)[:, None] / G_MPS2,
            _log_var(norm, 1)[:, None],
            drift,
        ],
        axis=1,
    )


#: Column layout of ``invariant_body_features``: the posture (the gravity direction's
#: component along the sensor's z axis) and the posture change.
INVARIANT_POSTURE = slice(0, 1)
INVARIANT_DRIFT = slice(4, 7)


def invariant_body_features(feats: ArrayLike) -> np.ndarray:
    """Calibration-free body features (W, 7) from ``body_features`` rows (W, 11).

    Real sensors read a constant offset and a gain error of a few percent, and are worn
    turned about the body's vertical (a belt clip anywhere round the waist); these features
    are built not to see them rather than to learn them away:

    - posture: the gravity direction's component along the sensor's z axis (the cosine
      of its tilt from upright) — a unit vector, so a gain error common to the axes
      cancels, and a turn about z does not move it;
    - movement: log variance in the sensor's horizontal plane (x + y: a turn about z
      mixes them, their sum stays), along z, and of the magnitude; variances do not see
      an offset, and a gain error shifts their logarithm by 0.02 a percent, far below
      the decades between still and moving;
    - posture change: the drift of the mean from the window's first half to its second
      (a constant offset cancels in the difference) as its size, its part along gravity
      and its part along z.
    """
    f = np.asarray(feats, float)
    mean, drift = f[:, BODY_MEAN], f[:, BODY_DRIFT]
    up = mean / np.maximum(_norm(mean), 1e-6)[:, None]
    var = 10.0 ** f[:, 3:6]
    return np.column_stack(
        [
            up[:, 2],
            np.log10(var[:, 0] + var[:, 1]),
            f[:, 5],
            f[:, 7],
            _norm(drift),
            np.add.reduce(drift * up, axis=1),
            drift[:, 2],
        ]
    )


#: Feature sets a body model can be trained on: the name in its file -> (transform of
#: ``body_features`` rows, posture columns, posture-change columns).
BODY_FEATURE_SETS = {
    "raw": (lambda feats: feats, BODY_MEAN, BODY_DRIFT),
    "invariant": (invariant_body_features, INVARIANT_POSTURE, INVARIANT_DRIFT),
}


def motion_features(accel: ArrayLike, gyro: ArrayLike) -> np.ndarray:
    """``body_features`` plus rotation features (W, 15) when a gyro is there too."""
    w = np.asarray(gyro, float)
    return np.concatenate(
        [
            body_features(accel),
            _log_var(w, 1),
            np.log10(_mean(np.add.reduce(w * w, axis=2), 1) + VAR_FLOOR)[:, None],
        ],
        axis=1,
    )


def hand_features(accel: ArrayLike, gyro: ArrayLike) -> np.ndarray:
    """Per-window hand features (W, 8): hand attitude (mean g), movement and rotation energy.

    These drive gesture spotting and give the daily stage the hand's posture (a book held
    up, hands on a keyboard).
    """
    a = np.asarray(accel, float)
    w = np.asarray(gyro, float)
    norm = _norm(a)
    return np.concatenate(
        [
            _mean(a, 1) / G_MPS2,
            _log_var(a, 1),
            _log_var(norm, 1)[:, None],
            np.log10(_mean(np.add.reduce(w * w, axis=2), 1) + VAR_FLOOR)[:, None],
        ],
        axis=1,
    )


def hand_frame_vectors(accel: ArrayLike, gyro: ArrayLike) -> np.ndarray:
    """Per-sample hand vectors (..., 6) for vector quantisation: specific force in g, rate."""
    return np.concatenate([np.asarray(accel, float) / G_MPS2, np.asarray(gyro, float)], axis=-1)


#: Floor under a short frame's variance, g² or (rad/s)², before the logarithm: about the
#: noise of a wrist IMU's accelerometer (0.01 g) and gyro (0.01 rad/s).
FRAME_VAR_FLOOR = 1e-4


def short_frame_statistics(vectors: ArrayLike, frame_samples: int) -> np.ndarray:
    """The gesture codebook's input: hand vectors (n, 6) summarised over short frames.

    Each sliding frame of ``frame_samples`` (hop 1, so still one symbol per sample step)
    gives the mean and log10 variance of every component (n - frame_samples + 1, 12): where
    the hand points and turns *and* how much each axis moves around that, which a single
    sample cannot tell.  ``frame_samples`` 1 gives the vectors themselves (models trained
    on single samples); fewer samples than a frame give one frame of what there is.
    """
    v = np.asarray(vectors, float)
    if frame_samples == 1:
        return v
    frames = sliding_windows(v, max(min(frame_samples, len(v)), 1), 1)
    return np.concatenate(
        [frames.mean(axis=1), np.log10(frames.var(axis=1) + FRAME_VAR_FLOOR)], axis=1
    )


def sliding_windows(values: ArrayLike, length: int, hop: int) -> np.ndarray:
    """Windows (W, length, k) of a regular series (n, k), every ``hop`` samples (a view)."""
    values = np.asarray(values)
    n = values.shape[0]
    if n < length:
        return np.empty((0, length) + values.shape[1:], values.dtype)
    starts = np.arange(0, n - length + 1, hop)
    view = np.lib.stride_tricks.sliding_window_view(values, length, axis=0)
    return np.moveaxis(view[starts], -1, 1)
