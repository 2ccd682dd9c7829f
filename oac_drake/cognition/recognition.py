"""Recognising known objects in a new scene from the robot's own perception (no pydrake).

1. :func:`segment_objects` — object hypotheses: the RGBD camera's points above the table,
   voxel-downsampled and grouped by single-linkage clustering (DBSCAN) of their horizontal
   positions (objects stand on the table apart from each other), give the objects' extents;
   each scene 3D primitive (paper E §2, the stereo head's) joins the group of its nearest point.
   Each group is one candidate object; its image region is the hull of its points and
   primitives projected into the left camera. (The stereo primitives alone are contours: a
   cylinder's two silhouettes are a diameter apart with nothing between, so clustering them
   splits or merges objects.)
2. The view memory (paper D, GNG keyframes of CCH features) and the saccadic classifier
   (paper B, NIM-CLASS^TD) each look at the masked region; :func:`fuse` ranks the known objects
   by their summed appearance score (GNG activation a_{i,x} at the nearest keyframe + NIM class
   probability) and takes the best one whose learned shape is compatible with the hypothesis
   (:func:`shape_compatible`: its height above the table and its horizontal extent, from the
   born model as it stood when grasped); none compatible: **unknown**. Appearance alone cannot
   say "unknown": the CCH quantiser and the NIM classes are learned on the known objects only,
   so a new object is always nearest to some known one (measured: a 5 cm block's own table view
   was farther from its 35 in-hand views than a cone's or a duck's; docs/lifecycle.md).
3. The pose estimator (paper A) then recovers X_WO from the group's primitives with the object's
   learned model (:mod:`oac_drake.systems.pose_estimator`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from oac_drake.perception.types import Primitives3D


@dataclass(frozen=True)
class Hypothesis:
    """One candidate object of a scene: the indices of its primitives and where they are."""

    index: int
    primitives: np.ndarray       # indices into the scene's Primitives3D
    centroid_W: np.ndarray       # (3,)
    height: float = 0.0          # top of the object above the table (m)
    footprint: float = 0.0       # largest horizontal extent (m)
    points: np.ndarray | None = None   # its RGBD points (W), downsampled

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class Recognition:
    """What the robot concluded about one hypothesis."""

    hypothesis: int
    object_id: str | None        # None: unknown
    scores: dict                 # object id → fused score
    gng_object: str | None
    gng_sq_distance: float
    nim_object: str | None
    fixations: int

    def as_dict(self) -> dict:
        return dict(hypothesis=self.hypothesis, object_id=self.object_id,
                    scores={k: round(float(v), 4) for k, v in self.scores.items()},
                    gng_object=self.gng_object, gng_sq_distance=float(self.gng_sq_distance),
                    nim_object=self.nim_object, fixations=int(self.fixations))


def segment_objects(P: Primitives3D, cloud_W: np.ndarray | None = None, *, table_z: float = 0.0,
                    min_height: float = 0.008, voxel: float = 0.004, eps: float = 0.012,
                    min_cloud_points: int = 30, attach_distance: float = 0.02,
                    min_primitives: int = 3, roi_lo=None, roi_hi=None) -> list[Hypothesis]:
    """Candidate objects (module docstring): RGBD points ``cloud_W`` (N, 3) higher than
    ``min_height`` above the table and inside the ROI, downsampled to ``voxel``, clustered by
    DBSCAN on (x, y) with ``eps``; groups of fewer than ``min_cloud_points`` points dropped;
    primitives within ``attach_distance`` of a group's points join it; groups with fewer than
    ``min_primitives`` primitives are kept only for their extent (no pose without primitives).
    Largest first."""
    from scipy.spatial import cKDTree
    from sklearn.cluster import DBSCAN

    from oac_drake.cognition.knowledge import horizontal_extent

    def inside(X):
        ok = X[:, 2] > table_z + min_height
        if roi_lo is not None:
            ok &= np.all(X >= np.asarray(roi_lo, float), axis=1)
        if roi_hi is not None:
            ok &= np.all(X <= np.asarray(roi_hi, float), axis=1)
        return ok

    if cloud_W is None or len(cloud_W) == 0:
        return []
    C = np.asarray(cloud_W, float).reshape(-1, 3)
    C = C[np.all(np.isfinite(C), axis=1)]
    C = C[inside(C)]
    if len(C) < min_cloud_points:
        return []
    key = np.floor(C / voxel).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    C = C[np.sort(first)]
    lab = DBSCAN(eps=eps, min_samples=4).fit_predict(C[:, :2])
    groups = [C[lab == k] for k in sorted(set(lab.tolist())) if k >= 0]
    groups = [g for g in groups if len(g) >= min_cloud_points]
    X = np.asarray(P.X, float) if len(P) else np.zeros((0, 3))
    owner = np.full(len(X), -1)
    if len(X) and groups:
        pts = np.concatenate(groups)
        gid = np.concatenate([np.full(len(g), k) for k, g in enumerate(groups)])
        d, j = cKDTree(pts).query(X)
        owner = np.where((d <= attach_distance) & inside(X), gid[j], -1)
    hyps = []
    for k, g in enumerate(groups):
        prim = np.flatnonzero(owner == k)
        hyps.append((len(g), Hypothesis(0, prim, g.mean(axis=0), float(g[:, 2].max() - table_z),
                                        horizontal_extent(g), g)))
    hyps.sort(key=lambda x: -x[0])
    out = [replace(h, index=i) for i, (_, h) in enumerate(hyps)]
    return [h for h in out if len(h.primitives) >= min_primitives]


def shape_compatible(rec, hyp: Hypothesis, height_tol: float = 0.2, min_height_tol: float = 0.015,
                     footprint_margin: float = 0.02) -> bool:
    """Could ``hyp`` be the known object ``rec`` standing on the table? Its top must be at the
    object's height (within ``height_tol`` of it, at least ``min_height_tol``) and its
    horizontal extent no larger than the object's plus ``footprint_margin`` (one view sees part
    of an object, never more). Tolerances fixed beforehand, not fitted to test scenes."""
    tol = max(min_height_tol, height_tol * rec.height)
    return bool(abs(hyp.height - rec.height) <= tol
                and hyp.footprint <= rec.footprint + footprint_margin)


def fuse(kb, gng, nim_probabilities, nim_fixations: int = 0, hypothesis: Hypothesis | None = None
         ) -> Recognition:
    """Combine the GNG candidates (:class:`~oac_drake.memory.view_memory.Candidates`) and the
    NIM-CLASS^TD class probabilities (over ``kb.nim_class_ids``) into appearance scores, and take
    the best-scoring known object whose shape fits ``hypothesis`` (module docstring)."""
    scores = {oid: 0.0 for oid in kb.ids}
    gng_obj, d2 = None, float("inf")
    if gng is not None and len(gng.objects):
        gng_obj, d2 = str(gng.objects[0]), float(gng.sq_distance)
        for name, a in zip(gng.objects, gng.activations):
            scores[str(name)] = scores.get(str(name), 0.0) + float(a)
    nim_obj = None
    p = np.asarray(nim_probabilities, float).reshape(-1)
    if p.size and p.size == len(kb.nim_class_ids) and np.isfinite(p).all() and p.sum() > 0:
        nim_obj = kb.nim_class_ids[int(np.argmax(p))]
        for oid, pk in zip(kb.nim_class_ids, p / p.sum()):
            scores[oid] = scores.get(oid, 0.0) + float(pk)
    best = None
    for oid in sorted(scores, key=lambda k: -scores[k]):
        if hypothesis is None or shape_compatible(kb.get(oid), hypothesis):
            best = oid
            break
    return Recognition(-1 if hypothesis is None else hypothesis.index, best, scores, gng_obj, d2,
                       nim_obj, int(nim_fixations))
