"""Small synthetic primitive objects shared by several tests (not a test module)."""
from __future__ import annotations

import numpy as np

from oac_drake.perception.types import Primitives3D


def four_contour_object(seed: int = 4) -> Primitives3D:
    """Four straight contours of different colours, 12 primitives each (frame O)."""
    rng = np.random.default_rng(seed)
    parts = []
    for k, col in enumerate(((0.9, 0.1, 0.1), (0.1, 0.8, 0.2), (0.1, 0.2, 0.9), (0.9, 0.9, 0.1))):
        t = np.linspace(-0.03, 0.03, 12)
        d = np.array([np.cos(k * 0.8), np.sin(k * 0.8), 0.2 * k])
        d /= np.linalg.norm(d)
        X = np.array([0.04 * np.cos(k * 1.6), 0.04 * np.sin(k * 1.6), 0.01 * k]) + t[:, None] * d
        C = np.zeros((12, 3, 3))
        C[:, 0], C[:, 1], C[:, 2] = 0.1, col, col
        parts.append(Primitives3D(X + rng.normal(0, 1e-4, X.shape), np.tile(d, (12, 1)),
                                  np.full(12, np.pi / 2), C, np.ones(12), np.full(12, 0.005), "O"))
    return Primitives3D.concatenate(parts)
