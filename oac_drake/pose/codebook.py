"""Codebook of primitive features (paper A §II-C, first step of model construction).

Observations are clustered in *appearance space*; each cluster centre is a *codebook vector* that
tags one primitive feature, and an observation is bound to the primitive feature of its nearest
codebook vector. §V of the paper bypasses this step by giving class labels directly; so does
:meth:`oac_drake.pose.model.HierarchicalModel.fit` when ``classes`` are given.

For 3D primitives of paper E (:class:`oac_drake.perception.types.Primitives3D`) the appearance
vector is :func:`primitive_appearance`: the mean colours on the two sides and in the middle of the
edge plus (cos ω, sin ω) of the phase ω (side colours sorted so that the vector does not depend on
the sign of the tangent).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.errors import InputError


@dataclass(frozen=True)
class AppearanceCodebook:
    """k-means codebook in appearance space: ``centers`` (C, D), standardisation ``mean``/``scale``."""

    centers: np.ndarray
    mean: np.ndarray
    scale: np.ndarray

    @property
    def n_classes(self) -> int:
        return int(self.centers.shape[0])

    @staticmethod
    def fit(appearance, n_classes: int, seed: int = 0) -> "AppearanceCodebook":
        """Cluster ``appearance`` (N, D) into ``n_classes`` codebook vectors (k-means, seeded)."""
        from sklearn.cluster import KMeans

        A = _check(appearance, "appearance")
        n_classes = int(n_classes)
        if n_classes < 1:
            raise InputError(f"AppearanceCodebook: n_classes must be >= 1, got {n_classes}")
        if A.shape[0] < n_classes:
            raise InputError(f"AppearanceCodebook: {A.shape[0]} observations cannot make "
                             f"{n_classes} classes; give at least n_classes observations")
        mean = A.mean(0)
        scale = A.std(0)
        scale = np.where(scale > 1e-9, scale, 1.0)
        Z = (A - mean) / scale
        km = KMeans(n_clusters=n_classes, n_init=4, random_state=int(seed)).fit(Z)
        return AppearanceCodebook(km.cluster_centers_ * scale + mean, mean, scale)

    def predict(self, appearance) -> np.ndarray:
        """Class label (index of the nearest codebook vector) of each observation, (N,) int."""
        A = _check(appearance, "appearance", self.centers.shape[1])
        Z = (A - self.mean) / self.scale
        C = (self.centers - self.mean) / self.scale
        d2 = (Z * Z).sum(1)[:, None] + (C * C).sum(1)[None] - 2 * Z @ C.T
        return np.argmin(d2, axis=1).astype(int)


def _check(a, name: str, d: int | None = None) -> np.ndarray:
    A = np.asarray(a, float)
    if A.ndim != 2 or (d is not None and A.shape[1] != d):
        want = f"(N, {d})" if d is not None else "(N, D)"
        raise InputError(f"{name}: expected shape {want}, got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise InputError(f"{name}: expected finite values, got NaN/inf")
    return A


def primitive_appearance(primitives) -> np.ndarray:
    """(N, 11) appearance vectors of :class:`Primitives3D`: sorted side colours, middle, phase.

    ``[min-side RGB, max-side RGB, middle RGB, cos ω, sin ω]`` where the two side colours are
    ordered by luminance so that flipping the tangent (which swaps left and right) leaves the
    vector unchanged.
    """
    col = np.asarray(primitives.color, float)
    lum = col[:, :, :] @ np.array([0.299, 0.587, 0.114])
    swap = lum[:, 0] > lum[:, 2]
    lo = np.where(swap[:, None], col[:, 2], col[:, 0])
    hi = np.where(swap[:, None], col[:, 0], col[:, 2])
    ph = np.asarray(primitives.phase, float)
    return np.concatenate([lo, hi, col[:, 1], np.cos(ph)[:, None], np.sin(ph)[:, None]], axis=1)
