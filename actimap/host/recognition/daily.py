"""Daily activities from body activity and hand gestures (paper §4.2, experiment 2).

Each hop, a small network maps the context — the body-activity posterior, the postures of
the waist and thigh (a sofa reclines the trunk, a chair does not), the hand's attitude and
movement, the gesture segment's vote shares, and the *bout's* trailing averages of the
gesture evidence (:class:`DailyContext`: one still second at a table looks like sitting on
a chair; ten seconds without a hand-to-mouth movement do not look like eating) — to a
posterior over the daily-activity vocabulary.  A daily activity lasts while the person
stays put, so these per-window posteriors are accumulated by a forward filter over daily
activities that mostly stays in its state (an HMM whose evidence is the network posterior
over its prior, tempered because overlapping windows are not independent).

A *bout* is one stationary posture held: the filter restarts whenever the body leaves the
stationary activities (walking, getting up) or its still posture changes (sitting up on
the bed's edge after lying is not more of the lying).  Every ``emit_every`` hops it emits
a :class:`~host.messages.DailyActivity` (``t_start`` = the bout's start) carrying the
filtered posterior over the whole vocabulary, calibrated (``temperature``, ``floor``,
fitted on subjects the network never saw): the soft evidence the semantic map consumes.

Degraded modes: a daily activity must still be recognised when a node is missing, so the
model holds one network (a *head*, with its own class prior and output calibration) per
recognition mode — the set of nodes whose data a window has: all three; waist + thigh with
no hand (body activity, postures and tilts only: the hand-bound activities then blur into
each other); and either body node alone, with or without the hand.  Each window uses the
head of the nodes it has.  An emission is calibrated by, and names, the mode that gave most
of its bout's evidence windows (on a tie the one with fewer nodes): a node lost for good
makes the bout's belief that mode's, while one window a radio dropout cost does not; the
semantic map weighs the emission by that mode's own ``P(O|A)``.
"""

import os
from collections.abc import Collection, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.messages import DailyActivity
from actimap.host.recognition import modelfile
from actimap.host.recognition.features import BODY_MEAN
from actimap.host.recognition.hmm import TINY
from actimap.host.recognition.mlp import Mlp
from actimap.host.recognition.vocabulary import (
    BODY_LOCATIONS,
    FULL_MODE,
    GESTURES,
    STATIONARY,
    mode_locations,
    mode_name,
)
from actimap.vocabulary import BODY_ACTIVITIES, DAILY_ACTIVITIES

_STATIONARY_IDX = [BODY_ACTIVITIES.index(name) for name in STATIONARY]


def daily_inputs(
    body_posterior: np.ndarray,
    feats: Mapping[str, np.ndarray],
    tilt: Mapping[str, ArrayLike],
    hand: tuple[np.ndarray, ...] | None = None,
) -> np.ndarray:
    """The daily network's input (W, ·) of one mode, from per-window pieces (each (W, ·)).

    ``feats``/``tilt``: location -> body features (W, F) / tilt (W,) of the body nodes the
    mode has; ``hand``: (hand features (W, 8), gesture posterior (W, G), spot probability
    (W,), bout context (W, G + 3)) when it has the hand, else None.  With every node the
    layout is the one every model file has had: posterior, postures, hand, gestures, spot,
    tilts, context.
    """
    locations = [loc for loc in BODY_LOCATIONS if loc in feats]
    parts = [body_posterior] + [feats[loc][:, BODY_MEAN] for loc in locations]
    if hand is not None:
        hand_feat, gesture_posterior, spot_p, context = hand
        parts += [hand_feat, gesture_posterior, np.asarray(spot_p, float)[:, None]]
    parts += [np.asarray(tilt[loc], float)[:, None] for loc in locations]
    if hand is not None:
        parts.append(context)
    return np.concatenate(parts, axis=1)


def window_mode(feats: Collection[str], hand: object | None) -> str:
    """The mode name of a window with body features ``feats`` (location -> ·) and ``hand``
    (anything, or None when the hand node delivered nothing)."""
    return mode_name(list(feats) + ([] if hand is None else ["hand"]))


_UPRIGHT_IDX = [BODY_ACTIVITIES.index("standing"), BODY_ACTIVITIES.index("walking")]


