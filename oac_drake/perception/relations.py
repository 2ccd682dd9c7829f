"""Perceptual relations between primitives (paper E §2.2, Fig. 2; after Kalkan et al.).

All relations are vectorised over pairs; pairs come from scipy KD-tree neighbourhoods, never
from a Python loop over primitives.

* **Co-planarity** (Fig. 2b): Π_i and Π_j are co-planar iff their orientation vectors lie on one
  plane. With t_i, t_j the unit tangents and d̂ the unit vector joining the positions, the plane
  normal is ``n = t_i × t_j`` when the tangents are not parallel, else ``n = t_i × d̂``
  (two parallel lines span a plane unless they are collinear); the co-planarity error is the
  largest out-of-plane sine ``max(|t_i·n|, |t_j·n|, |d̂·n|)``. Used by the EGAs (§3.1, Eq. 3).
* **Collinearity / good continuation** (Fig. 2a): computed on the 2D projections π_i, π_j
  ("due to uncertainty in the 3D reconstruction"): the angles α_i, α_j between each tangent and
  the line joining the two positions; collinear iff both are small. Collinear groups are the
  connected components of the collinearity graph (§3.2: one EGA per group is tested).
* **Co-colority** (Fig. 2c): the colours of the sides of π_i and π_j that *face each other* are
  equal (2D projections again).
* **Rigid body motion** ``Π^{t+1} = RBM(Π^t)``: position and orientation transformed
  analytically, phase and colour constant; :func:`project_primitives` maps the prediction into
  a camera (paper E §4.1).

Colour sides of a 3D primitive: the 2D tangent of its projection (direction of the projected
Θ) has the "left" colour at ``-n`` and the "right" one at ``+n``, n = (-sin θ, cos θ). When the
projected direction points into (-π, 0] it is flipped to θ ∈ [0, π): then the sides swap and the
step phase changes sign (:func:`project_primitives_2d` does this).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from oac_drake.errors import InputError
from oac_drake.perception.types import (CameraCalibration, Primitives2D, Primitives3D,
                                        StereoCalibration)

__all__ = ["coplanar_pairs", "coplanarity", "collinearity", "collinear_pairs_2d",
           "collinear_groups", "cocolority", "cocolor_distance", "rbm_predict",
           "project_primitives", "project_primitives_2d"]


def _check_p3(P, name="P") -> Primitives3D:
    if not isinstance(P, Primitives3D):
        raise InputError(f"{name}: expected Primitives3D, got {type(P).__name__}")
    return P


def _pairs_array(pairs, n: int, name="pairs") -> np.ndarray:
    a = np.asarray(pairs)
    if a.size == 0:
        return np.zeros((0, 2), np.intp)
    if a.ndim != 2 or a.shape[1] != 2 or not np.issubdtype(a.dtype, np.integer):
        raise InputError(f"{name}: expected an (M, 2) integer array, got {a.shape} {a.dtype}")
    if a.min() < 0 or a.max() >= n:
        raise InputError(f"{name}: indices must be in [0, {n}), got [{a.min()}, {a.max()}]")
    return a.astype(np.intp)


# ------------------------------------------------------------------ co-planarity
def _norm(v):
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def coplanarity(X_i, t_i, X_j, t_j, min_span_deg: float = 10.0):
    """Plane normal (M, 3) and co-planarity error (M,) (largest out-of-plane sine) of pairs.

    With n = t_i × t_j the tangents lie in the plane exactly and the error is |d̂·n|; with
    n = t_i × d̂ (near-parallel tangents) it is |t_j·n|. The error is ``inf`` where no plane is
    defined (collinear primitives).
    """
    X_i, t_i, X_j, t_j = (np.asarray(a, float).reshape(-1, 3) for a in (X_i, t_i, X_j, t_j))
    d = X_j - X_i
    dn = _norm(d)
    dh = d / np.maximum(dn, 1e-12)[:, None]
    s_min = np.sin(np.radians(min_span_deg))
    c = np.cross(t_i, t_j)
    cn = _norm(c)
    use_tangents = cn >= s_min
    n = c / np.maximum(cn, 1e-12)[:, None]
    err = np.abs(np.einsum("ij,ij->i", dh, n))
    par = np.flatnonzero(~use_tangents)
    undefined = dn < 1e-12
    if len(par):
        c2 = np.cross(t_i[par], dh[par])
        c2n = _norm(c2)
        n2 = c2 / np.maximum(c2n, 1e-12)[:, None]
        n[par] = n2
        err[par] = np.abs(np.einsum("ij,ij->i", t_j[par], n2))
        undefined[par] |= c2n < s_min
    err[undefined] = np.inf
    return n, err


def coplanar_pairs(P: Primitives3D, max_distance: float = 0.1, min_distance: float = 0.01,
                   max_angle_deg: float = 10.0, min_span_deg: float = 10.0,
                   up=(0.0, 0.0, 1.0), max_pairs: int | None = None):
    """Co-planar pairs of 3D primitives within ``max_distance`` of each other (paper E §2.2).

    Args:
        P: 3D primitives.
        max_distance, min_distance: distance range of the pair (m); neighbourhoods by KD-tree.
        max_angle_deg: tolerance on the out-of-plane angle of t_i, t_j and the joining line.
        min_span_deg: tangents closer than this to parallel use the joining line for the plane;
            pairs that are collinear within it define no plane and are rejected.
        up: normals are oriented with ``n · up >= 0``.
        max_pairs: keep only the best-scoring ones.

    Returns:
        ``pairs`` (M, 2) int (i < j), ``normals`` (M, 3) unit plane normals, ``scores`` (M,) in
        (0, 1] (1 = exactly co-planar).
    """
    P = _check_p3(P)
    if not (np.isfinite(max_distance) and max_distance > 0 and 0 <= min_distance < max_distance):
        raise InputError(f"coplanar_pairs: need 0 <= min_distance < max_distance, got "
                         f"{min_distance}, {max_distance}")
    if not 0 < max_angle_deg < 90:
        raise InputError(f"coplanar_pairs: max_angle_deg must be in (0, 90), got {max_angle_deg}")
    empty = (np.zeros((0, 2), np.intp), np.zeros((0, 3)), np.zeros(0))
    if len(P) < 2:
        return empty
    tree = cKDTree(P.X)
    pairs = tree.query_pairs(r=float(max_distance), output_type="ndarray")
    if len(pairs) == 0:
        return empty
    i, j = pairs[:, 0], pairs[:, 1]
    if min_distance > 0:
        close = tree.query_pairs(r=float(min_distance), output_type="ndarray")
        if len(close):
            n_ = len(P)
            drop = np.isin(i * n_ + j, close[:, 0] * n_ + close[:, 1])
            i, j = i[~drop], j[~drop]
    n, err = coplanarity(P.X[i], P.direction[i], P.X[j], P.direction[j], min_span_deg)
    tol = np.sin(np.radians(max_angle_deg))
    ok = err <= tol
    i, j, n, err = i[ok], j[ok], n[ok], err[ok]
    up = np.asarray(up, float)
    n = np.where((n @ up < 0)[:, None], -n, n)
    scores = 1.0 - err / tol
    scores = np.maximum(scores, 1e-9)
    out = np.stack([i, j], axis=1)
    order = np.lexsort((j, i))
    out, n, scores = out[order], n[order], scores[order]
    if max_pairs is not None and len(out) > max_pairs:
        best = np.sort(np.argsort(-scores, kind="stable")[: int(max_pairs)])
        out, n, scores = out[best], n[best], scores[best]
    return out, n, scores


# ------------------------------------------------------------------ projections
def _cams(cameras) -> list[CameraCalibration]:
    if isinstance(cameras, CameraCalibration):
        return [cameras]
    if isinstance(cameras, StereoCalibration):
        return [cameras.left, cameras.right]
    if isinstance(cameras, Sequence) and cameras and all(isinstance(c, CameraCalibration)
                                                         for c in cameras):
        return list(cameras)
    raise InputError("cameras: expected a CameraCalibration, a StereoCalibration or a list of "
                     f"CameraCalibration, got {type(cameras).__name__}")


def _project_full(P: Primitives3D, cam: CameraCalibration):
    if P.frame != "W":
        raise InputError(f"project_primitives: primitives must be in frame 'W' (the cameras' "
                         f"X_WC), got frame {P.frame!r}")
    uv, depth = cam.project(P.X)
    step = np.maximum(1e-3 * np.abs(depth), 1e-6)[:, None]
    uv2, _ = cam.project(P.X + step * P.direction)
    dt = uv2 - uv
    ang = np.arctan2(dt[:, 1], dt[:, 0])
    ang = np.where(np.isfinite(ang), ang, 0.0)
    return uv, ang, depth


def project_primitives(P: Primitives3D, cam: CameraCalibration):
    """Project 3D primitives (frame "W") into a camera (paper E §4.1).

    Returns ``uv`` (N, 2) pixels, ``theta`` (N,) tangent angle in [0, π) of the projected Θ, and
    ``depth`` (N,) z in the camera frame (<= 0: behind the camera).
    """
    P = _check_p3(P)
    if not isinstance(cam, CameraCalibration):
        raise InputError(f"cam: expected CameraCalibration, got {type(cam).__name__}")
    uv, ang, depth = _project_full(P, cam)
    return uv, np.mod(ang, np.pi), depth


def project_primitives_2d(P: Primitives3D, cam: CameraCalibration,
                          size: float | np.ndarray = 7.0) -> Primitives2D:
    """The 2D primitives a camera should see for 3D primitives ``P``: projected position and
    orientation, the colour sides swapped and the phase negated where the projected tangent had
    to be flipped into [0, π), zero flow, the given patch size, energy = confidence."""
    P = _check_p3(P)
    uv, ang, depth = _project_full(P, cam)
    flip = np.mod(ang, 2 * np.pi) >= np.pi
    theta = np.mod(ang, np.pi)
    color = P.color.copy()
    color[flip] = color[flip][:, ::-1]
    phase = np.where(flip, -P.phase, P.phase)
    phase = np.angle(np.exp(1j * phase))
    uv = np.where(np.isfinite(uv), uv, -1e9)
    size_arr = np.broadcast_to(np.asarray(size, float), (len(P),)).copy()
    return Primitives2D(uv, theta, phase, color, np.zeros_like(uv), size_arr,
                        P.confidence.copy())


# ------------------------------------------------------------------ collinearity
def _unit_angle_to_line(theta, d):
    """Angle in [0, π/2] between a tangent direction theta and the 2D vectors d."""
    t = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    dn = np.linalg.norm(d, axis=-1)
    c = np.abs(np.sum(t * d, axis=-1)) / np.maximum(dn, 1e-12)
    return np.arccos(np.clip(c, 0.0, 1.0))


def collinearity(x_i, theta_i, x_j, theta_j, sigma_deg: float = 10.0):
    """Good-continuation score of 2D primitive pairs (paper E Fig. 2a).

    ``α_i`` and ``α_j`` are the angles between each tangent and the line joining the two
    positions; the score ``exp(-(α_i² + α_j²) / (2 σ²))`` is 1 for two primitives on one straight
    line and falls off for parallel offset or crossing edges.

    Returns ``(score (M,), max_angle (M,) = max(α_i, α_j) in radians)``.
    """
    x_i, x_j = np.asarray(x_i, float).reshape(-1, 2), np.asarray(x_j, float).reshape(-1, 2)
    theta_i, theta_j = np.asarray(theta_i, float).ravel(), np.asarray(theta_j, float).ravel()
    d = x_j - x_i
    a_i = _unit_angle_to_line(theta_i, d)
    a_j = _unit_angle_to_line(theta_j, d)
    s = np.radians(sigma_deg)
    score = np.exp(-(a_i ** 2 + a_j ** 2) / (2 * s * s))
    return score, np.maximum(a_i, a_j)


def collinear_pairs_2d(P: Primitives2D, max_gap_px: float | None = None,
                       max_angle_deg: float = 15.0):
    """Pairs (M, 2) of 2D primitives closer than ``max_gap_px`` (default 2 ρ) that are collinear
    (both tangents within ``max_angle_deg`` of the joining line), and their scores."""
    if not isinstance(P, Primitives2D):
        raise InputError(f"P: expected Primitives2D, got {type(P).__name__}")
    if len(P) < 2:
        return np.zeros((0, 2), np.intp), np.zeros(0)
    gap = float(max_gap_px) if max_gap_px is not None else 2.0 * float(np.median(P.size))
    pairs = cKDTree(P.x).query_pairs(r=gap, output_type="ndarray").astype(np.intp)
    if len(pairs) == 0:
        return np.zeros((0, 2), np.intp), np.zeros(0)
    i, j = pairs[:, 0], pairs[:, 1]
    score, amax = collinearity(P.x[i], P.theta[i], P.x[j], P.theta[j])
    ok = amax <= np.radians(max_angle_deg)
    return pairs[ok], score[ok]


def collinear_groups(P: Primitives3D, cameras, max_gap_px: float = 14.0,
                     max_angle_deg: float = 15.0, max_gap_3d: float = 0.02,
                     min_group_size: int = 2) -> np.ndarray:
    """Collinear groups (contours) of 3D primitives via good continuation of their 2D
    projections in every given camera (paper E §2.2, §3.2).

    Two primitives are linked when, in every camera, both project in front of it, their image
    distance is at most ``max_gap_px`` and both tangents are within ``max_angle_deg`` of the
    joining line; and their 3D distance is at most ``max_gap_3d`` (m) so that contours at
    different depths that line up in the image are not merged. Groups are the connected
    components of the links.

    Returns:
        labels (N,) int: group id >= 0, or -1 for primitives in no group of ``min_group_size``.
    """
    P = _check_p3(P)
    cams = _cams(cameras)
    n = len(P)
    if n == 0:
        return np.zeros(0, int)
    pairs = cKDTree(P.X).query_pairs(r=float(max_gap_3d), output_type="ndarray").astype(np.intp)
    labels = -np.ones(n, int)
    if len(pairs) == 0:
        return labels
    ok = np.ones(len(pairs), bool)
    tol = np.radians(max_angle_deg)
    for cam in cams:
        uv, theta, depth = project_primitives(P, cam)
        i, j = pairs[:, 0], pairs[:, 1]
        front = (depth[i] > 0) & (depth[j] > 0)
        gap = np.linalg.norm(uv[j] - uv[i], axis=1)
        _, amax = collinearity(uv[i], theta[i], uv[j], theta[j])
        ok &= front & (gap <= max_gap_px) & (amax <= tol)
    pairs = pairs[ok]
    if len(pairs) == 0:
        return labels
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    counts = np.bincount(comp)
    big = counts[comp] >= int(min_group_size)
    _, relabel = np.unique(comp[big], return_inverse=True)
    labels[big] = relabel.reshape(-1)
    return labels


# ------------------------------------------------------------------ co-colority
def cocolor_distance(P, pairs, camera: CameraCalibration | None = None) -> np.ndarray:
    """Mean absolute RGB difference (M,) between the sides of π_i and π_j facing each other.

    ``P`` is :class:`Primitives2D`, or :class:`Primitives3D` with a ``camera`` to project into
    (co-colority is computed on the 2D projections, paper E §2.2).
    """
    if isinstance(P, Primitives3D):
        if camera is None:
            raise InputError("cocolority: a camera is needed to relate 3D primitives' colour sides")
        P2 = project_primitives_2d(P, camera)
    elif isinstance(P, Primitives2D):
        P2 = P
    else:
        raise InputError(f"P: expected Primitives2D or Primitives3D, got {type(P).__name__}")
    pr = _pairs_array(pairs, len(P2))
    if len(pr) == 0:
        return np.zeros(0)
    i, j = pr[:, 0], pr[:, 1]
    d = P2.x[j] - P2.x[i]
    n_i = np.stack([-np.sin(P2.theta[i]), np.cos(P2.theta[i])], axis=1)
    n_j = np.stack([-np.sin(P2.theta[j]), np.cos(P2.theta[j])], axis=1)
    side_i = np.where(np.sum(d * n_i, axis=1) > 0, 2, 0)     # side of i facing j
    side_j = np.where(np.sum(-d * n_j, axis=1) > 0, 2, 0)    # side of j facing i
    ci = P2.color[i, side_i]
    cj = P2.color[j, side_j]
    return np.abs(ci - cj).mean(axis=1)


def cocolority(P, pairs, camera: CameraCalibration | None = None,
               threshold: float = 0.12) -> np.ndarray:
    """Co-colority (paper E §2.2, Fig. 2c): (M,) bool, True where the sides of the two primitives
    facing each other have the same colour (mean abs RGB difference <= ``threshold``)."""
    if not 0 < threshold:
        raise InputError(f"cocolority: threshold must be positive, got {threshold}")
    return cocolor_distance(P, pairs, camera) <= threshold


# ------------------------------------------------------------------ rigid body motion
def rbm_predict(P: Primitives3D, X_AB, new_frame: str | None = None) -> Primitives3D:
    """Rigid-body-motion prediction Π^{t+1} = RBM(Π^t) (paper E §2.2, §4.1).

    Positions and orientations are transformed by the 4×4 rigid transform ``X_AB``; phase,
    colour, confidence and length are kept constant (paper E: "phase and colour can be
    approximated to be constant"). ``X_AB`` is either a motion expressed in P's frame (then the
    result stays in that frame, the default) or a change of frame B → A with ``new_frame="A"``.
    """
    P = _check_p3(P)
    T = np.asarray(X_AB, float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"rbm_predict: X_AB must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError("rbm_predict: X_AB rotation block is not a proper rotation")
    return P.transformed(T, P.frame if new_frame is None else new_frame)
