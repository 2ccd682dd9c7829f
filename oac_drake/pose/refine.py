"""Planar refinement of an object pose on a table (not in paper A): trimmed ICP over (x, y, yaw).

Paper A's hierarchical model gives a pose from a few features; on the sparse, partial stereo
primitives of one view of an object that estimate can be off by centimetres. When both the
reference scene and the new scene have the object **standing on the same table** — the life
cycle's case: the robot learned it as it stood when grasped, a person put it down elsewhere —
the motion between them is a rotation about the vertical plus a horizontal translation, three
numbers. :func:`refine_planar` finds them by trimmed ICP (nearest model point for each scene
point, 2D Procrustes on the closest ``keep`` fraction, repeated), started from the hierarchical
estimate and from ``n_starts`` yaw angles about the scene centroid, and keeps the start whose
result explains the scene best: the fraction of scene points within ``inlier_distance`` of the
moved model, plus — given the object's dense points seen by a depth camera (``extent_points``)
— the fraction of moved model points that fall on that seen extent (within ``extent_distance``
horizontally). The second term settles a few occluded contour points, which alone fit several
poses equally well. No pydrake import.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from oac_drake.errors import InputError


@dataclass(frozen=True)
class PlanarFit:
    """The refined motion T (reference → scene, 4×4), its yaw (deg) and how well it fits."""

    T: np.ndarray
    yaw_deg: float
    inlier_fraction: float        # scene points within inlier_distance of the moved model
    mean_distance: float          # over the kept (trimmed) points (m)
    start: str                    # "estimate" or "yaw <deg>"
    extent_fraction: float = 0.0  # moved model points on the seen extent (if given)


def _T(theta: float, t_xy) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = t_xy
    return T


def _procrustes_2d(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """Rotation angle and translation (2D) minimising Σ‖R a_i + t − b_i‖²."""
    ca, cb = a.mean(0), b.mean(0)
    A, B = a - ca, b - cb
    theta = np.arctan2(np.sum(A[:, 0] * B[:, 1] - A[:, 1] * B[:, 0]),
                       np.sum(A[:, 0] * B[:, 0] + A[:, 1] * B[:, 1]))
    c, s = np.cos(theta), np.sin(theta)
    return float(theta), cb - np.array([[c, -s], [s, c]]) @ ca


def refine_planar(model_ref: np.ndarray, scene: np.ndarray, T_init: np.ndarray | None = None,
                  *, n_starts: int = 12, iterations: int = 30, keep: float = 0.8,
                  inlier_distance: float = 0.005, extent_points: np.ndarray | None = None,
                  extent_distance: float = 0.012) -> PlanarFit:
    """Refine the motion reference → scene of an object on a table (module docstring).

    Args:
        model_ref: (N, 3) model points in the reference scene (W).
        scene: (K, 3) the object's points in the new scene (W).
        T_init: optional initial motion (e.g. paper A's); only its yaw and horizontal
            translation are used.
        extent_points: optional (M, 3) dense points of the object in the new scene (W).
    """
    M = np.asarray(model_ref, float).reshape(-1, 3)
    S = np.asarray(scene, float).reshape(-1, 3)
    if len(M) < 3 or len(S) < 3:
        raise InputError(f"refine_planar: need >= 3 model and scene points, got {len(M)}, "
                         f"{len(S)}")
    tree_cache = {}
    ext = None
    if extent_points is not None and len(extent_points) >= 3:
        ext = cKDTree(np.asarray(extent_points, float).reshape(-1, 3)[:, :2])
    starts = []
    if T_init is not None:
        T0 = np.asarray(T_init, float)
        starts.append(("estimate", float(np.arctan2(T0[1, 0], T0[0, 0])), T0[:2, 3].copy()))
    cm, cs = M[:, :2].mean(0), S[:, :2].mean(0)
    for k in range(int(n_starts)):
        th = 2 * np.pi * k / n_starts
        c, s = np.cos(th), np.sin(th)
        starts.append((f"yaw {np.degrees(th):.0f}", th, cs - np.array([[c, -s], [s, c]]) @ cm))
    best, best_key = None, None
    n_keep = max(3, int(round(keep * len(S))))
    for name, th, t in starts:
        for _ in range(int(iterations)):
            # scene points taken back into the reference frame, matched to the model there
            Tinv = np.linalg.inv(_T(th, t))
            S_ref = S @ Tinv[:3, :3].T + Tinv[:3, 3]
            tree = tree_cache.get("m") or tree_cache.setdefault("m", cKDTree(M))
            d, j = tree.query(S_ref)
            sel = np.argsort(d)[:n_keep]
            th2, t2 = _procrustes_2d(M[j[sel], :2], S[sel, :2])
            if abs(th2 - th) < 1e-6 and np.linalg.norm(t2 - t) < 1e-7:
                th, t = th2, t2
                break
            th, t = th2, t2
        Tinv = np.linalg.inv(_T(th, t))
        d, _ = tree_cache["m"].query(S @ Tinv[:3, :3].T + Tinv[:3, 3])
        inl = float(np.mean(d <= inlier_distance))
        mean_kept = float(np.sort(d)[:n_keep].mean())
        on = 0.0
        if ext is not None:
            T = _T(th, t)
            on = float(np.mean(ext.query((M @ T[:3, :3].T + T[:3, 3])[:, :2])[0]
                               <= extent_distance))
        cand = PlanarFit(_T(th, t), float(np.degrees(th)), inl, mean_kept, name, on)
        key = (round(cand.inlier_fraction + cand.extent_fraction, 6), -cand.mean_distance)
        if best is None or key > best_key:
            best, best_key = cand, key
    return best
