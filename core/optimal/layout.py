"""The NLP's stages: where the collocation points of a stage lie and how its integral is taken.

K collocation points per stage (odd), equally spaced from its start to its end.
"""

from __future__ import annotations

import numpy as np


def collocation_fractions(K: int) -> np.ndarray:
    """K equally spaced collocation points of a stage, as fractions of its duration."""
    return np.linspace(0.0, 1.0, K)


def simpson_weights(K: int) -> np.ndarray:
    """Composite Simpson weights (K,) on K (odd) equally spaced points of [0, 1]."""
    w = np.ones(K)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return w / (3.0 * (K - 1))
