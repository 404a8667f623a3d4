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
"""

import numpy as np

from actimap.host.messages import DailyActivity
from actimap.host.recognition import modelfile
from actimap.host.recognition.features import BODY_MEAN
from actimap.host.recognition.hmm import TINY
from actimap.host.recognition.mlp import Mlp
from actimap.host.recognition.vocabulary import BODY_ACTIVITIES, DAILY_ACTIVITIES, GESTURES, STATIONARY

_STATIONARY_IDX = [BODY_ACTIVITIES.index(name) for name in STATIONARY]


def daily_inputs(body_posterior, feat_waist, feat_thigh, hand_feat, gesture_posterior, spot_p,
                 tilt, context):
    """The daily network's input (W, 29 + CONTEXT) from per-window pieces (each (W, ·))."""
    return np.concatenate([body_posterior, feat_waist[:, BODY_MEAN], feat_thigh[:, BODY_MEAN],
                           hand_feat, gesture_posterior, np.asarray(spot_p, float)[:, None],
                           tilt, context], axis=1)


_UPRIGHT_IDX = [BODY_ACTIVITIES.index("standing"), BODY_ACTIVITIES.index("walking")]


class UprightReference:
    """Each body sensor's gravity direction while the person stands or walks (trunk and
    thigh vertical), and the tilt (rad) of the current window from it: the trunk's lean
    and the thigh's angle whatever way the node is mounted (a reclined sofa seat against
    an upright chair differs by ~10°, less than the ±15° a node can sit askew)."""

    def __init__(self, tau=400):
        self.tau = float(tau)
        self.ref = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
        self.n = 0

    def step(self, body_posterior, mean_waist, mean_thigh):
        """Update on an upright window, then the tilts (2,) of this window."""
        g = np.array([mean_waist, mean_thigh], float)
        g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-9)
        if body_posterior[_UPRIGHT_IDX].sum() >= 0.9:
            self.n += 1
            a = max(1.0 / self.n, 1.0 / self.tau)
            self.ref += a * (g - self.ref)
        ref = self.ref / np.maximum(np.linalg.norm(self.ref, axis=1, keepdims=True), 1e-9)
        return np.arccos(np.clip((g * ref).sum(axis=1), -1.0, 1.0))


def tilts(body_posterior, feat_waist, feat_thigh):
    """``UprightReference`` tilts (W, 2) over a recording's windows, as online."""
    upright = UprightReference()
    return np.array([upright.step(p, w, t) for p, w, t in
                     zip(body_posterior, feat_waist[:, BODY_MEAN], feat_thigh[:, BODY_MEAN])])


#: Hand-feature columns averaged over the bout: movement and rotation energy.
HAND_ENERGY = slice(6, 8)
CONTEXT_TAU_HOPS = 40     # 10 s at the shipped hop


class DailyContext:
    """Trailing averages over the current bout (G + 3,): spotter probability, gesture vote
    shares and hand energy.  An exponential average with time constant ``tau`` hops that is
    a plain mean over a bout's first ``tau`` hops, so a young bout is not biased by zeros.
    """

    def __init__(self, n_gestures, tau=CONTEXT_TAU_HOPS):
        self.size = n_gestures + 3
        self.tau = float(tau)
        self.reset()

    def reset(self):
        self.mean = np.zeros(self.size)
        self.n = 0

    def step(self, spot_p, gesture_posterior, hand_feat):
        """Add one window's evidence; returns the context vector after it."""
        x = np.empty(self.size)
        x[0] = spot_p
        x[1:-2] = gesture_posterior
        x[-2:] = hand_feat[HAND_ENERGY]
        self.n += 1
        a = max(1.0 / self.n, 1.0 / self.tau)
        self.mean += a * (x - self.mean)
        return self.mean.copy()


def bout_postures(body_posterior):
    """Per window (W,): index of the still posture held (argmax over the stationary body
    activities), -1 when the body is not stationary (P(stationary) < 0.5)."""
    post = np.atleast_2d(body_posterior)
    still = post[:, _STATIONARY_IDX]
    out = np.asarray(_STATIONARY_IDX)[np.argmax(still, axis=1)]
    return np.where(still.sum(axis=1) >= 0.5, out, -1)


def contexts(postures, spot_p, gesture_posterior, hand_feat, n_gestures):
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


