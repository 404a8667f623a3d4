"""Hand gesture spotting and recognition, paper §4.2.2.

Spotting separates gestures from other hand movement.  How much the hand moves during a
gesture depends on what the body does (typing while sitting barely moves it; stirring
while standing does), so the spotter is a small network over the hand window's features
*and* the body-activity posterior: its threshold adapts to the body activity.  Spotted
windows open a segment (with hysteresis, so one still moment does not split a gesture).

Recognition: the hand's samples (or short sliding frames of them, summarised by mean and
variance: ``frame_samples``) are vector-quantised into symbols; one discrete HMM per
gesture (trained by Baum–Welch) scores each 1 s sliding window of the segment's symbols,
the best-scoring gesture gets that window's vote, and the segment's label is the majority
of its votes.  While a segment is open a :class:`~host.messages.Gesture` goes out every
``emit_every`` windows (so decisions never wait for the gesture to end), and once more when
it closes; its posterior is the smoothed share of votes.
"""

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.messages import Gesture
from actimap.host.recognition import modelfile
from actimap.host.recognition.features import short_frame_statistics
from actimap.host.recognition.hmm import DiscreteHmmBank
from actimap.host.recognition.mlp import Mlp
from actimap.host.recognition.vocabulary import GESTURES
from actimap.host.recognition.vq import Codebook

#: Vote smoothing (a Dirichlet pseudo-count per gesture) for the segment posterior.
VOTE_PRIOR = 0.5


class GestureModel:
    """Spotter network, codebook and HMM bank, with the segmenter's settings (in windows)
    and the samples per codebook frame (1: single samples).  ``spotter`` is None in a model
    fitted only to classify whole segments (``datasets.fit_watch_models``): such a model
    neither spots nor tracks, nor is it saved."""

    kind = "gesture"

    def __init__(
        self,
        spotter: Mlp | None,
        codebook: Codebook,
        hmms: DiscreteHmmBank,
        classes: Sequence[str] = GESTURES,
        open_windows: int = 2,
        close_windows: int = 3,
        emit_every: int = 4,
        meta: Mapping[str, Any] | None = None,
        frame_samples: int = 1,
    ) -> None:
        self.spotter = spotter
        self.codebook = codebook
        self.hmms = hmms
        self.classes = tuple(classes)
        self.open_windows = int(open_windows)
        self.close_windows = int(close_windows)
        self.emit_every = int(emit_every)
        self.frame_samples = int(frame_samples)
        self.meta = dict(meta or {})

    def spot_probability(self, hand_feat: np.ndarray, body_posterior: np.ndarray) -> np.ndarray:
        """P(gesture) (W,) of hand features (W, 8) given body posteriors (W, 6)."""
        assert self.spotter is not None, "a segment classifier does not spot"
        x = np.concatenate([hand_feat, body_posterior], axis=1)
        return self.spotter.predict_proba(x)[:, 1]

    def symbols(self, vectors: ArrayLike) -> np.ndarray:
        """Codebook symbols of hand vectors (n, 6): one per frame of ``frame_samples``."""
        return self.codebook.encode(short_frame_statistics(vectors, self.frame_samples))

    def classify_window(self, vectors: ArrayLike) -> np.ndarray:
        """Per-gesture log-likelihoods (G,) of one window of hand vectors (n, 6)."""
        return self.hmms.log_likelihood(self.symbols(vectors))

    def classify_segment(
        self, vectors: np.ndarray, window: int, hop: int
    ) -> tuple[int, np.ndarray]:
        """Majority vote of the 1 s sliding windows over a whole segment's vectors (n, 6).

        ``window`` and ``hop`` are in samples.  Returns (label index, votes (G,)); the
        off-line form of what the tracker does (each window's symbols are those
        :meth:`classify_window` would see).
        """
        symbols = self.symbols(vectors)
        window = max(window - self.frame_samples + 1, 1)
        windows = np.stack(
            [
                symbols[start : start + window]
                for start in range(0, max(len(symbols) - window, 0) + 1, hop)
            ]
        )
        best = np.argmax(self.hmms.log_likelihood(windows), axis=1)
        votes = np.bincount(best, minlength=len(self.classes)).astype(float)
        return int(np.argmax(votes)), votes

    def tracker(self, window_s: float, hop_s: float) -> "GestureTracker":
        return GestureTracker(self, window_s, hop_s)

    def save(self, path: str | os.PathLike) -> None:
        assert self.spotter is not None, "a segment classifier is not saved"
        arrays = {}
        arrays.update(self.spotter.to_arrays("spotter"))
        arrays.update(self.codebook.to_arrays("codebook"))
        arrays.update(self.hmms.to_arrays("hmms"))
        modelfile.save(
            path,
            self.kind,
            arrays,
            dict(
                self.meta,
                classes=list(self.classes),
                open_windows=self.open_windows,
                close_windows=self.close_windows,
                emit_every=self.emit_every,
                frame_samples=self.frame_samples,
            ),
        )

    @classmethod
    def load(cls, path: str | os.PathLike | None = None) -> "GestureModel":
        arrays, meta = modelfile.load(path or modelfile.model_path(cls.kind), cls.kind)
        return cls(
            Mlp.from_arrays(arrays, "spotter", ("none", "gesture")),
            Codebook.from_arrays(arrays, "codebook"),
            DiscreteHmmBank.from_arrays(arrays, "hmms"),
            meta["classes"],
            meta["open_windows"],
            meta["close_windows"],
            meta["emit_every"],
            meta,
            # Models saved before frames existed quantise single samples.
            meta.get("frame_samples", 1),
        )


