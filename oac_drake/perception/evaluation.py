"""Accuracy of 3D primitives against simulator ground truth (scene surfaces as triangle meshes).

Two kinds of figures.

*Nearest surface* (:func:`evaluate_primitives_3d`): the **position error** of a 3D primitive is
its distance to the nearest scene surface; the **orientation error** is the angle between Θ and
the direction of the nearest crease/boundary edge when one lies within ``edge_radius``,
otherwise the angle between Θ and the tangent plane of the nearest surface. A primitive
anywhere *on* a surface scores 0 mm, even in the middle of a face where no edge is.

*True feature edges* (:func:`evaluate_feature_edges`): what paper E §2 says the primitives are
— local descriptors of **edges** (contours). The true edges of the scene as seen from the camera
are the meshes' **creases** (edges whose two faces' normals differ by more than ``crease_deg``,
30° by default, and open boundaries) and their **silhouettes** (occluding contours: edges between
a face turned towards the camera and one turned away, which on smooth bodies such as cylinders
and spheres are where the outline is). Per primitive: distance to the nearest such edge point
and the angle between Θ and that edge's direction; over the primitives: the fraction within
5 mm of a true edge (precision); over the true edges visible in the left image (ray-cast from
the camera, a sample of up to ``max_recall_samples`` edge points): the fraction within 5 mm of
a primitive (recall).
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from oac_drake.errors import InputError
from oac_drake.perception.types import Primitives3D

__all__ = ["SceneSurfaces", "evaluate_primitives_3d", "true_feature_edges", "FeatureEdges",
           "evaluate_feature_edges"]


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


def _sample_edges(m, edges: np.ndarray, edge_step: float):
    """Points every ``edge_step`` along the mesh edges ``edges`` (E, 2) and their directions."""
    if len(edges) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    a, b = m.vertices[edges[:, 0]], m.vertices[edges[:, 1]]
    length = np.linalg.norm(b - a, axis=1)
    k = np.maximum(1, np.ceil(length / edge_step)).astype(int)
    idx = np.repeat(np.arange(len(a)), k)
    t = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k) + 0.5) / np.repeat(k, k)
    d = (b - a) / np.maximum(length, 1e-12)[:, None]
    return a[idx] + t[:, None] * (b - a)[idx], d[idx]


class FeatureEdges:
    """The true feature edges of a scene seen from a camera centre ``camera_W`` (3,): sampled
    points (N, 3), unit directions (N, 3) and the kind of each (0 crease or boundary, 1
    silhouette). See the module docstring."""

    CREASE, SILHOUETTE = 0, 1

    def __init__(self, points, dirs, kinds):
        self.points = np.asarray(points, float).reshape(-1, 3)
        self.dirs = np.asarray(dirs, float).reshape(-1, 3)
        self.kinds = np.asarray(kinds, int).reshape(-1)
        self._tree = cKDTree(self.points) if len(self.points) else None

    def __len__(self) -> int:
        return len(self.points)

    def nearest(self, X):
        """(distances (N,), directions (N, 3), kinds (N,)) of the nearest edge points."""
        X = np.asarray(X, float).reshape(-1, 3)
        if self._tree is None:
            return np.full(len(X), np.inf), np.zeros((len(X), 3)), np.full(len(X), -1)
        d, k = self._tree.query(X)
        return d, self.dirs[k], self.kinds[k]


def true_feature_edges(meshes, camera_W, crease_deg: float = 30.0,
                       edge_step: float = 0.001) -> FeatureEdges:
    """Creases (and open boundaries) and silhouettes of ``meshes`` (trimesh, in W) as seen from
    the camera centre ``camera_W``."""
    cam = np.asarray(camera_W, float).reshape(3)
    pts, dirs, kinds = [], [], []
    for m in meshes:
        if m is None or not len(m.faces):
            continue
        crease = []
        sil = np.zeros((0, 2), int)
        if len(m.face_adjacency):
            fa = m.face_adjacency
            crease.append(m.face_adjacency_edges[m.face_adjacency_angles > np.radians(crease_deg)])
            front = np.einsum("ij,ij->i", m.face_normals, cam - m.triangles_center) > 0
            sil_mask = front[fa[:, 0]] != front[fa[:, 1]]
            sil = m.face_adjacency_edges[sil_mask]
        e = np.sort(m.edges, axis=1)
        uniq, counts = np.unique(e, axis=0, return_counts=True)
        crease.append(uniq[counts == 1])
        for edges, kind in ((np.concatenate(crease), FeatureEdges.CREASE),
                            (sil, FeatureEdges.SILHOUETTE)):
            p, d = _sample_edges(m, edges, edge_step)
            pts.append(p)
            dirs.append(d)
            kinds.append(np.full(len(p), kind))
    if not pts:
        raise InputError("true_feature_edges: need at least one non-empty mesh")
    return FeatureEdges(np.concatenate(pts), np.concatenate(dirs), np.concatenate(kinds))


def _first_hits(tri: np.ndarray, origin: np.ndarray, dirs: np.ndarray,
                chunk: int = 256) -> np.ndarray:
    """Distance along each unit ray (origin, dirs (N, 3)) to its first triangle of ``tri``
    (T, 3, 3), inf if none (vectorised Möller–Trumbore)."""
    v0 = tri[:, 0]
    e1, e2 = tri[:, 1] - v0, tri[:, 2] - v0
    s = origin[None, :] - v0                                  # (T, 3)
    q = np.cross(s, e1)                                       # (T, 3)
    out = np.full(len(dirs), np.inf)
    for a in range(0, len(dirs), chunk):
        D = dirs[a:a + chunk]                                 # (R, 3)
        p = np.cross(D[:, None, :], e2[None, :, :])           # (R, T, 3)
        det = np.einsum("rtk,tk->rt", p, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            u = np.einsum("rtk,tk->rt", p, s) * inv
            v = np.einsum("rk,tk->rt", D, q) * inv
            t = np.einsum("tk,tk->t", e2, q)[None, :] * inv
            ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
        out[a:a + chunk] = np.where(ok, t, np.inf).min(axis=1)
    return out


def _visible(meshes, camera_W, X, tolerance: float = 0.003) -> np.ndarray:
    """True where the segment from the camera to X (N, 3) meets no surface more than
    ``tolerance`` before X (ray casting on every triangle of ``meshes``)."""
    if len(X) == 0:
        return np.zeros(0, bool)
    tri = np.concatenate([np.asarray(m.triangles, float) for m in meshes
                          if m is not None and len(m.faces)])
    cam = np.asarray(camera_W, float).reshape(3)
    v = np.asarray(X, float) - cam
    dist = np.linalg.norm(v, axis=1)
    return _first_hits(tri, cam, v / dist[:, None]) >= dist - tolerance


def evaluate_feature_edges(P: Primitives3D, meshes, camera, radius: float = 0.005,
                           crease_deg: float = 30.0, max_recall_samples: int = 3000,
                           seed: int = 0) -> dict:
    """Accuracy of ``P`` (frame W) against the true feature edges of ``meshes`` seen by
    ``camera`` (a :class:`~oac_drake.perception.types.CameraCalibration`; the left camera).

    Returns SI values: ``fraction_within_5mm_of_true_edge`` (precision; ``radius`` = 5 mm),
    ``median_true_edge_distance_m``, ``median_true_edge_orientation_error_deg`` (over the
    primitives within ``radius`` of an edge), ``fraction_of_edge_primitives_on_silhouettes``,
    ``visible_edge_recall`` (visible true-edge samples within ``radius`` of a primitive) and
    ``num_visible_edge_samples``.
    """
    if not isinstance(P, Primitives3D):
        raise InputError(f"evaluate_feature_edges: expected Primitives3D, got {type(P).__name__}")
    if P.frame != "W":
        raise InputError(f"evaluate_feature_edges: primitives must be in W, got {P.frame!r}")
    meshes = [m for m in meshes if m is not None and len(m.faces)]
    cam = np.asarray(camera.X_WC, float)[:3, 3]
    fe = true_feature_edges(meshes, cam, crease_deg)
    out = dict(num=len(P), crease_deg=crease_deg, radius_m=radius)
    if len(P):
        d, edir, kind = fe.nearest(P.X)
        near = d <= radius
        ang = np.degrees(np.arccos(np.clip(np.abs(np.sum(P.direction * edir, axis=1)), 0, 1)))
        out.update(fraction_within_5mm_of_true_edge=float(np.mean(near)),
                   median_true_edge_distance_m=float(np.median(d)),
                   median_true_edge_orientation_error_deg=float(np.median(ang[near]))
                   if near.any() else None,
                   fraction_of_edge_primitives_on_silhouettes=float(
                       np.mean(kind[near] == FeatureEdges.SILHOUETTE)) if near.any() else None)
    else:
        out.update(fraction_within_5mm_of_true_edge=0.0, median_true_edge_distance_m=None,
                   median_true_edge_orientation_error_deg=None,
                   fraction_of_edge_primitives_on_silhouettes=None)
    # recall over the visible true edges inside the image
    uv, depth = camera.project(fe.points)
    inside = ((depth > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0)
              & (uv[:, 1] < camera.height))
    idx = np.flatnonzero(inside)
    if len(idx) > max_recall_samples:
        idx = np.sort(np.random.default_rng(seed).choice(idx, max_recall_samples, replace=False))
    vis = idx[_visible(meshes, cam, fe.points[idx])]
    if len(vis) and len(P):
        dd = cKDTree(P.X).query(fe.points[vis])[0]
        out["visible_edge_recall"] = float(np.mean(dd <= radius))
    else:
        out["visible_edge_recall"] = 0.0 if len(vis) else None
    out["num_visible_edge_samples"] = int(len(vis))
    return out
