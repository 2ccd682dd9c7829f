"""The robot's belief of a task scene, and the geometry the task planner reads off it (no pydrake).

A :class:`TaskState` is what the robot knows when it plans (never the scenario's ground truth):
per known object (:class:`ObjectBelief`) its id, its estimated pose ``X_WO`` (4×4), its learned
model's boxes in O (the MVBB leaf boxes of paper C, fitted on the born model: ``ObjectRecord.
boxes``) and its learned grasps ``X_OG`` with their jaw opening (best first); the destinations
(:class:`Destination`: the bin with its capacity, the tray, free table spots) with their spots;
what unknown things stand where (``obstacles``, boxes in W); what failed before and is excluded
(:class:`Failure`). :func:`state_from_knowledge` builds one from the knowledge base and the pose
estimates.

The planner's symbolic facts come from this geometry (module functions below):

* **faces** — an object's top (bottom) face is the top (bottom) face of its highest (lowest)
  learned box, merged with the boxes whose face lies within ``face_tol`` of it; *flat* if that
  box's axis nearest the vertical is within ``flat_tol_deg`` of it (:func:`top_face`,
  :func:`bottom_face`);
* **stacking** — ``o`` can stand on ``b`` when both faces are flat and o's bottom face, side by
  side, is no larger than b's top face plus ``stack_slack`` (:func:`can_stand_on`);
* **fits** — an object fits a destination spot when its footprint (the smallest rectangle
  around its boxes seen from above; the robot may turn it about the vertical when placing) is
  no larger than the spot (:func:`fits_spot`);
* **grasps** — a learned grasp at the estimated pose (``X_WG = X_WO · X_OG``) is *reachable*
  when it does not approach from below, the PG 70's boxes (:func:`oac_drake.gripper.
  gripper_boxes_G`: housing and both fingers at the grasp's opening, swept back along the
  approach by ``approach_clearance``, inflated by ``gripper_margin``) stay above the table and G
  is within ``reach`` of the arm's base; a reachable grasp whose boxes overlap a neighbour's
  learned boxes (at the neighbour's estimated pose; separating-axis test of oriented boxes) is
  *blocked* by that neighbour: the neighbour must be moved first; one overlapping an obstacle
  cannot be used (:func:`grasp_check`).

Geometric thresholds are in :class:`GeometryParams`; they were set on synthetic boxes and the
built-in objects' learned models (development data), not on the task benchmark's evaluation
seeds. Not in the papers: paper E hands the born objects to LDEC planning (Geib et al.) without
geometry; this module is the geometric grounding of that hand-off.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from oac_drake import gripper as pg70
from oac_drake.errors import InputError

#: where objects start (the centres of their bottom faces): the station's free-spot sampler
#: (``station.builder.placements``) and the life cycle's new scenes use x, y in this rectangle;
#: no destination may overlap it (:func:`check_destinations`)
START_AREA = ((-0.25, -0.15), (0.25, 0.22))
#: the known-objects area ("bin") on the table's right: two rectangles that keep >= 4 cm from
#: the start area (the old single rectangle from x = 0.22 overlapped it) and hold the explore
#: phase's parking spots (``systems.explore_sequencer.PARKING``); the planner's bin spots are a 2 × 3
#: grid in it, 10 × 14 cm apart
BIN_REGIONS = (((0.29, -0.36), (0.49, 0.16)), ((0.22, -0.36), (0.49, -0.20)))
BIN_SPOTS = ((0.34, -0.26), (0.34, -0.12), (0.34, 0.02), (0.44, -0.26), (0.44, -0.12),
             (0.44, 0.02))
BIN_SPOT_SIZE = (0.095, 0.13)
#: a tray of small compartments (7 × 7 cm) on the table's left
TRAY_SPOTS = ((-0.34, -0.20), (-0.34, -0.11), (-0.34, -0.02), (-0.43, -0.20), (-0.43, -0.11),
              (-0.43, -0.02))
TRAY_SPOT_SIZE = (0.07, 0.07)
TRAY_REGIONS = (((-0.48, -0.26), (-0.29, 0.03)),)
#: free table spots in front (between the arm's base and the start area), to set objects aside
TABLE_SPOTS = ((-0.12, -0.27), (0.0, -0.27), (0.12, -0.27))
TABLE_SPOT_SIZE = (0.11, 0.13)
TABLE_REGIONS = (((-0.19, -0.34), (0.19, -0.20)),)


@dataclass(frozen=True)
class GeometryParams:
    """Thresholds of the planner's geometry (m, degrees)."""

    flat_tol_deg: float = 10.0        # a face within this of horizontal is flat
    face_tol: float = 0.005           # boxes whose top (bottom) lies this near the extreme join it
    stack_slack: float = 0.005        # o's bottom face may exceed b's top face by this per side
    support_tol: float = 0.015        # o stands on b (the table) when its bottom is this near
    approach_clearance: float = 0.06  # the gripper boxes are swept back along the approach
    gripper_margin: float = 0.003     # and inflated by this
    table_tol: float = 0.003          # gripper boxes may reach this far below the table top
    approach_up_max: float = 0.3      # z of the approach direction above this: from below
    reach: float = 0.85               # G this far from the arm's base (horizontally) at most
    upright_tol_deg: float = 15.0     # an object stands as born when its O z axis is this near

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class Box:
    """An oriented box: centre (3,), axes as the columns of ``R`` (3×3), half extents (3,)."""

    center: np.ndarray
    R: np.ndarray
    half: np.ndarray

    def __deepcopy__(self, memo):
        return self

    def transformed(self, X: np.ndarray) -> "Box":
        """The box (given in frame B) in frame A for ``X = X_AB`` (4×4)."""
        X = np.asarray(X, float)
        return Box(X[:3, :3] @ self.center + X[:3, 3], X[:3, :3] @ self.R, self.half)

    def corners(self) -> np.ndarray:
        s = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
        return self.center + (s * self.half) @ self.R.T

    def overlaps(self, other: "Box") -> bool:
        """Separating-axis test (:func:`oac_drake.grasping.box_grasps.obb_overlap`)."""
        from oac_drake.grasping.box_grasps import obb_overlap

        return bool(obb_overlap(self.center, self.R, self.half, other.center, other.R,
                                other.half))


