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
   (paper B, NIM-CLASS^TD) each look at the masked region, and :func:`decide` (through
   :func:`fuse` from a knowledge base) turns their evidence and the hypothesis's size into a
   known object or **unknown**, by one of three rules (``mode``), so that a benchmark can report
   each on the same hypotheses:

   * ``"shape"`` — size alone: the known objects whose learned shape is compatible with the
     hypothesis (:func:`shape_compatible`: its height above the table within 20 % of the
     object's, at least 1.5 cm, and its horizontal extent at most the object's + 2 cm — one view
     sees part of an object, never more); the one of nearest height, ties in memory order;
     none compatible: unknown. Two known objects of one size cannot be told apart, and a
     look-alike of a known object's size is taken for it.
   * ``"appearance"`` — appearance alone, open set. Each channel c with a calibrated "unknown"
     threshold T_c gives every known object k a *normalised distance* r_c(k) = d_c(k) / T_c:
     GNG: d = the squared distance of the region's CCH to the nearest keyframe labelled k
     (:attr:`~oac_drake.memory.view_memory.Candidates.object_sq_distances`, threshold from held-out
     views: :meth:`~oac_drake.memory.view_memory.ViewMemory.calibrate_unknown`); NIM-CLASS^TD:
     d = the mean over the fixations of the squared distance to k's nearest stored sample
     (:class:`~oac_drake.memory.nim_class.NimEvidence`, threshold from perturbed study views:
     :func:`~oac_drake.memory.nim_class.calibrate_unknown`). k is *accepted* when r_c(k) <= 1
     in every channel that has a sample of k; the answer is the accepted object of least
     weighted mean r (ties: larger GNG activation + NIM vote share, then memory order); none
     accepted: unknown. Only the channels in ``FusionParams.reject_channels`` may reject; the
     others rank only (the live recogniser lets only GNG reject: its NIM threshold, from
     perturbed in-hand study views, put the robot's own objects standing on the table at
     1.0–2.6× it on development scenes, so it would reject them; docs/recognition.md). A channel without a threshold does not reject; with no calibrated
     channel at all the answer is the largest GNG activation + NIM vote share (paper D's and
     paper B's own outputs, no open set).
   * ``"fused"`` (default) — both: the appearance rule over the shape-compatible objects only.
     Size settles what appearance confuses across sizes, appearance what size cannot
     (equal-size objects, look-alikes), and the open-set test rejects what is far from every
     learned view.

   ``Recognition.scores`` is higher-is-better: exp(−mean r) for the appearance rules (1 at a
   perfect match, e^-1 at the threshold), exp(−|Δh| / tolerance) for shape alone, the summed
   activations and votes without thresholds. The tolerances were fixed beforehand, the
   thresholds' margins on the development seed of ``oac-drake bench recognition``.
3. The pose estimator (paper A) then recovers X_WO from the group's primitives with the object's
   learned model (:mod:`oac_drake.systems.pose_estimator`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from oac_drake.errors import InputError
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


MODES = ("shape", "appearance", "fused")


@dataclass(frozen=True)
class Recognition:
    """What the robot concluded about one hypothesis (module docstring)."""

    hypothesis: int
    object_id: str | None        # None: unknown
    scores: dict                 # object id → score of the mode's rule (higher is better)
    gng_object: str | None
    gng_sq_distance: float
    nim_object: str | None
    fixations: int
    mode: str = "fused"
    shape_ok: tuple = ()         # ids compatible with the hypothesis's size
    accepted: tuple = ()         # ids the mode's rule accepted (before taking the best)
    distances: dict = field(default_factory=dict)   # id → {"gng": r, "nim": r} normalised
    reason: str = ""             # why unknown / how decided
    # the other rules' answers on the same evidence (mode → object id or None): the ablation
    # of the live recognition (:func:`fuse` with ``alternatives=True``)
    alternatives: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        def num(v):
            return round(float(v), 4) if np.isfinite(v) else None

        return dict(hypothesis=self.hypothesis, object_id=self.object_id,
                    scores={k: round(float(v), 4) for k, v in self.scores.items()},
                    gng_object=self.gng_object,
                    gng_sq_distance=num(self.gng_sq_distance),
                    nim_object=self.nim_object, fixations=int(self.fixations), mode=self.mode,
                    shape_ok=list(self.shape_ok), accepted=list(self.accepted),
                    distances={k: {c: num(v) for c, v in d.items()}
                               for k, d in self.distances.items()},
                    reason=self.reason, alternatives=dict(self.alternatives))


@dataclass(frozen=True)
class FusionParams:
    """Tolerances and weights of the rules (module docstring). Shape tolerances as
    :func:`shape_compatible`; ``gng_weight`` and ``nim_weight`` weigh the channels' normalised
    distances in the mean."""

    height_tol: float = 0.2
    min_height_tol: float = 0.015
    footprint_margin: float = 0.02
    gng_weight: float = 1.0
    nim_weight: float = 1.0
    accept: str = "every"       # "every" channel's r <= 1, or their weighted "mean" <= 1
    # the channels whose threshold may reject (the open-set test); the others only rank
    reject_channels: tuple = ("gng", "nim")

    def __post_init__(self):
        if self.accept not in ("every", "mean"):
            raise InputError(f"FusionParams.accept: expected 'every' or 'mean', got "
                             f"{self.accept!r}")
        for name in ("height_tol", "min_height_tol", "footprint_margin", "gng_weight",
                     "nim_weight"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise InputError(f"FusionParams.{name}: expected a finite number >= 0, got {v!r}")
        if not set(self.reject_channels) <= {"gng", "nim"}:
            raise InputError(f"FusionParams.reject_channels: expected a subset of ('gng', "
                             f"'nim'), got {self.reject_channels!r}")
        if self.gng_weight + self.nim_weight <= 0:
            raise InputError("FusionParams: gng_weight + nim_weight must be > 0")


@dataclass(frozen=True)
class Appearance:
    """The appearance evidence of one hypothesis, aligned with the known ids of :func:`decide`
    (build it with :func:`appearance_evidence`). Each array is (K,); ``inf`` distance where a
    channel has no sample of that object; a channel is absent (None) when it did not look.

    Attributes:
        gng_sq_distances: GNG squared distance to each object's nearest labelled keyframe.
        gng_threshold: the view memory's unknown threshold (None: not calibrated).
        gng_activations: a_{i,k} of each object at the nearest keyframe (0 if not a label).
        nim_sq_distances: NIM mean squared fixation distance to each object's stored samples.
        nim_threshold: the NIM memory's unknown threshold (None: not calibrated).
        nim_probabilities: NIM-CLASS^TD vote shares (0 for objects not in the NIM memory).
        nim_fixations: fixations made.
    """

    gng_sq_distances: np.ndarray | None = None
    gng_threshold: float | None = None
    gng_activations: np.ndarray | None = None
    nim_sq_distances: np.ndarray | None = None
    nim_threshold: float | None = None
    nim_probabilities: np.ndarray | None = None
    nim_fixations: int = 0
    gng_nearest_sq_distance: float = float("inf")

    def __deepcopy__(self, memo):
        return self


def appearance_evidence(ids, gng=None, nim_evidence=None, nim_class_ids=(),
                        nim_probabilities=None, nim_fixations: int | None = None) -> Appearance:
    """:class:`Appearance` over the known ``ids`` from what the memories said: ``gng`` a
    :class:`~oac_drake.memory.view_memory.Candidates` (its object names are object ids),
    ``nim_evidence`` a :class:`~oac_drake.memory.nim_class.NimEvidence` and/or
    ``nim_probabilities`` over ``nim_class_ids`` (class index → object id)."""
    ids = [str(i) for i in ids]
    K = len(ids)
    pos = {k: j for j, k in enumerate(ids)}
    g_d = g_a = None
    g_thr, g_near = None, float("inf")
    if gng is not None and len(getattr(gng, "objects", ())):
        g_a = np.zeros(K)
        for name, a in zip(gng.objects, gng.activations):
            if str(name) in pos:
                g_a[pos[str(name)]] += float(a)
        g_near = float(gng.sq_distance)
        if getattr(gng, "object_sq_distances", None) is not None:
            g_d = np.array([gng.object_sq_distance(k) for k in ids], float)
            g_thr = gng.threshold
    n_d = n_p = None
    n_thr, n_fix = None, 0
    cls = [str(c) for c in nim_class_ids]
    if nim_evidence is not None:
        ev = np.asarray(nim_evidence.class_mean_sq_distance, float).reshape(-1)
        if ev.size != len(cls):
            raise InputError(f"nim_evidence: {ev.size} classes, expected {len(cls)} "
                             "(nim_class_ids)")
        n_d = np.full(K, np.inf)
        for c, v in zip(cls, ev):
            if c in pos:
                n_d[pos[c]] = float(v)
        n_thr, n_fix = nim_evidence.threshold, int(nim_evidence.fixations)
    p = np.asarray([] if nim_probabilities is None else nim_probabilities, float).reshape(-1)
    if p.size and p.size == len(cls) and np.isfinite(p).all() and p.sum() > 0:
        n_p = np.zeros(K)
        for c, v in zip(cls, p / p.sum()):
            if c in pos:
                n_p[pos[c]] = float(v)
    if nim_fixations is not None:
        n_fix = int(nim_fixations)
    return Appearance(g_d, g_thr, g_a, n_d, n_thr, n_p, n_fix, g_near)


def _shape_distance(rec, hyp: Hypothesis, params: FusionParams) -> float:
    tol = max(params.min_height_tol, params.height_tol * rec.height)
    return abs(hyp.height - rec.height) / tol if tol > 0 else float("inf")


def decide(ids, shapes, hypothesis: Hypothesis | None, appearance: Appearance | None,
           mode: str = "fused", params: FusionParams = FusionParams()) -> Recognition:
    """The recognition rule of ``mode`` (module docstring) for one hypothesis: ``ids`` the known
    object ids in memory order, ``shapes`` their learned shapes (anything with ``height`` and
    ``footprint``, e.g. :class:`~oac_drake.cognition.knowledge.ObjectRecord`; same order),
    ``hypothesis`` its size (None: no size, every object compatible), ``appearance`` over
    ``ids``. A pure function of its arguments."""
    if mode not in MODES:
        raise InputError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    ids = [str(i) for i in ids]
    shapes = list(shapes)
    if len(shapes) != len(ids):
        raise InputError(f"shapes: {len(shapes)} shapes for {len(ids)} ids")
    K = len(ids)
    app = appearance if appearance is not None else Appearance()
    hyp_index = -1 if hypothesis is None else int(hypothesis.index)
    gng_obj = ids[int(np.argmax(app.gng_activations))] if (
        app.gng_activations is not None and K and app.gng_activations.max() > 0) else None
    nim_obj = ids[int(np.argmax(app.nim_probabilities))] if (
        app.nim_probabilities is not None and K and app.nim_probabilities.max() > 0) else None
    if nim_obj is None and app.nim_sq_distances is not None and K and \
            np.isfinite(app.nim_sq_distances).any():
        nim_obj = ids[int(np.argmin(app.nim_sq_distances))]
    common = dict(gng_object=gng_obj, gng_sq_distance=float(app.gng_nearest_sq_distance),
                  nim_object=nim_obj, fixations=int(app.nim_fixations), mode=mode)
    shape_ok = tuple(k for k, rec in zip(ids, shapes)
                     if hypothesis is None or shape_compatible(
                         rec, hypothesis, params.height_tol, params.min_height_tol,
                         params.footprint_margin))
    if mode == "shape":
        if not shape_ok:
            return Recognition(hyp_index, None, {}, shape_ok=shape_ok,
                               reason="no known object of this size", **common)
        dist = {k: (0.0 if hypothesis is None else _shape_distance(rec, hypothesis, params))
                for k, rec in zip(ids, shapes) if k in shape_ok}
        best = min(shape_ok, key=lambda k: (dist[k], ids.index(k)))
        return Recognition(hyp_index, best, {k: float(np.exp(-d)) for k, d in dist.items()},
                           shape_ok=shape_ok, accepted=shape_ok,
                           reason="nearest height among the compatible objects", **common)
    pool = list(ids) if mode == "appearance" else [k for k in ids if k in shape_ok]
    votes = np.zeros(K)
    if app.gng_activations is not None:
        votes = votes + app.gng_activations
    if app.nim_probabilities is not None:
        votes = votes + app.nim_probabilities
    channels = []                              # (name, distances, threshold, weight)
    if app.gng_sq_distances is not None and app.gng_threshold is not None \
            and app.gng_threshold > 0 and params.gng_weight > 0:
        channels.append(("gng", np.asarray(app.gng_sq_distances, float) / app.gng_threshold,
                         params.gng_weight))
    if app.nim_sq_distances is not None and app.nim_threshold is not None \
            and app.nim_threshold > 0 and params.nim_weight > 0:
        channels.append(("nim", np.asarray(app.nim_sq_distances, float) / app.nim_threshold,
                         params.nim_weight))
    if not channels:                           # no calibrated channel: the memories' votes
        scores = {k: float(votes[ids.index(k)]) for k in pool}
        best = max(pool, key=lambda k: (scores[k], -ids.index(k))) if pool else None
        if best is not None and scores[best] <= 0 and (app.gng_activations is not None
                                                       or app.nim_probabilities is not None):
            best = None
        return Recognition(hyp_index, best, scores, shape_ok=shape_ok,
                           accepted=tuple(pool), reason="no calibrated appearance channel: "
                           "largest activation + vote share (no open set)" if best else
                           "no compatible object with appearance support", **common)
    distances, key, accepted = {}, {}, []
    for k in pool:
        j = ids.index(k)
        d = {name: float(r[j]) for name, r, _ in channels if np.isfinite(r[j])}
        distances[k] = d
        w = [wt for name, _, wt in channels if name in d]
        if not d:
            continue                           # no channel has seen this object
        m = float(sum(wt * d[name] for name, _, wt in channels if name in d) / sum(w))
        key[k] = m
        rej = {c: v for c, v in d.items() if c in params.reject_channels}
        if params.accept == "mean" and rej:
            wr = {name: wt for name, _, wt in channels if name in rej}
            ok = sum(wr[c] * v for c, v in rej.items()) / sum(wr.values()) <= 1.0
        else:
            ok = all(v <= 1.0 for v in rej.values())
        if ok:
            accepted.append(k)
    scores = {k: float(np.exp(-m)) for k, m in key.items()}
    if not accepted:
        why = ("no known object of this size" if not pool else
               "farther than the unknown threshold from every "
               + ("compatible " if mode == "fused" else "") + "known object")
        return Recognition(hyp_index, None, scores, shape_ok=shape_ok, accepted=(),
                           distances=distances, reason=why, **common)
    best = min(accepted, key=lambda k: (key[k], -votes[ids.index(k)], ids.index(k)))
    return Recognition(hyp_index, best, scores, shape_ok=shape_ok, accepted=tuple(accepted),
                       distances=distances, reason="least normalised appearance distance among "
                       "the accepted objects", **common)


def segment_objects(P: Primitives3D, cloud_W: np.ndarray | None = None, *, table_z: float = 0.0,
                    min_height: float = 0.008, voxel: float = 0.004, eps: float = 0.012,
                    min_cloud_points: int = 30, attach_distance: float = 0.02,
                    min_primitives: int = 3, roi_lo=None, roi_hi=None) -> list[Hypothesis]:
    """Candidate objects (module docstring): RGBD points ``cloud_W`` (N, 3) higher than
    ``min_height`` above the table and inside the ROI, downsampled to ``voxel``, clustered by
    DBSCAN on (x, y) with ``eps``; groups of fewer than ``min_cloud_points`` points dropped;
    primitives within ``attach_distance`` of a group's points join it; groups with fewer than
    ``min_primitives`` primitives are dropped (no pose without primitives). Largest first;
    each hypothesis's ``index`` is its position in the returned list."""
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
    kept = [h for _, h in hyps if len(h.primitives) >= min_primitives]
    return [replace(h, index=i) for i, h in enumerate(kept)]   # index = position in the list


def shape_compatible(rec, hyp: Hypothesis, height_tol: float = 0.2, min_height_tol: float = 0.015,
                     footprint_margin: float = 0.02) -> bool:
    """Could ``hyp`` be the known object ``rec`` standing on the table? Its top must be at the
    object's height (within ``height_tol`` of it, at least ``min_height_tol``) and its
    horizontal extent no larger than the object's plus ``footprint_margin`` (one view sees part
    of an object, never more). Tolerances fixed beforehand, not fitted to test scenes."""
    tol = max(min_height_tol, height_tol * rec.height)
    return bool(abs(hyp.height - rec.height) <= tol
                and hyp.footprint <= rec.footprint + footprint_margin)


def fuse(kb, gng, nim_probabilities=(), nim_fixations: int = 0,
         hypothesis: Hypothesis | None = None, *, nim_evidence=None, mode: str = "fused",
         params: FusionParams = FusionParams(), alternatives: bool = False) -> Recognition:
    """:func:`decide` over the known objects of the knowledge base ``kb`` (ids and learned
    shapes from its records; NIM classes from ``kb.nim_class_ids``): ``gng`` the view memory's
    :class:`~oac_drake.memory.view_memory.Candidates` for the region, ``nim_probabilities`` /
    ``nim_evidence`` (:func:`oac_drake.memory.nim_class.fixation_evidence` of the gaze's
    fixations) NIM-CLASS^TD's, ``hypothesis`` the region's size. With ``alternatives`` the
    answer also carries every rule's answer on the same evidence (``Recognition.alternatives``)."""
    app = appearance_evidence(kb.ids, gng, nim_evidence, kb.nim_class_ids, nim_probabilities,
                              nim_fixations)
    shapes = [kb.get(k) for k in kb.ids]
    rec = decide(kb.ids, shapes, hypothesis, app, mode, params)
    if not alternatives:
        return rec
    alt = {m: (rec.object_id if m == mode else
               decide(kb.ids, shapes, hypothesis, app, m, params).object_id) for m in MODES}
    return replace(rec, alternatives=alt)


def localised_hypotheses(recognitions) -> dict:
    """Which hypothesis is localised as each known object: of the hypotheses recognised as an
    object, the one with its best score (one hypothesis per known object). ``recognitions``:
    :class:`Recognition` s; returns object id → hypothesis index. The recogniser localises
    these, and the evaluation scores a pose by whether this hypothesis was recognised
    correctly (the same rule)."""
    best = {}
    for r in recognitions:
        if r.object_id is not None:
            sc = r.scores.get(r.object_id, 0.0)
            if r.object_id not in best or sc > best[r.object_id][1]:
                best[r.object_id] = (r.hypothesis, sc)
    return {o: h for o, (h, _) in best.items()}
