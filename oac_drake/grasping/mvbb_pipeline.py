"""The MVBB grasp planner of paper C as one call: cloud -> box tree -> ranked box grasps.

:func:`prepare_cloud` cleans a sensor cloud (drops non-finite points and the supporting table,
crops to a region of interest, voxel-downsamples, caps the count); :func:`plan_box_grasps` runs
fit-and-split (:mod:`~oac_drake.grasping.fit_split`) and the box grasp hypotheses
(:mod:`~oac_drake.grasping.box_grasps`). Parameters in :class:`MvbbParams` default to the paper's
(gain t = 0.90, 5 points per box for models; use ``min_points=20, samples=300`` for stereo data).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.errors import InputError
from oac_drake.grasping.box_grasps import GraspHypotheses, box_grasp_hypotheses
from oac_drake.grasping.fit_split import BoxTree, fit_and_split


@dataclass(frozen=True)
class MvbbParams:
    gain: float = 0.90
    min_points: int = 5
    grid: int = 3
    samples: int = 200
    split_grid: int = 32
    table_z: float | None = 0.0
    above_table: float = 0.004        # m, points closer to the table than this are dropped
    roi_min: tuple | None = None      # (3,) region of interest (W), optional
    roi_max: tuple | None = None
    voxel: float = 0.0                # m, voxel downsampling (0: off)
    max_points: int = 40000
    strategies: tuple = ("backup", "pinch")
    mu: float = 0.5
    seed: int = 0


def prepare_cloud(points_W, params: MvbbParams = MvbbParams()) -> np.ndarray:
    """Finite points above the table inside the ROI, voxel-downsampled and capped."""
    p = np.asarray(points_W, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        if p.ndim == 2 and p.shape[0] == 3:
            p = p.T  # Drake PointCloud.xyzs() is (3, N)
        else:
            raise InputError(f"points_W: expected an (N, 3) array, got shape {p.shape}")
    p = p[np.isfinite(p).all(axis=1)]
    if params.table_z is not None:
        p = p[p[:, 2] > params.table_z + params.above_table]
    if params.roi_min is not None:
        p = p[np.all(p >= np.asarray(params.roi_min, float), axis=1)]
    if params.roi_max is not None:
        p = p[np.all(p <= np.asarray(params.roi_max, float), axis=1)]
    if params.voxel > 0 and len(p):
        key = np.floor(p / params.voxel).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        p = p[np.sort(first)]
    if len(p) > params.max_points:
        p = p[np.random.default_rng(params.seed).choice(len(p), params.max_points, replace=False)]
    return p


def plan_box_grasps(points_W, params: MvbbParams = MvbbParams(), prepared: bool = False
                    ) -> tuple[BoxTree, GraspHypotheses, np.ndarray]:
    """(box tree, ranked grasp hypotheses, the points used), all in the points' frame W."""
    pts = np.asarray(points_W, float) if prepared else prepare_cloud(points_W, params)
    if len(pts) < max(4, params.min_points):
        raise InputError(f"points_W: only {len(pts)} usable points (after removing the table and "
                         f"cropping); need at least {max(4, params.min_points)}")
    tree = fit_and_split(pts, gain=params.gain, min_points=params.min_points, grid=params.grid,
                         samples=params.samples, split_grid=params.split_grid, seed=params.seed)
    hyps = box_grasp_hypotheses(pts, tree, table_z=params.table_z, strategies=params.strategies,
                                mu=params.mu, seed=params.seed)
    return tree, hyps, pts


@dataclass(frozen=True)
class BestBoxGrasp:
    """The best box grasp over several box sets (paper C §VI-B protocol)."""

    X_WG: np.ndarray
    opening: float
    gain: float          # the box set it came from (0 = the root box alone)
    strategy: str
    epsilon: float
    volume: float
    squeeze_angle: float
    tree: BoxTree


def best_box_grasp(points_W, gains=(0.0, 0.90, 0.94, 0.98), table_z: float | None = 0.0,
                   min_points: int = 5, seed: int = 0) -> BestBoxGrasp | None:
    """Decompose at every threshold in ``gains`` (0: root only), generate the box grasps of each
    box set with both strategies and return the best one ranked by (force closure, epsilon,
    smaller squeeze angle, volume) — "the one grasp that is best rated" of §VI-B — or None if no
    box set has a valid hypothesis."""
    from oac_drake.grasping.box_grasps import STRATEGY_NAMES

    pts = np.asarray(points_W, float)
    best, best_key = None, None
    for t in gains:
        tree = fit_and_split(pts, gain=t, min_points=min_points, seed=seed)
        H = box_grasp_hypotheses(pts, tree, table_z=table_z, seed=seed)
        if not H.valid.any():
            continue
        sq = float(H.squeeze_angle[0]) if np.isfinite(H.squeeze_angle[0]) else np.pi
        key = (bool(H.epsilon[0] > 0), float(H.epsilon[0]), -sq, float(H.volume[0]))
        if best_key is None or key > best_key:
            best_key = key
            best = BestBoxGrasp(H.X_WG[0].copy(), float(H.opening[0]), float(t),
                                STRATEGY_NAMES[int(H.strategy[0])], float(H.epsilon[0]),
                                float(H.volume[0]), float(H.squeeze_angle[0]), tree)
    return best