def box_from_points(points: np.ndarray) -> Box:
    """The axis-aligned box around ``points`` (N, 3) (e.g. an unknown object's RGBD points)."""
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) == 0 or not np.all(np.isfinite(p)):
        raise InputError("box_from_points: expected finite (N, 3) points, N >= 1")
    lo, hi = p.min(0), p.max(0)
    return Box((lo + hi) / 2, np.eye(3), np.maximum((hi - lo) / 2, 1e-4))


@dataclass(frozen=True)
class GraspBelief:
    """A learned grasp: ``index`` into the object record's ``grasps`` (stable across tries),
    ``X_OG`` (4×4, in the object's frame), the initial jaw ``opening`` (m), its ``source``."""

    index: int
    X_OG: np.ndarray
    opening: float
    source: str = "box"

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class ObjectBelief:
    """One known object as the robot believes it is: id, estimated ``X_WO``, learned boxes in O,
    learned grasps (best first)."""

    id: str
    X_WO: np.ndarray
    boxes_O: tuple
    grasps: tuple = ()

    def __deepcopy__(self, memo):
        return self

    @property
    def boxes_W(self) -> list[Box]:
        return [b.transformed(self.X_WO) for b in self.boxes_O]

    def moved_to(self, X_WO: np.ndarray) -> "ObjectBelief":
        return replace(self, X_WO=np.asarray(X_WO, float))


@dataclass(frozen=True)
class Destination:
    """Where objects may be put: named spots (x, y on the table, W) of size ``spot_size``
    (w, l, m) inside ``regions`` (rectangles ((x_lo, y_lo), (x_hi, y_hi)) for "is it in
    there"); ``storage``: a place objects are cleared into (bin, tray); else a place to set
    them aside (table spots). Its capacity is its number of spots."""

    name: str
    spots: tuple
    spot_size: tuple
    regions: tuple
    storage: bool = True

    def __deepcopy__(self, memo):
        return self

    @property
    def capacity(self) -> int:
        return len(self.spots)

    def contains(self, xy) -> bool:
        return in_regions(xy, self.regions)


