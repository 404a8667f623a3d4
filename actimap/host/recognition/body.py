"""Body activity recognition, paper §4.2.1 and Fig. 7: networks, fusion, HMM.

Coarse-grained stage: one small network per body sensor (waist, thigh) maps that sensor's
window features to the coarse classes (zero displacement, transitional, strong
displacement).  Fusion: a second small network combines both sensors' coarse posteriors
with their postures (mean gravity direction) and posture changes into a posterior over the
six body activities — the coarse classes say *whether* the body moves, the postures say
*which* still posture or transition it is.  Fine-grained stage: an HMM over body
activities whose transitions encode the order of daily life (one stands up before walking),
decoded online by :class:`~host.recognition.viterbi.BoundedViterbi`; the fusion posterior
divided by the class prior is its observation likelihood (the hybrid network/HMM rule).

Degraded modes: a node whose battery ran out or that fell off must not stop recognition,
so there is one fusion network per non-empty set of body nodes (waist + thigh, waist
alone, thigh alone), each trained on the same windows with the other node's inputs left
out.  The coarse networks are per sensor already, and the HMM is shared: each window is
decided from whichever nodes delivered it, and the decoder's likelihoods stay on one scale
(each network's posterior divided by its own training prior).
"""

import os
from collections.abc import Collection, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.errors import InputError
from actimap.host.recognition import modelfile
from actimap.host.recognition.features import BODY_FEATURE_SETS
from actimap.host.recognition.mlp import Mlp
from actimap.host.recognition.viterbi import BoundedViterbi
from actimap.host.recognition.vocabulary import BODY_LOCATIONS, COARSE_CLASSES
from actimap.vocabulary import BODY_ACTIVITIES

#: Every non-empty set of body nodes a fusion network can decide from, the full one first.
BODY_SUBSETS = (BODY_LOCATIONS, ("waist",), ("thigh",))


def fusion_inputs(
    coarse: Mapping[str, np.ndarray],
    feats: Mapping[str, np.ndarray],
    subset: Sequence[str] = BODY_LOCATIONS,
    features: str = "raw",
) -> np.ndarray:
    """Fusion network input of the nodes in ``subset``: their coarse posteriors, postures
    and posture changes (``coarse``/``feats``: location -> (W, ·), ``feats`` in the
    feature set ``features`` of ``BODY_FEATURE_SETS``: 9 columns a node raw, 7 invariant)."""
    _, posture, drift = BODY_FEATURE_SETS[features]
    return np.concatenate(
        [coarse[loc] for loc in subset]
        + [feats[loc][:, posture] for loc in subset]
        + [feats[loc][:, drift] for loc in subset],
        axis=1,
    )


def _suffix(subset):
    """Model-file key suffix of a subset's fusion network: "" for the pair (the name every
    model file has had), "_waist" or "_thigh" for one node."""
    return "" if tuple(subset) == BODY_LOCATIONS else "_" + "_".join(subset)


