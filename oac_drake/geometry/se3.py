"""SE(3) helpers on (position, quaternion) arrays, vectorised over particles (numpy and scipy).

A pose ``x = (p, q)`` stands for the rigid transform ``X(v) = R(q) v + p`` (monogram: ``X_AB`` with
``p = p_AB``, ``q`` the rotation of B in A). Arrays: positions ``(..., 3)``, quaternions ``(..., 4)``
in Drake's ``(w, x, y, z)`` order. 4×4 homogeneous matrices are accepted and returned where noted.

Paper A §III-B represents feature poses as particles in SE(3) = R³ × SO(3) with quaternions for the
rotation part; composition, inversion and relative poses below are the operations of its
compatibility potentials ψ_ij (relative poses) and messages (Eq. 2).
"""

from __future__ import annotations

import numpy as np

from oac_drake.errors import InputError
from oac_drake.geometry import quaternion as qt


def compose(p1, q1, p2, q2) -> tuple[np.ndarray, np.ndarray]:
    """``x1 ∘ x2``: (p1 + R(q1) p2, q1 ⊗ q2), broadcasting."""
    return np.asarray(p1, float) + qt.rotate(q1, p2), qt.multiply(q1, q2)


def invert(p, q) -> tuple[np.ndarray, np.ndarray]:
    """``x⁻¹``: (-R(q)ᵀ p, q*)."""
    qi = qt.conjugate(q)
    return -qt.rotate(qi, p), qi


def relative(p1, q1, p2, q2) -> tuple[np.ndarray, np.ndarray]:
    """``x1⁻¹ ∘ x2`` (pose of 2 expressed in the frame of 1), broadcasting."""
    qi = qt.conjugate(q1)
    return qt.rotate(qi, np.asarray(p2, float) - np.asarray(p1, float)), qt.multiply(qi, q2)


def to_matrix(p, q) -> np.ndarray:
    """Homogeneous matrices ``(..., 4, 4)``."""
    p = np.asarray(p, float)
    R = qt.to_matrix(q)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def from_matrix(T) -> tuple[np.ndarray, np.ndarray]:
    """(p, q) of homogeneous matrices ``(..., 4, 4)`` (rotation part must be orthonormal)."""
    M = np.asarray(T, float)
    if M.shape[-2:] != (4, 4):
        raise InputError(f"from_matrix: expected (..., 4, 4) homogeneous matrices, got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise InputError("from_matrix: matrix has NaN/inf entries")
    R = M[..., :3, :3]
    err = np.abs(np.einsum("...ji,...jk->...ik", R, R) - np.eye(3)).max() if R.size else 0.0
    if err > 1e-4:
        raise InputError(f"from_matrix: rotation block is not orthonormal (|RᵀR - I| = {err:.2g})")
    return M[..., :3, 3].copy(), qt.from_matrix(R)


def transform_points(T, pts) -> np.ndarray:
    """Apply a 4×4 transform to ``(N, 3)`` points."""
    T = np.asarray(T, float)
    return np.asarray(pts, float) @ T[:3, :3].T + T[:3, 3]


def make_transform(R=None, p=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def invert_matrix(T) -> np.ndarray:
    T = np.asarray(T, float)
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def mean_pose(p, q, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean pose of particles: mean position and Markley mean rotation."""
    p = np.asarray(p, float).reshape(-1, 3)
    w = np.ones(p.shape[0]) if weights is None else np.asarray(weights, float).reshape(-1)
    if p.shape[0] == 0 or w.sum() <= 0:
        raise InputError("mean_pose: need at least one particle with positive weight")
    return (w[:, None] * p).sum(0) / w.sum(), qt.average(q, w)


def random_pose(rng: np.random.Generator, translation_scale: float = 1.0) -> np.ndarray:
    """A uniformly random rotation with a Gaussian translation (std ``translation_scale``), 4×4."""
    q = qt.random_uniform(1, rng)[0]
    return to_matrix(rng.normal(0.0, translation_scale, 3), q)


def pose_error(T_est, T_true, center=None) -> tuple[float, float]:
    """(translation error, rotation error in degrees) between two 4×4 transforms.

    The translation error is measured at ``center`` (default the origin): ``|T_est c - T_true c|``,
    which is the distance between the translation parts when ``c = 0`` (paper A §V).
    """
    A = np.asarray(T_est, float)
    B = np.asarray(T_true, float)
    c = np.zeros(3) if center is None else np.asarray(center, float)
    te = float(np.linalg.norm(transform_points(A, c[None])[0] - transform_points(B, c[None])[0]))
    re = float(qt.distance_deg(qt.from_matrix(A[:3, :3]), qt.from_matrix(B[:3, :3])))
    return te, re
