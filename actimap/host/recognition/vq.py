"""Vector quantisation: hand vectors to symbols for the discrete gesture HMMs (§4.2.2)."""

import numpy as np


class Codebook:
    """Nearest-centre coding after standardisation (``mean``, ``scale`` (d,), ``centres`` (K, d))."""

    def __init__(self, centres, mean, scale) -> None:
        self.centres = np.asarray(centres, float)
        self.mean = np.asarray(mean, float)
        self.scale = np.asarray(scale, float)
        self._centre_sq = (self.centres ** 2).sum(axis=1)

    @property
    def size(self):
        return self.centres.shape[0]

    def encode(self, vectors):
        """Symbol (n,) of each vector (n, d): index of the nearest centre."""
        z = (np.asarray(vectors, float) - self.mean) / self.scale
        if z.ndim == 1:
            z = z[None]
        dist = self._centre_sq[None] - 2.0 * z @ self.centres.T
        return np.argmin(dist, axis=1)

    def to_arrays(self, prefix):
        return {f"{prefix}.centres": self.centres, f"{prefix}.mean": self.mean,
                f"{prefix}.scale": self.scale}

    @classmethod
    def from_arrays(cls, arrays, prefix):
        return cls(arrays[f"{prefix}.centres"], arrays[f"{prefix}.mean"], arrays[f"{prefix}.scale"])
