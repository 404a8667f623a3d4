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
"""

import numpy as np

from actimap.host.recognition import modelfile
from actimap.host.recognition.features import BODY_DRIFT, BODY_MEAN
from actimap.host.recognition.mlp import Mlp
from actimap.host.recognition.viterbi import BoundedViterbi
from actimap.host.recognition.vocabulary import BODY_ACTIVITIES, COARSE_CLASSES


def fusion_inputs(coarse_waist, coarse_thigh, feat_waist, feat_thigh):
    """Fusion network input (W, 18): both coarse posteriors, postures and posture changes."""
    return np.concatenate([coarse_waist, coarse_thigh,
                           feat_waist[:, BODY_MEAN], feat_thigh[:, BODY_MEAN],
                           feat_waist[:, BODY_DRIFT], feat_thigh[:, BODY_DRIFT]], axis=1)


class BodyModel:
    """The trained body recogniser; see the module docstring.

    ``start``/``trans`` are the HMM's probabilities over ``BODY_ACTIVITIES`` per hop,
    ``prior`` the class frequencies the fusion network was trained under, ``max_delay``
    the decoder's bound in hops.
    """

    kind = "body"

    def __init__(self, nn_waist, nn_thigh, fusion, start, trans, prior, max_delay, meta=None):
        self.nn_waist = nn_waist
        self.nn_thigh = nn_thigh
        self.fusion = fusion
        self.start = np.asarray(start, float)
        self.trans = np.asarray(trans, float)
        self.prior = np.asarray(prior, float)
        self.max_delay = int(max_delay)
        self.meta = dict(meta or {})

    def coarse(self, feat_waist, feat_thigh):
        """Coarse-class posteriors (W, 3) of each sensor."""
        return self.nn_waist.predict_proba(feat_waist), self.nn_thigh.predict_proba(feat_thigh)

    def posterior(self, feat_waist, feat_thigh):
        """Fusion posterior over body activities (W, 6) of window features (W, 11) each."""
        cw, ct = self.coarse(feat_waist, feat_thigh)
        return self.fusion.predict_proba(fusion_inputs(cw, ct, feat_waist, feat_thigh))

    def likelihood(self, feat_waist, feat_thigh):
        """HMM observation likelihoods (W, 6), up to a constant per window."""
        return self.posterior(feat_waist, feat_thigh) / self.prior

    def decoder(self):
        return BoundedViterbi(self.start, self.trans, self.max_delay)

    def save(self, path):
        arrays = {"start": self.start, "trans": self.trans, "prior": self.prior}
        arrays.update(self.nn_waist.to_arrays("nn_waist"))
        arrays.update(self.nn_thigh.to_arrays("nn_thigh"))
        arrays.update(self.fusion.to_arrays("fusion"))
        modelfile.save(path, self.kind, arrays, dict(self.meta, max_delay=self.max_delay,
                                                     classes=list(BODY_ACTIVITIES)))

    @classmethod
    def load(cls, path=None):
        arrays, meta = modelfile.load(path or modelfile.model_path(cls.kind), cls.kind)
        return cls(Mlp.from_arrays(arrays, "nn_waist", COARSE_CLASSES),
                   Mlp.from_arrays(arrays, "nn_thigh", COARSE_CLASSES),
                   Mlp.from_arrays(arrays, "fusion", BODY_ACTIVITIES),
                   arrays["start"], arrays["trans"], arrays["prior"], meta["max_delay"], meta)
