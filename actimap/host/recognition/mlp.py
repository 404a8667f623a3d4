"""Feed-forward network inference in numpy: the networks of paper §4.2.1 at run time.

Training (scikit-learn, ``tools/train.py``) exports the weights; here they are only
multiplied.  A network with no hidden layer is multinomial logistic regression, which the
fusion, spotting and daily stages use.
"""

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike


def softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


class Mlp:
    """Standardise the input, then (affine, ReLU)* and an affine softmax output layer.

    ``mean``/``scale`` (F,) standardise features; ``weights[i]`` (in, out), ``biases[i]``
    (out,).  ``classes`` names the outputs in order.
    """

    def __init__(
        self,
        mean: ArrayLike,
        scale: ArrayLike,
        weights: Sequence[ArrayLike],
        biases: Sequence[ArrayLike],
        classes: Sequence[str],
    ) -> None:
        self.mean = np.asarray(mean, float)
        self.scale = np.asarray(scale, float)
        self.weights = [np.asarray(w, float) for w in weights]
        self.biases = [np.asarray(b, float) for b in biases]
        self.classes = tuple(classes)
        if self.weights[-1].shape[1] != len(self.classes):
            raise ValueError("output layer and class names disagree")

    @property
    def n_inputs(self) -> int:
        return self.weights[0].shape[0]

    def predict_proba(self, x: ArrayLike) -> np.ndarray:
        """Class probabilities (W, C) of feature rows (W, F)."""
        h = (np.asarray(x, float) - self.mean) / self.scale
        for w, b in zip(self.weights[:-1], self.biases[:-1]):
            h = np.maximum(h @ w + b, 0.0)
        return softmax(h @ self.weights[-1] + self.biases[-1])

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """Named arrays for a model file (``models.save``)."""
        out = {
            f"{prefix}.mean": self.mean,
            f"{prefix}.scale": self.scale,
            f"{prefix}.layers": np.array(len(self.weights)),
        }
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            out[f"{prefix}.w{i}"] = w
            out[f"{prefix}.b{i}"] = b
        return out

    @classmethod
    def from_arrays(
        cls, arrays: Mapping[str, np.ndarray], prefix: str, classes: Sequence[str]
    ) -> "Mlp":
        layers = int(arrays[f"{prefix}.layers"])
        return cls(
            arrays[f"{prefix}.mean"],
            arrays[f"{prefix}.scale"],
            [arrays[f"{prefix}.w{i}"] for i in range(layers)],
            [arrays[f"{prefix}.b{i}"] for i in range(layers)],
            classes,
        )
