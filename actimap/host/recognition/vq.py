"""Vector quantisation: hand vectors to symbols for the discrete gesture HMMs (§4.2.2)."""

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike


class Codebook:
    """Nearest-centre coding after standardisation (``mean``, ``scale`` (d,), ``centres`` (K, d))."""

    def __init__(self, centres: ArrayLike, mean: ArrayLike, scale: ArrayLike) -> None:
        self.centres = np.asarray(centres, float)
        self.mean = np.asarray(mean, float)
        self.scale = np.asarray(scale, float)
        self._centre_sq = (self.centres**2).sum(axis=1)

    @property
    def size(self) -> int:
        return self.centres.shape[0]

    def encode(self, vectors: ArrayLike) -> np.ndarray:
        """Symbol (n,) of each vector (n, d): index of the nearest centre."""
        z = (np.asarray(vectors, float) - self.mean) / self.scale
        if z.ndim == 1:
            z = z[None]
        dist = self._centre_sq[None] - 2.0 * z @ self.centres.T
        return np.argmin(dist, axis=1)

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {
            f"{prefix}.centres": self.centres,
            f"{prefix}.mean": self.mean,
            f"{prefix}.scale": self.scale,
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], prefix: str) -> "Codebook":
        return cls(arrays[f"{prefix}.centres"], arrays[f"{prefix}.mean"], arrays[f"{prefix}.scale"])
