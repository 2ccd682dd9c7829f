"""The object knowledge base: what the robot learned about each object it gave birth to.

Paper E §5 closes with objects "as the basic entities that higher level reasoning is based on …
used for object identification and pose estimation". Each born object (an :class:`ObjectRecord`,
id ``object_1``, ``object_2``, …) keeps

* its **model**: the accumulated 3D primitives in its frame O (= the gripper frame G at the grasp,
  paper E §4) and the pose X_WO_ref of O in the world when it was grasped (O then stood on the
  table: the reference instantiation of the pose model);
* a **pose model** of paper A (:class:`~oac_drake.pose.model.HierarchicalModel`) fitted on the
  model's primitives at X_WO_ref;
* **view-memory entries** of paper D: its masked image regions in the frames seen while it
  turned in the hand (the CCH quantiser and the GNG keyframes over all objects are learned from
  them);
* **NIM study samples** of paper B: a few masked, resized image regions (study images);
* the **boxes** of paper C (fit-and-split MVBB tree of the model's points, in O) and box grasps;
* **grasps** ``X_OG`` with their EGA type, opening, tries and successes (the reflex grasp that
  worked, then box grasps as alternatives);
* a **grasp density** over X_OG (:class:`~oac_drake.cognition.grasp_density.GraspDensity`,
  Detry et al. 2011), seeded from the grasps tried at its birth and updated after every later
  grasp (:meth:`KnowledgeBase.with_grasp_try`); a memory saved before densities gets one from
  its grasps' tries and successes (:func:`~oac_drake.cognition.grasp_density.density_from_record`).

:class:`KnowledgeBase` holds the records plus the memories learned over all of them
(:class:`~oac_drake.memory.view_memory.ViewMemory`, :class:`~oac_drake.memory.nim_class.NimMemory`)
and saves to / loads from a directory (``index.json`` + oac-drake model files, see
docs/formats.md). It is immutable (a change makes a new one), so a Drake abstract state can hold
it without copying. No pydrake import.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from oac_drake.errors import DataError, InputError
from oac_drake.jsonio import write_json
from oac_drake.perception.types import Primitives3D

INDEX_FORMAT = "oac-drake-object-memory"
INDEX_VERSION = 1
STUDY_SIZE = 128            # NIM study images are resized to this square (pixels)


@dataclass(frozen=True)
class GraspRecord:
    """A grasp of an object in its frame O, with what happened when it was tried."""

    X_OG: np.ndarray            # 4×4
    ega_type: int               # 1..4 (paper E), or 0 for a box grasp (paper C)
    opening: float              # initial jaw opening δ (m)
    source: str                 # "reflex" or "box"
    tries: int = 0
    successes: int = 0
    quality: float = 0.0

    @property
    def success_rate(self) -> float:
        return self.successes / self.tries if self.tries else 0.0

    def as_dict(self) -> dict:
        return dict(X_OG=np.asarray(self.X_OG, float).tolist(), ega_type=int(self.ega_type),
                    opening=float(self.opening), source=self.source, tries=int(self.tries),
                    successes=int(self.successes), quality=float(self.quality))

    @staticmethod
    def from_dict(d: dict) -> "GraspRecord":
        return GraspRecord(np.asarray(d["X_OG"], float), int(d["ega_type"]), float(d["opening"]),
                           str(d["source"]), int(d["tries"]), int(d["successes"]),
                           float(d.get("quality", 0.0)))


@dataclass(frozen=True)
class ObjectRecord:
    """Everything known of one object (see the module docstring)."""

    id: str
    model_O: Primitives3D
    X_WO_ref: np.ndarray
    view_images: np.ndarray                   # (n, S, S, 3) uint8 masked views (S = STUDY_SIZE)
    study_images: tuple = ()                  # NIM study images (STUDY_SIZE² × 3 uint8)
    grasps: tuple = ()                        # GraspRecord, best first
    pose_model: object = None                 # HierarchicalModel | None
    boxes: dict = field(default_factory=dict)  # centers/rotations/extents (in O) of leaf boxes
    born_at: float = 0.0                      # simulated time of the birth
    grasp_density: object = None              # GraspDensity | None (None: from the grasps)

    def density(self):
        """The object's :class:`~oac_drake.cognition.grasp_density.GraspDensity`: the stored
        one, or one seeded from its grasps' tries and successes."""
        from oac_drake.cognition.grasp_density import density_from_record

        return self.grasp_density if self.grasp_density is not None else \
            density_from_record(self)

    def __deepcopy__(self, memo):
        return self

    @property
    def model_W_ref(self) -> Primitives3D:
        """The model where it stood when it was grasped (O at X_WO_ref)."""
        return self.model_O.transformed(self.X_WO_ref, "W")

    @property
    def height(self) -> float:
        """Top of the model above the table (z = 0) as it stood at the grasp (m)."""
        return float(self.model_W_ref.X[:, 2].max()) if len(self.model_O) else 0.0

    @property
    def footprint(self) -> float:
        """Largest horizontal extent of the model as it stood (m)."""
        return horizontal_extent(self.model_W_ref.X)

    @property
    def axis_point_O(self) -> np.ndarray:
        """A point (in O) on the object's vertical axis as it stood when it was grasped: the
        centre of the model's horizontal bounding box in W at X_WO_ref (for a body of revolution,
        a point of its axis of symmetry)."""
        X = self.model_W_ref.X if len(self.model_O) else self.X_WO_ref[:3, 3][None]
        c = np.r_[(X[:, :2].min(0) + X[:, :2].max(0)) / 2, X[:, 2].mean(), 1.0]
        return (np.linalg.inv(self.X_WO_ref) @ c)[:3]

    def axis_point_W(self, X_WO: np.ndarray | None = None) -> np.ndarray:
        """:attr:`axis_point_O` in W with the object at ``X_WO`` (default: X_WO_ref)."""
        X = self.X_WO_ref if X_WO is None else np.asarray(X_WO, float)
        return (X @ np.r_[self.axis_point_O, 1.0])[:3]

    def yaw_symmetry(self, step_deg: float = 15.0, tol: float = 0.005,
                     continuous_min: float = 0.2, flat: float = 0.45,
                     peak_min: float = 0.4, peak_rel: float = 0.6) -> tuple[bool, tuple]:
        """The turns about the object's vertical axis (through :attr:`axis_point_O`) that map
        its learned model onto itself, from the model alone. For each turn θ (every
        ``step_deg``) the score is the fraction of model points within ``tol`` of a model point
        after the turn; over the turns at least 45° away from 0 (nearer ones score high on any
        object) it is compared with its maximum m. A flat score — every such turn ≥
        ``continuous_min`` and ≥ ``flat`` · m — is a body of revolution: (True, ()). Otherwise
        (False, 0 and the turns at circular local maxima scoring ≥ max(``peak_min``,
        ``peak_rel`` · m)): e.g. (0, 180) for a box, (0, 90, 180, 270) for a square block, (0,)
        for no symmetry. The thresholds were set on the models of the default table's explore
        phase (development data) and synthetic rims and boxes (tests). Not in the papers."""
        from scipy.spatial import cKDTree

        if len(self.model_O) < 3:
            return False, (0.0,)
        P = self.model_W_ref.X
        Q = P - np.r_[self.axis_point_W()[:2], 0.0]
        tree = cKDTree(Q)
        angles = np.arange(0.0, 360.0, step_deg)
        score = []
        for deg in angles:
            a = np.deg2rad(deg)
            R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
            score.append(float(np.mean(tree.query(Q @ R.T)[0] <= tol)))
        score = np.array(score)
        far = (angles >= 45.0) & (angles <= 315.0)
        m = float(score[far].max())
        lo = float(score[far].min())
        if lo >= continuous_min and lo >= flat * m:
            return True, ()
        thr = max(peak_min, peak_rel * m)
        peaks = [0.0] + [float(angles[k]) for k in range(1, len(angles))
                         if score[k] >= thr and score[k] >= score[k - 1]
                         and score[k] >= score[(k + 1) % len(angles)]]
        return False, tuple(peaks)

    def transfer_grasp(self, g: GraspRecord, X_WO: np.ndarray, *, base_xy=(0.0, 0.0),
                       symmetry: tuple | None = None) -> np.ndarray:
        """The grasp ``g`` in W with the object at ``X_WO``: X_WG = X_WO · X_OG, turned by the
        one of the object's self-symmetric turns (:meth:`yaw_symmetry`, or ``symmetry`` if
        given) about its vertical axis that makes it meet the object from the side it met it
        at X_WO_ref, as seen from the arm's base at ``base_xy``: the grasp's horizontal
        direction (the approach's, or for an approach from above the jaws' x axis) makes the
        angle it made then with the line from the base to the object. A turn that maps the
        model onto itself is as consistent with what was seen as the estimate itself, and
        the side that worked is the one the arm is known to reach. Not in the papers."""
        X = np.asarray(X_WO, float) @ np.asarray(g.X_OG, float)
        continuous, turns = self.yaw_symmetry() if symmetry is None else symmetry
        if not continuous and len(turns) <= 1:
            return X
        ref = np.asarray(self.X_WO_ref, float) @ np.asarray(g.X_OG, float)
        c_ref, c_now = self.axis_point_W(), self.axis_point_W(X_WO)
        b = np.asarray(base_xy, float)

        def side(Xg, c):
            h = Xg[:2, 2] if np.hypot(*Xg[:2, 2]) > 0.3 else Xg[:2, 0]
            r = c[:2] - b
            return np.arctan2(h[1], h[0]) - np.arctan2(r[1], r[0])

        want = side(ref, c_ref) - side(X, c_now)
        if continuous:
            a = want
        else:
            wrap = lambda x: (x + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
            a = min(np.deg2rad(turns), key=lambda th: abs(wrap(th - want)))
        R = np.eye(4)
        R[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        T = np.eye(4)
        T[:3, 3] = c_now
        return T @ R @ np.linalg.inv(T) @ X

    def ranked_grasps(self) -> list[GraspRecord]:
        """Grasps by (observed success rate, successes, reflex before box, quality)."""
        return sorted(self.grasps, key=lambda g: (-(g.successes + 1) / (g.tries + 2),
                                                  g.source != "reflex", -g.quality))

    def summary(self) -> dict:
        d = self.grasp_density
        return dict(id=self.id, model_primitives=len(self.model_O),
                    views=int(len(self.view_images)), study_images=len(self.study_images),
                    boxes=int(len(self.boxes.get("extents", []))), pose_model=self.pose_model
                    is not None, grasps=[g.as_dict() for g in self.grasps],
                    X_WO_ref=np.asarray(self.X_WO_ref, float).tolist(), born_at=self.born_at,
                    grasp_density=None if d is None else dict(tries=len(d),
                                                              successes=d.n_successes))


@dataclass(frozen=True)
class KnowledgeBase:
    """The objects known so far and the memories learned over all of them."""

    objects: tuple = ()                       # ObjectRecord
    view_memory: object = None                # ViewMemory trained on every object's views
    nim_memory: object = None                 # NimMemory over the study images (>= 2 objects)
    nim_class_ids: tuple = ()                 # NIM class index → object id
    nim_feature_params: object = None         # the NIM front-end the memory was built with
    view_threshold: float = float("inf")      # GNG distance above which a view is "unknown"

    def __deepcopy__(self, memo):
        return self

    def __len__(self) -> int:
        return len(self.objects)

    @property
    def ids(self) -> list[str]:
        return [o.id for o in self.objects]

    def get(self, object_id: str) -> ObjectRecord:
        for o in self.objects:
            if o.id == object_id:
                return o
        raise InputError(f"object memory: no object {object_id!r}; known: {self.ids}")

    def next_id(self) -> str:
        return f"object_{len(self.objects) + 1}"

    def with_object(self, rec: ObjectRecord, **learners) -> "KnowledgeBase":
        """A new knowledge base with ``rec`` added (or replaced) and the shared memories learned
        again (:func:`learn_memories`)."""
        objs = tuple(o for o in self.objects if o.id != rec.id) + (rec,)
        return learn_memories(objs, **learners)

    def with_grasp_result(self, object_id: str, grasp_index: int, success: bool
                          ) -> "KnowledgeBase":
        """Count one more try (and success) of grasp ``grasp_index`` of ``object_id``."""
        rec = self.get(object_id)
        g = list(rec.grasps)
        if not 0 <= grasp_index < len(g):
            raise InputError(f"object memory: {object_id} has no grasp {grasp_index}")
        g[grasp_index] = replace(g[grasp_index], tries=g[grasp_index].tries + 1,
                                 successes=g[grasp_index].successes + int(bool(success)))
        objs = tuple(replace(o, grasps=tuple(g)) if o.id == object_id else o
                     for o in self.objects)
        return replace(self, objects=objs)

    def with_grasp_try(self, object_id: str, X_OG: np.ndarray, success: bool,
                       log_q: float | None = None, ega_type: int = 0,
                       opening: float = 0.0) -> "KnowledgeBase":
        """One more try of a grasp X_OG (in the object's frame) added to ``object_id``'s grasp
        density (``log_q`` from the :class:`~oac_drake.cognition.grasp_density.GraspChoice` it
        was drawn as; None if it was not drawn from the density). The shared memories are not
        learned again."""
        rec = self.get(object_id)
        d = rec.density().with_try(X_OG, success, log_q, ega_type, opening)
        objs = tuple(replace(o, grasp_density=d) if o.id == object_id else o
                     for o in self.objects)
        return replace(self, objects=objs)


def horizontal_extent(X: np.ndarray) -> float:
    """Largest distance between two points' (x, y) projections, via their convex hull (m)."""
    from scipy.spatial import ConvexHull, QhullError

    xy = np.asarray(X, float)[:, :2]
    if len(xy) < 2:
        return 0.0
    try:
        xy = xy[ConvexHull(xy).vertices] if len(xy) > 3 else xy
    except QhullError:
        pass
    d = xy[:, None, :] - xy[None, :, :]
    return float(np.sqrt((d ** 2).sum(-1)).max())


# ------------------------------------------------------------------------------ learning
def learn_memories(objects, *, nim_feature_params=None, nim_s: int = 60,
                   seed: int = 0, nim_calibration_views: int = 2,
                   nim_calibration_t: int = 12) -> KnowledgeBase:
    """Learn the shared memories over ``objects``: the view memory of paper D (CCH quantiser,
    GNG keyframes, labels) on every object's views, with its "unknown" threshold from held-out
    views (:meth:`~oac_drake.memory.view_memory.ViewMemory.calibrate_unknown`), and — with two
    or more objects — the NIM-CLASS memory (paper B) of their study images, with its threshold
    from ``nim_calibration_views`` perturbed copies of each study image, classified from
    ``nim_calibration_t`` fixations like the recognise phase's 12 saccades
    (:func:`~oac_drake.memory.nim_class.calibrate_unknown`). ``objects`` are
    :class:`ObjectRecord` (or anything with ``id``, ``view_images`` and ``study_images``)."""
    objects = tuple(objects)
    vm, thr = learn_view_memory(objects, seed)
    nim, ids, params = None, (), None
    if sum(1 for o in objects if o.study_images) >= 2:
        params = nim_feature_params or default_nim_feature_params()
        nim, ids = _nim_memory(objects, params, nim_s, seed, nim_calibration_views,
                               nim_calibration_t)
    return KnowledgeBase(objects, vm, nim, ids, params if nim is not None else None, thr)


def learn_view_memory(objects, seed: int = 0):
    """(ViewMemory, unknown threshold) of paper D over the objects' view images (None, inf
    without any view)."""
    from oac_drake.memory.cch import CCHExtractor
    from oac_drake.memory.gng import GrowingNeuralGas
    from oac_drake.memory.view_memory import ViewMemory

    imgs = [o.view_images for o in objects if len(o.view_images)]
    if not imgs:
        return None, float("inf")
    images = list(np.concatenate(imgs))
    y = np.concatenate([np.full(len(o.view_images), k) for k, o in enumerate(objects)
                        if len(o.view_images)])
    names = [o.id for o in objects]
    vm = ViewMemory(CCHExtractor(seed=seed), GrowingNeuralGas(random_state=seed))
    F = vm.cch.fit_transform(images)
    vm.fit_features(F, y, names)
    return vm, float(vm.unknown_threshold)


def default_nim_feature_params():
    """Front-end of the NIM study images: the defaults for 128 px images, with colour."""
    from oac_drake.memory.nim_features import FeatureParams

    return FeatureParams(patch_size=32, n_scales=3, color_weight=0.5)


def _nim_memory(objects, params, s, seed, calibration_views: int = 2, calibration_t: int = 12):
    from oac_drake.memory.nim_class import calibrate_unknown, store
    from oac_drake.memory.nim_features import extract_image_features

    study, labels, images = [], [], []
    for k, o in enumerate(objects):
        for img in o.study_images:
            f = extract_image_features(np.asarray(img), params)
            if len(f) >= 4:
                study.append(f)
                labels.append(k)
                images.append(np.asarray(img))
    if len(set(labels)) < 2:
        return None, ()
    s_eff = int(min(s, min(len(f) for f in study)))
    used = sorted(set(labels))
    remap = {c: i for i, c in enumerate(used)}
    lab = [remap[c] for c in labels]
    mem = store(study, lab, s_eff, rng=seed)
    if calibration_views > 0:
        mem = calibrate_unknown(mem, images, lab, params, t=calibration_t,
                                n_aug=calibration_views, seed=seed)
    return mem, tuple(objects[c].id for c in used)


def masked_region(rgb: np.ndarray, uv: np.ndarray, exclude_polygons=(), margin_px: int = 6,
                  size: int | None = None) -> tuple[np.ndarray, tuple]:
    """The image region of an object: the convex hull of its projected points ``uv`` (N, 2),
    dilated by ``margin_px``, minus the ``exclude_polygons`` (e.g. the projected gripper boxes),
    black elsewhere; cropped to its bounding box (and resized to ``size`` × ``size`` if given).
    Returns (image, (u0, v0, u1, v1))."""
    import cv2

    h, w = rgb.shape[:2]
    uv = np.asarray(uv, float).reshape(-1, 2)
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    uv = uv[(uv[:, 0] > -w) & (uv[:, 0] < 2 * w) & (uv[:, 1] > -h) & (uv[:, 1] < 2 * h)]
    if len(uv) < 3:
        raise InputError(f"masked_region: {len(uv)} projected points; need >= 3")
    mask = np.zeros((h, w), np.uint8)
    hull = cv2.convexHull(np.round(uv).astype(np.int32))
    cv2.fillConvexPoly(mask, hull, 255)
    if margin_px > 0:
        k = 2 * int(margin_px) + 1
        mask = cv2.dilate(mask, np.ones((k, k), np.uint8))
    for poly in exclude_polygons:
        cv2.fillConvexPoly(mask, np.round(np.asarray(poly)).astype(np.int32), 0)
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        raise InputError("masked_region: the region is empty (outside the image or masked)")
    u0, u1, v0, v1 = int(xs.min()), int(xs.max()) + 1, int(ys.min()), int(ys.max()) + 1
    out = np.where(mask[..., None] > 0, rgb[..., :3], 0).astype(np.uint8)[v0:v1, u0:u1]
    if size is not None:
        s = max(out.shape[:2])
        pad = np.zeros((s, s, 3), np.uint8)
        pad[(s - out.shape[0]) // 2:(s - out.shape[0]) // 2 + out.shape[0],
            (s - out.shape[1]) // 2:(s - out.shape[1]) // 2 + out.shape[1]] = out
        out = cv2.resize(pad, (size, size), interpolation=cv2.INTER_AREA)
    return out, (u0, v0, u1, v1)


def gripper_polygons(cam, X_WG: np.ndarray, opening: float, margin: float = 0.004) -> list:
    """The PG 70's three boxes (paper E Fig. 7) at X_WG projected into ``cam``: one convex
    polygon (pixels) per box in front of the camera, to mask the gripper out of a view."""
    import cv2

    from oac_drake.gripper import gripper_boxes_G

    out = []
    for b in gripper_boxes_G(opening):
        he = b.half_extents + margin
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        P_G = b.center_G + corners * he
        P_W = P_G @ np.asarray(X_WG)[:3, :3].T + np.asarray(X_WG)[:3, 3]
        uv, z = cam.project(P_W)
        if np.all(z > 0):
            out.append(cv2.convexHull(np.round(uv).astype(np.int32)).reshape(-1, 2))
    return out


# ------------------------------------------------------------------------------ saving
def save_knowledge(kb: KnowledgeBase, directory, command: str | None = None) -> Path:
    """Write ``kb`` to ``directory``: ``index.json`` (objects, grasps with tries/successes,
    reference poses, the unknown-view threshold) and per object ``<id>/model_O.npz``,
    ``<id>/pose_model.npz``, ``<id>/views.npz`` (view images, study images, boxes),
    ``<id>/grasp_density.npz`` (if it has one); the shared ``view_memory.npz`` (and
    ``nim_memory.npz`` with two or more objects)."""
    from oac_drake import modelio

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    objs = []
    for o in kb.objects:
        od = d / o.id
        od.mkdir(exist_ok=True)
        modelio.save_primitives(od / "model_O.npz", o.model_O, command=command)
        if o.pose_model is not None:
            modelio.save_pose_model(od / "pose_model.npz", o.pose_model,
                                    input_kind="primitives3d", command=command,
                                    meta={"X_WO_reference": np.round(o.X_WO_ref, 9).tolist()})
        study = (np.stack(o.study_images) if o.study_images
                 else np.zeros((0, STUDY_SIZE, STUDY_SIZE, 3), np.uint8))
        boxes = {f"box_{k}": np.asarray(v) for k, v in o.boxes.items()}
        modelio.save_model(od / "views.npz", "object_views",
                           dict(view_images=np.asarray(o.view_images, np.uint8),
                                study_images=study, **boxes),
                           meta={"object": o.id}, command=command)
        if o.grasp_density is not None:
            from oac_drake.cognition.grasp_density import save_grasp_density

            save_grasp_density(od / "grasp_density.npz", o.grasp_density, command=command)
        elif (od / "grasp_density.npz").exists():
            (od / "grasp_density.npz").unlink()      # a stale one from an earlier save
        objs.append(o.summary())
    if kb.view_memory is not None:
        modelio.save_view_memory(d / "view_memory.npz", kb.view_memory, command=command)
    if kb.nim_memory is not None:
        modelio.save_nim_memory(d / "nim_memory.npz", kb.nim_memory, kb.nim_feature_params,
                                class_names=list(kb.nim_class_ids), command=command)
    write_json(d / "index.json", dict(format=INDEX_FORMAT, version=INDEX_VERSION,
                                      view_threshold=kb.view_threshold, objects=objs))
    return d


def load_knowledge(directory, relearn: bool = True) -> KnowledgeBase:
    """Read a directory written by :func:`save_knowledge` (errors name the file). The shared
    memories are learned again from the records (same data, same seed: the same memories)."""
    from oac_drake import modelio

    d = Path(directory)
    idx = d / "index.json"
    if not idx.is_file():
        raise DataError(f"{d}: not an object memory (no index.json)")
    try:
        index = json.loads(idx.read_text())
    except json.JSONDecodeError as e:
        raise DataError(f"{idx}: not valid JSON ({e})") from None
    if index.get("format") != INDEX_FORMAT:
        raise DataError(f"{idx}: format is {index.get('format')!r}, expected {INDEX_FORMAT!r}")
    if int(index.get("version", 0)) > INDEX_VERSION:
        raise DataError(f"{idx}: version {index.get('version')} is newer than this oac-drake "
                        f"reads ({INDEX_VERSION}); upgrade oac-drake")
    recs = []
    for item in index.get("objects", []):
        oid = str(item["id"])
        od = d / oid
        model = modelio.load_primitives(od / "model_O.npz")
        pose = None
        if (od / "pose_model.npz").is_file():
            pose = modelio.load_pose_model(od / "pose_model.npz")
        _, arr = modelio.read_model(od / "views.npz", "object_views",
                                    required=("view_images", "study_images"))
        boxes = {k[4:]: np.asarray(v) for k, v in arr.items() if k.startswith("box_")}
        density = None                    # absent in memories saved before grasp densities
        if (od / "grasp_density.npz").is_file():
            from oac_drake.cognition.grasp_density import load_grasp_density

            density = load_grasp_density(od / "grasp_density.npz")
        recs.append(ObjectRecord(
            oid, model, np.asarray(item["X_WO_ref"], float), np.asarray(arr["view_images"]),
            tuple(np.asarray(a) for a in arr["study_images"]),
            tuple(GraspRecord.from_dict(g) for g in item.get("grasps", [])), pose, boxes,
            float(item.get("born_at", 0.0)), density))
    if not relearn:
        return KnowledgeBase(tuple(recs))
    return learn_memories(recs)
