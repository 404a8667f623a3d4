"""Short-time Viterbi decoding with a bounded decision delay (paper §4.2.1, its ref. [37]).

The plain Viterbi algorithm decides nothing until the sequence ends.  Run online, a step
is decided as soon as the survivor paths of every live state agree on it (they have
*merged*): from then on no future evidence can change it.  Survivors may stay apart for
ever, though, so a step still undecided after ``max_delay`` further steps is decided by
force along the currently best path, and every survivor that disagrees with that decision
is dropped, so later decisions stay consistent with it.  Decisions therefore lag the
evidence by at most ``max_delay`` steps.

Each decision also carries a fixed-lag smoothed posterior (forward probabilities at the
decided step times backward probabilities over the steps seen since): the soft evidence the
later stages use, and the confidence that drops when observations go missing.
"""

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.recognition.hmm import TINY

#: One decision: (step index, state, posterior over the states (S,)).
Decision = tuple[int, int, np.ndarray]


class BoundedViterbi:
    """Online decoder of an HMM with ``start`` (S,) and ``trans`` (S, S) probabilities.

    ``step(likelihood)`` takes P(observation | state) up to a constant (S,) — all ones for a
    missing observation — and returns the decisions it makes: a list of
    ``(step_index, state, posterior (S,))`` in step order.
    """

    def __init__(self, start: ArrayLike, trans: ArrayLike, max_delay: int) -> None:
        self.start = np.asarray(start, float)
        self.trans = np.asarray(trans, float)
        self.log_start = np.log(np.maximum(self.start, TINY))
        self.log_trans = np.log(np.maximum(self.trans, TINY))
        self.max_delay = int(max_delay)
        self.reset()

    def reset(self) -> None:
        self._delta = None
        # per undecided step: (S,) state of each survivor there; normalised forward
        # probabilities; the observation likelihoods
        self._ancestors: list[np.ndarray] = []
        self._alphas: list[np.ndarray] = []
        self._likelihoods: list[np.ndarray] = []
        self._alpha = None
        self.decided = 0  # index of the oldest undecided step
        self.seen = 0  # steps fed so far

    @property
    def filtered(self) -> np.ndarray:
        """P(current state | observations so far) (S,): the undelayed forward estimate."""
        if self._alpha is None:
            return self.start.copy()
        return self._alpha

    @property
    def pending(self) -> int:
        """Steps fed but not yet decided."""
        return self.seen - self.decided

    def step(self, likelihood: ArrayLike) -> list[Decision]:
        lik = np.maximum(np.asarray(likelihood, float), TINY)
        lik = lik / lik.max()
        n = len(self.start)
        if self._delta is None:
            delta = self.log_start + np.log(lik)
            alpha = self.start * lik
            self._ancestors = [np.arange(n)]
        else:
            scores = self._delta[:, None] + self.log_trans
            back = np.argmax(scores, axis=0)
            delta = scores[back, np.arange(n)] + np.log(lik)
            alpha = (self._alpha @ self.trans) * lik
            self._ancestors = [row[back] for row in self._ancestors] + [np.arange(n)]
        self._delta = delta - delta.max()
        self._alpha = alpha / max(alpha.sum(), TINY)
        self._alphas.append(self._alpha)
        self._likelihoods.append(lik)
        self.seen += 1
        return self._decide(force_beyond=self.max_delay)

    def flush(self) -> list[Decision]:
        """Decide every pending step along the best path (end of a recording)."""
        return self._decide(force_beyond=0)

    def _decide(self, force_beyond):
        out = []
        while self._ancestors:
            alive = self._delta > -np.inf
            row = self._ancestors[0][alive]
            merged = bool((row == row[0]).all())
            if merged:
                state = int(row[0])
            elif len(self._ancestors) > force_beyond:
                state = int(self._ancestors[0][int(np.argmax(self._delta))])
                self._delta = np.where(self._ancestors[0] == state, self._delta, -np.inf)
            else:
                break
            out.append((self.decided, state, self._smoothed_posterior()))
            self._ancestors.pop(0)
            self._alphas.pop(0)
            self._likelihoods.pop(0)
            self.decided += 1
        return out

    def _smoothed_posterior(self):
        """P(state at the oldest pending step | everything seen), by a backward pass."""
        beta = np.ones(len(self.start))
        for lik in reversed(self._likelihoods[1:]):
            beta = self.trans @ (lik * beta)
            beta /= max(beta.sum(), TINY)
        post = self._alphas[0] * beta
        return post / max(post.sum(), TINY)
