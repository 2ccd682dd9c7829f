"""Elementary grasping actions (EGAs) from co-planar primitive pairs, and their reduction.

Paper E ("Birth of the Object"), §3.1–§3.3, Fig. 3, Eq. 3, Table 1. An *EGA* is an
object-independent grasp hypothesis for a parallel-jaw gripper, derived from a pair
Γ = {Π_1, Π_2} of co-planar 3D primitives spanning a plane with normal n = ∇(p):

* **EGA1** – "pinch" on a thin edge, approach along the plane normal (gripper centre on one
  primitive, jaws closing across the edge, inside the plane). Two per pair (i = 1, 2).
* **EGA2** – "inverted" grasp inside two edges, approach along the normal, starts closed and
  opens until the jaws touch the two edges from inside. One per pair.
* **EGA3** – "pinch" on one edge with the approach *perpendicular* to the normal (inside the
  plane, towards the surface), jaws closing along the normal. Two per pair.
* **EGA4** – wide grasp on the two edges, approach along the normal, jaws closing along the line
  joining the primitives. One per pair.

That is six grasps per co-planar pair, as in the paper. Each EGA has the paper's seven parameters
(x, y, z, roll, pitch, yaw, δ): the position p of the gripper centre (here the origin of the grasp
frame G: midway between the finger pads, at the pads' centre), the roll/pitch/yaw of the gripper
orientation R_WG (Drake's convention R = Rz(yaw)·Ry(pitch)·Rx(roll)) and the initial jaw opening
δ (m). Eq. 3 gives p = Λ(Π_i), n = ∇(p), a = perp_n(Θ(Π_i))/‖perp_n(Θ(Π_i))‖ for EGA1; here a
(the edge direction inside the plane) is the x axis of G, so the jaws close across the edge.
Gripper frame G (``oac_drake.gripper``): +z approach, +y closing axis, x = y × z.

The reduction (§3.2–§3.3) is a chain of stages, each a function that returns the indices it
keeps: clustering by collinear groups (one EGA per group), co-colority of the two edges of the
two-edge grasps, region of interest, reachability (a callable, e.g. the station's IK),
collision with table/floor (the gripper's bounding boxes at the EGA's opening), self-collision
(a callable). :func:`reduce_egas` runs them and returns a count table like the paper's Table 1.
:func:`propose_egas` (not in the paper) backs off the EGAs that reach into the table before the
region of interest (:func:`lift_off_table`: shallower grasps for low objects, tried after the
full-depth ones) and adds wide grasps fitted to the seen surface (:func:`fit_to_seen`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

from oac_drake import gripper as pg70
from oac_drake.errors import InputError
from oac_drake.perception.types import Primitives3D

EGA_NAMES = {1: "EGA1 pinch (normal)", 2: "EGA2 inverted", 3: "EGA3 pinch (side)", 4: "EGA4 wide"}
PINCH_TYPES = (1, 3)
TWO_EDGE_TYPES = (2, 4)


# --------------------------------------------------------------------------------------------
# rotations
# --------------------------------------------------------------------------------------------
def rotation_from_rpy(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (Drake's RollPitchYaw convention: scipy's extrinsic
    ``"xyz"`` Euler angles); rpy (..., 3) → (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    a = np.asarray(rpy, float)
    if a.size == 0:
        return np.zeros(a.shape[:-1] + (3, 3))
    return Rotation.from_euler("xyz", a.reshape(-1, 3)).as_matrix().reshape(a.shape[:-1] + (3, 3))


def rpy_from_rotation(R) -> np.ndarray:
    """Inverse of :func:`rotation_from_rpy` (pitch in [-π/2, π/2]; scipy's ``as_euler("xyz")``);
    R (..., 3, 3) → (..., 3). At gimbal lock (|pitch| = π/2, only yaw ∓ roll is defined) the
    whole angle goes into yaw (roll = 0)."""
    import warnings

    from scipy.spatial.transform import Rotation

    M = np.asarray(R, float)
    if M.size == 0:
        return np.zeros(M.shape[:-2] + (3,))
    flat = M.reshape(-1, 3, 3)
    with warnings.catch_warnings():        # "Gimbal lock detected": handled below
        warnings.simplefilter("ignore", UserWarning)
        rpy = Rotation.from_matrix(flat).as_euler("xyz")
    lock = np.abs(flat[:, 2, 0]) > 1.0 - 1e-9
    if np.any(lock):     # R depends on yaw - sign(pitch) roll only: move it all into yaw
        r, p, y = rpy[lock].T
        rpy[lock] = np.stack([np.zeros_like(r), p, y - np.sign(p) * r], axis=1)
    return rpy.reshape(M.shape[:-2] + (3,))


# --------------------------------------------------------------------------------------------
# EGA set
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Egas:
    """M elementary grasping actions as a struct of arrays (paper E Eq. 3, 7 parameters each).

    Attributes:
        X_WG: (M, 4, 4) final gripper pose (grasp frame G in W).
        opening: (M,) initial jaw opening δ (m) set before the approach.
        ega_type: (M,) int in {1, 2, 3, 4}.
        pair: (M, 2) indices of the two primitives of the co-planar pair; for EGA1/EGA3 column 0
            is the primitive the pinch is placed on.
        pair_id: (M,) index of the co-planar pair (row of ``pairs`` given to the generator).
        score: (M,) co-planarity score of the source pair (higher is better).
    """

    X_WG: np.ndarray
    opening: np.ndarray
    ega_type: np.ndarray
    pair: np.ndarray
    pair_id: np.ndarray
    score: np.ndarray

    def __post_init__(self):
        X = np.asarray(self.X_WG, float).reshape(-1, 4, 4)
        m = len(X)
        object.__setattr__(self, "X_WG", X)
        object.__setattr__(self, "opening", np.asarray(self.opening, float).reshape(m))
        object.__setattr__(self, "ega_type", np.asarray(self.ega_type, int).reshape(m))
        object.__setattr__(self, "pair", np.asarray(self.pair, int).reshape(m, 2))
        object.__setattr__(self, "pair_id", np.asarray(self.pair_id, int).reshape(m))
        object.__setattr__(self, "score", np.asarray(self.score, float).reshape(m))

    def __len__(self) -> int:
        return int(self.X_WG.shape[0])

    @staticmethod
    def empty() -> "Egas":
        return Egas(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0, int), np.zeros((0, 2), int),
                    np.zeros(0, int), np.zeros(0))

    def subset(self, idx) -> "Egas":
        idx = np.asarray(idx)
        return Egas(self.X_WG[idx], self.opening[idx], self.ega_type[idx], self.pair[idx],
                    self.pair_id[idx], self.score[idx])

    @property
    def position(self) -> np.ndarray:
        return self.X_WG[:, :3, 3]

    @property
    def approach(self) -> np.ndarray:
        """(M, 3) approach direction (+z of G) in W."""
        return self.X_WG[:, :3, 2]

    @property
    def params(self) -> np.ndarray:
        """(M, 7) the paper's parameters (x, y, z, roll, pitch, yaw, δ)."""
        return np.concatenate([self.position, rpy_from_rotation(self.X_WG[:, :3, :3]),
                               self.opening[:, None]], axis=1)

    def counts_by_type(self) -> dict[int, int]:
        return {t: int(np.sum(self.ega_type == t)) for t in (1, 2, 3, 4)}


@dataclass(frozen=True)
class EgaParams:
    """Parameters of EGA generation (distances in m).

    grasp_depth: how far past the edge (along the approach) the gripper centre is placed, so the
        pads (30 mm long) hold the contour rather than touching it with their tips.
    pinch_opening: initial opening δ of the pinch grasps EGA1/EGA3.
    wide_clearance: EGA4 opens to the edge distance plus this on each side (capped at 70 mm);
        it needs at least ``wide_min_clearance`` per side within the 70 mm.
    inverted_clearance: EGA2 needs the closed fingers (2 × finger thickness) plus this on each
        side to fit between the edges.
    min_edge_distance / min_wide_distance: two-edge grasps need the edges this far apart
        (EGA2 / EGA4).
    max_edge_angle_deg: two-edge grasps (EGA2, EGA4) make contact on two *separate edges*; the
        edges must be parallel within this angle and the jaws close perpendicular to them
        (inside the plane). None: close along the line joining the two primitives.
    up: the plane normal is flipped to point to this side (approach from above)…
    view_point_W: …unless the plane is near vertical (|n·up| < 0.3), then it is oriented towards
        this point (the stereo head), i.e. the visible side of the surface…
    outward_radius: …or, when set (not in the paper), away from the centroid of the primitives
        within this distance of the pair when that centroid lies ≥ ``outward_min_offset`` off
        the plane: the bulk of the thing is behind a surface seen from outside. Applies to
        planes tilted more than ``outward_min_tilt_deg`` from horizontal. The view point
        alone is a coin toss for faces seen at a grazing angle (a board's 8 mm rim), and an
        approach from the wrong side sweeps the gripper through the object.
    """

    grasp_depth: float = 0.012
    pinch_opening: float = 0.030
    wide_clearance: float = 0.010
    wide_min_clearance: float = 0.004
    inverted_clearance: float = 0.004
    min_edge_distance: float = 0.010
    min_wide_distance: float = 0.020
    max_edge_angle_deg: float | None = 25.0
    up: tuple = (0.0, 0.0, 1.0)
    view_point_W: tuple | None = (0.0, 0.55, 0.55)
    outward_radius: float | None = 0.10
    outward_min_offset: float = 0.005
    outward_min_tilt_deg: float = 45.0     # planes steeper than this use the bulk cue
    types: tuple = (1, 2, 3, 4)


def _unit(v, eps=1e-9):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = n[..., 0] > eps
    return np.where(n > eps, v / np.maximum(n, eps), 0.0), ok


def orient_normals(normals: np.ndarray, midpoints: np.ndarray, params: EgaParams,
                   points: np.ndarray | None = None) -> np.ndarray:
    """Flip plane normals up; near-vertical planes towards the view point or, with
    ``points`` (all 3D primitive positions) and ``params.outward_radius``, away from the local
    centroid of the primitives (see :class:`EgaParams`)."""
    n, ok = _unit(np.asarray(normals, float))
    up = np.asarray(params.up, float)
    s = n @ up
    flip = s < 0
    vertical = np.abs(s) < 0.3
    if params.view_point_W is not None:
        to_view = np.asarray(params.view_point_W, float) - midpoints
        flip = np.where(vertical, np.sum(n * to_view, axis=1) < 0, flip)
    steep = np.abs(s) < np.cos(np.deg2rad(params.outward_min_tilt_deg))
    if params.outward_radius is not None and points is not None and len(points) and steep.any():
        from scipy.spatial import cKDTree

        pts = np.asarray(points, float).reshape(-1, 3)
        tree = cKDTree(pts)
        for k in np.flatnonzero(steep):
            nb = tree.query_ball_point(midpoints[k], params.outward_radius)
            if not nb:
                continue
            off = float((pts[nb].mean(axis=0) - midpoints[k]) @ n[k])
            if abs(off) >= params.outward_min_offset:
                flip[k] = off > 0
    return np.where(flip[:, None], -n, n)


def _local_offsets(points, centres, dirs, radius):
    """(M,) offset along ``dirs`` of the centroid of ``points`` within ``radius`` of each
    centre (0 where there are none)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    out = np.zeros(len(centres))
    for k, nb in enumerate(tree.query_ball_point(centres, radius)):
        if nb:
            out[k] = float((points[nb].mean(axis=0) - centres[k]) @ dirs[k])
    return out


def _frames(x, y, z, p):
    T = np.zeros((len(p), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3] = x, y, z, p
    T[:, 3, 3] = 1.0
    return T


def generate_egas(P: Primitives3D, pairs, normals, scores=None,
                  params: EgaParams = EgaParams()) -> Egas:
    """All EGAs (paper E §3.1, Fig. 3, Eq. 3) of the co-planar pairs of ``P``.

    Args:
        P: 3D primitives (frame W).
        pairs: (K, 2) int indices into P of co-planar pairs.
        normals: (K, 3) normal of the plane spanned by each pair (any sign; oriented here).
        scores: (K,) co-planarity scores (default 1).
    Returns:
        :class:`Egas`, up to 6 per pair (degenerate ones – an edge parallel to the normal, two
        edges too close, too far apart for the 70 mm opening – are not generated).
    """
    pairs = np.asarray(pairs, int).reshape(-1, 2) if np.size(pairs) else np.zeros((0, 2), int)
    normals = np.asarray(normals, float).reshape(-1, 3) if np.size(normals) else np.zeros((0, 3))
    K = len(pairs)
    if len(normals) != K:
        raise InputError(f"generate_egas: normals must be (K, 3) with K = {K} pairs, "
                         f"got {normals.shape}")
    if K and (pairs.min() < 0 or pairs.max() >= len(P)):
        raise InputError(f"generate_egas: pair indices must be in [0, {len(P)}), got "
                         f"[{pairs.min()}, {pairs.max()}]")
    if not np.all(np.isfinite(normals)):
        raise InputError("generate_egas: normals contain NaN/inf")
    scores = np.ones(K) if scores is None else np.asarray(scores, float).reshape(K)
    if K == 0:
        return Egas.empty()
    Xi, Xj = P.X[pairs[:, 0]], P.X[pairs[:, 1]]
    n = orient_normals(normals, 0.5 * (Xi + Xj), params, P.X)
    depth = params.grasp_depth
    out: list[Egas] = []

    def add(T, opening, t, pr, ids):
        if len(T):
            out.append(Egas(T, opening, np.full(len(T), t), pr, ids, scores[ids]))

    ids_all = np.arange(K)
    for col in (0, 1):                                   # EGA1 and EGA3 on Π_1 and on Π_2
        k, o = pairs[:, col], pairs[:, 1 - col]
        Xk, Xo = P.X[k], P.X[o]
        t = P.direction[k]
        a, ok = _unit(t - np.sum(t * n, axis=1, keepdims=True) * n)   # perp_n(Θ(Π_k)) (Eq. 3)
        pr = np.stack([k, o], axis=1)
        if 1 in params.types:
            z = -n
            y = np.cross(z, a)
            T = _frames(a, y, z, Xk + depth * z)
            sel = np.flatnonzero(ok)
            add(T[sel], np.full(len(sel), params.pinch_opening), 1, pr[sel], ids_all[sel])
        if 3 in params.types:
            side = np.cross(n, a)                       # in the plane, perpendicular to the edge
            off = np.sum((Xo - Xk) * side, axis=1)
            if params.outward_radius is not None:
                # partner (nearly) on the edge's own line: its side is noise; take the side of
                # the primitives around the edge instead (the thing's bulk, see EgaParams)
                amb = np.abs(off) < params.outward_min_offset
                if amb.any():
                    off = off.copy()
                    off[amb] = _local_offsets(P.X, Xk[amb], side[amb], params.outward_radius)
            s = np.sign(off)
            s[s == 0] = 1.0
            z = side * s[:, None]
            y = n
            x = np.cross(y, z)
            T = _frames(x, y, z, Xk + depth * z)
            sel = np.flatnonzero(ok)
            add(T[sel], np.full(len(sel), params.pinch_opening), 3, pr[sel], ids_all[sel])

    d = Xj - Xi
    if params.max_edge_angle_deg is None:
        u = d - np.sum(d * n, axis=1, keepdims=True) * n  # edge-to-edge line inside the plane
        dist = np.linalg.norm(u, axis=1)
        u, ok = _unit(u)
    else:
        # two separate (parallel) edges: close perpendicular to them, inside the plane
        ti, tj = P.direction[pairs[:, 0]], P.direction[pairs[:, 1]]
        tj = tj * np.where(np.sum(ti * tj, axis=1) < 0, -1.0, 1.0)[:, None]
        parallel = np.sum(ti * tj, axis=1) >= np.cos(np.deg2rad(params.max_edge_angle_deg))
        tm = ti + tj
        tm = tm - np.sum(tm * n, axis=1, keepdims=True) * n
        u, ok = _unit(np.cross(n, tm))
        sgn = np.sign(np.sum(u * d, axis=1))
        sgn[sgn == 0] = 1.0
        u = u * sgn[:, None]
        dist = np.abs(np.sum(u * d, axis=1))
        ok &= parallel
    ok &= dist >= params.min_edge_distance
    z = -n
    x = np.cross(u, z)
    T = _frames(x, u, z, 0.5 * (Xi + Xj) + depth * z)
    if 4 in params.types:
        sel = np.flatnonzero(ok & (dist + 2 * params.wide_min_clearance <= pg70.MAX_OPENING)
                             & (dist >= params.min_wide_distance))
        add(T[sel], np.minimum(dist[sel] + 2 * params.wide_clearance, pg70.MAX_OPENING), 4,
            pairs[sel], ids_all[sel])
    if 2 in params.types:
        need = 2 * pg70.FINGER_SIZE[1] + 2 * params.inverted_clearance
        sel = np.flatnonzero(ok & (dist >= need))
        add(T[sel], np.zeros(len(sel)), 2, pairs[sel], ids_all[sel])
    if not out:
        return Egas.empty()
    return Egas(np.concatenate([e.X_WG for e in out]), np.concatenate([e.opening for e in out]),
                np.concatenate([e.ega_type for e in out]), np.concatenate([e.pair for e in out]),
                np.concatenate([e.pair_id for e in out]), np.concatenate([e.score for e in out]))


# --------------------------------------------------------------------------------------------
# robust geometry from the relations (not in the paper: making Eq. 3 robust to stereo noise)
# --------------------------------------------------------------------------------------------
def refine_directions_by_groups(P: Primitives3D, groups, min_members: int = 3,
                                min_extent: float = 0.015, max_rms: float = 0.003) -> Primitives3D:
    """Replace the tangent Θ of primitives in a collinear group (a contour, paper E §2.2) by the
    group's principal axis (SVD of the members' positions) when the group is long
    (``min_extent``), has ``min_members`` and is straight (``max_rms`` off the line).

    Single-primitive tangents from stereo are off by 10–20°; a straight contour's axis is much
    better, and the grasp frame of Eq. 3 is built from it."""
    g = np.asarray(groups, int).reshape(-1)
    if len(g) != len(P):
        raise InputError(f"refine_directions_by_groups: {len(g)} labels for {len(P)} primitives")
    d = P.direction.copy()
    for lab in np.unique(g[g >= 0]):
        idx = np.flatnonzero(g == lab)
        if len(idx) < min_members:
            continue
        X = P.X[idx]
        c = X.mean(axis=0)
        _, sv, vt = np.linalg.svd(X - c, full_matrices=False)
        axis = vt[0]
        proj = (X - c) @ axis
        rms = np.sqrt(np.mean(np.sum((X - c - proj[:, None] * axis) ** 2, axis=1)))
        if np.ptp(proj) < min_extent or rms > max_rms:
            continue
        sgn = np.sign(d[idx] @ axis)
        sgn[sgn == 0] = 1.0
        d[idx] = sgn[:, None] * axis
    return Primitives3D(P.X, d, P.phase, P.color, P.confidence, P.length, P.frame)


def refine_plane_normals(P: Primitives3D, pairs, normals, radius: float = 0.05,
                         tol: float = 0.006, min_support: int = 5, min_spread: float = 0.01
                         ) -> np.ndarray:
    """Least-squares plane through the primitives supporting each pair's plane (within
    ``radius`` of the pair's midpoint and ``tol`` of the plane); the fitted normal replaces the
    pair's when at least ``min_support`` primitives spread over ``min_spread`` in two directions.
    Returns (K, 3) normals with the input signs."""
    pairs = np.asarray(pairs, int).reshape(-1, 2)
    n0 = np.asarray(normals, float).reshape(-1, 3)
    out = n0.copy()
    if len(pairs) == 0 or len(P) == 0:
        return out
    c = 0.5 * (P.X[pairs[:, 0]] + P.X[pairs[:, 1]])
    for a in range(0, len(pairs), 256):
        b = slice(a, a + 256)
        D = P.X[None, :, :] - c[b, None, :]
        sup = (np.linalg.norm(D, axis=2) <= radius) & (np.abs(np.einsum("mnk,mk->mn", D, n0[b]))
                                                       <= tol)
        for r in np.flatnonzero(sup.sum(axis=1) >= min_support):
            X = P.X[sup[r]]
            Xc = X - X.mean(axis=0)
            _, sv, vt = np.linalg.svd(Xc, full_matrices=False)
            if sv[1] / np.sqrt(len(X)) < min_spread / 2:
                continue                      # degenerate (a single line): keep the pair's normal
            nn = vt[2]
            k = a + r
            out[k] = nn if nn @ n0[k] >= 0 else -nn
    return out


def line_pair_normals(P: Primitives3D, pairs, normals, max_deg: float = 10.0,
                      up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Not in the paper: a pair whose two primitives lie on one straight line (both tangents and
    the joining line within ``max_deg`` of each other) does not determine a plane — the normal
    from the pair is stereo noise. Such pairs get the *vertical* plane through the line (normal
    horizontal, ⟂ the line): its EGA1 is then the side pinch (horizontal approach, jaws closing
    vertically across the edge) and its EGA3 the pinch from above. Lines within ``max_deg`` of
    vertical keep their normal. Returns (K, 3) normals."""
    pairs = np.asarray(pairs, int).reshape(-1, 2)
    out = np.asarray(normals, float).reshape(-1, 3).copy()
    if len(pairs) == 0:
        return out
    ti, tj = P.direction[pairs[:, 0]], P.direction[pairs[:, 1]]
    d, ok = _unit(P.X[pairs[:, 1]] - P.X[pairs[:, 0]])
    c = np.cos(np.deg2rad(max_deg))
    line = ok & (np.abs(np.sum(ti * tj, axis=1)) >= c) & (np.abs(np.sum(ti * d, axis=1)) >= c) \
        & (np.abs(np.sum(tj * d, axis=1)) >= c)
    u = np.asarray(up, float)
    n, nok = _unit(np.cross(d, u))
    sel = line & nok & (np.abs(d @ u) < c)
    out[sel] = n[sel]
    return out


