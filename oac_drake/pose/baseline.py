"""Baseline for paper A's experiments: global registration by FPFH + RANSAC, refined by ICP.

The well-known point-cloud pipeline (Rusu et al. 2009, as packaged by Open3D): normals and Fast
Point Feature Histograms on the observation *positions* of the reference and of the scene,
RANSAC over FPFH correspondences (3-point hypotheses, edge-length and distance checkers), then
point-to-point ICP. It ignores orientations and class labels — the information the hierarchical
model exploits — so it is a fair "geometry only" reference point.

Needs ``open3d`` (imported lazily; a clear :class:`InputError` if missing).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from oac_drake.errors import InputError


@dataclass(frozen=True)
class RegistrationResult:
    transform: np.ndarray  # (4, 4) reference → scene
    fitness: float
    seconds: float


def _o3d():
    try:
        import open3d as o3d  # noqa: F401
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise InputError("the FPFH+RANSAC+ICP baseline needs open3d (pip install open3d)") from e
    return o3d


def fpfh_cloud(X: np.ndarray, voxel: float):
    """An Open3D point cloud of ``X`` (N, 3) with normals (radius 2·voxel, 30 neighbours) and
    its FPFH features (radius 5·voxel, 100 neighbours): ``(PointCloud, Feature)``."""
    o3d = _o3d()
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(X)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    f = o3d.pipelines.registration.compute_fpfh_feature(
        pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    return pc, f


def fpfh_ransac_icp(ref_points, scene_points, voxel: float, seed: int = 0,
                    max_iterations: int = 100000, confidence: float = 0.999) -> RegistrationResult:
    """Register ``ref_points`` (N, 3) onto ``scene_points`` (M, 3); ``voxel`` is the scale unit.

    Normal radius 2·voxel, FPFH radius 5·voxel, RANSAC correspondence distance 1.5·voxel, ICP
    distance 1.0·voxel (Open3D's global-registration recipe).
    """
    o3d = _o3d()
    reg = o3d.pipelines.registration
    A = np.asarray(ref_points, float)
    B = np.asarray(scene_points, float)
    for name, X in (("ref_points", A), ("scene_points", B)):
        if X.ndim != 2 or X.shape[1] != 3 or X.shape[0] < 4:
            raise InputError(f"fpfh_ransac_icp: {name} must be (N >= 4, 3), got {X.shape}")
    if not voxel > 0:
        raise InputError(f"fpfh_ransac_icp: voxel must be > 0, got {voxel}")
    o3d.utility.random.seed(int(seed))
    t0 = time.perf_counter()

    pa, fa = fpfh_cloud(A, voxel)
    pb, fb = fpfh_cloud(B, voxel)
    dist = 1.5 * voxel
    res = reg.registration_ransac_based_on_feature_matching(
        pa, pb, fa, fb, True, dist,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
         reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(int(max_iterations), float(confidence)))
    icp = reg.registration_icp(pa, pb, 1.0 * voxel, res.transformation,
                               reg.TransformationEstimationPointToPoint())
    return RegistrationResult(np.asarray(icp.transformation, float).copy(), float(icp.fitness),
                              time.perf_counter() - t0)