class DailyModel:
    """Context network, class prior and the filter's settings (per hop)."""

    kind = "daily"

    def __init__(self, network, prior, stay_prob=0.9999, temper=0.35, emit_every=4, meta=None,
                 temperature=1.0, floor=0.0):
        self.network = network
        self.prior = np.asarray(prior, float)
        self.stay_prob = float(stay_prob)
        self.temper = float(temper)
        self.emit_every = int(emit_every)
        self.temperature = float(temperature)
        self.floor = float(floor)
        self.meta = dict(meta or {})
        n = len(self.prior)
        self.trans = np.full((n, n), (1.0 - self.stay_prob) / (n - 1))
        np.fill_diagonal(self.trans, self.stay_prob)

    @property
    def classes(self):
        return self.network.classes

    def posterior(self, inputs):
        return self.network.predict_proba(inputs)

    def likelihood(self, inputs):
        """Tempered observation likelihoods (W, A) of context inputs (W, F)."""
        return (self.posterior(inputs) / self.prior) ** self.temper

    def calibrate(self, belief, temperature=None, floor=None):
        """The emitted posterior (..., A) of filter beliefs: flattened by ``temperature``
        and mixed with ``floor`` of the uniform distribution, so evidence piled up over a
        long bout never claims more certainty than the recogniser has earned."""
        temperature = self.temperature if temperature is None else temperature
        floor = self.floor if floor is None else floor
        log_b = np.log(np.maximum(belief, TINY)) / temperature
        p = np.exp(log_b - log_b.max(axis=-1, keepdims=True))
        p /= p.sum(axis=-1, keepdims=True)
        return (1.0 - floor) * p + floor / p.shape[-1]

    def tracker(self, window_s):
        return DailyTracker(self, window_s)

    def save(self, path):
        arrays = {"prior": self.prior}
        arrays.update(self.network.to_arrays("network"))
        modelfile.save(path, self.kind, arrays, dict(
            self.meta, classes=list(self.classes), stay_prob=self.stay_prob,
            temper=self.temper, emit_every=self.emit_every, temperature=self.temperature,
            floor=self.floor))

    @classmethod
    def load(cls, path=None):
        arrays, meta = modelfile.load(path or modelfile.model_path(cls.kind), cls.kind)
        classes = meta.get("classes", list(DAILY_ACTIVITIES))
        return cls(Mlp.from_arrays(arrays, "network", classes), arrays["prior"],
                   meta["stay_prob"], meta["temper"], meta["emit_every"], meta,
                   meta.get("temperature", 1.0), meta.get("floor", 0.0))


class DailyTracker:
    """The online filter over daily activities; see the module docstring."""

    def __init__(self, model, window_s):
        self.model = model
        self.window_s = float(window_s)
        self.context = DailyContext(len(GESTURES))
        self.belief = None
        self.posture = -1
        self.t_start = 0.0
        self._since_emit = 0
        self._evidence = 0

    def reset(self):
        self.belief = None
        self.posture = -1

    def _start(self, t_end, posture):
        self.belief = self.model.prior.copy()
        self.posture = posture
        self.t_start = t_end - self.window_s
        self._since_emit = 0
        self._evidence = 0
        self.context.reset()

    def _filter(self, likelihood):
        """One forward step; True when an emission is due."""
        belief = self.belief @ self.model.trans
        if likelihood is not None:
            belief = belief * likelihood
            self._evidence += 1
        self.belief = belief / max(belief.sum(), TINY)
        self._since_emit += 1
        if self._since_emit < self.model.emit_every or not self._evidence:
            return False
        self._since_emit = 0
        return True

    def step_likelihood(self, t_end, posture, likelihood):
        """``step`` with the window's likelihood (A,) already computed (training replays a
        whole recording's windows in one batch); True when an emission is due."""
        if posture < 0:
            self.reset()
            return False
        if self.belief is None or posture != self.posture:
            self._start(t_end, posture)
        return self._filter(likelihood)

    def step(self, t_end, posture, window):
        """Feed one hop.  ``posture``: the still posture held (``bout_postures``; -1 when
        not stationary); ``window``: the per-window pieces of ``daily_inputs`` but the
        context — (body posterior (1, 6), waist (1, F), thigh (1, F), hand (1, 8), gesture
        posterior (1, G), [spot_p], tilt (1, 2)) — or None when the samples were lost.

        With no evidence yet in a bout nothing is emitted (a prior is not an observation);
        once there is, lost windows only widen the posterior.
        """
        if posture < 0:
            self.reset()
            return []
        m = self.model
        if self.belief is None or posture != self.posture:
            self._start(t_end, posture)
        likelihood = None
        if window is not None:
            body, waist, thigh, hand, gesture, spot, tilt = window
            ctx = self.context.step(spot[0], gesture[0], hand[0])
            likelihood = m.likelihood(daily_inputs(body, waist, thigh, hand, gesture, spot,
                                                   tilt, ctx[None]))[0]
        if not self._filter(likelihood):
            return []   # not due, or nothing observed in this bout yet
        names = m.classes
        post = m.calibrate(self.belief)
        return [DailyActivity(t=t_end, label=names[int(np.argmax(post))],
                              t_start=self.t_start,
                              posterior={n: float(p) for n, p in zip(names, post)})]