@dataclass(frozen=True)
class Failure:
    """What failed in execution, excluded from the next plans: ``kind`` "grasp" (grasp
    ``grasp_index`` of ``object_id``), "placement" (``object_id`` at spot ``spot`` of
    ``destination``; spot -1: anywhere in it) or "stack" (``object_id`` on ``on_object``);
    ``note`` says what was seen."""

    kind: str
    object_id: str
    grasp_index: int = -1
    destination: str = ""
    spot: int = -1
    on_object: str = ""
    note: str = ""

    def __post_init__(self):
        if self.kind not in ("grasp", "placement", "stack"):
            raise InputError(f"Failure.kind: expected 'grasp', 'placement' or 'stack', got "
                             f"{self.kind!r}")

    def __str__(self) -> str:
        what = {"grasp": f"grasp {self.grasp_index} of {self.object_id}",
                "placement": f"{self.object_id} at {self.destination}"
                             + (f" spot {self.spot}" if self.spot >= 0 else ""),
                "stack": f"{self.object_id} on {self.on_object}"}[self.kind]
        return what + (f" ({self.note})" if self.note else "")


@dataclass(frozen=True)
class TaskState:
    """The belief the planner plans from (module docstring)."""

    objects: tuple
    destinations: tuple
    obstacles: tuple = ()             # Box in W: unknown things (cannot be moved)
    excluded: tuple = ()              # Failure
    base_xy: tuple = (0.0, -0.45)     # the arm's base
    holding: str = ""                 # the object in the hand ("" : none)
    params: GeometryParams = field(default_factory=GeometryParams)

    def __deepcopy__(self, memo):
        return self

    def __post_init__(self):
        ids = [o.id for o in self.objects]
        if len(set(ids)) != len(ids):
            raise InputError(f"TaskState: object ids must be unique, got {ids}")
        if self.holding and self.holding not in ids:
            raise InputError(f"TaskState.holding: {self.holding!r} is not a known object")
        names = [d.name for d in self.destinations]
        if len(set(names)) != len(names):
            raise InputError(f"TaskState: destination names must be unique, got {names}")

    @property
    def ids(self) -> list[str]:
        return [o.id for o in self.objects]

    def get(self, object_id: str) -> ObjectBelief:
        for o in self.objects:
            if o.id == object_id:
                return o
        raise InputError(f"task state: no object {object_id!r}; known: {self.ids}")

    def destination(self, name: str) -> Destination:
        for d in self.destinations:
            if d.name == name:
                return d
        raise InputError(f"task state: no destination {name!r}; known: "
                         f"{[d.name for d in self.destinations]}")

    def with_pose(self, object_id: str, X_WO) -> "TaskState":
        self.get(object_id)
        return replace(self, objects=tuple(o.moved_to(X_WO) if o.id == object_id else o
                                           for o in self.objects))

    def excluding(self, *failures: Failure) -> "TaskState":
        return replace(self, excluded=self.excluded + tuple(failures))


def default_destinations(bin_capacity: int | None = None, tray: bool = True,
                         table: bool = True) -> tuple:
    """The bin (its first ``bin_capacity`` spots of :data:`BIN_SPOTS`, all six by default), the
    tray (six compartments 7 × 7 cm) and the three free table spots (not storage)."""
    spots = BIN_SPOTS if bin_capacity is None else BIN_SPOTS[:int(bin_capacity)]
    if bin_capacity is not None and not 0 <= int(bin_capacity) <= len(BIN_SPOTS):
        raise InputError(f"bin_capacity: expected 0..{len(BIN_SPOTS)}, got {bin_capacity}")
    out = [Destination("bin", tuple(spots), BIN_SPOT_SIZE, BIN_REGIONS, True)]
    if tray:
        out.append(Destination("tray", TRAY_SPOTS, TRAY_SPOT_SIZE, TRAY_REGIONS, True))
    if table:
        out.append(Destination("table", TABLE_SPOTS, TABLE_SPOT_SIZE, TABLE_REGIONS, False))
    return tuple(out)


def in_regions(xy, regions) -> bool:
    x, y = float(xy[0]), float(xy[1])
    return any(lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] for lo, hi in regions)


def check_destinations(destinations, start_area=START_AREA, margin: float = 0.02) -> None:
    """Every destination's regions and spots lie outside the start area (grown by ``margin``)
    and every spot inside its own regions; InputError naming the first that does not. An
    object that starts inside a destination would count as put there."""
    (sx0, sy0), (sx1, sy1) = start_area
    for d in destinations:
        for lo, hi in d.regions:
            if lo[0] < sx1 + margin and hi[0] > sx0 - margin and lo[1] < sy1 + margin \
                    and hi[1] > sy0 - margin:
                raise InputError(f"destination {d.name!r}: region {lo}–{hi} overlaps the area "
                                 f"where objects start {start_area} (+{margin} m)")
        for k, s in enumerate(d.spots):
            if not d.contains(s):
                raise InputError(f"destination {d.name!r}: spot {k} {tuple(s)} is outside its "
                                 f"regions")