class UprightReference:
    """Each body sensor's gravity direction while the person stands or walks (trunk and
    thigh vertical), and the tilt (rad) of the current window from it: the trunk's lean
    and the thigh's angle whatever way the node is mounted (a reclined sofa seat against
    an upright chair differs by ~10°, less than the ±15° a node can sit askew).  Each
    node's reference learns from the windows that node delivered."""

    def __init__(self, tau: float = 400) -> None:
        self.tau = float(tau)
        self.ref = {loc: np.array([0.0, 0.0, 1.0]) for loc in BODY_LOCATIONS}
        self.n = dict.fromkeys(BODY_LOCATIONS, 0)

    def step(self, body_posterior: np.ndarray, means: Mapping[str, ArrayLike]) -> dict[str, float]:
        """Update on an upright window, then the tilts {location: rad} of this window's
        nodes (``means``: location -> mean specific force (3,) of the nodes it has)."""
        upright = body_posterior[_UPRIGHT_IDX].sum() >= 0.9
        out = {}
        for loc, mean in means.items():
            g = np.asarray(mean, float)
            g = g / max(np.linalg.norm(g), 1e-9)
            if upright:
                self.n[loc] += 1
                self.ref[loc] += max(1.0 / self.n[loc], 1.0 / self.tau) * (g - self.ref[loc])
            ref = self.ref[loc] / max(np.linalg.norm(self.ref[loc]), 1e-9)
            out[loc] = float(np.arccos(np.clip(g @ ref, -1.0, 1.0)))
        return out


