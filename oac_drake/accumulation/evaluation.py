"""Ground-truth evaluation of an accumulated object model (paper E §4.1 "we measured α, β, γ").

The paper measured α, β, γ on a sequence with known motion and range-scanner depth. Here the
simulator gives the true surface: a 3D primitive is *correct* when it lies within
``correct_distance`` of the true object surface (expressed in the object frame O).

* α = fraction of the primitives entering the accumulation that are correct (the prior that a
  stereo hypothesis near the hand belongs to the object);
* β = fraction of the prediction tests of correct primitives that were confirmed (μ_t = 1);
* γ = the same for erroneous primitives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from oac_drake.errors import InputError


class SurfaceDistance:
    """Distance of points to a triangle mesh (exact, via trimesh's closest-point query)."""

    def __init__(self, mesh):
        import trimesh

        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise InputError("SurfaceDistance: expected a non-empty trimesh.Trimesh")
        self.mesh = mesh

    def __call__(self, p: np.ndarray) -> np.ndarray:
        import trimesh

        p = np.asarray(p, float).reshape(-1, 3)
        if len(p) == 0:
            return np.zeros(0)
        _, d, _ = trimesh.proximity.closest_point(self.mesh, p)
        return np.asarray(d, float)


@dataclass(frozen=True)
class RateEstimate:
    alpha: float
    beta: float
    gamma: float
    num_entered: int
    num_tests_correct: int
    num_tests_erroneous: int

    def as_dict(self) -> dict:
        return dict(alpha=self.alpha, beta=self.beta, gamma=self.gamma,
                    num_entered=self.num_entered, num_tests_correct=self.num_tests_correct,
                    num_tests_erroneous=self.num_tests_erroneous)


def estimate_rates(reports, distance, correct_distance: float = 0.005,
                   use_all_tests: bool = True) -> RateEstimate:
    """α, β, γ from the :class:`FrameReport` s of an accumulation run.

    Args:
        reports: the per-frame reports.
        distance: callable mapping (N, 3) positions in O to distances to the true surface (m).
        use_all_tests: count the tests of fixed primitives too (more samples), not only the n
            first ones.
    """
    ids, X = [], []
    for r in reports:
        ids.append(r.entered_ids)
        X.append(r.entered_X_O)
    if not ids or sum(len(i) for i in ids) == 0:
        raise InputError("estimate_rates: no primitive ever entered the accumulation")
    ids = np.concatenate(ids)
    X = np.concatenate(X)
    correct = distance(X) <= correct_distance
    lut = dict(zip(ids.tolist(), correct.tolist()))
    tc = te = nc = ne = 0
    for r in reports:
        tid, mu = (r.all_tested_ids, r.all_tested_mu) if use_all_tests else (r.tested_ids,
                                                                               r.tested_mu)
        for i, u in zip(tid.tolist(), mu.tolist()):
            if lut.get(i, False):
                nc += 1
                tc += u
            else:
                ne += 1
                te += u
    nan = float("nan")
    return RateEstimate(float(correct.mean()), tc / nc if nc else nan, te / ne if ne else nan,
                        len(ids), nc, ne)


def within_fraction(X_O: np.ndarray, distance, tol: float = 0.005) -> float:
    """Fraction of model primitives within ``tol`` of the true surface (NaN for an empty model)."""
    X_O = np.asarray(X_O, float).reshape(-1, 3)
    if len(X_O) == 0:
        return float("nan")
    return float(np.mean(distance(X_O) <= tol))


def surface_coverage(mesh_O, X_O: np.ndarray, tol: float = 0.01, opening: float | None = None,
                     num_samples: int = 4000, seed: int = 0,
                     occlusion_margin: float = 0.01, jaw_offset: float = 0.0) -> float:
    """Fraction of the true surface (area-uniform samples) within ``tol`` of a model primitive.

    The part of the surface hidden by the gripper — samples inside its bounding boxes (at jaw
    width ``opening``, inflated by ``occlusion_margin``; O = G) — is excluded, as in the paper's
    Fig. 9 ("the hole in the model corresponds to the part occluded by the gripper").
    """
    import trimesh

    pts, _ = trimesh.sample.sample_surface(mesh_O, num_samples, seed=seed)
    pts = np.asarray(pts)
    if opening is not None:
        from oac_drake.accumulation.gripper_elimination import points_in_gripper_boxes_G

        pts = pts[~points_in_gripper_boxes_G(pts, opening, occlusion_margin, jaw_offset)]
    if len(pts) == 0:
        return float("nan")
    X_O = np.asarray(X_O, float).reshape(-1, 3)
    if len(X_O) == 0:
        return 0.0
    d, _ = cKDTree(X_O).query(pts, k=1)
    return float(np.mean(d <= tol))
