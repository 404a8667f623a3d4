"""Discrete hidden Markov models: scaled forward passes and Baum–Welch in numpy.

One HMM per gesture (paper §4.2.2), all with the same number of states and symbols, are
stacked into a bank so one forward pass over a 1 s window scores every gesture at once.
The shipped models are trained with hmmlearn (``tools/train.py``); :meth:`DiscreteHmmBank.fit`
is a Baum–Welch over equal-length chunks, vectorised across the chunks, fast enough to
refit a bank for every fold of a cross-validation (``tools/datasets.py``).
"""

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

#: Floor under probabilities before logarithms and divisions.
TINY = 1e-300
#: Floor under fitted start and transition probabilities, so no path is impossible.
PROB_FLOOR = 1e-6


def baum_welch(
    chunks: ArrayLike,
    start: np.ndarray,
    trans: np.ndarray,
    emit: np.ndarray,
    n_iter: int,
    tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Baum–Welch re-estimation of one discrete HMM from equal-length symbol chunks (B, T).

    Starts from ``start`` (S,), ``trans`` (S, S), ``emit`` (S, K); the scaled forward and
    backward passes step through time for all chunks at once, so the cost is one numpy
    operation per time step rather than per chunk.  Stops after ``n_iter`` iterations or
    once the log-likelihood gains less than ``tol`` of itself.  Returns (start, trans, emit).
    """
    chunks = np.asarray(chunks, dtype=np.intp)
    n_chunks, length = chunks.shape
    n_states, n_symbols = emit.shape
    by_time = chunks.T.ravel()
    alpha = np.empty((length, n_chunks, n_states))
    beta = np.empty_like(alpha)
    scale = np.empty((length, n_chunks))
    previous = -np.inf
    for _ in range(n_iter):
        e = emit.T[chunks.T]  # (T, B, S)
        a = start * e[0]
        for t in range(length):
            if t:
                a = (alpha[t - 1] @ trans) * e[t]
            scale[t] = np.maximum(a.sum(axis=1), TINY)
            alpha[t] = a / scale[t, :, None]
        beta[-1] = 1.0
        for t in range(length - 2, -1, -1):
            beta[t] = ((beta[t + 1] * e[t + 1]) @ trans.T) / scale[t + 1, :, None]
        gamma = (alpha * beta).reshape(-1, n_states)
        xi = trans * (
            alpha[:-1].reshape(-1, n_states).T
            @ (beta[1:] * e[1:] / scale[1:, :, None]).reshape(-1, n_states)
        )
        start = (alpha[0] * beta[0]).sum(axis=0)
        start = start / start.sum()
        trans = xi / np.maximum(xi.sum(axis=1, keepdims=True), TINY)
        emit = np.stack(
            [
                np.bincount(by_time, weights=gamma[:, s], minlength=n_symbols)
                for s in range(n_states)
            ]
        )
        emit = emit / np.maximum(emit.sum(axis=1, keepdims=True), TINY)
        log_likelihood = np.log(scale).sum()
        if log_likelihood - previous < tol * abs(log_likelihood):
            break
        previous = log_likelihood
    return start, trans, emit


def _floored(p, floor):
    p = p + floor
    return p / p.sum(axis=-1, keepdims=True)


#: The forward pass rescales alpha every this many steps, not every step: a step scales it
#: by no less than the smallest transition times the smallest emission (the trainers floor
#: both: 1e-6 and ~1e-3 in the shipped models), so eight steps stay above 1e-72, far from
#: float64's 1e-308 underflow.
RESCALE_STEPS = 8


class DiscreteHmmBank:
    """G discrete HMMs: ``start`` (G, S), ``trans`` (G, S, S), ``emit`` (G, S, K)."""

    def __init__(self, start: ArrayLike, trans: ArrayLike, emit: ArrayLike) -> None:
        self.start = np.asarray(start, float)
        self.trans = np.asarray(trans, float)
        self.emit = np.asarray(emit, float)
        g, s, k = self.emit.shape
        if self.start.shape != (g, s) or self.trans.shape != (g, s, s):
            raise ValueError("HMM bank arrays disagree in shape")
        # The forward pass runs every model at once as one flat state vector of G·S
        # entries: a block-diagonal transition matrix (one S×S block per model) makes each
        # time step a single matrix product, and symbol-major emissions make a symbol's
        # emission row for every model one contiguous row.
        self._start_flat = self.start.reshape(g * s)
        self._block = np.zeros((g * s, g * s))
        for m in range(g):
            self._block[m * s : (m + 1) * s, m * s : (m + 1) * s] = self.trans[m]
        self._emit_flat = np.ascontiguousarray(np.moveaxis(self.emit, 2, 0)).reshape(k, g * s)

    @property
    def n_symbols(self) -> int:
        return self.emit.shape[2]

    def log_likelihood(self, symbols: ArrayLike) -> np.ndarray:
        """log P(symbols | model) by the scaled forward algorithm; 0 for no symbols.

        ``symbols`` is one window (T,) giving (G,), or a batch of equal-length windows
        (W, T) giving (W, G): a whole segment's sliding windows are scored in one pass
        instead of one Python loop per window.
        """
        symbols = np.asarray(symbols, dtype=np.intp)
        g, s = self.start.shape
        batch = symbols.reshape((int(np.prod(symbols.shape[:-1])), symbols.shape[-1]))
        w, steps = batch.shape
        if not steps:
            return np.zeros(symbols.shape[:-1] + (g,))
        emitted = self._emit_flat[batch]  # (W, T, G·S)
        total = np.zeros((w, g))
        alpha = self._start_flat * emitted[:, 0]
        for t in range(steps):
            if t:
                alpha = (alpha @ self._block) * emitted[:, t]
            if t % RESCALE_STEPS == RESCALE_STEPS - 1 or t == steps - 1:
                by_model = alpha.reshape(w, g, s)
                scale = np.maximum(by_model.sum(axis=2), TINY)
                total += np.log(scale)
                alpha = (by_model / scale[..., None]).reshape(w, g * s)
        return total.reshape(symbols.shape[:-1] + (g,))

    @classmethod
    def fit(
        cls,
        symbols_by_class: Sequence[Sequence[np.ndarray]],
        n_states: int,
        n_symbols: int,
        seed: int,
        chunk_length: int = 40,
        n_iter: int = 20,
        tol: float = 1e-3,
        emit_floor: float = 1e-3,
    ) -> "DiscreteHmmBank":
        """One HMM per class by Baum–Welch on its symbol sequences cut into chunks.

        ``symbols_by_class[c]`` is a list of symbol sequences of class c.  The chunks
        (``chunk_length`` symbols, non-overlapping; a shorter remainder is dropped) begin
        at arbitrary phases of a gesture, as the sliding windows they will score do.  The
        start is hmmlearn's: uniform start and transitions, random emissions.  Emissions
        get ``emit_floor`` so a symbol a class never produced in training lowers its
        score instead of vetoing it.
        """
        rng = np.random.default_rng(seed)
        uniform = np.full(n_states, 1.0 / n_states)
        fitted = []
        for sequences in symbols_by_class:
            chunks = [
                q[s : s + chunk_length]
                for q in sequences
                for s in range(0, len(q) - chunk_length + 1, chunk_length)
            ]
            emit = rng.random((n_states, n_symbols))
            fitted.append(
                baum_welch(
                    chunks,
                    uniform,
                    np.tile(uniform, (n_states, 1)),
                    emit / emit.sum(axis=1, keepdims=True),
                    n_iter,
                    tol,
                )
            )
        start, trans, emit = (np.array(p) for p in zip(*fitted))
        return cls(
            _floored(start, PROB_FLOOR), _floored(trans, PROB_FLOOR), _floored(emit, emit_floor)
        )

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {
            f"{prefix}.start": self.start,
            f"{prefix}.trans": self.trans,
            f"{prefix}.emit": self.emit,
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], prefix: str) -> "DiscreteHmmBank":
        return cls(arrays[f"{prefix}.start"], arrays[f"{prefix}.trans"], arrays[f"{prefix}.emit"])