# ------------------------------------------------------------------------------ knowledge
def boxes_of_record(rec) -> tuple:
    """The learned boxes of an :class:`~oac_drake.cognition.knowledge.ObjectRecord` in O: its
    MVBB leaf boxes, else the axis-aligned box of its model points (InputError if neither)."""
    b = rec.boxes or {}
    if len(b.get("extents", [])):
        return tuple(Box(np.asarray(c, float), np.asarray(R, float), np.asarray(e, float) / 2)
                     for c, R, e in zip(b["centers"], b["rotations"], b["extents"]))
    if len(rec.model_O) >= 4:
        return (box_from_points(rec.model_O.X),)
    raise InputError(f"object {rec.id}: no learned boxes and fewer than 4 model points; "
                     f"nothing to plan with")


def state_from_knowledge(kb, poses: dict, destinations=None, obstacles=(), excluded=(),
                         base_xy=(0.0, -0.45), params: GeometryParams | None = None
                         ) -> TaskState:
    """The belief of the objects of ``kb`` localised at ``poses`` (id → estimated X_WO): their
    learned boxes and ranked grasps; each grasp is expressed at that pose with the object's
    self-symmetric turn that meets it from the side it worked from
    (:meth:`~oac_drake.cognition.knowledge.ObjectRecord.transfer_grasp`), so the belief's
    ``X_OG`` is ``X_WO⁻¹ · X_WG``. ``destinations`` default: :func:`default_destinations`."""
    objs = []
    for oid, X in poses.items():
        rec = kb.get(oid)
        X = np.asarray(X, float)
        if X.shape != (4, 4) or not np.all(np.isfinite(X)):
            raise InputError(f"state_from_knowledge: pose of {oid} must be a finite 4×4")
        sym = rec.yaw_symmetry()
        index = {id(g): k for k, g in enumerate(rec.grasps)}
        Xi = np.linalg.inv(X)
        grasps = tuple(GraspBelief(index[id(g)], Xi @ rec.transfer_grasp(g, X, base_xy=base_xy,
                                                                          symmetry=sym),
                                   float(g.opening), g.source) for g in rec.ranked_grasps())
        objs.append(ObjectBelief(oid, X, boxes_of_record(rec), grasps))
    return TaskState(tuple(objs), tuple(destinations or default_destinations()),
                     tuple(obstacles), tuple(excluded), tuple(base_xy),
                     params=params or GeometryParams())


# ------------------------------------------------------------------------------ faces
@dataclass(frozen=True)
class Face:
    """A horizontal face of an object in W: centre (3,), in-plane axes (2, 3) and side lengths
    (2,), whether it is flat (its box stands within the tolerance)."""

    center: np.ndarray
    axes: np.ndarray
    dims: np.ndarray
    flat: bool

    def __deepcopy__(self, memo):
        return self

    def contains_xy(self, xy, margin: float = 0.0) -> bool:
        d = np.asarray(xy, float)[:2] - self.center[:2]
        return bool(all(abs(d @ a[:2]) <= s / 2 + margin for a, s in zip(self.axes, self.dims)))


def _z_extent(b: Box) -> float:
    return float(np.abs(b.R[2]) @ b.half)


def _face(boxes_W: list[Box], top: bool, p: GeometryParams) -> Face:
    if not boxes_W:
        raise InputError("an object without boxes has no faces")
    ext = [(b.center[2] + _z_extent(b)) if top else (b.center[2] - _z_extent(b)) for b in boxes_W]
    k0 = int(np.argmax(ext) if top else np.argmin(ext))
    b0 = boxes_W[k0]
    up = int(np.argmax(np.abs(b0.R[2])))
    tilt = np.degrees(np.arccos(min(1.0, abs(float(b0.R[2, up])))))
    axes = np.array([b0.R[:, j] for j in range(3) if j != up])
    axes[:, 2] = 0.0
    axes /= np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-9)
    pts = []
    for b, e in zip(boxes_W, ext):
        if abs(e - ext[k0]) <= p.face_tol:
            c = b.corners()
            pts.append(c[np.argsort(c[:, 2])[4:] if top else np.argsort(c[:, 2])[:4]])
    P = np.vstack(pts)[:, :2]
    lo, hi = (P @ axes[:, :2].T).min(0), (P @ axes[:, :2].T).max(0)
    mid = (lo + hi) / 2
    center = np.r_[mid @ axes[:, :2], ext[k0]]
    return Face(center, axes, hi - lo, bool(tilt <= p.flat_tol_deg))