def snap_vertical_planes(normals, max_deg: float = 15.0, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Not in the paper: planes within ``max_deg`` of vertical are made exactly vertical (their
    normal loses its vertical component). Stereo tilts the short vertical faces (a board's rim)
    by 10–15°; a side approach along such a normal dips the gripper's housing into the table."""
    n = np.asarray(normals, float).reshape(-1, 3).copy()
    u = np.asarray(up, float)
    u = u / np.linalg.norm(u)
    nu, _ = _unit(n)
    s = nu @ u
    sel = np.abs(s) < np.sin(np.deg2rad(max_deg))
    h, ok = _unit(nu - s[:, None] * u)
    sel &= ok
    n[sel] = h[sel]
    return n


# --------------------------------------------------------------------------------------------
# reduction stages (§3.2, §3.3, Table 1)
# --------------------------------------------------------------------------------------------
def _group_labels(groups, n_prims: int) -> np.ndarray:
    g = np.asarray(groups, int).reshape(-1)
    if len(g) != n_prims:
        raise InputError(f"collinear groups: expected one label per primitive ({n_prims}), "
                         f"got {len(g)}")
    g = g.copy()
    lone = g < 0                                     # ungrouped primitives: a group of their own
    g[lone] = g.max(initial=-1) + 1 + np.arange(int(lone.sum()))
    return g


def cluster_by_collinear_groups(egas: Egas, groups) -> np.ndarray:
    """Keep one EGA per set of redundant ones (paper E §3.2): EGAs of the same type whose
    primitives lie on the same collinear groups (contours).

    For EGA1/EGA3 the key is (type, group of the pinched primitive, group of the partner — it
    fixes the plane); for EGA2/EGA4 (type, unordered pair of groups). The representative of a
    cluster is the member closest to the cluster's mean position (the middle of the contour).

    Args:
        groups: (N,) collinear-group label of every primitive (-1: ungrouped).
    Returns: sorted indices of the kept EGAs.
    """
    if len(egas) == 0:
        return np.zeros(0, int)
    n_prims = int(np.max(egas.pair)) + 1
    g_all = np.asarray(groups, int).reshape(-1)
    if len(g_all) < n_prims:
        raise InputError(f"cluster_by_collinear_groups: groups has {len(g_all)} labels but EGAs "
                         f"refer to primitive {n_prims - 1}")
    g = _group_labels(g_all, len(g_all))
    ga, gb = g[egas.pair[:, 0]], g[egas.pair[:, 1]]
    two = np.isin(egas.ega_type, TWO_EDGE_TYPES)
    lo, hi = np.where(two, np.minimum(ga, gb), ga), np.where(two, np.maximum(ga, gb), gb)
    keys = np.stack([egas.ega_type, lo, hi], axis=1)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    nk = inv.max() + 1
    pos = egas.position
    mean = np.zeros((nk, 3))
    np.add.at(mean, inv, pos)
    mean /= np.bincount(inv, minlength=nk)[:, None]
    dev = np.linalg.norm(pos - mean[inv], axis=1) - 1e-6 * egas.score
    order = np.lexsort((dev, inv))
    first = np.ones(len(order), bool)
    first[1:] = inv[order][1:] != inv[order][:-1]
    return np.sort(order[first])


def filter_cocolor(egas: Egas, pair_cocolor) -> np.ndarray:
    """Co-colority cue (paper E §2.2, §3.2): a two-edge grasp (EGA2, EGA4) is kept only when its
    two edges are co-colour (the sides facing each other have the same colour, so they likely
    bound one surface). Pinch grasps are unaffected.

    Args:
        pair_cocolor: (K,) bool per co-planar pair (indexed by ``egas.pair_id``).
    """
    cc = np.asarray(pair_cocolor, bool).reshape(-1)
    if len(egas) and egas.pair_id.max() >= len(cc):
        raise InputError(f"filter_cocolor: pair_cocolor has {len(cc)} entries but EGAs refer to "
                         f"pair {egas.pair_id.max()}")
    two = np.isin(egas.ega_type, TWO_EDGE_TYPES)
    keep = ~two | cc[egas.pair_id]
    return np.flatnonzero(keep)


def filter_roi(egas: Egas, lo, hi) -> np.ndarray:
    """Region of interest: the gripper centre must lie in the axis-aligned box [lo, hi] (W)."""
    lo, hi = np.asarray(lo, float).reshape(3), np.asarray(hi, float).reshape(3)
    if np.any(lo > hi):
        raise InputError(f"filter_roi: lo {lo} must be <= hi {hi}")
    p = egas.position
    return np.flatnonzero(np.all((p >= lo) & (p <= hi), axis=1))


def gripper_box_corners_W(X_WG: np.ndarray, opening: float, margin: float = 0.0) -> np.ndarray:
    """(3 boxes × 8, 3) corners of the gripper's bounding boxes (Fig. 7) at pose X_WG."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    pts = np.concatenate([b.center_G + signs * b.half_extents
                          for b in pg70.gripper_boxes_G(opening, margin)])
    return pts @ X_WG[:3, :3].T + X_WG[:3, 3]


def filter_table_collision(egas: Egas, table_z: float = 0.0, floor_z: float = -0.75,
                           table_xy=((-0.6, 0.6), (-0.4, 0.4)), clearance: float = 0.003,
                           pregrasp_distance: float = 0.10) -> np.ndarray:
    """Collision with table and floor (paper E §3.3, Table 1 "collision free (floor)").

    The gripper's three bounding boxes (housing, fingers; ``oac_drake.gripper``) at the EGA's
    opening (for EGA2 the full opening it reaches inside) are placed at the grasp pose and at the
    pre-grasp pose (``pregrasp_distance`` back along the approach); an EGA collides when a box
    corner goes below the table top (+``clearance``) above the table's footprint, or below the
    floor anywhere.
    """
    (x0, x1), (y0, y1) = table_xy
    keep = np.ones(len(egas), bool)
    for i in range(len(egas)):
        w = pg70.MAX_OPENING if egas.ega_type[i] == 2 else egas.opening[i]
        for back in (0.0, pregrasp_distance):
            T = egas.X_WG[i].copy()
            T[:3, 3] -= back * T[:3, 2]
            c = gripper_box_corners_W(T, w)
            over = (c[:, 0] >= x0) & (c[:, 0] <= x1) & (c[:, 1] >= y0) & (c[:, 1] <= y1)
            if np.any(over & (c[:, 2] < table_z + clearance)) or np.any(c[:, 2] < floor_z):
                keep[i] = False
                break
    return np.flatnonzero(keep)


def lift_off_table(egas: Egas, max_lift: float = 0.017, table_z: float = 0.0,
                   table_xy=((-0.6, 0.6), (-0.4, 0.4)), clearance: float = 0.003,
                   min_down: float = 0.3) -> tuple[Egas, np.ndarray]:
    """Shallower grasps for low objects (not in the paper): an EGA placed ``grasp_depth``
    past an edge puts the fingertips 15 mm further (G is the middle of the 30 mm pads), so on
    anything lower than about 3 cm every grasp from above reaches into the table and
    :func:`filter_table_collision` removes it. A robot grasps such a thing with the pads
    higher: each EGA whose gripper boxes (at the grasp pose) go below the table top
    (+``clearance``) above the table is backed off along its approach by just enough to clear
    it, when that is at most ``max_lift`` (default 17 mm: G at most 5 mm above the edge for the
    12 mm default ``EgaParams.grasp_depth`` — change the two together — so ≥ 10 mm of the
    30 mm pad lies beside the contour) and the approach points down (its z ≤ −``min_down``;
    backing off a side approach does not raise it). The 17 mm is the pad's geometry, not a
    tuned figure.

    Returns ``(egas, lifted)``: the EGAs with the lifted ones moved (every other one
    unchanged) and a boolean mask (M,) of the lifted ones. EGAs that still collide (or hit the
    floor) are left for :func:`filter_table_collision` to remove."""
    (x0, x1), (y0, y1) = table_xy
    X = egas.X_WG.copy()
    lifted = np.zeros(len(egas), bool)
    for i in range(len(egas)):
        a_z = float(X[i, 2, 2])
        if a_z > -min_down:
            continue
        w = pg70.MAX_OPENING if egas.ega_type[i] == 2 else egas.opening[i]
        c = gripper_box_corners_W(X[i], w)
        over = (c[:, 0] >= x0) & (c[:, 0] <= x1) & (c[:, 1] >= y0) & (c[:, 1] <= y1)
        if not np.any(over):
            continue
        need = table_z + clearance - float(c[over, 2].min())
        if need <= 0.0:
            continue
        d = need / -a_z + 1e-6
        if d > max_lift:
            continue
        X[i, :3, 3] -= d * X[i, :3, 2]
        lifted[i] = True
    if not lifted.any():
        return egas, lifted
    return replace(egas, X_WG=X), lifted


class SeenCloud:
    """The observed surface points (e.g. the RGB-D cloud) prepared once for the seen-surface
    stages: finite points at or above ``min_z`` (the table is handled by its own stage) and
    one k-d tree over them, shared by :func:`seen_flags` and :func:`fit_to_seen`."""

    def __init__(self, points_W, min_z: float = 0.003):
        from scipy.spatial import cKDTree

        pts = np.asarray(points_W, float).reshape(-1, 3)
        self.points = pts[np.all(np.isfinite(pts), axis=1) & (pts[:, 2] >= min_z)]
        self.min_z = float(min_z)
        self.tree = cKDTree(self.points) if len(self.points) else None

    def __len__(self) -> int:
        return len(self.points)

    @staticmethod
    def of(points_W, min_z: float = 0.003) -> "SeenCloud":
        """``points_W`` itself when it is already a :class:`SeenCloud`, else a new one."""
        return points_W if isinstance(points_W, SeenCloud) else SeenCloud(points_W, min_z)


def seen_flags(egas: Egas, points_W, *, distance: float = 0.08, side_distance: float = 0.04,
               margin: float = -0.002, max_points: int = 3, min_z: float = 0.003) -> np.ndarray:
    """Collision with the surfaces the robot sees (not in the paper; its Table 1 has no such
    stage): one bool per EGA, True when it collides. The gripper's three boxes (housing,
    fingers) at the width it approaches with (the EGA's opening; EGA2 approaches closed),
    swept back along the approach from the grasp to the pre-grasp (``distance`` from above,
    ``side_distance`` for a side approach, as the executor moves) and grown by ``margin``
    (negative: shrunk, for depth noise), may hold at most ``max_points`` of ``points_W`` (an
    (N, 3) array or a :class:`SeenCloud`); points below ``min_z`` are ignored. It flags the
    EGAs whose finger would pass through or end inside a seen surface: a pinch (EGA1) on the
    convex edge of a solid object puts one pad inside it, an inverted grasp (EGA2) on a solid
    top pushes the closed fingers through the top face."""
    n = len(egas)
    cloud = SeenCloud.of(points_W, min_z)
    hit = np.zeros(n, bool)
    if n == 0 or not len(cloud):
        return hit
    pts = cloud.points
    for i in range(n):
        X = egas.X_WG[i]
        w = 0.0 if egas.ega_type[i] == 2 else float(egas.opening[i])
        back = side_distance if X[2, 2] >= -np.cos(np.deg2rad(45.0)) else distance
        boxes = pg70.gripper_boxes_G(w, margin)
        # every box swept along -z by `back`: the same box, longer towards -z
        lo = np.array([b.center_G - b.half_extents - np.array([0.0, 0.0, back]) for b in boxes])
        hi = np.array([b.center_G + b.half_extents for b in boxes])
        reach = float(np.max(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi)), axis=1)))
        near = cloud.tree.query_ball_point(X[:3, 3], reach)
        if len(near) <= max_points:
            continue
        p_G = (pts[near] - X[:3, 3]) @ X[:3, :3]
        inside = np.zeros(len(p_G), bool)
        for a, b in zip(lo, hi):
            inside |= np.all((p_G >= a) & (p_G <= b), axis=1)
        hit[i] = int(inside.sum()) > max_points
    return hit


def filter_seen_collision(egas: Egas, points_W, **seen_kwargs) -> np.ndarray:
    """The indices of the EGAs :func:`seen_flags` does not flag (the seen-surface stage as a
    filter)."""
    return np.flatnonzero(~seen_flags(egas, points_W, **seen_kwargs))


#: the thinnest seen extent :func:`fit_to_seen` widens a pinch around: a thinner thing (a
#: board's rim, a plate) is what the pinch is for, and a wide grasp across it slips
FIT_MIN_EXTENT = 0.015


def fit_to_seen(egas: Egas, points_W, *, flagged: np.ndarray | None = None,
                clearance: float = 0.008, gap: float = 0.008,
                min_extent: float = FIT_MIN_EXTENT, min_z: float = 0.003,
                **seen_kwargs) -> Egas:
    """Wide grasps fitted to what the robot sees (not in the paper): a pinch (EGA1/EGA3) whose
    finger would end in a seen surface (:func:`seen_flags`) sits on the edge of a solid, not
    of a thin rim. Its jaws are widened around the seen thing instead: the observed points in
    the fingers' slab (the finger width across, the finger length along the approach) that
    connect to the edge along the closing axis (no gap wider than ``gap``) give the thing's
    extent across the jaws; the gripper is centred on it and opens to the extent plus
    ``clearance`` on each side. Kept when the extent is at least ``min_extent`` (thinner is a
    rim the pinch holds), fits the 70 mm jaws and the widened gripper sweeps through no seen
    surface. Returned as EGA4 (a wide grasp: judged fully closed = failed, no pinch-width
    rule), with the source EGA's pair and score. ``flagged``: :func:`seen_flags` of ``egas``
    when the caller has it (not computed twice)."""
    cloud = SeenCloud.of(points_W, min_z)
    if flagged is None:
        flagged = seen_flags(egas, cloud, min_z=min_z, **seen_kwargs)
    cand = np.flatnonzero(np.asarray(flagged, bool) & np.isin(egas.ega_type, PINCH_TYPES))
    if not len(cand) or not len(cloud):
        return Egas.empty()
    pts = cloud.points
    fb = pg70.gripper_boxes_G(pg70.MAX_OPENING)[1]          # a finger: its x and z extent
    x_half = fb.half_extents[0]
    z_lo, z_hi = fb.center_G[2] - fb.half_extents[2], fb.center_G[2] + fb.half_extents[2]
    X_out, w_out, src = [], [], []
    for i in cand:
        X = egas.X_WG[i]
        near = cloud.tree.query_ball_point(X[:3, 3], pg70.MAX_OPENING / 2 + 0.08)
        if not near:
            continue
        p_G = (pts[near] - X[:3, 3]) @ X[:3, :3]
        slab = p_G[(np.abs(p_G[:, 0]) <= x_half) & (p_G[:, 2] >= z_lo) & (p_G[:, 2] <= z_hi)]
        y = np.sort(slab[:, 1])
        if not len(y) or np.min(np.abs(y)) > gap:
            continue
        j = int(np.argmin(np.abs(y)))
        lo = hi = j
        while lo > 0 and y[lo] - y[lo - 1] <= gap:
            lo -= 1
        while hi < len(y) - 1 and y[hi + 1] - y[hi] <= gap:
            hi += 1
        extent = float(y[hi] - y[lo])
        width = extent + 2 * clearance
        if extent < min_extent or width > pg70.MAX_OPENING:
            continue
        T = X.copy()
        T[:3, 3] = X[:3, 3] + X[:3, 1] * 0.5 * float(y[hi] + y[lo])
        X_out.append(T)
        w_out.append(width)
        src.append(i)
    if not X_out:
        return Egas.empty()
    src = np.asarray(src, int)
    fitted = Egas(np.asarray(X_out), np.asarray(w_out), np.full(len(src), 4), egas.pair[src],
                  egas.pair_id[src], egas.score[src])
    return fitted.subset(filter_seen_collision(fitted, cloud, min_z=min_z, **seen_kwargs))


def poses_in(X_WG: np.ndarray, among: np.ndarray, decimals: int = 9) -> np.ndarray:
    """One bool per pose of ``X_WG`` (K, 4, 4): is it one of the poses ``among`` (M, 4, 4)?
    Exact up to ``decimals`` (EGAs keep their pose through every reduction, so a pose names an
    EGA across the proposal's lists)."""
    X_WG = np.asarray(X_WG, float).reshape(-1, 4, 4)
    keys = {np.round(X, decimals).tobytes() for X in np.asarray(among, float).reshape(-1, 4, 4)}
    return np.array([np.round(X, decimals).tobytes() in keys for X in X_WG], bool)


def filter_callable(egas: Egas, ok: Callable[[np.ndarray, float], bool], progress: str | None = None
                    ) -> np.ndarray:
    """Keep the EGAs for which ``ok(X_WG, opening)`` is true (reachability, self-collision)."""
    it = range(len(egas))
    if progress:
        from tqdm import tqdm
        it = tqdm(it, desc=progress, leave=False)
    return np.array([i for i in it if ok(egas.X_WG[i], float(egas.opening[i]))], int)


#: the name of :func:`filter_seen_collision`'s stage in the reduction table
SEEN_STAGE = "collision free (seen surfaces)"
#: the row of the wide grasps :func:`fit_to_seen` adds (a gain: "deleted" is negative)
FIT_STAGE = "fitted wide grasps (added)"


def concat_egas(a: Egas, b: Egas) -> Egas:
    """The EGAs of ``a`` then those of ``b``."""
    if not len(b):
        return a
    if not len(a):
        return b
    return Egas(np.concatenate([a.X_WG, b.X_WG]), np.concatenate([a.opening, b.opening]),
                np.concatenate([a.ega_type, b.ega_type]), np.concatenate([a.pair, b.pair]),
                np.concatenate([a.pair_id, b.pair_id]), np.concatenate([a.score, b.score]))


@dataclass
class ReductionTable:
    """Counts per reduction stage, as the paper's Table 1."""

    rows: list = field(default_factory=list)   # (stage, initial, deleted, remaining)

    def add(self, stage: str, before: int, after: int):
        if after > before:
            raise AssertionError(f"reduction stage {stage} increased the count {before}->{after}")
        self.rows.append((stage, int(before), int(before - after), int(after)))

    def add_gain(self, stage: str, before: int, after: int):
        """A row that adds EGAs (``deleted`` is minus the number added)."""
        if after < before:
            raise AssertionError(f"gain row {stage} decreased the count {before}->{after}")
        self.rows.append((stage, int(before), int(before - after), int(after)))

    def as_dicts(self) -> list[dict]:
        return [dict(stage=s, initial=a, deleted=d, remaining=r) for s, a, d, r in self.rows]

    def emptied_by(self) -> str | None:
        """The reduction that removed the last EGAs (None when some remain or none came in)."""
        for stage, initial, _, remaining in self.rows:
            if initial > 0 and remaining == 0:
                return stage
        return None

    def format(self) -> str:
        lines = [f"{'reduction':34s} {'initial':>8s} {'deleted':>8s} {'remaining':>9s}"]
        lines += [f"{s:34s} {a:8d} {d:8d} {r:9d}" for s, a, d, r in self.rows]
        return "\n".join(lines)


def reduce_egas(egas: Egas, *, groups=None, pair_cocolor=None, roi=None,
                table_kwargs: dict | None = None, reachable=None, self_collision_free=None,
                progress: bool = False) -> tuple[Egas, ReductionTable]:
    """Run the reduction chain of paper E §3.2–§3.3 and return the kept EGAs and Table 1.

    Stages (each skipped when its input is None): collinear groups (``groups``), co-colority
    (``pair_cocolor``), region of interest (``roi`` = (lo, hi)), table/floor collision
    (``table_kwargs``; cheap, so run before IK), reachability (``reachable(X_WG, δ)``),
    self-collision (``self_collision_free(X_WG, δ)``).
    """
    table = ReductionTable()
    cur = egas

    def stage(name, fn):
        nonlocal cur
        before = len(cur)
        idx = fn(cur) if before else np.zeros(0, int)
        cur = cur.subset(idx)
        table.add(name, before, len(cur))

    if groups is not None:
        stage("collinear groups (one per group)", lambda e: cluster_by_collinear_groups(e, groups))
    if pair_cocolor is not None:
        stage("co-colority (two-edge EGAs)", lambda e: filter_cocolor(e, pair_cocolor))
    if roi is not None:
        stage("to region of interest", lambda e: filter_roi(e, *roi))
    if table_kwargs is not None:
        stage("collision free (table/floor)", lambda e: filter_table_collision(e, **table_kwargs))
    if reachable is not None:
        stage("to reachable configurations",
              lambda e: filter_callable(e, reachable, "IK" if progress else None))
    if self_collision_free is not None:
        stage("collision free (self)", lambda e: filter_callable(e, self_collision_free))
    return cur, table


def plane_normals(egas: Egas) -> np.ndarray:
    """(M, 3) normal of the plane each EGA was made from (-z_G for EGA1/2/4, y_G for EGA3)."""
    return np.where((egas.ega_type == 3)[:, None], egas.X_WG[:, :3, 1], -egas.X_WG[:, :3, 2])


def plane_support(egas: Egas, P: Primitives3D, radius: float = 0.05, tol: float = 0.004,
                  max_out_of_plane_deg: float = 15.0) -> np.ndarray:
    """(M,) how many primitives of ``P`` lie in the EGA's plane near its pair (within
    ``radius`` of the pair's midpoint, ``tol`` of the plane, tangent inside the plane).

    Not in the paper: a ranking cue. A plane spanned by many primitives is a real surface; one
    spanned by a single pair is often a wrong stereo match."""
    if len(egas) == 0 or len(P) == 0:
        return np.zeros(len(egas), int)
    n = plane_normals(egas)
    c = 0.5 * (P.X[egas.pair[:, 0]] + P.X[egas.pair[:, 1]])
    out = np.zeros(len(egas), int)
    s = np.sin(np.deg2rad(max_out_of_plane_deg))
    for a in range(0, len(egas), 256):                 # blocks keep memory small
        b = slice(a, a + 256)
        d = P.X[None, :, :] - c[b, None, :]
        near = np.linalg.norm(d, axis=2) <= radius
        inplane = np.abs(np.einsum("mnk,mk->mn", d, n[b])) <= tol
        tang = np.abs(P.direction @ n[b].T).T <= s
        out[b] = np.sum(near & inplane & tang, axis=1)
    return out


def rank_egas(egas: Egas, type_priority: Sequence[int] = (4, 1, 2, 3),
              support: np.ndarray | None = None, view_point_W=None,
              top_down_cos: float | None = 0.8, aligned_deg: float | None = 15.0) -> np.ndarray:
    """Order in which to try EGAs: approaches within ``aligned_deg`` of straight down or of
    horizontal first (None: no preference; not in the paper), then by type priority, then top-down approaches first (approach
    within acos(``top_down_cos``) of straight down; for the pinches EGA1/EGA3: jaws closing
    within that of vertical; None: no preference), then plane support (if
    given, see :func:`plane_support`), then co-planarity score, then (if given) distance from
    the view point (closer first). Returns an index permutation."""
    pri = {t: i for i, t in enumerate(type_priority)}
    p = np.array([pri.get(int(t), len(pri)) for t in egas.ega_type])
    d = (np.zeros(len(egas)) if view_point_W is None
         else np.linalg.norm(egas.position - np.asarray(view_point_W, float), axis=1))
    sup = np.zeros(len(egas)) if support is None else -np.asarray(support, float)
    td = (np.zeros(len(egas)) if top_down_cos is None
          else (egas.approach[:, 2] > -top_down_cos).astype(float))
    if top_down_cos is not None:
        # pinches: jaws closing vertically (across a horizontal rim, the board of paper E's
        # simple plane) first; a pinch from above on a solid's edge lands a finger on its face
        pinch = np.isin(egas.ega_type, PINCH_TYPES)
        td = np.where(pinch, (np.abs(egas.X_WG[:, 2, 1]) < top_down_cos).astype(float), td)
    tilted = np.zeros(len(egas))
    if aligned_deg is not None:
        # approaches within aligned_deg of straight down or of horizontal first: the tilted ones
        # come from planes mixing two surfaces (stereo), and failed in every bench reflex run
        az = np.abs(egas.approach[:, 2])
        ok = (az >= np.cos(np.deg2rad(aligned_deg))) | (az <= np.sin(np.deg2rad(aligned_deg)))
        tilted = (~ok).astype(float)
    return np.lexsort((d, -egas.score, sup, td, p, tilted))


# --------------------------------------------------------------------------------------------
# success from the jaw width (§3.1)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SuccessRules:
    """Jaw-width thresholds of the success rules of paper E §3.1 (m)."""

    closed_width: float = 0.003         # at or below: fully closed (nothing between the jaws)
    open_tolerance: float = 0.003       # EGA2: within this of 70 mm is fully open
    pinch_max_width: float = 0.040      # EGA1/EGA3 halting wider than this is not a pinch
    settle_tolerance: float = 0.0015    # the jaws have halted when the last samples vary < this
    settle_samples: int = 5


@dataclass(frozen=True)
class GraspOutcome:
    """Result of one EGA attempt judged from the jaw width."""

    success: bool
    reason: str
    final_width: float
    ega_type: int
    halted: bool


def judge_grasp(ega_type: int, widths, rules: SuccessRules = SuccessRules()) -> GraspOutcome:
    """Paper E §3.1: EGA1/3/4 fail when fully closed, EGA1/3 also when they halt too wide for a
    pinch, EGA2 fails when fully open; otherwise success. ``widths`` is the jaw-width trace (m)
    recorded while closing (opening for EGA2), oldest first."""
    w = np.asarray(widths, float).reshape(-1)
    t = int(ega_type)
    if t not in (1, 2, 3, 4):
        raise InputError(f"judge_grasp: ega_type must be 1..4, got {ega_type}")
    if len(w) == 0 or not np.all(np.isfinite(w)):
        raise InputError("judge_grasp: widths must be a non-empty finite trace")
    tail = w[-rules.settle_samples:]
    halted = bool(np.ptp(tail) < rules.settle_tolerance)
    final = float(np.median(tail))
    if t in (1, 3, 4) and final <= rules.closed_width:
        return GraspOutcome(False, "fully closed: nothing between the jaws", final, t, halted)
    if t in PINCH_TYPES and final > rules.pinch_max_width:
        return GraspOutcome(False, f"halted too wide for a pinch ({final * 1000:.1f} mm)",
                            final, t, halted)
    if t == 2 and final >= pg70.MAX_OPENING - rules.open_tolerance:
        return GraspOutcome(False, "fully open: no contact from inside", final, t, halted)
    if not halted:
        return GraspOutcome(False, "jaws still moving at the end of the grasp", final, t, halted)
    return GraspOutcome(True, "holding", final, t, halted)


def closing_settled(widths, rules: SuccessRules = SuccessRules(), min_samples: int = 7) -> bool:
    """The jaws have stopped moving: the last ``rules.settle_samples`` widths of the trace
    (sampled while closing, oldest first) vary by less than 0.3 × ``settle_tolerance``, after at
    least ``min_samples`` samples. The grasp is judged (:func:`judge_grasp`) once this holds or
    the close times out."""
    w = np.asarray(widths, float).reshape(-1)
    return bool(len(w) >= min_samples
                and np.ptp(w[-rules.settle_samples:]) < 0.3 * rules.settle_tolerance)


def still_holding(ega_type: int, width_at_grasp: float, width_now: float,
                  rules: SuccessRules = SuccessRules(), slip_tolerance: float = 0.004) -> bool:
    """After the lift / during rotation: the object is still held when the width stayed within
    ``slip_tolerance`` of the width at grasp time and did not reach fully closed (fully open for
    EGA2)."""
    if int(ega_type) == 2:
        if width_now >= pg70.MAX_OPENING - rules.open_tolerance:
            return False
    elif width_now <= rules.closed_width:
        return False
    return abs(width_now - width_at_grasp) <= slip_tolerance


# --------------------------------------------------------------------------------------------
# the whole proposal: relations → EGAs → reductions
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ProposalParams:
    """Parameters of :func:`propose_egas` (distances in m)."""

    roi_lo: tuple = (-0.40, -0.30, -0.005)
    roi_hi: tuple = (0.40, 0.35, 0.30)
    coplanar_max_distance: float = 0.08
    max_pairs: int = 4000
    refine_geometry: bool = True
    type_priority: tuple = (4, 1, 3, 2)
    line_pair_max_deg: float | None = 20.0     # see line_pair_normals (None: off)
    snap_vertical_deg: float | None = 15.0     # see snap_vertical_planes (None: off)
    ega: EgaParams = EgaParams()
    table: dict = field(default_factory=dict)     # kwargs of filter_table_collision
    #: kwargs of :func:`seen_flags`, ``mode``: "rank" (default: EGAs it flags are tried after
    #: the others) or "filter" (removed, a reduction stage of the table), and ``fit`` (default
    #: True): add the wide grasps of :func:`fit_to_seen`
    seen: dict = field(default_factory=dict)
    collinear_groups: bool = True     # the collinear-group reduction (one EGA per group)
    cocolority: bool = True           # the co-colority reduction
    #: :func:`lift_off_table`'s ``max_lift`` (m): EGAs that reach into the table are backed
    #: off by up to this much before the table stage (tried after the full-depth ones);
    #: None: off (every such EGA is removed, as in the paper)
    lift: float | None = 0.017

    def __post_init__(self):
        import inspect

        allowed = {"mode", "fit"} | set(inspect.signature(seen_flags).parameters) - \
            {"egas", "points_W"}
        bad = sorted(set(self.seen) - allowed)
        if bad:
            raise InputError(f"ProposalParams.seen: unknown key(s) {', '.join(bad)}; expected "
                             f"some of {', '.join(sorted(allowed))}")
        if self.seen.get("mode", "rank") not in ("rank", "filter"):
            raise InputError(f"ProposalParams.seen['mode']: expected 'rank' or 'filter', got "
                             f"{self.seen['mode']!r}")

    def lift_egas(self, egas: Egas) -> tuple[Egas, np.ndarray]:
        """:func:`lift_off_table` with ``lift`` as its ``max_lift`` and the table of
        ``table`` (its top, footprint and clearance); ``lift`` None: unchanged, none lifted."""
        if self.lift is None or not len(egas):
            return egas, np.zeros(len(egas), bool)
        keys = ("table_z", "table_xy", "clearance")
        return lift_off_table(egas, self.lift, **{k: v for k, v in self.table.items()
                                                  if k in keys})

    def relaxed(self, level: int, roi_margin: float = 0.05) -> "ProposalParams":
        """The reductions relaxed, for a robot that found no EGA to try (not in the paper):
        level 1 widens the region of interest by ``roi_margin`` on each horizontal side; level
        2 also keeps every EGA of a collinear group and skips co-colority, so EGAs from other
        pairs are tried. Level 0: these parameters."""
        if level <= 0:
            return self
        lo = (self.roi_lo[0] - roi_margin, self.roi_lo[1] - roi_margin) + tuple(self.roi_lo[2:])
        hi = (self.roi_hi[0] + roi_margin, self.roi_hi[1] + roi_margin) + tuple(self.roi_hi[2:])
        out = replace(self, roi_lo=lo, roi_hi=hi)
        if level >= 2:
            out = replace(out, collinear_groups=False, cocolority=False)
        return out


@dataclass(frozen=True)
class Proposal:
    """Output of :func:`propose_egas`: every EGA generated, the reduced and ranked ones, Table 1."""

    primitives: Primitives3D      # (direction-refined) primitives the EGAs were made from
    pairs: np.ndarray
    egas: Egas
    reduced: Egas                 # ranked: try in this order
    table: ReductionTable
    groups: np.ndarray
    #: (K, 4, 4) X_WG of the EGAs the seen-surface check flagged (:func:`filter_seen_collision`;
    #: removed in its "filter" mode, tried after the others in its "rank" mode)
    seen_hits: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    #: (L, 4, 4) X_WG of the EGAs :func:`lift_off_table` backed off and of the wide grasps
    #: fitted around them (shallower grasps, tried after the full-depth ones); it may hold
    #: poses a later stage removed
    lifted: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))


def propose_egas(P: Primitives3D, cameras, params: ProposalParams = ProposalParams(),
                 reachable=None, self_collision_free=None, max_ik_checks: int | None = None,
                 progress: bool = False, seen_points_W=None) -> Proposal:
    """Paper E §3: co-planar pairs → EGA1–4 → reductions (Table 1) → ranked EGAs.

    Order: collinear groups, co-colority, the lift of EGAs that reach into the table
    (:func:`lift_off_table`, ``params.lift``), region of interest, table/floor, the seen
    surface (:func:`seen_flags`, :func:`fit_to_seen`), ranking, the IK budget, reachability and
    self-collision, ranking again (full-depth EGAs, then lifted ones, then seen-surface hits).

    Args:
        P: 3D primitives in W.
        cameras: the calibrated cameras (collinearity and co-colority are computed on the 2D
            projections, paper E §2.2); the first one is used for co-colority.
        reachable, self_collision_free: optional callables ``(X_WG, δ) -> bool`` (the station's
            IK and its collision query); run on the best-ranked ``max_ik_checks`` EGAs only.
        seen_points_W: the observed surface points (N, 3) (e.g. the RGB-D cloud), for the
            seen-surface collision stage (:func:`filter_seen_collision`); None: no such stage.
    """
    from oac_drake.perception import relations as rel

    cams = list(cameras)
    groups = rel.collinear_groups(P, cams) if len(P) else np.zeros(0, int)
    if params.refine_geometry and len(P):
        P = refine_directions_by_groups(P, groups)
    pairs, normals, scores = rel.coplanar_pairs(P, max_distance=params.coplanar_max_distance,
                                                max_pairs=params.max_pairs)
    if params.refine_geometry:
        normals = refine_plane_normals(P, pairs, normals)
    if params.line_pair_max_deg is not None and len(pairs):
        normals = line_pair_normals(P, pairs, normals, params.line_pair_max_deg,
                                    params.ega.up)
    if params.snap_vertical_deg is not None and len(pairs):
        normals = snap_vertical_planes(normals, params.snap_vertical_deg, params.ega.up)
    egas = generate_egas(P, pairs, normals, scores, params.ega)
    cocolor = (rel.cocolority(P, pairs, cams[0]) if len(pairs) else np.zeros(0, bool)) \
        if params.cocolority else None
    cur, table = reduce_egas(egas, groups=groups if params.collinear_groups else None,
                             pair_cocolor=cocolor)
    # the lift before the region of interest, so that applies to the pose the gripper goes to
    cur, up = params.lift_egas(cur)
    lifted = cur.X_WG[up]
    cur, t_rest = reduce_egas(cur, roi=(params.roi_lo, params.roi_hi),
                              table_kwargs=dict(params.table))
    table.rows += t_rest.rows
    seen_hits = np.zeros((0, 4, 4))
    seen_kw = dict(params.seen)
    mode = seen_kw.pop("mode", "rank")
    fit = bool(seen_kw.pop("fit", True))
    if seen_points_W is not None:
        cloud = SeenCloud(seen_points_W, seen_kw.get("min_z", 0.003))
        hit = seen_flags(cur, cloud, **seen_kw)
        if fit and len(cur):
            # wide grasps fitted around lifted pinches are shallower too (tried with them)
            low = poses_in(cur.X_WG, lifted)
            parts = [fit_to_seen(cur.subset(np.flatnonzero(m)), cloud, flagged=hit[m],
                                 **seen_kw) for m in (~low, low)]       # pass the check
            parts = [f.subset(filter_table_collision(f, **dict(params.table))) for f in parts]
            fitted = concat_egas(parts[0], parts[1])
            lifted = np.concatenate([lifted, parts[1].X_WG])
            table.add_gain(FIT_STAGE, len(cur), len(cur) + len(fitted))
            egas, cur = concat_egas(egas, fitted), concat_egas(cur, fitted)
            hit = np.concatenate([hit, np.zeros(len(fitted), bool)])
        seen_hits = cur.X_WG[hit]
        if mode == "filter":
            table.add(SEEN_STAGE, len(cur), int((~hit).sum()))
            cur = cur.subset(np.flatnonzero(~hit))
    cur = _seen_last(cur.subset(rank_egas(cur, params.type_priority, plane_support(cur, P))),
                     seen_hits, lifted)
    if max_ik_checks is not None and len(cur) > max_ik_checks:
        before = len(cur)
        cur = cur.subset(np.arange(max_ik_checks))
        table.add(f"IK budget (best {max_ik_checks} ranked)", before, len(cur))
    if reachable is not None or self_collision_free is not None:
        cur, t2 = reduce_egas(cur, reachable=reachable, self_collision_free=self_collision_free,
                              progress=progress)
        table.rows += t2.rows
    cur = _seen_last(cur.subset(rank_egas(cur, params.type_priority, plane_support(cur, P))),
                     seen_hits, lifted)
    return Proposal(P, pairs, egas, cur, table, groups, seen_hits, lifted)


def _seen_last(egas: Egas, seen_hits: np.ndarray, lifted: np.ndarray | None = None) -> Egas:
    """``egas`` with the shallower ones in ``lifted`` (X_WG) behind the full-depth ones, and
    those in ``seen_hits`` behind both, each part in its order: the seen-surface check ranks
    (``mode="rank"``) rather than removes, so a patient robot still tries them when the rest
    failed."""
    if not len(egas) or (not len(seen_hits) and (lifted is None or not len(lifted))):
        return egas
    key = np.zeros(len(egas), int)
    if lifted is not None and len(lifted):
        key[poses_in(egas.X_WG, lifted)] = 1
    if len(seen_hits):
        key[poses_in(egas.X_WG, seen_hits)] = 2
    return egas.subset(np.argsort(key, kind="stable"))
