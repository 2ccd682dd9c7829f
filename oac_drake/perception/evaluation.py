"""Accuracy of 3D primitives against simulator ground truth (scene surfaces as triangle meshes).

For each 3D primitive: the **position error** is its distance to the nearest scene surface; the
**orientation error** is the angle between Θ and the true contour tangent — the direction of
the nearest *feature edge* of the meshes (crease of more than ``crease_deg`` between adjacent
faces, or a mesh boundary) when one lies within ``edge_radius``, otherwise the angle between Θ and
the tangent plane of the nearest surface (occluding contours of smooth surfaces, texture edges).
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from oac_drake.errors import InputError
from oac_drake.perception.types import Primitives3D

__all__ = ["SceneSurfaces", "evaluate_primitives_3d"]


class SceneSurfaces:
    """All ground-truth surfaces of a scene, in W, ready for nearest-point queries."""

    def __init__(self, meshes, crease_deg: float = 30.0, edge_step: float = 0.001):
        meshes = [m for m in meshes if m is not None and len(m.faces)]
        if not meshes:
            raise InputError("SceneSurfaces: need at least one non-empty mesh")
        self.mesh = trimesh.util.concatenate(meshes)
        pts, dirs = [], []
        for m in meshes:
            fe = []
            if len(m.face_adjacency):
                sharp = m.face_adjacency_angles > np.radians(crease_deg)
                fe.append(m.face_adjacency_edges[sharp])
            # boundary edges (open meshes): edges used by one face only
            e = np.sort(m.edges, axis=1)
            uniq, counts = np.unique(e, axis=0, return_counts=True)
            fe.append(uniq[counts == 1])
            edges = np.concatenate(fe) if fe else np.zeros((0, 2), int)
            if len(edges) == 0:
                continue
            a, b = m.vertices[edges[:, 0]], m.vertices[edges[:, 1]]
            length = np.linalg.norm(b - a, axis=1)
            k = np.maximum(1, np.ceil(length / edge_step)).astype(int)
            idx = np.repeat(np.arange(len(a)), k)
            t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k) + 0.5) / np.repeat(k, k)
            pts.append(a[idx] + t[:, None] * (b - a)[idx])
            d = (b - a) / np.maximum(length, 1e-12)[:, None]
            dirs.append(d[idx])
        self.edge_points = np.concatenate(pts) if pts else np.zeros((0, 3))
        self.edge_dirs = np.concatenate(dirs) if dirs else np.zeros((0, 3))
        self._edge_tree = cKDTree(self.edge_points) if len(self.edge_points) else None

    def nearest(self, X: np.ndarray):
        """Distances (N,) to the surfaces and the normals (N, 3) of the nearest faces."""
        cp, d, tri = trimesh.proximity.closest_point(self.mesh, np.asarray(X, float))
        return np.asarray(d), self.mesh.face_normals[tri]

    def nearest_edge(self, X: np.ndarray):
        if self._edge_tree is None:
            return np.full(len(X), np.inf), np.zeros((len(X), 3))
        d, k = self._edge_tree.query(np.asarray(X, float))
        return d, self.edge_dirs[k]


def evaluate_primitives_3d(P: Primitives3D, surfaces: SceneSurfaces,
                           edge_radius: float = 0.005) -> dict:
    """Position and orientation errors of ``P`` (frame "W") against ``surfaces``.

    Returns a dict of SI values: ``median_position_error_m``, ``p90_position_error_m``,
    ``fraction_within_5mm``, ``median_orientation_error_deg``, ``fraction_on_feature_edges``,
    and the per-primitive arrays ``position_error_m`` / ``orientation_error_deg``.
    """
    if not isinstance(P, Primitives3D):
        raise InputError(f"evaluate_primitives_3d: expected Primitives3D, got {type(P).__name__}")
    if P.frame != "W":
        raise InputError(f"evaluate_primitives_3d: primitives must be in W, got {P.frame!r}")
    n = len(P)
    if n == 0:
        nan = float("nan")
        return dict(num=0, median_position_error_m=nan, p90_position_error_m=nan,
                    fraction_within_5mm=0.0, median_orientation_error_deg=nan,
                    fraction_on_feature_edges=0.0, position_error_m=np.zeros(0),
                    orientation_error_deg=np.zeros(0))
    d, normal = surfaces.nearest(P.X)
    de, edir = surfaces.nearest_edge(P.X)
    on_edge = de <= edge_radius
    c_edge = np.abs(np.sum(P.direction * edir, axis=1))
    ang_edge = np.degrees(np.arccos(np.clip(c_edge, 0.0, 1.0)))
    s_plane = np.abs(np.sum(P.direction * normal, axis=1))
    ang_plane = np.degrees(np.arcsin(np.clip(s_plane, 0.0, 1.0)))
    ang = np.where(on_edge, ang_edge, ang_plane)
    return dict(num=n, median_position_error_m=float(np.median(d)),
                p90_position_error_m=float(np.percentile(d, 90)),
                fraction_within_5mm=float(np.mean(d <= 0.005)),
                median_orientation_error_deg=float(np.median(ang)),
                fraction_on_feature_edges=float(np.mean(on_edge)),
                position_error_m=d, orientation_error_deg=ang)