def top_face(obj: ObjectBelief, p: GeometryParams = GeometryParams()) -> Face:
    """The object's top face in W (module docstring)."""
    return _face(obj.boxes_W, True, p)


def bottom_face(obj: ObjectBelief, p: GeometryParams = GeometryParams()) -> Face:
    """The object's bottom face in W: where it stands (its centre is the object's base point)."""
    return _face(obj.boxes_W, False, p)


def can_stand_on(obj: ObjectBelief, support: ObjectBelief,
                 p: GeometryParams = GeometryParams()) -> bool:
    """Both faces flat and ``obj``'s bottom face no larger, side by side, than ``support``'s top
    face + ``stack_slack`` (the robot may turn it about the vertical)."""
    if obj.id == support.id:
        return False
    b, t = bottom_face(obj, p), top_face(support, p)
    return bool(b.flat and t.flat and np.all(np.sort(b.dims) <= np.sort(t.dims)
                                             + 2 * p.stack_slack))


def footprint_rectangle(obj: ObjectBelief) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The smallest rectangle around the object's boxes seen from above (1° steps): its sides
    (short, long), the direction of its long side (unit, in W's x-y plane) and its centre."""
    P = np.vstack([b.corners() for b in obj.boxes_W])[:, :2]
    best = None
    for deg in range(0, 90):
        a = np.deg2rad(deg)
        u, v = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        qu, qv = P @ u, P @ v
        d = np.array([qu.max() - qu.min(), qv.max() - qv.min()])
        if best is None or d[0] * d[1] < best[0][0] * best[0][1] - 1e-12:
            c = u * (qu.max() + qu.min()) / 2 + v * (qv.max() + qv.min()) / 2
            best = (d, u if d[0] >= d[1] else v, c)
    d, long_dir, c = best
    return np.sort(d), long_dir, c


def footprint(obj: ObjectBelief) -> np.ndarray:
    """Sides (short, long) of :func:`footprint_rectangle`."""
    return footprint_rectangle(obj)[0]


def place_pose(obj: ObjectBelief, xy, spot_size) -> np.ndarray:
    """Where a put-down puts the object: turned about the vertical (by less than 90°) so its
    footprint's long side lies along the spot's long side, the footprint's centre on ``xy``,
    its bottom on the table."""
    _, long_dir, c = footprint_rectangle(obj)
    want = np.array([0.0, 1.0]) if spot_size[1] >= spot_size[0] else np.array([1.0, 0.0])
    a = np.arctan2(want[1], want[0]) - np.arctan2(long_dir[1], long_dir[0])
    a = (a + np.pi / 2) % np.pi - np.pi / 2
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    X = np.array(obj.X_WO, float)
    X[:3, :3] = R @ X[:3, :3]
    X[:3, 3] = R @ (X[:3, 3] - np.r_[c, 0.0]) + np.r_[c, 0.0]
    z = bottom_face(obj.moved_to(X)).center[2]
    X[:3, 3] += np.r_[np.asarray(xy, float)[:2] - c, -z]
    return X


def fits_spot(obj: ObjectBelief, dest: Destination) -> bool:
    return bool(np.all(footprint(obj) <= np.sort(np.asarray(dest.spot_size, float))))


def upright(obj: ObjectBelief, p: GeometryParams = GeometryParams()) -> bool:
    """Whether the object's bottom face is flat on something (it stands, not lies tilted)."""
    return bottom_face(obj, p).flat


# ------------------------------------------------------------------------------ grasps
@dataclass(frozen=True)
class GraspCheck:
    """Whether a learned grasp can be used at the believed poses: ``reachable`` (not from
    below, above the table, within reach), the neighbours it collides with (``blockers``,
    sorted), whether it hits an unknown obstacle; ``why`` in words."""

    reachable: bool
    blockers: tuple
    obstacle: bool
    why: str
    X_WG: np.ndarray

    def __deepcopy__(self, memo):
        return self

    @property
    def free(self) -> bool:
        return self.reachable and not self.blockers and not self.obstacle


def gripper_boxes_W(X_WG: np.ndarray, opening: float, p: GeometryParams) -> list[Box]:
    """The PG 70's housing and fingers at ``opening``, swept back along the approach by
    ``approach_clearance`` and inflated by ``gripper_margin``, in W."""
    out = []
    c = p.approach_clearance
    for b in pg70.gripper_boxes_G(opening, p.gripper_margin):
        center = b.center_G - np.array([0.0, 0.0, c / 2])
        half = b.half_extents + np.array([0.0, 0.0, c / 2])
        out.append(Box(center, np.eye(3), half).transformed(X_WG))
    return out


def grasp_check(state: TaskState, obj: ObjectBelief, grasp: GraspBelief,
                others=None) -> GraspCheck:
    """The grasp at the believed poses (module docstring). ``others``: the neighbours to test
    (default: every other object of ``state``)."""
    p = state.params
    X = obj.X_WO @ grasp.X_OG
    approach = X[:3, 2]
    if approach[2] > p.approach_up_max:
        return GraspCheck(False, (), False, "approaches from below", X)
    if np.hypot(X[0, 3] - state.base_xy[0], X[1, 3] - state.base_xy[1]) > p.reach:
        return GraspCheck(False, (), False, "out of reach", X)
    boxes = gripper_boxes_W(X, grasp.opening, p)
    if min(float(b.corners()[:, 2].min()) for b in boxes) < -p.table_tol:
        return GraspCheck(False, (), False, "the gripper would enter the table", X)
    hit_obstacle = any(g.overlaps(o) for g in boxes for o in state.obstacles)
    blockers = []
    for n in (state.objects if others is None else others):
        if n.id == obj.id or n.id == state.holding:
            continue
        nb = n.boxes_W
        if any(g.overlaps(b) for g in boxes for b in nb):
            blockers.append(n.id)
    why = ("collides with an unknown object" if hit_obstacle else
           ("collides with " + ", ".join(sorted(blockers))) if blockers else "free")
    return GraspCheck(True, tuple(sorted(blockers)), bool(hit_obstacle), why, X)


# ------------------------------------------------------------------------------ where things are
@dataclass(frozen=True)
class Location:
    """Where an object is: ``on_object`` (stands on another object), or at ``spot`` of
    ``destination`` (-1: in the destination's region but not at a spot), or ``destination``
    "" (where it stood in the scene: the workspace)."""

    object_id: str
    destination: str = ""
    spot: int = -1
    on_object: str = ""


def locate(state: TaskState) -> dict:
    """Object id → :class:`Location` from the believed poses: on the object whose top face its
    bottom face rests on (heights within ``support_tol``, its base inside that face), else at
    the destination spot its base is on (within half the spot), else in a destination's region,
    else in the workspace."""
    p = state.params
    bottoms = {o.id: bottom_face(o, p) for o in state.objects}
    tops = {o.id: top_face(o, p) for o in state.objects}
    out = {}
    for o in state.objects:
        if o.id == state.holding:
            continue
        b = bottoms[o.id]
        loc = Location(o.id)
        for n in state.objects:
            if n.id != o.id and n.id != state.holding and abs(b.center[2] - tops[n.id].center[2]) <= p.support_tol \
                    and tops[n.id].contains_xy(b.center, 0.005):
                loc = Location(o.id, on_object=n.id)
                break
        else:
            if b.center[2] <= p.support_tol:
                for d in state.destinations:
                    for k, s in enumerate(d.spots):
                        if np.all(np.abs(b.center[:2] - np.asarray(s)) <= np.asarray(
                                d.spot_size) / 2):
                            loc = Location(o.id, d.name, k)
                            break
                    if loc.destination:
                        break
                    if d.contains(b.center):
                        loc = Location(o.id, d.name, -1)
                        break
        out[o.id] = loc
    return out


def spot_occupant(state: TaskState, dest: Destination, k: int, locations=None) -> str | None:
    """What occupies spot ``k`` of ``dest``: the id of an object at it, "?" for another
    object's or an obstacle's footprint reaching into it, None when it is free."""
    locations = locate(state) if locations is None else locations
    for oid, loc in locations.items():
        if loc.destination == dest.name and loc.spot == k and not loc.on_object:
            return oid
    s = np.asarray(dest.spots[k], float)
    half = np.asarray(dest.spot_size, float) / 2 - 0.01
    things = [np.vstack([b.corners() for b in o.boxes_W]) for o in state.objects
              if o.id != state.holding] + \
        [b.corners() for b in state.obstacles]
    for P in things:
        lo, hi = P[:, :2].min(0), P[:, :2].max(0)
        if np.all(lo <= s + half) and np.all(hi >= s - half):
            return "?"
    return None
