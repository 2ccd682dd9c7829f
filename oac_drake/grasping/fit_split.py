"""Fit-and-split decomposition of a point set into a binary tree of minimum-volume boxes.

Paper C §IV-B ("Best Split Computation") and §IV-C ("Fit-and-Split Hierarchy Building"):

* The points of a box P (its MVBB, :func:`oac_drake.grasping.mvbb.mvbb`) are projected onto the
  three face planes A = (b, c), B = (a, c), C = (a, b) of the box, each rasterised on a
  ``split_grid x split_grid`` occupancy grid.
* Six split measures (Eq. 1): in each plane, a cut perpendicular to either of its two axes at
  grid line i. ``theta(P, p, i)`` is the summed area of the bounding rectangles of the occupied
  cells on both sides of the cut divided by the area of the whole projection's bounding
  rectangle ("the fraction between the whole projection rectangular and the sum of the two best
  cut rectangles"). The minimum over the six families and all i is the best split theta*.
  Cuts that would leave fewer than ``min_points`` points on either side are not considered
  (paper: boxes with very few points are not kept; 5 for models, 20 for stereo data).
* The points are split by the plane of theta*; both halves get their own MVBB, and the real gain
  of Eq. 2 is computed::

      Theta* = (V(C1) + V(C2) + V(A \\ P)) / (V(P) + V(A \\ P))

  with A the current set of leaf boxes, P the parent and C1, C2 the children. The split is made
  only if ``Theta* < t`` (the gain threshold, paper: 0.90-0.98); so t = 0 returns the root box
  (and tries no split: ``gain`` of the root is NaN then; the root is then :func:`mvbb`'s full
  result, with the fine polish that fit-and-split otherwise leaves out of its root).
  (Volumes count every side as at least the point spacing, so flat slices of sparse vertex
  grids are not free.)
* Accepted children are split again (breadth first) until no leaf can be split; all levels form
  a binary tree whose leaves are the decomposition.
* Speed, same tree: a box contains the convex hull of its points, so the children's hull
  volumes (known after the first step of :func:`~oac_drake.grasping.mvbb.mvbb`) bound Theta*
  from below; a split whose bound is already >= t -- with both hulls, or with the larger-hull
  child's box searched -- is rejected without searching the (other) box (:func:`_try_split`).

Every point belongs to exactly one leaf, and each box contains all its points.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from oac_drake.errors import InputError
from oac_drake.grasping.mvbb import (DEFAULT_GRID, DEFAULT_SAMPLES, OrientedBox, _as_points, mvbb,
                                     mvbb_prepare)

#: The six split families of Eq. (1): (projection plane, its two axes, cut axis).
#: Box axes are a = 0, b = 1, c = 2; plane A spans (b, c), B spans (a, c), C spans (a, b).
SPLIT_FAMILIES = (
    ("A", (1, 2), 2),  # theta_1(A, c, i)
    ("A", (1, 2), 1),  # theta_2(A, b, i)
    ("C", (0, 1), 0),  # theta_3(C, a, i)
    ("C", (0, 1), 1),  # theta_4(C, b, i)
    ("B", (0, 2), 0),  # theta_5(B, a, i)
    ("B", (0, 2), 2),  # theta_6(B, c, i)
)


@dataclass(frozen=True)
class SplitCandidate:
    """The best grid split of a box: family index (0..5, theta_1..theta_6 of Eq. 1), cut axis,
    grid index i, measure theta, and the mask of points on the lower side."""

    family: int
    axis: int
    index: int
    theta: float
    lower: np.ndarray


@dataclass(frozen=True)
class BoxTree:
    """Binary tree of boxes (struct of arrays; node 0 is the root).

    ``centers`` (M, 3), ``rotations`` (M, 3, 3) (columns = box axes), ``extents`` (M, 3) full side
    lengths, ``num_points`` (M,), ``parent`` (M,) (-1 for the root), ``children`` (M, 2) (-1 for
    leaves), ``depth`` (M,), ``gain`` (M,) the Theta* of the split tried at that node (NaN if
    none was tried; for a split rejected by the convex-hull bound before its boxes were
    searched, that lower bound of Theta*, already >= t), ``point_leaf`` (N,) the leaf node of
    every input point.
    """

    centers: np.ndarray
    rotations: np.ndarray
    extents: np.ndarray
    num_points: np.ndarray
    parent: np.ndarray
    children: np.ndarray
    depth: np.ndarray
    gain: np.ndarray
    point_leaf: np.ndarray

    @property
    def num_nodes(self) -> int:
        return len(self.centers)

    @property
    def leaves(self) -> np.ndarray:
        """Node indices of the leaves (the decomposition), in creation order."""
        return np.flatnonzero(self.children[:, 0] < 0)

    @property
    def num_leaves(self) -> int:
        return int((self.children[:, 0] < 0).sum())

    def box(self, i: int) -> OrientedBox:
        return OrientedBox(self.centers[i], self.rotations[i], self.extents[i],
                           int(self.num_points[i]))

    @property
    def root(self) -> OrientedBox:
        return self.box(0)

    def leaf_boxes(self) -> list[OrientedBox]:
        return [self.box(int(i)) for i in self.leaves]

    def volumes(self) -> np.ndarray:
        return np.prod(self.extents, axis=1)

    def transformed(self, X_AB: np.ndarray) -> "BoxTree":
        """The tree (given in frame B) expressed in frame A (4x4 ``X_AB``)."""
        X = np.asarray(X_AB, dtype=np.float64)
        R, p = X[:3, :3], X[:3, 3]
        return BoxTree(self.centers @ R.T + p, np.einsum("ij,mjk->mik", R, self.rotations),
                       self.extents.copy(), self.num_points.copy(), self.parent.copy(),
                       self.children.copy(), self.depth.copy(), self.gain.copy(),
                       self.point_leaf.copy())

    def as_dict(self) -> dict:
        return {"root": self.root.as_dict(), "leaves": [b.as_dict() for b in self.leaf_boxes()],
                "num_nodes": self.num_nodes}


def _grid_measure(ip: np.ndarray, ir: np.ndarray, G: int, counts_min: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """theta(P, p, i) for i = 1..G-1 on one projection (cells ``ip`` along the cut axis, ``ir``
    along the other), and which cuts leave >= counts_min points on both sides."""
    occ = np.zeros(G * G, dtype=bool)
    occ[ip * G + ir] = True
    occ = occ.reshape(G, G)
    rows = _arange(G)
    rmin = np.where(occ, rows, G).min(axis=1)
    rmax = np.where(occ, rows, -1).max(axis=1)
    colocc = rmax >= 0
    c_hi = np.where(colocc, rows, -1)
    c_lo = np.where(colocc, rows, G)
    # prefix (left of cut i: columns < i) and suffix (columns >= i)
    l_rmin = np.minimum.accumulate(rmin)[:-1]
    l_rmax = np.maximum.accumulate(rmax)[:-1]
    l_cmax = np.maximum.accumulate(c_hi)[:-1]
    l_cmin = np.minimum.accumulate(c_lo)[:-1]
    r_rmin = np.minimum.accumulate(rmin[::-1])[::-1][1:]
    r_rmax = np.maximum.accumulate(rmax[::-1])[::-1][1:]
    r_cmin = np.minimum.accumulate(c_lo[::-1])[::-1][1:]
    r_cmax = np.maximum.accumulate(c_hi[::-1])[::-1][1:]
    area_l = np.maximum(l_cmax - l_cmin + 1, 0) * np.maximum(l_rmax - l_rmin + 1, 0)
    area_r = np.maximum(r_cmax - r_cmin + 1, 0) * np.maximum(r_rmax - r_rmin + 1, 0)
    whole = (int(c_hi.max()) - int(c_lo.min()) + 1) * (int(rmax.max()) - int(rmin.min()) + 1)
    theta = (area_l + area_r) / float(whole)
    cnt = np.cumsum(np.bincount(ip, minlength=G))
    n = cnt[-1]
    ok = (cnt[:-1] >= counts_min) & (n - cnt[:-1] >= counts_min)
    return theta, ok


@lru_cache(maxsize=8)
def _arange(G: int) -> np.ndarray:
    a = np.arange(G)
    a.flags.writeable = False
    return a


def best_split(points: np.ndarray, box: OrientedBox, min_points: int = 5, split_grid: int = 32
               ) -> SplitCandidate | None:
    """theta* over the six families of Eq. (1) for ``points`` in ``box`` (None if no admissible
    cut leaves ``min_points`` points on both sides)."""
    G = int(split_grid)
    ext = np.where(box.extent > 0, box.extent, 1.0)
    u = (box.to_local(points) + 0.5 * box.extent) / ext
    cell = np.clip((u * G).astype(np.int64), 0, G - 1)
    best = None
    for fam, (_, plane_axes, cut) in enumerate(SPLIT_FAMILIES):
        if box.extent[cut] <= 0:
            continue
        other = plane_axes[0] if plane_axes[1] == cut else plane_axes[1]
        theta, ok = _grid_measure(cell[:, cut], cell[:, other], G, min_points)
        if not ok.any():
            continue
        th = np.where(ok, theta, np.inf)
        i = int(np.argmin(th))
        if best is None or th[i] < best[3]:
            best = (fam, cut, i + 1, float(th[i]))
    if best is None:
        return None
    fam, cut, i, th = best
    return SplitCandidate(fam, cut, i, th, cell[:, cut] < i)


def gain_eq2(v_c1: float, v_c2: float, v_parent: float, v_rest: float) -> float:
    """Theta* of Eq. (2): (V(C1) + V(C2) + V(A\\P)) / (V(P) + V(A\\P)); 1.0 if the denominator
    is zero (nothing to gain)."""
    den = v_parent + v_rest
    if den <= 0:
        return 1.0
    return (v_c1 + v_c2 + v_rest) / den


def _unique_rows(p: np.ndarray) -> np.ndarray:
    """``np.unique(p, axis=0)`` (rows sorted lexicographically, duplicates dropped) by one
    lexsort of the three columns: the same rows in the same order, ~4x faster."""
    if len(p) == 0:
        return p.reshape(0, p.shape[1])
    ps = p[np.lexsort(p.T[::-1])]
    keep = np.empty(len(ps), bool)
    keep[0] = True
    np.any(ps[1:] != ps[:-1], axis=1, out=keep[1:])
    return ps[keep]


def point_spacing(points: np.ndarray, max_points: int = 4000, seed: int = 0) -> float:
    """Median distance of a point to its nearest distinct neighbour (seeded subsample)."""
    from scipy.spatial import cKDTree

    p = _unique_rows(np.asarray(points, float))  # duplicates (mesh seams) are not spacing
    if len(p) < 2:
        return 0.0
    if len(p) > max_points:
        sub = p[np.random.default_rng(seed).choice(len(p), max_points, replace=False)]
    else:
        sub = p
    # the distances do not depend on the tree's shape: an unbalanced tree builds faster
    d, _ = cKDTree(p, balanced_tree=False, compact_nodes=False).query(sub, k=2)
    return float(np.median(d[:, 1]))


def _try_split(p1: np.ndarray, p2: np.ndarray, v_parent: float, v_rest: float, gain: float,
               vol, grid: int, samples: int, seed: int):
    """Theta* (Eq. 2) of splitting a box into the point sets ``p1`` and ``p2`` and their boxes
    ``(theta, c1, c2)``; ``c2`` (or both) is None when the split was rejected before its boxes
    were searched, and ``theta`` is then a lower bound of Theta* that is already >= ``gain``.

    A box contains the convex hull of its points, so with hull volumes H_i <= V(C_i)
    (:attr:`~oac_drake.grasping.mvbb.MvbbPrepared.volume_lower_bound`) the ratio
    (H_1 + H_2 + V(A\\P)) / (V(P) + V(A\\P)) bounds Theta* from below; when it is >= t, or
    with the larger-hull child's box searched still >= t, the split is rejected as the full
    computation would reject it (floating-point sums and the division are monotone), without
    the search. The tree is the same; only the rejected node's recorded gain is the bound."""
    den = v_parent + v_rest
    prep = [mvbb_prepare(p, grid=grid, samples=samples) for p in (p1, p2)]
    if den <= 0:                  # gain_eq2's degenerate case: no bound, search both
        c = [pr.finish(seed=seed, exact_polish=False) for pr in prep]
        return gain_eq2(vol(c[0]), vol(c[1]), v_parent, v_rest), c[0], c[1]
    lower = [pr.volume_lower_bound if pr.box is None else vol(pr.box) for pr in prep]
    bound = (lower[0] + lower[1] + v_rest) / den
    if not bound < gain:
        return bound, None, None
    first = 0 if lower[0] >= lower[1] else 1          # the larger hull first
    cf = prep[first].finish(seed=seed, exact_polish=False)
    v = [0.0, 0.0]
    v[first], v[1 - first] = vol(cf), lower[1 - first]
    bound = (v[0] + v[1] + v_rest) / den
    if not bound < gain:
        return bound, (cf if first == 0 else None), None
    co = prep[1 - first].finish(seed=seed, exact_polish=False)
    c = (cf, co) if first == 0 else (co, cf)
    return gain_eq2(vol(c[0]), vol(c[1]), v_parent, v_rest), c[0], c[1]


