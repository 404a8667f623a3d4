"""Learning ``P(A|F)`` and ``P(LT|F)`` from many homes' unlabelled places, by EM.

Nobody tells the fleet what furniture a place is.  Each place only carries what its agent
observed there: per update, the activity likelihood ``λ_k(A) ∝ p(data_k | A)`` (the
recogniser's evidence, :meth:`SemanticModel.activity_likelihood`, with its own ``P(O|A)``
already applied) and the location type the grid gave at that moment.  The furniture type
``F`` of each place is the latent variable of exactly the generative model the agent's
filter scores with (paper eqs. 1–2, uniform ``P(F)`` as the filter starts):

    p(place | θ) = Σ_F (1/|F|) Π_k [Σ_A λ_k(A) P(A|F)] · P(LT_k|F)

so the learned tables are the ones that make the fleet's own evidence most probable under
the agent's own scoring — not a different model that happens to be convenient.

- **E-step**: each place's responsibility ``r(F) ∝ Π_k (λ_k · P(·|F)) P(LT_k|F)``, and per
  update the activity's posterior given F, ``s_k(A|F) ∝ λ_k(A) P(A|F)``.
- **M-step** (MAP): with a Dirichlet prior ``α = 1 + κ·P₀`` around the shipped model ``P₀``,
  ``P(A|F) = (Σ r(F) s_k(A|F) + κ P₀(A|F)) / (Σ r(F) + κ)``, and the same for ``P(LT|F)``
  with the location-type counts.  ``κ`` (``prior_strength``) is how many observations the
  shipped model is worth per furniture type: a few homes outweigh it, a type the fleet has
  never seen stays at it, and no entry the fleet has not seen falls to zero (a zero
  would make a later contrary observation impossible rather than unlikely).

The prior also names the latent types: EM starts from ``P₀``, so "the component that
sleeps" stays ``bed`` (no label switching).  Pure numpy over arrays; no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: Observations the shipped model is worth per furniture type (see the module docstring).
PRIOR_STRENGTH = 5.0
#: EM stops when the log-likelihood gains less than this (nats) in an iteration.
TOLERANCE_NATS = 1e-6
MAX_ITERATIONS = 200


@dataclass(frozen=True)
class PlaceEvidence:
    """One place's updates: ``likelihood[k]`` over the model's activities (non-negative,
    not all zero) and ``location_type[k]``, an index into its location types or -1 when
    the update had no grid."""

    likelihood: np.ndarray
    location_type: np.ndarray


@dataclass(frozen=True)
class Learned:
    """EM's answer: the tables (column-stochastic, as in :class:`SemanticModel`), each
    place's responsibilities ``P(F | its evidence)``, the final log-likelihood (nats) and
    the iterations taken."""

    activity_given_furniture: np.ndarray
    location_given_furniture: np.ndarray
    responsibilities: np.ndarray
    log_likelihood: float
    iterations: int


def learn(
    places: Sequence[PlaceEvidence],
    prior_activity: np.ndarray,
    prior_location: np.ndarray,
    prior_strength: float = PRIOR_STRENGTH,
    max_iterations: int = MAX_ITERATIONS,
    tolerance: float = TOLERANCE_NATS,
) -> Learned:
    """MAP-EM for ``P(A|F)`` (activities × furniture) and ``P(LT|F)`` (location types ×
    furniture) from unlabelled places, starting from and regularised towards the priors."""
    p0_a = np.asarray(prior_activity, dtype=np.float64)
    p0_l = np.asarray(prior_location, dtype=np.float64)
    n_a, n_f = p0_a.shape
    n_l = p0_l.shape[0]
    if p0_l.shape[1] != n_f:
        raise ValueError("the priors must range over the same furniture types")
    if not prior_strength > 0:
        raise ValueError("prior_strength must be positive")
    places = [p for p in places if len(p.likelihood)]
    if not places:
        return Learned(p0_a.copy(), p0_l.copy(), np.zeros((0, n_f)), 0.0, 0)
    lam = np.concatenate([np.asarray(p.likelihood, dtype=np.float64) for p in places])
    lt = np.concatenate([np.asarray(p.location_type, dtype=np.int64) for p in places])
    owner = np.concatenate([np.full(len(p.likelihood), i) for i, p in enumerate(places)])
    if lam.shape[1] != n_a or (lam < 0).any() or not np.isfinite(lam).all():
        raise ValueError(f"likelihoods must be finite, non-negative, over {n_a} activities")
    if ((lt < -1) | (lt >= n_l)).any():
        raise ValueError(f"location types must be -1 or 0..{n_l - 1}")
    lam = lam / lam.sum(axis=1, keepdims=True)  # scale is irrelevant; keeps logs tame
    has_lt = lt >= 0
    lt_one_hot = np.zeros((len(lt), n_l))
    lt_one_hot[has_lt, lt[has_lt]] = 1.0

    p_a, p_l = p0_a.copy(), p0_l.copy()
    previous = -np.inf
    for iteration in range(1, max_iterations + 1):  # noqa: B007 - returned after the loop
        # E-step: log p(update k | F), summed per place
        per_update = lam @ p_a  # (K, F)
        log_k = np.log(np.maximum(per_update, 1e-300))
        log_k[has_lt] += np.log(np.maximum(p_l[lt[has_lt]], 1e-300))
        log_place = np.zeros((len(places), n_f))
        np.add.at(log_place, owner, log_k)
        top = log_place.max(axis=1, keepdims=True)
        weights = np.exp(log_place - top)
        total = weights.sum(axis=1, keepdims=True)
        log_likelihood = float((top[:, 0] + np.log(total[:, 0] / n_f)).sum())
        r = weights / total  # (P, F)
        r_k = r[owner]  # (K, F)
        # expected counts: Σ_k r(F) s_k(A|F), s_k(A|F) = λ_k(A) P(A|F) / (λ_k · P(·|F))
        scaled = r_k / np.maximum(per_update, 1e-300)  # (K, F)
        counts_a = p_a * (lam.T @ scaled)  # (A, F)
        counts_l = lt_one_hot.T @ r_k  # (L, F)
        p_a = (counts_a + prior_strength * p0_a) / (counts_a.sum(0) + prior_strength)
        p_l = (counts_l + prior_strength * p0_l) / (counts_l.sum(0) + prior_strength)
        if log_likelihood - previous < tolerance:
            break
        previous = log_likelihood
    return Learned(p_a, p_l, r, log_likelihood, iteration)
