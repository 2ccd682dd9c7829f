"""Minimum-volume bounding box (MVBB) of a 3D point set.

Paper C (Huebner, Sommerfeld, Ruthotto, Kragic, "Minimum Volume Bounding Box Decomposition for
Robot Grasping"), §IV, bases its decomposition on the approximate MVBB of Barequet and
Har-Peled [15] ("Efficiently approximating the minimum-volume bounding box of a point set in three
dimensions", J. Algorithms 2001). :func:`mvbb` follows that algorithm:

1. Reduce the input: large inputs to the grid core set of [15] (per grid cell of the three
   coordinate planes of the diameter box, the two extreme points), then to its
   convex-hull vertices (qhull); points the core set missed are added back at the end (step 6).
   (:func:`mvbb_prepare` stops here: its hull volume is a lower bound of every box's volume.)
2. *Approximate diameter direction*: a few farthest-point sweeps give a direction d1 close to the
   diameter; the same in the plane orthogonal to d1 gives d2; d3 = d1 x d2. The box aligned with
   (d1, d2, d3) is a constant-factor approximation of the MVBB.
3. *Point sampling*: ``samples`` hull vertices are drawn (seeded) plus the extreme vertices along
   the three approximate axes (paper: 200 samples; 300 for stereo data).
4. *Grid search over directions*: every direction ``R_d @ (i, j, k)``, ``i, j, k`` in
   ``{-grid..grid}`` (paper: grid = 3: 7^3 - 1 grid vectors, 145 distinct directions up to sign),
   is tried as one box axis; the two other axes come from the minimum-area rectangle of the sample
   projected onto the orthogonal plane (rotating calipers). The direction of least sampled volume
   wins. The axis-aligned and PCA frames and the normals of the largest hull faces are added as
   candidates, so the result is never worse than those boxes.
5. *Local optimisation* (as in Barequet & Har-Peled's "improve by optimising one axis at a
   time", also used by ApproxMVBB): keep one box axis, re-solve the minimum-area rectangle
   of all hull vertices in the orthogonal plane, accept if the volume drops; repeat over the three
   axes until no axis improves.
6. Points outside the core set's box are added to the hull and step 5 is repeated (<= 3 times);
   on a curved input, a last step 5 on a finer hull (all points, or a 64-cell core set).

The final extents are always computed from *all* input points in float64, so every point lies in
its box up to rounding. :func:`mvbb_reference` is the near-exact reference used by tests and the
benchmark: every distinct hull-face normal is tried as an axis with the exact 2D minimum-area
rectangle (O'Rourke's observation that an optimal box has a face flush with the hull in the common
case; this is also what ``trimesh.bounds.oriented_bounds`` does), followed by the same local
optimisation.

Degenerate inputs give a defined result: one point (or only duplicates) -> a box of extent 0;
collinear points -> extent 0 across the line; coplanar points -> the exact 2D minimum-area
rectangle with extent 0 along the plane normal. Empty or non-finite input raises
:class:`~oac_drake.errors.InputError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
import math
from math import gcd

import cv2
import numpy as np

from oac_drake.kernels import optional_module
from scipy.spatial import ConvexHull, QhullError

from oac_drake.errors import InputError

#: Paper C §V: "The grid parameter ... we keep it small at 3. We decide to sample sets of 200
#: points".
DEFAULT_GRID = 3
DEFAULT_SAMPLES = 200


@dataclass(frozen=True)
class OrientedBox:
    """An oriented box: ``center`` (3,), ``rotation`` (3, 3) whose columns are the box axes in the
    input frame (a proper rotation), ``extent`` (3,) full side lengths, and the number of points
    it was fitted to."""

    center: np.ndarray
    rotation: np.ndarray
    extent: np.ndarray
    num_points: int = 0

    @property
    def volume(self) -> float:
        return float(np.prod(self.extent))

    @property
    def half_extent(self) -> np.ndarray:
        return 0.5 * self.extent

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Coordinates of ``points`` (N, 3) in the box frame (origin at the centre)."""
        return (np.asarray(points, dtype=np.float64) - self.center) @ self.rotation

    def contains(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Boolean mask: which points lie in the box, ``tol`` relative to the box's size."""
        scale = max(float(np.max(self.extent)), float(np.max(np.abs(self.center))), 1e-300)
        loc = np.abs(self.to_local(points))
        return np.all(loc <= self.half_extent + tol * scale, axis=1)

    def corners(self) -> np.ndarray:
        """The eight corners (8, 3) in the input frame."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                          for sz in (-1, 1)], float)
        return self.center + (signs * self.half_extent) @ self.rotation.T

    def as_dict(self) -> dict:
        return {"center": [float(v) for v in self.center],
                "rotation": [[float(v) for v in row] for row in self.rotation],
                "extent": [float(v) for v in self.extent],
                "num_points": int(self.num_points)}

    def transformed(self, X_AB: np.ndarray) -> "OrientedBox":
        """This box (given in frame B) expressed in frame A, ``X_AB`` a 4x4 rigid transform."""
        X = np.asarray(X_AB, dtype=np.float64)
        return OrientedBox(X[:3, :3] @ self.center + X[:3, 3], X[:3, :3] @ self.rotation,
                           self.extent.copy(), self.num_points)


@dataclass
class MvbbStats:
    """What :func:`mvbb` did (for benchmarks and debugging)."""

    num_points: int = 0
    num_hull_vertices: int = 0
    num_directions: int = 0
    volume_diameter_box: float = float("nan")
    volume_after_grid: float = float("nan")
    volume_final: float = float("nan")
    optimisation_sweeps: int = 0
    degenerate: str = ""
    extra: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------
# helpers


def _as_points(points, name: str = "points") -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"{name}: expected an (N, 3) array of numbers ({e})") from e
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"{name}: expected shape (N, 3), got {pts.shape}")
    if pts.shape[0] == 0:
        raise InputError(f"{name}: expected at least one point, got 0")
    if not np.isfinite(pts).all():
        bad = int((~np.isfinite(pts).all(axis=1)).sum())
        raise InputError(f"{name}: {bad} of {len(pts)} points are NaN or infinite")
    return pts


def _proper(R: np.ndarray) -> np.ndarray:
    """Orthonormalise (Gram-Schmidt on the columns, in order: what QR with a positive diagonal
    gives) and make right-handed (the third column is the cross product of the first two)."""
    (a0, b0, c0), (a1, b1, c1), (a2, b2, c2) = np.asarray(R, dtype=np.float64).tolist()
    n = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if n == 0.0:
        return _proper_qr(R)
    a0, a1, a2 = a0 / n, a1 / n, a2 / n
    d = a0 * b0 + a1 * b1 + a2 * b2
    b0, b1, b2 = b0 - d * a0, b1 - d * a1, b2 - d * a2
    n = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if n < 1e-9:                                 # (nearly) dependent columns
        return _proper_qr(R)
    b0, b1, b2 = b0 / n, b1 / n, b2 / n
    return np.array([[a0, b0, a1 * b2 - a2 * b1],
                     [a1, b1, a2 * b0 - a0 * b2],
                     [a2, b2, a0 * b1 - a1 * b0]])


def _proper_qr(R: np.ndarray) -> np.ndarray:
    """:func:`_proper` for rank-deficient frames: QR, signs, right-handed."""
    Q, r = np.linalg.qr(R)
    Q = Q * np.sign(np.where(np.diag(r) == 0, 1.0, np.diag(r)))
    if np.linalg.det(Q) < 0:
        Q[:, 2] = -Q[:, 2]
    return Q


def _lo_hi(points: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of the points' coordinates along the columns of R. Computed on the (3, N)
    layout: numpy reduces a contiguous row ~100x faster than a column of an (N, 3) array."""
    lt = R.T @ points.T
    return lt.min(axis=1), lt.max(axis=1)


def box_from_frame(points: np.ndarray, R: np.ndarray) -> OrientedBox:
    """The smallest box with axes ``R`` (columns) that contains ``points`` (float64, exact)."""
    lo, hi = _lo_hi(points, R)
    return OrientedBox(R @ (0.5 * (lo + hi)), R.copy(), hi - lo, int(len(points)))


def _frame_volume(points: np.ndarray, R: np.ndarray) -> float:
    lo, hi = _lo_hi(points, R)
    return float(np.prod(hi - lo))


def _orthonormal_basis(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing unit ``v`` to a right-handed frame (e1, e2, v)."""
    e1, e2 = _bases(np.asarray(v, dtype=np.float64)[None, :])
    return e1[0], e2[0]


def min_area_rectangle(p2: np.ndarray) -> tuple[float, float]:
    """Exact minimum-area enclosing rectangle of 2D points by rotating calipers.

    Returns ``(angle, area)``: the rectangle's first side has direction (cos a, sin a).
    """
    p2 = np.asarray(p2, dtype=np.float64)
    if len(p2) < 3:
        d = p2[-1] - p2[0]
        return float(np.arctan2(d[1], d[0])) if np.any(d) else 0.0, 0.0
    c = p2.mean(axis=0)
    q = p2 - c
    try:
        h = q[ConvexHull(q).vertices]
    except QhullError:  # collinear in 2D
        _, _, vt = np.linalg.svd(q, full_matrices=False)
        return float(np.arctan2(vt[0, 1], vt[0, 0])), 0.0
    e = np.roll(h, -1, axis=0) - h
    theta = np.arctan2(e[:, 1], e[:, 0])
    ang = np.unique(np.round(theta % (np.pi / 2), 12))
    ca, sa = np.cos(ang), np.sin(ang)
    if len(h) <= _CALIPER_WINDOW_MIN:
        u = h[:, 0][None, :] * ca[:, None] + h[:, 1][None, :] * sa[:, None]
        v = -h[:, 0][None, :] * sa[:, None] + h[:, 1][None, :] * ca[:, None]
    else:
        u, v = _caliper_coordinates(h, theta, ang, ca, sa)
    area = (u.max(1) - u.min(1)) * (v.max(1) - v.min(1))
    k = int(np.argmin(area))
    return float(ang[k]), float(area[k])


#: hulls up to this many vertices are evaluated at every vertex for every angle
_CALIPER_WINDOW_MIN = 24
#: vertices on each side of the extreme one that the calipers evaluate
_CALIPER_HALF_WINDOW = 3


def _caliper_coordinates(h: np.ndarray, theta: np.ndarray, ang: np.ndarray, ca: np.ndarray,
                         sa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotated coordinates u = x cos a + y sin a and v = -x sin a + y cos a of a convex
    polygon ``h`` (counter-clockwise, edge directions ``theta``) at every angle ``ang``, but only
    at the few vertices around each of the four extreme ones (rotating calipers: the extreme
    vertex of a direction is found from the sorted outward edge normals), so that max/min over
    them are the max/min over all vertices -- (A, 4 x (2w + 1)) values instead of (A, H)."""
    H = len(h)
    normal = np.unwrap(theta - np.pi / 2)          # outward normal of edge j, increasing
    base = normal[0]
    w = _CALIPER_HALF_WINDOW
    offs = np.arange(-w, w + 1)
    idx = []
    for phi in (ang, ang + np.pi, ang + np.pi / 2, ang - np.pi / 2):   # +u, -u, +v, -v
        j = np.searchsorted(normal, base + np.mod(phi - base, 2 * np.pi), side="right") - 1
        idx.append((j[:, None] + 1 + offs[None, :]) % H)   # edge j ends at the extreme vertex
    idx = np.concatenate(idx, axis=1)                           # (A, 4 (2w + 1))
    x, y = h[idx, 0], h[idx, 1]
    return x * ca[:, None] + y * sa[:, None], -x * sa[:, None] + y * ca[:, None]


def _min_area_rectangle_fast(p2: np.ndarray) -> float:
    """Angle of the minimum-area rectangle via OpenCV (float32; used in the search only)."""
    c = p2.mean(axis=0)
    s = float(np.abs(p2 - c).max()) or 1.0
    (_, _), (_, _), a = cv2.minAreaRect(((p2 - c) / s).astype(np.float32))
    return float(np.deg2rad(a))


def _bases(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`_orthonormal_basis` for unit rows ``v`` (D, 3)."""
    a = np.zeros_like(v)
    use_x = np.abs(v[:, 0]) < 0.9
    a[use_x, 0] = 1.0
    a[~use_x, 1] = 1.0
    e1 = _cross(v, a)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, _cross(v, e1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _frames_with_axes(pts: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """(D, 3, 3) frames, third axis ``dirs[d]``, in-plane axes from OpenCV's min-area rectangle
    of the projected points (the search step; exact extents are recomputed afterwards)."""
    e1, e2 = _bases(dirs)
    c = pts.mean(axis=0)
    q = pts - c
    p1, p2 = e1 @ q.T, e2 @ q.T  # (D, S)
    s = np.maximum(np.maximum(np.abs(p1).max(1), np.abs(p2).max(1)), 1e-300)[:, None]
    p2d = np.empty(p1.shape + (2,), np.float32)  # (D, S, 2): the float64 quotients, rounded
    np.divide(p1, s, out=p2d[..., 0], casting="unsafe")
    np.divide(p2, s, out=p2d[..., 1], casting="unsafe")
    ang = np.deg2rad([cv2.minAreaRect(x)[2] for x in p2d])[:, None]
    u1 = np.cos(ang) * e1 + np.sin(ang) * e2
    return np.stack([u1, _cross(dirs, u1), dirs], axis=-1)


def _frame_volumes(pts: np.ndarray, frames: np.ndarray) -> np.ndarray:
    loc = np.matmul(np.swapaxes(frames, 1, 2), pts.T)  # (D, 3, N)
    return np.prod(loc.max(axis=2) - loc.min(axis=2), axis=1)


def _frame_with_axis(pts: np.ndarray, v: np.ndarray, exact: bool) -> np.ndarray:
    """Frame whose third axis is ``v`` and whose two others are the min-area rectangle's sides
    of ``pts`` projected onto the plane orthogonal to ``v``."""
    v = np.asarray(v, dtype=np.float64)
    a0 = (1.0, 0.0, 0.0) if abs(v[0]) < 0.9 else (0.0, 1.0, 0.0)
    e1 = np.array([v[1] * a0[2] - v[2] * a0[1], v[2] * a0[0] - v[0] * a0[2],
                   v[0] * a0[1] - v[1] * a0[0]])
    e1 /= np.sqrt(e1 @ e1)
    e2 = np.array([v[1] * e1[2] - v[2] * e1[1], v[2] * e1[0] - v[0] * e1[2],
                   v[0] * e1[1] - v[1] * e1[0]])
    E = np.empty((3, 2))
    E[:, 0], E[:, 1] = e1, e2
    p2 = pts @ E
    if exact:
        a = min_area_rectangle(p2)[0]
    else:
        c = p2.mean(axis=0)
        p2 = p2 - c
        s = float(np.abs(p2).max()) or 1.0
        a = float(np.deg2rad(cv2.minAreaRect((p2 * (1.0 / s)).astype(np.float32))[2]))
    u1 = np.cos(a) * e1 + np.sin(a) * e2
    R = np.empty((3, 3))
    R[:, 0] = u1
    R[:, 1] = [v[1] * u1[2] - v[2] * u1[1], v[2] * u1[0] - v[0] * u1[2],
               v[0] * u1[1] - v[1] * u1[0]]
    R[:, 2] = v
    return R


@lru_cache(maxsize=16)
def _grid_directions_cached(grid: int) -> np.ndarray:
    return _grid_directions(grid)


def grid_directions(grid: int) -> np.ndarray:
    """Distinct unit directions (up to sign) of the integer vectors in ``{-grid..grid}^3``."""
    if grid < 1:
        raise InputError(f"grid: expected an integer >= 1, got {grid}")
    return _grid_directions_cached(int(grid)).copy()


def _grid_directions(grid: int) -> np.ndarray:
    """Distinct unit directions (up to sign) of the integer vectors in ``{-grid..grid}^3``."""
    if grid < 1:
        raise InputError(f"grid: expected an integer >= 1, got {grid}")
    r = np.arange(-grid, grid + 1)
    ijk = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    out = set()
    for i, j, k in ijk:
        if i == j == k == 0:
            continue
        g = gcd(gcd(abs(int(i)), abs(int(j))), abs(int(k)))
        t = (int(i) // g, int(j) // g, int(k) // g)
        first = next(x for x in t if x != 0)
        if first < 0:
            t = (-t[0], -t[1], -t[2])
        out.add(t)
    d = np.array(sorted(out), dtype=np.float64)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _farthest(pts: np.ndarray, p: np.ndarray) -> np.ndarray:
    d = pts - p
    return pts[int(np.argmax(np.einsum("ij,ij->i", d, d)))]


def approx_diameter_direction(pts: np.ndarray, sweeps: int = 3) -> np.ndarray:
    """Unit direction of an approximate diameter (farthest-point sweeps; a 1/sqrt(3) approx.)."""
    q = _farthest(pts, pts.mean(axis=0))
    best, best_d = None, -1.0
    for _ in range(sweeps):
        p = _farthest(pts, q)
        d = float(((p - q) ** 2).sum())
        if d <= best_d:
            break
        best, best_d = (p - q), d
        q = p
    if best is None or best_d == 0.0:
        return np.array([1.0, 0.0, 0.0])
    return best / np.sqrt(best_d)


def diameter_frame(pts: np.ndarray) -> np.ndarray:
    """Barequet & Har-Peled's first box: axes along the approximate 3D diameter, then the 2D
    diameter of the projection onto the orthogonal plane."""
    d1 = approx_diameter_direction(pts)
    e1, e2 = _orthonormal_basis(d1)
    p2 = np.stack([pts @ e1, pts @ e2, np.zeros(len(pts))], axis=1)
    d2_2 = approx_diameter_direction(p2)
    d2 = d2_2[0] * e1 + d2_2[1] * e2
    n = np.linalg.norm(d2)
    d2 = e1 if n < 1e-12 else d2 / n
    return _proper(np.stack([d1, d2, np.cross(d1, d2)], axis=1))


def pca_frame(pts: np.ndarray) -> np.ndarray:
    q = pts - pts.mean(axis=0)
    w, V = np.linalg.eigh(q.T @ q)
    return _proper(V[:, ::-1])


def _start(pts: np.ndarray, stats):
    """Common start of both MVBB routines: stats, centroid, centred points, principal axes, and
    the defined box of a degenerate (rank < 3) input, or None."""
    st = stats if stats is not None else MvbbStats()
    st.num_points = len(pts)
    c0 = pts.mean(axis=0)
    q = pts - c0
    rank, R_pca = _degeneracy(q)
    box = _degenerate_box(pts, q, rank, R_pca, st) if rank < 3 else None
    return st, c0, q, R_pca, box


def _degeneracy(q: np.ndarray) -> tuple[int, np.ndarray]:
    """Affine rank (0..3) of centred points and their principal axes (columns)."""
    scale = float(np.abs(q).max())
    if scale == 0.0:
        return 0, np.eye(3)
    R = pca_frame(q)
    lo, hi = _lo_hi(q, R)
    ext = hi - lo
    tol = 1e-10 * scale
    return int((ext > tol).sum()), R


def _axis_frame(PT: np.ndarray, v, exact: bool) -> tuple[np.ndarray, float]:
    """:func:`_frame_with_axis` and its box volume for points given as ``PT`` (3, H) (rows
    contiguous: projections and extremes are row reductions), with the small vector algebra in
    Python floats (the same IEEE operations, without numpy's per-call overhead)."""
    v0, v1, v2 = float(v[0]), float(v[1]), float(v[2])
    if abs(v0) < 0.9:                       # e1 = v x (1, 0, 0)
        e10, e11, e12 = 0.0, v2, -v1
    else:                                   # e1 = v x (0, 1, 0)
        e10, e11, e12 = -v2, 0.0, v0
    n = math.sqrt(e10 * e10 + e11 * e11 + e12 * e12)
    e10, e11, e12 = e10 / n, e11 / n, e12 / n
    e20, e21, e22 = v1 * e12 - v2 * e11, v2 * e10 - v0 * e12, v0 * e11 - v1 * e10
    p2 = np.array([[e10, e11, e12], [e20, e21, e22]]) @ PT          # (2, H)
    if exact:
        a = min_area_rectangle(p2.T)[0]
    else:
        p2 -= p2.sum(axis=1, keepdims=True) / p2.shape[1]     # the mean (numpy's formula)
        s = float(np.abs(p2).max()) or 1.0
        p2 *= 1.0 / s
        a = math.radians(cv2.minAreaRect(p2.T.astype(np.float32))[2])
    ca, sa = math.cos(a), math.sin(a)
    u0, u1, u2 = ca * e10 + sa * e20, ca * e11 + sa * e21, ca * e12 + sa * e22
    w0, w1, w2 = v1 * u2 - v2 * u1, v2 * u0 - v0 * u2, v0 * u1 - v1 * u0
    R = np.array([[u0, w0, v0], [u1, w1, v1], [u2, w2, v2]])
    lt = R.T @ PT
    e = (lt.max(axis=1) - lt.min(axis=1)).tolist()
    return R, e[0] * e[1] * e[2]


def _local_optimise(hull_pts: np.ndarray, R: np.ndarray, vol: float, max_sweeps: int = 20,
                    exact: bool = False, rtol: float = 1e-7) -> tuple[np.ndarray, float, int]:
    """Coordinate descent: per axis, the min-area rectangle in the orthogonal plane (OpenCV's
    rotating calipers in float32 on normalised coordinates, or our float64 one if ``exact``).

    A frame accepted from axis v has v as its third column; re-solving that axis on the same
    points gives the same frame again, so it is skipped until another axis changes the frame."""
    PT = np.ascontiguousarray(hull_pts.T)
    sweeps = 0
    solved = -1                     # the column of R whose rectangle R already is
    for sweeps in range(1, max_sweeps + 1):
        improved = False
        for k in range(3):
            if k == solved:
                continue
            Rk, vk = _axis_frame(PT, R[:, k], exact)
            if vk < vol * (1.0 - rtol):
                R, vol, improved, solved = Rk, vk, True, 2
        if not improved:
            break
    return _proper(R), vol, sweeps


def _degenerate_box(pts: np.ndarray, q: np.ndarray, rank: int, R_pca: np.ndarray,
                    stats: MvbbStats) -> OrientedBox:
    stats.degenerate = {0: "single point", 1: "collinear", 2: "coplanar"}[rank]
    if rank <= 1:
        R = R_pca if rank == 1 else np.eye(3)
    else:
        n = R_pca[:, 2]
        R = _proper(_frame_with_axis(q, n, exact=True))
    box = box_from_frame(pts, R)
    # the flat directions have no extent: what the frame's rounding leaves there (~1e-15 of the
    # scale) is set to 0, so a flat input's box has volume 0, like its axis-aligned box
    tol = 1e-10 * max(float(np.abs(q).max()), 1e-300)
    box = OrientedBox(box.center, box.rotation, np.where(box.extent <= tol, 0.0, box.extent),
                      box.num_points)
    stats.volume_final = box.volume
    return box


def _hull_vertices(q: np.ndarray) -> tuple[np.ndarray, ConvexHull | None]:
    return _hull_vertices_joggled(q)[:2]


def _hull_vertices_joggled(q: np.ndarray) -> tuple[np.ndarray, ConvexHull, bool]:
    """Hull vertices, the hull, and whether qhull needed joggling (``QJ``: nearly flat input)."""
    try:
        hull = ConvexHull(q)
        joggled = False
    except QhullError:
        hull = ConvexHull(q, qhull_options="QJ")
        joggled = True
    return q[hull.vertices], hull, joggled


def grid_coreset(q: np.ndarray, R: np.ndarray, cells: int) -> np.ndarray:
    """Barequet & Har-Peled's grid reduction: in the frame ``R``, bucket the points into a
    ``cells x cells`` grid on each of the three coordinate planes and keep, per occupied cell, the
    two extreme points along the third axis. The hull of this core set approximates the hull of
    all points (an eps-kernel with eps ~ 1/cells); indices into ``q`` are returned.

    Computed in numpy (per plane one unbuffered ``maximum.at`` / ``minimum.at`` over the cells);
    the compiled kernel (:mod:`oac_drake.grasping._kernels`, the same kept points) is used only
    when it is already running in this process or the input is huge: loading numba and its
    cached code costs 0.3-1.5 s on the first call in a process, more than the numpy selection
    costs below a few million points (``oac-drake mvbb FILE`` pays that first call)."""
    loc = R.T @ q.T  # (3, N)
    lo = loc.min(axis=1, keepdims=True)
    span = np.maximum(loc.max(axis=1, keepdims=True) - lo, 1e-300)
    kern = _warm_kernels(loc.shape[1])
    if kern is not None:  # the same cells and extremes in one compiled pass per plane
        return np.flatnonzero(kern.coreset_mask(np.ascontiguousarray(loc), lo[:, 0].copy(),
                                                span[:, 0].copy(), int(cells)))
    return _grid_coreset_at(loc, lo, span, int(cells))


def _grid_coreset_at(loc, lo, span, cells) -> np.ndarray:
    """:func:`grid_coreset`'s selection with ``ufunc.at``: per plane the maximum and minimum of
    the third coordinate per cell, then every point attaining one of them (all of them on
    ties) -- exactly :func:`_grid_coreset_numpy`'s points, ~2-3x faster (no sort)."""
    cell = np.minimum((cells * (loc - lo) / span).astype(np.int64), cells - 1)
    mask = np.zeros(loc.shape[1], bool)
    vmax = np.empty(cells * cells)
    vmin = np.empty(cells * cells)
    for a, b, c in ((0, 1, 2), (1, 2, 0), (0, 2, 1)):
        key = cell[a] * cells + cell[b]
        v = loc[c]
        vmax.fill(-np.inf)
        vmin.fill(np.inf)
        np.maximum.at(vmax, key, v)
        np.minimum.at(vmin, key, v)
        mask |= (v == vmax[key]) | (v == vmin[key])
    return np.flatnonzero(mask)


def _grid_coreset_numpy(loc, lo, span, cells) -> np.ndarray:
    """:func:`grid_coreset`'s selection by sorting the cell keys (the reference of the compiled
    kernel and of :func:`_grid_coreset_at`)."""
    cell = np.minimum((cells * (loc - lo) / span).astype(np.int64), cells - 1)
    keep = []
    for a, b, c in ((0, 1, 2), (1, 2, 0), (0, 2, 1)):
        key = (cell[a] * cells + cell[b]).astype(np.uint16 if cells <= 255 else np.int64)
        order = np.argsort(key, kind="stable")  # radix sort for small keys: O(N)
        ks = key[order]
        v = loc[c][order]
        start = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
        grp = np.repeat(np.arange(len(start)), np.diff(np.r_[start, len(ks)]))
        vmax = np.maximum.reduceat(v, start)[grp]
        vmin = np.minimum.reduceat(v, start)[grp]
        keep.append(order[v == vmax])
        keep.append(order[v == vmin])
    return np.unique(np.concatenate(keep))


#: above this many points the compiled core set is worth loading numba for (its first call in a
#: process costs about what the numpy selection costs on this many points)
KERNEL_MIN_POINTS = 5_000_000


def _kernels():
    """The compiled kernels (:mod:`oac_drake.grasping._kernels`), or None without numba."""
    return optional_module("oac_drake.grasping._kernels")


def _warm_kernels(n: int):
    """The compiled kernels if they already run in this process (a signature compiled or loaded)
    or ``n`` >= :data:`KERNEL_MIN_POINTS`; else None (the numpy selection). Never imports numba
    for a small input."""
    import sys

    mod = sys.modules.get("oac_drake.grasping._kernels")
    if mod is not None and mod.coreset_mask.signatures:
        return mod
    return _kernels() if n >= KERNEL_MIN_POINTS else None


def _largest_face_normals(hull: ConvexHull, k: int) -> np.ndarray:
    """Normals of the ``k`` hull faces of largest area; coplanar triangles (same normal to
    ~1e-3) are merged into one face first, so a flat side made of many small triangles counts
    with its whole area."""
    if k <= 0 or hull is None:
        return np.zeros((0, 3))
    eq = hull.equations[:, :3]
    tri = hull.points[hull.simplices]
    area = np.sqrt(np.square(_cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])).sum(axis=1))
    q = np.round(eq * 500.0).astype(np.int64) + 1024
    key = (q[:, 0] * 4096 + q[:, 1]) * 4096 + q[:, 2]
    uniq, first, inv = np.unique(key, return_index=True, return_inverse=True)
    tot = np.bincount(inv.ravel(), weights=area)
    order = np.argsort(-tot)[:k]
    n = eq[first[order]]
    return n / np.linalg.norm(n, axis=1, keepdims=True)


# ---------------------------------------------------------------------------------------------
# public API


def mvbb(points, grid: int = DEFAULT_GRID, samples: int = DEFAULT_SAMPLES, optimise: bool = True,
         face_candidates: int = 32, coreset_cells: int = 16, coreset_min_points: int = 1500,
         starts: int = 3, exact_polish: bool = True, seed: int = 0,
         stats: MvbbStats | None = None, fine_cells: int = 64,
         fine_min_hull_vertices: int = 300, fine_all_points: int = 20000) -> OrientedBox:
    """Approximate minimum-volume bounding box of ``points`` (N, 3) after Barequet & Har-Peled.

    ``grid`` and ``samples`` are the two approximation parameters of [15] (paper C §V: 3 and 200).
    ``face_candidates`` largest hull-face normals are tried too; ``optimise`` runs the local
    axis-by-axis optimisation from the ``starts`` best candidate frames, ``exact_polish`` a last
    float64 pass (gains ~1e-7 relative volume; fit-and-split skips it below the root). Inputs
    larger than ``coreset_min_points`` are first reduced to the grid core set
    (:func:`grid_coreset`). Deterministic for a given ``seed``.

    Curved inputs (the core set's hull has more than ``fine_min_hull_vertices`` vertices) get,
    with ``exact_polish``, a last local optimisation on a finer hull: of all points up to
    ``fine_all_points`` points, else of the ``fine_cells`` grid core set in the best frame (the
    16-cell core set's hull misses a round surface's extreme points in most directions; the
    finer kernel's error is ~1/64²). Box-like inputs (few hull vertices) skip it.
    """
    prep = mvbb_prepare(points, grid=grid, samples=samples, coreset_cells=coreset_cells,
                        coreset_min_points=coreset_min_points, stats=stats)
    return prep.finish(optimise=optimise, face_candidates=face_candidates, starts=starts,
                       exact_polish=exact_polish, seed=seed, fine_cells=fine_cells,
                       fine_min_hull_vertices=fine_min_hull_vertices,
                       fine_all_points=fine_all_points)


@dataclass
class MvbbPrepared:
    """:func:`mvbb` after its first steps (validated input, core set, its convex hull): what
    :func:`mvbb_prepare` returns. :attr:`volume_lower_bound` bounds the volume of every box
    containing the points from below (the core set's hull volume), before any search;
    :meth:`finish` runs the rest of :func:`mvbb`."""

    pts: np.ndarray
    grid: int
    samples: int
    st: MvbbStats
    q: np.ndarray | None = None
    R_pca: np.ndarray | None = None
    core: np.ndarray | None = None
    R_d: np.ndarray | None = None
    h: np.ndarray | None = None
    hull: ConvexHull | None = None
    box: OrientedBox | None = None      # the box of a degenerate input (no search needed)
    volume_lower_bound: float = 0.0

    def finish(self, optimise: bool = True, face_candidates: int = 32, starts: int = 3,
               exact_polish: bool = True, seed: int = 0, fine_cells: int = 64,
               fine_min_hull_vertices: int = 300, fine_all_points: int = 20000) -> OrientedBox:
        """The box (:func:`mvbb`'s remaining steps with these parameters)."""
        if self.box is not None:
            return self.box
        return _mvbb_search(self.pts, self.st, self.q, self.R_pca, self.core, self.R_d, self.h,
                            self.hull, self.grid, self.samples, optimise, face_candidates,
                            starts, exact_polish, seed, fine_cells, fine_min_hull_vertices,
                            fine_all_points)


def mvbb_prepare(points, grid: int = DEFAULT_GRID, samples: int = DEFAULT_SAMPLES,
                 coreset_cells: int = 16, coreset_min_points: int = 1500,
                 stats: MvbbStats | None = None) -> MvbbPrepared:
    """Steps 1 of :func:`mvbb` (validation, the core set, the diameter frame and the convex
    hull); ``.finish(...)`` completes it. fit-and-split uses the hull volume in between to reject
    a split without searching the children's boxes (:func:`oac_drake.grasping.fit_split`)."""
    pts = _as_points(points)
    if not isinstance(grid, (int, np.integer)) or grid < 1:
        raise InputError(f"grid: expected an integer >= 1, got {grid!r}")
    if not isinstance(samples, (int, np.integer)) or samples < 4:
        raise InputError(f"samples: expected an integer >= 4, got {samples!r}")
    st, c0, q, R_pca, box = _start(pts, stats)
    if box is not None:
        return MvbbPrepared(pts, grid, samples, st, box=box)
    if coreset_cells and len(q) > coreset_min_points:
        # the diameter frame from a core set in the PCA frame (its farthest points are the
        # input's), then the core set of [15] in the diameter box
        R_d = diameter_frame(q[grid_coreset(q, R_pca, coreset_cells)])
        core = q[grid_coreset(q, R_d, coreset_cells)]
    else:
        core = q
        R_d = diameter_frame(core)
    h, hull, joggled = _hull_vertices_joggled(core)
    # the hull of a subset lies inside every box containing all points (less 1e-9 for qhull's
    # rounding); a joggled (QJ) hull is not exactly the points' hull, so it bounds nothing
    lower = 0.0 if joggled else float(hull.volume) * (1.0 - 1e-9)
    return MvbbPrepared(pts, int(grid), int(samples), st, q, R_pca, core, R_d, h, hull,
                        volume_lower_bound=lower)


def _mvbb_search(pts, st, q, R_pca, core, R_d, h, hull, grid, samples, optimise,
                 face_candidates, starts, exact_polish, seed, fine_cells,
                 fine_min_hull_vertices, fine_all_points) -> OrientedBox:
    """Steps 2-6 of :func:`mvbb` on a prepared input (:func:`mvbb_prepare`)."""
    st.num_hull_vertices = len(h)
    st.extra["coreset_size"] = len(core)
    st.volume_diameter_box = _frame_volume(h, R_d)
    rng = np.random.default_rng(seed)
    if len(h) > samples:
        idx = rng.choice(len(h), size=samples, replace=False)
        loc = R_d.T @ h.T
        extremes = np.concatenate([np.argmin(loc, 1), np.argmax(loc, 1)])
        s = h[np.unique(np.concatenate([idx, extremes]))]
    else:
        s = h
    dirs = grid_directions(grid) @ R_d.T
    st.num_directions = len(dirs)
    frames = _frames_with_axes(s, dirs)
    vols = _frame_volumes(s, frames)
    k = int(np.argmin(vols))
    best_R = frames[k] if vols[k] < _frame_volume(s, R_d) else R_d
    # candidates evaluated on all hull vertices
    cands = [best_R, R_d, np.eye(3), R_pca]
    normals = _largest_face_normals(hull, face_candidates)
    if len(normals):
        cands.extend(list(_frames_with_axes(h, normals)))
    vols = _frame_volumes(h, np.stack(cands))
    order = np.argsort(vols)
    R, vol = _proper(cands[order[0]]), float(vols[order[0]])
    st.volume_after_grid = vol
    if optimise:  # local optimisation from the best few starts
        for k in order[:starts]:
            if vols[k] > 1.03 * vols[order[0]]:  # only near-best starts are worth polishing
                break
            Rk, vk, sw = _local_optimise(h, _proper(cands[k]), float(vols[k]))
            st.optimisation_sweeps += sw
            if vk < vol:
                R, vol = Rk, vk
        if core is not q:  # refine: add the points the core set missed, re-optimise
            for _ in range(3):
                lo_h, hi_h = _lo_hi(h, R)
                loc = R.T @ q.T
                out = np.any((loc < lo_h[:, None] - 1e-12) | (loc > hi_h[:, None] + 1e-12),
                             axis=0)
                if not out.any():
                    break
                h, hull = _hull_vertices(np.vstack([h, q[out]]))
                R, vol, sw = _local_optimise(h, R, _frame_volume(h, R))
                st.optimisation_sweeps += sw
                # the refined hull may have new large faces: try them as axes too
                normals = _largest_face_normals(hull, face_candidates)
                if len(normals):
                    fr = _frames_with_axes(h, normals)
                    fv = _frame_volumes(h, fr)
                    j = int(np.argmin(fv))
                    if fv[j] < vol:
                        Rj, vj, sw = _local_optimise(h, _proper(fr[j]), float(fv[j]))
                        st.optimisation_sweeps += sw
                        if vj < vol:
                            R, vol = Rj, vj
            st.extra["refined_hull_vertices"] = len(h)
        if (exact_polish and fine_cells
                and st.num_hull_vertices > fine_min_hull_vertices):
            # a round surface: polish on a finer hull (module docstring, step 6)
            if core is not q:
                fine = q if len(q) <= fine_all_points else np.vstack(
                    [h, q[grid_coreset(q, R, fine_cells)]])
                h, hull = _hull_vertices(fine)
                n_faces = face_candidates
            else:  # the hull is already exact: try more of its faces instead (4x)
                n_faces = 4 * face_candidates
            # (OpenCV's float32 calipers, as in step 5: the float64 ones are ~10x slower per
            # rectangle and find at most ~1e-7 more; the last polish below is float64)
            R, vol, sw = _local_optimise(h, R, _frame_volume(h, R))
            st.optimisation_sweeps += sw
            # and from the best of the fine hull's largest faces (as in step 6)
            normals = _largest_face_normals(hull, n_faces)
            if len(normals):
                fr = _frames_with_axes(h, normals)
                fv = _frame_volumes(h, fr)
                for j in np.argsort(fv)[:starts]:
                    if fv[j] > 1.03 * vol:
                        break
                    Rj, vj, sw = _local_optimise(h, _proper(fr[j]), float(fv[j]))
                    st.optimisation_sweeps += sw
                    if vj < vol:
                        R, vol = Rj, vj
            st.extra["fine_hull_vertices"] = len(h)
        if exact_polish:  # last polish with float64 rotating calipers (OpenCV is float32)
            R, vol, sw = _local_optimise(h, R, _frame_volume(h, R), max_sweeps=3, exact=True,
                                         rtol=1e-13)
            st.optimisation_sweeps += sw
    box = box_from_frame(pts, R)
    st.volume_final = box.volume
    return box


def mvbb_reference(points, stats: MvbbStats | None = None) -> OrientedBox:
    """Near-exact MVBB: every distinct hull-face normal as one axis with the exact 2D minimum-area
    rectangle in the orthogonal plane (rotating calipers), then the local optimisation.
    O(F * H) — slow on big hulls; meant for tests and benchmarks."""
    pts = _as_points(points)
    st, c0, q, R_pca, box = _start(pts, stats)
    if box is not None:
        return box
    h, hull = _hull_vertices(q)
    st.num_hull_vertices = len(h)
    normals = np.unique(np.round(hull.equations[:, :3], 9), axis=0)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    st.num_directions = len(normals)
    best_R, best_v = np.eye(3), _frame_volume(h, np.eye(3))
    for n in normals:
        Rn = _frame_with_axis(h, n, exact=True)
        vol = _frame_volume(h, Rn)
        if vol < best_v:
            best_R, best_v = Rn, vol
    R, vol, st.optimisation_sweeps = _local_optimise(h, _proper(best_R), best_v, exact=True)
    box = box_from_frame(pts, R)
    st.volume_final = box.volume
    return box


def aabb(points) -> OrientedBox:
    """Axis-aligned bounding box (for comparison)."""
    return box_from_frame(_as_points(points), np.eye(3))


def pca_box(points) -> OrientedBox:
    """Bounding box along the principal axes (for comparison)."""
    pts = _as_points(points)
    return box_from_frame(pts, pca_frame(pts))
