"""Symmetries of an object in 3D, and pose errors over symmetry-equivalent poses (no pydrake).

Not in the papers. A pose of a symmetric object is only defined up to the rotations that map
the object onto itself; an estimate that differs from the truth by such a rotation is as right
as the truth. :func:`symmetry_rotations` finds those rotations from points of the object (with
optional labels, e.g. part colours or appearance classes: a rotation must map points onto points
of the same label, so a box with a band at its top is not symmetric upside down), and
:func:`symmetric_pose_error` measures an estimate against the nearest equivalent of the truth.

The same function serves the evaluation (points sampled on the true mesh, labels the part
colours) and the robot (its learned model points, labels the appearance classes): the
evaluation generalises ``oac.lifecycle.yaw_symmetry``/``pose_error`` (turns about the vertical
only) to any axis.

Candidate axes through the centre of the points' bounding box: the frame's own x, y, z and the
principal axes of the points; for each axis the turns 360°/n (n = 2, 3, 4, 6, 8) that map the
points onto themselves (the ``quantile`` of nearest-neighbour distances, same label, ≤ ``tol``),
and "continuous" when turns of 7°, 13°, 29° and 61° all do (a body of revolution). The discrete
turns are closed into a group (products, at most 48 elements); a continuous axis adds its turns
every ``continuous_step_deg``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from oac_drake.errors import InputError

_ORDERS = (8, 6, 4, 3, 2)


def _rot(axis, angle) -> np.ndarray:
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


@dataclass(frozen=True)
class Symmetry:
    """The rotations (G, 3, 3) about ``center`` (in the points' frame) that map the object onto
    itself (the identity first), and the axes found continuous (body of revolution)."""

    rotations: np.ndarray
    center: np.ndarray
    continuous_axes: tuple = ()

    @property
    def order(self) -> int:
        return int(len(self.rotations))

    def transforms(self) -> np.ndarray:
        """(G, 4, 4) the rotations as motions about ``center``: x ↦ S (x − c) + c."""
        G = np.tile(np.eye(4), (len(self.rotations), 1, 1))
        G[:, :3, :3] = self.rotations
        G[:, :3, 3] = self.center - self.rotations @ self.center
        return G

    def expressed_in(self, X_AB) -> "Symmetry":
        """This symmetry (given in frame A) expressed in frame B, with ``X_AB`` the 4×4 pose of
        B in A: S_B = R_ABᵀ S_A R_AB about the centre taken into B. E.g. a true mesh's symmetry
        (frame T) in a learned object frame O: ``object_symmetry(name).expressed_in(X_TO)``."""
        X = np.asarray(X_AB, float)
        R, t = X[:3, :3], X[:3, 3]
        rots = np.einsum("ji,gjk,kl->gil", R, self.rotations, R)
        return Symmetry(rots, R.T @ (self.center - t),
                        tuple(R.T @ a for a in self.continuous_axes))

    @staticmethod
    def none(center=(0.0, 0.0, 0.0)) -> "Symmetry":
        return Symmetry(np.eye(3)[None], np.asarray(center, float))


def symmetry_rotations(points, labels=None, *, tol: float = 0.003, quantile: float = 0.95,
                       continuous_step_deg: float = 2.0, center=None,
                       max_group: int = 48) -> Symmetry:
    """The object's symmetry rotations (module docstring) from ``points`` (N, 3) in its frame.

    Args:
        points: points of the object (a dense surface sample, or a learned model's points).
        labels: optional (N,) labels; a symmetry maps every point near a point of its label.
        tol: distance (m) within which a turned point must find a point (of its label); at
            least 1.5 × the points' own nearest-neighbour spacing (at ``quantile``).
        quantile: that must hold for this fraction of the points (outliers, sampling).
        center: the centre of the turns (default: the centre of the bounding box).
    """
    P = np.asarray(points, float).reshape(-1, 3)
    if len(P) < 4 or not np.all(np.isfinite(P)):
        raise InputError(f"symmetry_rotations: need >= 4 finite points, got {len(P)}")
    lab = np.zeros(len(P), int) if labels is None else np.asarray(labels).reshape(-1)
    if lab.shape[0] != len(P):
        raise InputError(f"symmetry_rotations: {len(P)} points but {lab.shape[0]} labels")
    c = (P.max(0) + P.min(0)) / 2 if center is None else np.asarray(center, float)
    Q = P - c
    groups = {v: np.flatnonzero(lab == v) for v in np.unique(lab)}
    trees = {v: cKDTree(Q[ix]) for v, ix in groups.items()}

    # a sparse sample's own spacing: a turned point is as far from the nearest sample as a
    # sample is from its neighbour, so the tolerance is at least that (at the same quantile)
    own = np.empty(len(Q))
    for v, ix in groups.items():
        own[ix] = trees[v].query(Q[ix], k=2)[0][:, 1] if len(ix) > 1 else np.inf
    tol_eff = max(float(tol), 1.5 * float(np.quantile(own[np.isfinite(own)], quantile))
                  if np.any(np.isfinite(own)) else float(tol))

    def maps(R) -> bool:
        Y = Q @ R.T
        d = np.empty(len(Q))
        for v, ix in groups.items():
            d[ix] = trees[v].query(Y[ix])[0]
        return float(np.quantile(d, quantile)) <= tol_eff

    axes = [np.eye(3)[k] for k in range(3)]
    w, V = np.linalg.eigh(np.cov(Q.T))
    for k in range(3):
        if not any(abs(float(V[:, k] @ a)) > np.cos(np.radians(5)) for a in axes):
            axes.append(V[:, k] / np.linalg.norm(V[:, k]))
    gens, cont = [], []
    for a in axes:
        if all(maps(_rot(a, np.radians(d))) for d in (7.0, 13.0, 29.0, 61.0)):
            cont.append(a)
            continue
        for n in _ORDERS:
            if maps(_rot(a, 2 * np.pi / n)):
                gens.append(_rot(a, 2 * np.pi / n))
                break
    # close the discrete turns (and the half turns that flip a continuous axis) into a group
    group = [np.eye(3)]

    def add(R) -> bool:
        if any(np.abs(R - G).max() < 1e-6 for G in group):
            return False
        group.append(R)
        return True

    frontier = list(gens)
    while frontier and len(group) < max_group:
        R = frontier.pop()
        if add(R):
            frontier.extend(R @ G for G in list(group))
            frontier.extend(G @ R for G in list(group))
    rots = group
    if cont:
        a = cont[0]
        turns = [_rot(a, np.radians(t)) for t in np.arange(0.0, 360.0, continuous_step_deg)]
        rots = [T @ G for G in group for T in turns]
    return Symmetry(np.asarray(rots), c, tuple(np.asarray(a) for a in cont))


def symmetric_pose_error(X_est, X_true, symmetry: Symmetry | None = None,
                         center=None) -> tuple[float, float]:
    """(translation m, rotation deg) of the estimate X_est of an object's pose against the
    nearest symmetry-equivalent of X_true (both 4×4, object frame → world).

    The equivalents are X_true · S for S in ``symmetry.transforms()`` (turns about the symmetry
    centre c in the object frame); the translation error is measured at ``center`` (default c),
    where every S leaves it unchanged, the rotation error is the smallest over S."""
    A = np.asarray(X_est, float)
    B = np.asarray(X_true, float)
    sym = symmetry or Symmetry.none()
    c = sym.center if center is None else np.asarray(center, float)
    e_t = float(np.linalg.norm((A[:3, :3] @ c + A[:3, 3]) - (B[:3, :3] @ c + B[:3, 3])))
    R_true = B[:3, :3] @ sym.rotations                      # (G, 3, 3)
    D = np.einsum("gji,jk->gik", R_true, A[:3, :3])         # R_true^T R_est
    cos = (np.trace(D, axis1=1, axis2=2) - 1) / 2
    e_r = float(np.degrees(np.arccos(np.clip(cos.max(), -1, 1))))
    return e_t, e_r


def canonical_pose(X, symmetry: Symmetry, X_prefer) -> np.ndarray:
    """Among the poses X · S equivalent to ``X`` (S in ``symmetry``), the one whose rotation is
    nearest ``X_prefer``'s: one deterministic representative, chosen the way
    :func:`symmetric_pose_error` compares (the robot's side of "the same symmetries")."""
    X = np.asarray(X, float)
    G = symmetry.transforms()
    cand = X @ G
    D = np.einsum("gji,jk->gik", cand[:, :3, :3], np.asarray(X_prefer, float)[:3, :3])
    return cand[int(np.argmax(np.trace(D, axis1=1, axis2=2)))].copy()


def object_symmetry(name: str, n: int = 6000, seed: int = 0, quantile: float = 0.99) -> Symmetry:
    """Evaluation: the symmetry of built-in object ``name`` (``oac_drake.objects``) in its frame
    O, from ``n`` surface samples per 0.02 m² of its visual parts labelled by part colour (the
    ground truth the robot's learned-model symmetry is compared with). A dense sample and the
    0.99 quantile keep a small coloured cap (the ball's) from being lost."""
    import trimesh

    from oac_drake.objects import get_object, part_mesh

    pts, lab, cols = [], [], {}
    for part in get_object(name).parts:
        if not part.visual:
            continue
        m = part_mesh(part)
        k = max(50, int(n * m.area / 0.02))
        p, _ = trimesh.sample.sample_surface(m, k, seed=seed)
        pts.append(np.asarray(p))
        lab.append(np.full(len(p), cols.setdefault(tuple(part.color or (0, 0, 0)), len(cols))))
    return symmetry_rotations(np.concatenate(pts), np.concatenate(lab), quantile=quantile)