class GestureTracker:
    """Online segmenter and voter over hand windows; see the module docstring."""

    def __init__(self, model: GestureModel, window_s: float, hop_s: float) -> None:
        self.model = model
        self.window_s = float(window_s)
        self.hop_s = float(hop_s)
        self.n = len(model.classes)
        self._reset()

    def _reset(self) -> None:
        self.open = False
        self.t_start = 0.0
        self.votes = np.zeros(self.n)
        self._above = 0
        self._below = 0
        self._since_emit = 0

    @property
    def posterior(self) -> np.ndarray:
        """Smoothed vote shares (G,) of the open segment; zeros when none is open."""
        if not self.open or self.votes.sum() == 0:
            return np.zeros(self.n)
        v = self.votes + VOTE_PRIOR
        return v / v.sum()

    def step(self, t_end: float, spot_p: float | None, loglik: np.ndarray | None) -> list[Gesture]:
        """Feed one hand window ending at ``t_end``; returns the Gesture records it yields.

        ``spot_p`` is the spotter's probability (None when the hand's samples were lost:
        the segment neither opens nor closes on no evidence); ``loglik`` (G,) the HMM
        scores, or None.
        """
        out: list[Gesture] = []
        m = self.model
        if spot_p is not None:
            if spot_p >= 0.5:
                self._above += 1
                self._below = 0
            else:
                self._below += 1
                self._above = 0
        if not self.open and self._above >= m.open_windows:
            self.open = True
            # The segment starts where its first spotted window did.
            self.t_start = t_end - (self._above - 1) * self.hop_s - self.window_s
            self.votes = np.zeros(self.n)
            self._since_emit = 0
        if not self.open:
            return out
        if loglik is not None and spot_p is not None and spot_p >= 0.5:
            self.votes[int(np.argmax(loglik))] += 1
        self._since_emit += 1
        closing = self._below >= m.close_windows
        if (closing or self._since_emit >= m.emit_every) and self.votes.sum() > 0:
            out.append(self.record(t_end))
            self._since_emit = 0
        if closing:
            self._reset()
        return out

    def record(self, t_end: float) -> Gesture:
        post = self.posterior
        names = self.model.classes
        return Gesture(
            t=t_end,
            label=names[int(np.argmax(post))],
            t_start=self.t_start,
            posterior={name: float(p) for name, p in zip(names, post)},
        )
