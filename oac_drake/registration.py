"""A class-aware registration baseline for paper A's experiments: FPFH + RANSAC + ICP given the
same information as the hierarchical model.

The plain baseline (:func:`oac_drake.pose.baseline.fpfh_ransac_icp`) sees observation positions
only, while the hierarchical model also sees each observation's class (its appearance label):
on the square and the triangle, whose edges carry different classes, geometry alone is
symmetric and the plain baseline cannot tell a 90°/120° turn from the truth. Here the labels are
used wherever a correspondence is made:

* **RANSAC restricted to same-class correspondences**: FPFH descriptors are computed on the
  positions (normals 2·voxel, features 5·voxel, as the plain baseline), and every reference
  point gets its ``k`` nearest scene points *of its own class* in FPFH space; Open3D's RANSAC
  over those correspondences (3-point hypotheses, edge-length and distance checkers) gives the
  coarse pose;
* **class-aware ICP**: point-to-point ICP whose nearest neighbours are searched among the
  scene points of the same class only (Kabsch per iteration), with distance gates shrinking
  from 3 to 1 voxel (:data:`ICP_GATES`; chosen on the scenes of seeds 2–4, which the benchmark
  does not use).

Needs ``open3d`` (the ``baseline`` extra; :func:`oac_drake.optional.import_open3d`).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial import cKDTree

from oac_drake.errors import InputError
from oac_drake.pose.baseline import RegistrationResult, fpfh_cloud

__all__ = ["labelled_fpfh_ransac_icp", "class_aware_icp", "kabsch"]

#: ICP distance gates (× voxel), coarse to fine
ICP_GATES = (3.0, 2.0, 1.5, 1.0)


def kabsch(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """4×4 rigid transform T minimising Σ‖T·a_i − b_i‖² (A, B: (N, 3), N >= 3)."""
    ca, cb = A.mean(0), B.mean(0)
    H = (A - ca).T @ (B - cb)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = cb - R @ ca
    return T


def class_aware_icp(ref, ref_cls, scene, scene_cls, T0, max_distance: float,
                    iterations: int = 40, tol: float = 1e-7) -> tuple[np.ndarray, float]:
    """Point-to-point ICP from ``T0`` whose correspondences stay within a class; returns (T,
    fitness = fraction of reference points with a same-class neighbour within the gate)."""
    trees = {c: (cKDTree(scene[scene_cls == c]), scene[scene_cls == c])
             for c in np.unique(scene_cls)}
    T = np.asarray(T0, float).copy()
    fitness = 0.0
    for _ in range(int(iterations)):
        X = ref @ T[:3, :3].T + T[:3, 3]
        src, dst = [], []
        for c, (tree, pts) in trees.items():
            m = ref_cls == c
            if not m.any():
                continue
            d, k = tree.query(X[m], distance_upper_bound=max_distance)
            ok = np.isfinite(d)
            src.append(ref[m][ok])
            dst.append(pts[k[ok]])
        src = np.concatenate(src) if src else np.zeros((0, 3))
        dst = np.concatenate(dst) if dst else np.zeros((0, 3))
        fitness = len(src) / max(len(ref), 1)
        if len(src) < 3:
            break
        T_new = kabsch(src, dst)
        if np.abs(T_new - T).max() < tol:
            T = T_new
            break
        T = T_new
    return T, float(fitness)


def labelled_fpfh_ransac_icp(ref_points, ref_classes, scene_points, scene_classes,
                             voxel: float, seed: int = 0, k: int = 5,
                             max_iterations: int = 100000,
                             confidence: float = 0.999) -> RegistrationResult:
    """Register the labelled reference onto the labelled scene (module docstring)."""
    from oac_drake.optional import import_open3d

    o3d = import_open3d("the class-aware FPFH baseline")
    reg = o3d.pipelines.registration
    A = np.asarray(ref_points, float)
    B = np.asarray(scene_points, float)
    ca = np.asarray(ref_classes).astype(int).reshape(-1)
    cb = np.asarray(scene_classes).astype(int).reshape(-1)
    for name, X, c in (("ref", A, ca), ("scene", B, cb)):
        if X.ndim != 2 or X.shape[1] != 3 or X.shape[0] < 4:
            raise InputError(f"labelled_fpfh_ransac_icp: {name}_points must be (N >= 4, 3), "
                             f"got {X.shape}")
        if c.shape != (X.shape[0],):
            raise InputError(f"labelled_fpfh_ransac_icp: {name}_classes must have one label per "
                             f"point ({X.shape[0]}), got {c.shape}")
    if not voxel > 0:
        raise InputError(f"labelled_fpfh_ransac_icp: voxel must be > 0, got {voxel}")
    o3d.utility.random.seed(int(seed))
    t0 = time.perf_counter()

    pa, fa = fpfh_cloud(A, voxel)
    pb, fb = fpfh_cloud(B, voxel)
    fa, fb = np.asarray(fa.data).T, np.asarray(fb.data).T
    corres = []
    for c in np.intersect1d(np.unique(ca), np.unique(cb)):
        ia, ib = np.flatnonzero(ca == c), np.flatnonzero(cb == c)
        kk = min(int(k), len(ib))
        _, nn = cKDTree(fb[ib]).query(fa[ia], k=kk)
        nn = np.asarray(nn).reshape(len(ia), kk)
        corres.append(np.stack([np.repeat(ia, kk), ib[nn.reshape(-1)]], axis=1))
    if not corres:
        raise InputError("labelled_fpfh_ransac_icp: the reference and the scene share no class")
    corres = np.concatenate(corres).astype(np.int32)
    dist = 1.5 * voxel
    res = reg.registration_ransac_based_on_correspondence(
        pa, pb, o3d.utility.Vector2iVector(corres), dist,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
         reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(int(max_iterations), float(confidence)))
    T = np.asarray(res.transformation, float)
    for gate in ICP_GATES:                     # coarse to fine: a wide gate first pulls in
        T, fitness = class_aware_icp(A, ca, B, cb, T, gate * voxel)   # the noisy neighbours

    return RegistrationResult(T, fitness, time.perf_counter() - t0)