def tilts(body_posterior: np.ndarray, feats: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``UprightReference`` tilts {location: (W,)} over a recording's windows, as online
    (``feats``: location -> body features (W, F) of the nodes the mode has)."""
    upright = UprightReference()
    rows = [
        upright.step(p, {loc: f[i, BODY_MEAN] for loc, f in feats.items()})
        for i, p in enumerate(body_posterior)
    ]
    return {loc: np.array([r[loc] for r in rows]) for loc in feats}


#: Hand-feature columns averaged over the bout: movement and rotation energy.
HAND_ENERGY = slice(6, 8)
CONTEXT_TAU_HOPS = 40  # 10 s at the shipped hop


class DailyContext:
    """Trailing averages over the current bout (G + 3,): spotter probability, gesture vote
    shares and hand energy.  An exponential average with time constant ``tau`` hops that is
    a plain mean over a bout's first ``tau`` hops, so a young bout is not biased by zeros.
    """

    def __init__(self, n_gestures: int, tau: float = CONTEXT_TAU_HOPS) -> None:
        self.size = n_gestures + 3
        self.tau = float(tau)
        self.reset()

    def reset(self) -> None:
        self.mean = np.zeros(self.size)
        self.n = 0

    def step(
        self, spot_p: float, gesture_posterior: np.ndarray, hand_feat: np.ndarray
    ) -> np.ndarray:
        """Add one window's evidence; returns the context vector after it."""
        x = np.empty(self.size)
        x[0] = spot_p
        x[1:-2] = gesture_posterior
        x[-2:] = hand_feat[HAND_ENERGY]
        self.n += 1
        a = max(1.0 / self.n, 1.0 / self.tau)
        self.mean += a * (x - self.mean)
        return self.mean.copy()


def bout_postures(body_posterior: ArrayLike) -> np.ndarray:
    """Per window (W,): index of the still posture held (argmax over the stationary body
    activities), -1 when the body is not stationary (P(stationary) < 0.5)."""
    post = np.atleast_2d(body_posterior)
    still = post[:, _STATIONARY_IDX]
    out = np.asarray(_STATIONARY_IDX)[np.argmax(still, axis=1)]
    return np.where(still.sum(axis=1) >= 0.5, out, -1)


def contexts(
    postures: Sequence[int] | np.ndarray,
    spot_p: np.ndarray,
    gesture_posterior: np.ndarray,
    hand_feat: np.ndarray,
    n_gestures: int,
) -> np.ndarray:
    """The ``DailyContext`` of every window of a recording (W, G + 3), as the online tracker
    computes it (restarted at every bout boundary); rows outside bouts are zeros."""
    ctx = DailyContext(n_gestures)
    out = np.zeros((len(postures), ctx.size))
    previous = -1
    for i, posture in enumerate(postures):
        if posture != previous:
            ctx.reset()
        previous = posture
        if posture >= 0:
            out[i] = ctx.step(spot_p[i], gesture_posterior[i], hand_feat[i])
    return out


class DailyHead:
    """One mode's network, the class prior it was trained under and its output
    calibration (``temperature``, ``floor``; see :meth:`DailyModel.calibrate`)."""

    def __init__(
        self, network: Mlp, prior: ArrayLike, temperature: float = 1.0, floor: float = 0.0
    ) -> None:
        self.network = network
        self.prior = np.asarray(prior, float)
        self.temperature = float(temperature)
        self.floor = float(floor)


class DailyModel:
    """One :class:`DailyHead` per recognition mode (``heads``: mode name -> head) and the
    filter's settings (per hop)."""

    kind = "daily"

    def __init__(
        self,
        heads: Mapping[str, DailyHead],
        stay_prob: float = 0.9999,
        temper: float = 0.35,
        emit_every: int = 4,
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        self.heads = dict(heads)
        self.stay_prob = float(stay_prob)
        self.temper = float(temper)
        self.emit_every = int(emit_every)
        self.meta = dict(meta or {})
        first = self.heads.get(FULL_MODE) or next(iter(self.heads.values()))
        self.classes = first.network.classes
        #: The filter starts each bout from the class frequencies of training.
        self.prior = first.prior
        n = len(self.prior)
        self.trans = np.full((n, n), (1.0 - self.stay_prob) / (n - 1))
        np.fill_diagonal(self.trans, self.stay_prob)

    @property
    def modes(self) -> tuple[str, ...]:
        return tuple(self.heads)

    def likelihood(self, inputs: np.ndarray, mode: str = FULL_MODE) -> np.ndarray:
        """Tempered observation likelihoods (W, A) of one mode's context inputs (W, F)."""
        head = self.heads[mode]
        return (head.network.predict_proba(inputs) / head.prior) ** self.temper

    def calibrate(
        self,
        belief: np.ndarray,
        mode: str = FULL_MODE,
        temperature: float | None = None,
        floor: float | None = None,
    ) -> np.ndarray:
        """The emitted posterior (..., A) of filter beliefs: flattened by the mode's
        ``temperature`` and mixed with its ``floor`` of the uniform distribution, so
        evidence piled up over a long bout never claims more certainty than the recogniser
        has earned in that mode."""
        head = self.heads[mode]
        temperature = head.temperature if temperature is None else temperature
        floor = head.floor if floor is None else floor
        log_b = np.log(np.maximum(belief, TINY)) / temperature
        p = np.exp(log_b - log_b.max(axis=-1, keepdims=True))
        p /= p.sum(axis=-1, keepdims=True)
        return (1.0 - floor) * p + floor / p.shape[-1]

    def tracker(self, window_s: float) -> "DailyTracker":
        return DailyTracker(self, window_s)

    @staticmethod
    def _prefix(name, mode):
        """Model-file key of a head's array: the full mode keeps the keys every model file
        has had (``network.*``, ``prior``)."""
        return name if mode == FULL_MODE else f"{name}[{mode}]"

    def save(self, path: str | os.PathLike) -> None:
        arrays, modes = {}, {}
        for mode, head in self.heads.items():
            arrays[self._prefix("prior", mode)] = head.prior
            arrays.update(head.network.to_arrays(self._prefix("network", mode)))
            modes[mode] = {"temperature": head.temperature, "floor": head.floor}
        full = modes.get(FULL_MODE, {})
        modelfile.save(
            path,
            self.kind,
            arrays,
            dict(
                self.meta,
                classes=list(self.classes),
                stay_prob=self.stay_prob,
                temper=self.temper,
                emit_every=self.emit_every,
                modes=modes,
                **full,
            ),
        )

    @classmethod
    def load(cls, path: str | os.PathLike | None = None) -> "DailyModel":
        arrays, meta = modelfile.load(path or modelfile.model_path(cls.kind), cls.kind)
        classes = meta.get("classes", list(DAILY_ACTIVITIES))
        # Files from before the degraded modes hold the full mode only, its calibration
        # at the top level.
        modes = meta.get("modes") or {
            FULL_MODE: {
                "temperature": meta.get("temperature", 1.0),
                "floor": meta.get("floor", 0.0),
            }
        }
        heads = {
            mode: DailyHead(
                Mlp.from_arrays(arrays, cls._prefix("network", mode), classes),
                arrays[cls._prefix("prior", mode)],
                c["temperature"],
                c["floor"],
            )
            for mode, c in modes.items()
        }
        return cls(heads, meta["stay_prob"], meta["temper"], meta["emit_every"], meta)


class DailyTracker:
    """The online filter over daily activities; see the module docstring."""

    def __init__(self, model: DailyModel, window_s: float) -> None:
        self.model = model
        self.window_s = float(window_s)
        self.context = DailyContext(len(GESTURES))
        self.belief: np.ndarray | None = None
        self.posture = -1
        self.t_start = 0.0
        self.mode: str | None = None  # the mode that gave most of this bout's evidence
        self._mode_windows: dict[str, int] = {}
        self._since_emit = 0
        self._evidence = 0

    def reset(self) -> None:
        self.belief = None
        self.posture = -1

    def _start(self, t_end, posture) -> None:
        self.belief = self.model.prior.copy()
        self.posture = posture
        self.t_start = t_end - self.window_s
        self.mode = None
        self._mode_windows = {}
        self._since_emit = 0
        self._evidence = 0
        self.context.reset()

    def _filter(self, likelihood, mode) -> bool:
        """One forward step; True when an emission is due."""
        belief = self.belief @ self.model.trans
        if likelihood is not None:
            belief = belief * likelihood
            self._evidence += 1
            counts = self._mode_windows
            counts[mode] = counts.get(mode, 0) + 1
            self.mode = max(counts, key=lambda m: (counts[m], -len(mode_locations(m))))
        self.belief = belief / max(belief.sum(), TINY)
        self._since_emit += 1
        if self._since_emit < self.model.emit_every or not self._evidence:
            return False
        self._since_emit = 0
        return True

    def step_likelihood(
        self, t_end: float, posture: int, likelihood: np.ndarray | None, mode: str = FULL_MODE
    ) -> bool:
        """``step`` with the window's likelihood (A,) of ``mode`` already computed (training
        replays a whole recording's windows in one batch); True when an emission is due."""
        if posture < 0:
            self.reset()
            return False
        if self.belief is None or posture != self.posture:
            self._start(t_end, posture)
        return self._filter(likelihood, mode)

    def step(
        self, t_end: float, posture: int, window: tuple[Any, ...] | None
    ) -> list[DailyActivity]:
        """Feed one hop.  ``posture``: the still posture held (``bout_postures``; -1 when
        not stationary); ``window``: (body posterior (1, 6), body features {location:
        (1, F)}, tilts {location: rad}, hand) with hand = (hand features (1, 8), gesture
        posterior (1, G), [spot_p]) or None — or None altogether when the window has no
        evidence (samples lost, or no head for the nodes it has).

        With no evidence yet in a bout nothing is emitted (a prior is not an observation);
        once there is, lost windows only widen the posterior.
        """
        if posture < 0:
            self.reset()
            return []
        m = self.model
        if self.belief is None or posture != self.posture:
            self._start(t_end, posture)
        likelihood = mode = None
        if window is not None:
            body, feats, tilt, hand = window
            mode = window_mode(feats, hand)
            if hand is not None:
                hand_feat, gesture, spot = hand
                ctx = self.context.step(spot[0], gesture[0], hand_feat[0])
                hand = (hand_feat, gesture, spot, ctx[None])
            likelihood = m.likelihood(
                daily_inputs(body, feats, {k: [v] for k, v in tilt.items()}, hand), mode
            )[0]
        if not self._filter(likelihood, mode):
            return []  # not due, or nothing observed in this bout yet
        names = m.classes
        # _filter said yes: this bout has evidence, so a belief and the mode it came from
        assert self.belief is not None and self.mode is not None
        post = m.calibrate(self.belief, self.mode)
        return [
            DailyActivity(
                t=t_end,
                label=names[int(np.argmax(post))],
                t_start=self.t_start,
                posterior={n: float(p) for n, p in zip(names, post)},
                mode=self.mode,
            )
        ]
