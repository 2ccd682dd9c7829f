"""Grasp quality of a parallel-jaw grasp: epsilon (Ferrari-Canny, L1) and the L1 GWS volume.

Paper C §VI-A evaluates every box grasp with GraspIt!'s two measures EPS_L1 and VOL_L1. Both are
defined on the L1 grasp wrench space (Ferrari & Canny 1992): the convex hull of the primitive
wrenches of all contact friction cones, each cone linearised by ``cone_edges`` edges with unit
normal force and friction coefficient ``mu`` (default mu = 0.5, 4 edges: a friction pyramid;
more edges cost a much larger 6D hull):

    w_ij = [ f_ij ;  (p_i - c) x f_ij / r ],   f_ij = n_i + mu (cos phi_j t1_i + sin phi_j t2_i)

with c the object's centroid and r its largest distance from c (so torques are in the same
unit as forces, as GraspIt! does). epsilon is the radius of the largest origin-centred ball in
the hull (0 if the origin is not strictly inside, i.e. no force closure); the volume is the hull's
6D volume.

Contacts of the closing PG 70 (:func:`parallel_jaw_contacts`): the object points between the
jaws in the pads' footprint (|x| <= finger width/2, |z| <= pad depth/2 in G), the first points
each pad meets while closing along y (the extreme y on each side) and all points within
``patch_tol`` of them (the compliant contact patch), reduced to the corners of the patch. The
contact normal of a patch is the mean of the object's surface normals there (estimated by PCA
over the ``k`` nearest points, oriented along the pad's push), so a pad on a slanted surface
(a cone, a tangent grazing contact) gets the slanted normal and the friction cone decides
whether it holds; with no normals given the pad normal is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from oac_drake.errors import InputError

DEFAULT_MU = 0.5
CONE_EDGES = 4


@dataclass(frozen=True)
class GraspQuality:
    """epsilon and volume of the L1 GWS, the number of contacts, whether the grasp is force
    closure, and the squeeze angle: the largest angle (rad) between a pad's contact normal and
    the closing axis; above atan(mu) the squeeze itself pushes the object out of that pad."""

    epsilon: float
    volume: float
    num_contacts: int
    force_closure: bool
    squeeze_angle: float = float("nan")


def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def contact_wrenches(p: np.ndarray, n: np.ndarray, center: np.ndarray, torque_radius: float,
                     mu: float = DEFAULT_MU, cone_edges: int = CONE_EDGES,
                     torsion: float = 0.0) -> np.ndarray:
    """Primitive wrenches (K * cone_edges [* 2], 6) of K point contacts at ``p`` with inward unit
    normals ``n`` (the direction the finger pushes the object). ``torsion`` > 0 adds a soft-finger
    torsional friction moment +-torsion * |f_n| about the normal to every cone edge (m)."""
    p = np.asarray(p, float).reshape(-1, 3)
    n = np.asarray(n, float).reshape(-1, 3)
    if len(p) != len(n):
        raise InputError(f"contact_wrenches: {len(p)} points but {len(n)} normals")
    if mu < 0:
        raise InputError(f"mu: expected a friction coefficient >= 0, got {mu}")
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = _tangent_basis(n)
    phi = 2 * np.pi * np.arange(cone_edges) / cone_edges
    f = (n[:, None, :] + mu * (np.cos(phi)[None, :, None] * t1[:, None, :]
                               + np.sin(phi)[None, :, None] * t2[:, None, :]))  # (K, E, 3)
    r = np.asarray(p - center)[:, None, :]
    rr = max(float(torque_radius), 1e-12)
    tau = np.cross(np.broadcast_to(r, f.shape), f) / rr
    w = np.concatenate([f, tau], axis=-1)
    if torsion > 0:
        t_n = (torsion / rr) * n[:, None, :]
        dt = np.concatenate([np.zeros_like(f), np.broadcast_to(t_n, f.shape)], -1)
        w = np.concatenate([w + dt, w - dt], axis=1)
    return w.reshape(-1, 6)


def l1_gws_quality(wrenches: np.ndarray) -> tuple[float, float]:
    """(epsilon, volume) of the convex hull of ``wrenches`` (M, 6); (0, 0) when degenerate."""
    w = np.asarray(wrenches, float)
    if len(w) < 7:
        return 0.0, 0.0
    try:
        hull = ConvexHull(w)
    except (QhullError, ValueError):
        return 0.0, 0.0
    offsets = hull.equations[:, -1]  # n.x + d <= 0 inside; origin distance = -d
    eps = float(np.min(-offsets))
    return (eps if eps > 1e-12 else 0.0), float(hull.volume)


def estimate_normals(points: np.ndarray, k: int = 12) -> np.ndarray:
    """Unoriented unit surface normals (N, 3) of a point set by PCA of the ``k`` nearest points."""
    from scipy.spatial import cKDTree

    p = np.asarray(points, float)
    k = int(min(k, len(p)))
    if k < 3:
        return np.tile([0.0, 0.0, 1.0], (len(p), 1))
    _, idx = cKDTree(p).query(p, k=k)
    nb = p[idx] - p[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vec = np.linalg.eigh(cov)
    return vec[:, :, 0]


def parallel_jaw_contacts(p_G: np.ndarray, opening: float, pad_half_x: float,
                          pad_half_z: float, patch_tol: float = 0.002, max_per_pad: int = 6,
                          normals_G: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray] | None:
    """Contact points and inward normals (in G) of the two pads closing on points ``p_G``
    starting from jaw width ``opening``; None if a pad touches nothing."""
    p = np.asarray(p_G, float)
    m = ((np.abs(p[:, 0]) <= pad_half_x) & (np.abs(p[:, 2]) <= pad_half_z)
         & (np.abs(p[:, 1]) <= 0.5 * opening))
    q = p[m]
    if len(q) == 0:
        return None
    qn = None if normals_G is None else np.asarray(normals_G, float)[m]
    pts, nrm = [], []
    for side in (+1, -1):  # +y pad pushes towards -y and vice versa
        y = side * q[:, 1]
        top = y.max()
        sel = y >= top - patch_tol
        patch = q[sel]
        push = np.array([0.0, -float(side), 0.0])
        if qn is None:
            n_patch = push
        else:
            nn = qn[sel]
            nn = nn * np.where(nn @ push < 0, -1.0, 1.0)[:, None]
            n_patch = nn.sum(axis=0)
            n_patch = n_patch / max(np.linalg.norm(n_patch), 1e-12)
        if len(patch) > max_per_pad:
            xz = patch[:, [0, 2]]
            # the patch corners: extremes along 8 directions in the pad plane
            ang = np.linspace(0, 2 * np.pi, max_per_pad, endpoint=False)
            d = np.stack([np.cos(ang), np.sin(ang)], 1)
            idx = np.unique(np.argmax(xz @ d.T, axis=0))
            patch = patch[idx]
        pts.append(patch)
        nrm.append(np.tile(n_patch, (len(patch), 1)))
    return np.vstack(pts), np.vstack(nrm)


def grasp_quality(points_W: np.ndarray, X_WG: np.ndarray, opening: float, pad_half_x: float,
                  pad_half_z: float, mu: float = DEFAULT_MU, center_W: np.ndarray | None = None,
                  torque_radius: float | None = None, patch_tol: float = 0.002,
                  normals_W: np.ndarray | None = None, torsion: float = 0.0) -> GraspQuality:
    """epsilon and volume of the L1 GWS for the PG 70 closing at pose ``X_WG`` on the object
    points ``points_W`` (optional surface normals ``normals_W``, see :func:`estimate_normals`)."""
    pts = np.asarray(points_W, float)
    X = np.asarray(X_WG, float)
    c = pts.mean(axis=0) if center_W is None else np.asarray(center_W, float)
    r = float(np.max(np.linalg.norm(pts - c, axis=1))) if torque_radius is None else torque_radius
    p_G = (pts - X[:3, 3]) @ X[:3, :3]
    n_G = None if normals_W is None else np.asarray(normals_W, float) @ X[:3, :3]
    cont = parallel_jaw_contacts(p_G, opening, pad_half_x, pad_half_z, patch_tol,
                                 normals_G=n_G)
    if cont is None:
        return GraspQuality(0.0, 0.0, 0, False, float("nan"))
    pc_G, n_G = cont
    pc_W = pc_G @ X[:3, :3].T + X[:3, 3]
    n_W = n_G @ X[:3, :3].T
    eps, vol = l1_gws_quality(contact_wrenches(pc_W, n_W, c, r, mu, torsion=torsion))
    squeeze = float(np.arccos(np.clip(np.abs(n_G[:, 1]), 0.0, 1.0)).max())
    return GraspQuality(eps, vol, len(pc_W), eps > 0.0, squeeze)