def fit_and_split(points, gain: float = 0.90, min_points: int = 5, grid: int = DEFAULT_GRID,
                  samples: int = DEFAULT_SAMPLES, split_grid: int = 32, max_boxes: int = 256,
                  min_thickness: float | None = None, seed: int = 0,
                  progress: bool = False) -> BoxTree:
    """Decompose ``points`` (N, 3) into a tree of MVBBs (paper C §IV).

    ``gain`` is the threshold t on Theta* (Eq. 2; paper 0.90-0.98), ``min_points`` the minimum
    number of points per box, ``grid``/``samples`` the MVBB parameters, ``split_grid`` the
    resolution of the projection grids, ``max_boxes`` a cap on the number of leaves.
    The volumes in Eq. 2 are measured with every box side at least ``min_thickness`` (default:
    twice the median nearest-neighbour spacing of the points, the finest thickness the sampling
    resolves), so that a slice of a regular vertex grid (a flat set of zero volume) does not look
    like a perfect split.
    """
    pts = _as_points(points)
    if not np.isfinite(gain) or gain < 0:
        raise InputError(f"gain: expected a threshold t >= 0 (paper: 0.90-0.98), got {gain}")
    if int(min_points) < 1:
        raise InputError(f"min_points: expected an integer >= 1, got {min_points}")
    if int(split_grid) < 2:
        raise InputError(f"split_grid: expected an integer >= 2, got {split_grid}")
    min_points = int(min_points)
    boxes: list[OrientedBox] = []
    members: list[np.ndarray] = []
    parent, children, depth, gains = [], [], [], []

    def add(box, idx, par, d):
        boxes.append(box)
        members.append(idx)
        parent.append(par)
        children.append([-1, -1])
        depth.append(d)
        gains.append(np.nan)
        return len(boxes) - 1

    # Theta* >= 0 (a ratio of volumes), so with t <= 0 no split can be accepted: the root alone,
    # without trying one (its gain stays NaN) or measuring the point spacing, and as the best
    # box mvbb() finds (with its fine polish on curved inputs). With t > 0 the root is paper C's
    # (no fine polish: the splits, and so the trees, stay as tuned).
    root = mvbb(pts, grid=grid, samples=samples, seed=seed, fine_cells=0 if gain > 0 else 64)
    add(root, np.arange(len(pts)), -1, 0)
    queue = deque([0] if gain > 0 else [])
    if not queue:
        thick = 0.0
    elif min_thickness is None:
        thick = 2.0 * point_spacing(pts, seed=seed)
    else:
        thick = float(min_thickness)

    def vol(b: OrientedBox) -> float:
        return float(np.prod(np.maximum(b.extent, thick)))

    leaf_volume = {0: vol(root)}
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(desc="fit-and-split", unit="box")
    while queue and len(leaf_volume) < max_boxes:
        node = queue.popleft()
        idx = members[node]
        if len(idx) < 2 * min_points:
            continue
        p = pts[idx]
        cand = best_split(p, boxes[node], min_points=min_points, split_grid=split_grid)
        if cand is None:
            continue
        lo_idx, hi_idx = idx[cand.lower], idx[~cand.lower]
        v_rest = max(sum(leaf_volume.values()) - leaf_volume[node], 0.0)
        g, c1, c2 = _try_split(pts[lo_idx], pts[hi_idx], leaf_volume[node], v_rest, gain, vol,
                               grid, samples, seed)
        gains[node] = g
        if bar is not None:
            bar.update(1)
        if c2 is None or not g < gain:
            continue
        k1 = add(c1, lo_idx, node, depth[node] + 1)
        k2 = add(c2, hi_idx, node, depth[node] + 1)
        children[node] = [k1, k2]
        del leaf_volume[node]
        leaf_volume[k1], leaf_volume[k2] = vol(c1), vol(c2)
        queue.extend([k1, k2])
    if bar is not None:
        bar.close()
    point_leaf = np.empty(len(pts), dtype=np.int64)
    for k in leaf_volume:
        point_leaf[members[k]] = k
    return BoxTree(
        centers=np.array([b.center for b in boxes]),
        rotations=np.array([b.rotation for b in boxes]),
        extents=np.array([b.extent for b in boxes]),
        num_points=np.array([b.num_points for b in boxes], dtype=np.int64),
        parent=np.array(parent, dtype=np.int64),
        children=np.array(children, dtype=np.int64).reshape(-1, 2),
        depth=np.array(depth, dtype=np.int64),
        gain=np.array(gains, dtype=np.float64),
        point_leaf=point_leaf)