class BodyModel:
    """The trained body recogniser; see the module docstring.

    ``fusions`` maps each body-node subset (a tuple of ``BODY_LOCATIONS``) the model can
    decide from to its fusion network, ``priors`` to the class frequencies that network
    was trained under (its likelihoods divide by them); ``fusion`` is the waist + thigh
    network.  ``start``/``trans`` are the HMM's probabilities over ``BODY_ACTIVITIES`` per
    hop, shared by every subset (the order of daily life does not depend on the sensors),
    ``max_delay`` the decoder's bound in hops.  ``meta["features"]`` names the feature
    set its networks read (``BODY_FEATURE_SETS``; files without it: "raw"); the model
    takes ``body_features`` rows either way and transforms them itself.
    """

    kind = "body"

    def __init__(
        self,
        nn_waist: Mlp,
        nn_thigh: Mlp,
        fusions: Mapping[tuple[str, ...], Mlp],
        start: ArrayLike,
        trans: ArrayLike,
        priors: Mapping[tuple[str, ...], ArrayLike],
        max_delay: int,
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        self.coarse_nets = {"waist": nn_waist, "thigh": nn_thigh}
        self.fusions = {tuple(k): v for k, v in fusions.items()}
        self.start = np.asarray(start, float)
        self.trans = np.asarray(trans, float)
        self.priors = {tuple(k): np.asarray(v, float) for k, v in priors.items()}
        self.max_delay = int(max_delay)
        self.meta = dict(meta or {})
        self.features = self.meta.get("features", "raw")
        self._transform = BODY_FEATURE_SETS[self.features][0]

    @property
    def fusion(self) -> Mlp:
        return self.fusions[BODY_LOCATIONS]

    @property
    def prior(self) -> np.ndarray:
        return self.priors[BODY_LOCATIONS]

    @property
    def subsets(self) -> tuple[tuple[str, ...], ...]:
        """The body-node subsets this model decides from (older model files: the pair)."""
        return tuple(self.fusions)

    def subset_of(self, locations: Collection[str]) -> tuple[str, ...]:
        """The largest subset of the nodes ``locations`` this model has a network for, or
        () when it has none (the decoder then gets a flat likelihood)."""
        present = tuple(loc for loc in BODY_LOCATIONS if loc in locations)
        return present if present in self.fusions else ()

    def posterior(
        self, feat_waist: np.ndarray | None = None, feat_thigh: np.ndarray | None = None
    ) -> np.ndarray:
        """Fusion posterior over body activities (W, 6) of window features (W, 11) of the
        nodes that delivered (None for one that did not)."""
        feats = {
            loc: self._transform(f)
            for loc, f in zip(BODY_LOCATIONS, (feat_waist, feat_thigh))
            if f is not None
        }
        subset = tuple(feats)
        coarse = {loc: self.coarse_nets[loc].predict_proba(f) for loc, f in feats.items()}
        return self.fusions[subset].predict_proba(
            fusion_inputs(coarse, feats, subset, self.features)
        )

    def likelihood(
        self, feat_waist: np.ndarray | None = None, feat_thigh: np.ndarray | None = None
    ) -> np.ndarray:
        """HMM observation likelihoods (W, 6), up to a constant per window."""
        subset = tuple(
            loc for loc, f in zip(BODY_LOCATIONS, (feat_waist, feat_thigh)) if f is not None
        )
        return self.posterior(feat_waist, feat_thigh) / self.priors[subset]

    def decoder(self) -> BoundedViterbi:
        return BoundedViterbi(self.start, self.trans, self.max_delay)

    def save(self, path: str | os.PathLike) -> None:
        arrays = {"start": self.start, "trans": self.trans}
        arrays.update(self.coarse_nets["waist"].to_arrays("nn_waist"))
        arrays.update(self.coarse_nets["thigh"].to_arrays("nn_thigh"))
        for subset, net in self.fusions.items():
            arrays["prior" + _suffix(subset)] = self.priors[subset]
            arrays.update(net.to_arrays("fusion" + _suffix(subset)))
        modelfile.save(
            path,
            self.kind,
            arrays,
            dict(
                self.meta,
                max_delay=self.max_delay,
                classes=list(BODY_ACTIVITIES),
                subsets=["+".join(s) for s in self.fusions],
            ),
        )

    @classmethod
    def load(cls, path: str | os.PathLike | None = None) -> "BodyModel":
        path = path or modelfile.model_path(cls.kind)
        arrays, meta = modelfile.load(path, cls.kind)
        if meta.get("features", "raw") not in BODY_FEATURE_SETS:
            raise InputError(
                f"{path}: body features {meta['features']!r} unknown to this "
                f"actimap (it knows {', '.join(BODY_FEATURE_SETS)}); retrain "
                "with actimap train"
            )
        present = [s for s in BODY_SUBSETS if f"fusion{_suffix(s)}.layers" in arrays]
        return cls(
            Mlp.from_arrays(arrays, "nn_waist", COARSE_CLASSES),
            Mlp.from_arrays(arrays, "nn_thigh", COARSE_CLASSES),
            {s: Mlp.from_arrays(arrays, "fusion" + _suffix(s), BODY_ACTIVITIES) for s in present},
            arrays["start"],
            arrays["trans"],
            {s: arrays["prior" + _suffix(s)] for s in present},
            meta["max_delay"],
            meta,
        )
