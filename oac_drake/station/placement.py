"""Where the station puts each object at the start, for any mesh, and whether it stayed there.

A user's mesh has its origin wherever its author left it: at its centre, a corner, or far
outside the geometry. Placing that origin at z = 0 starts the mesh half inside the table, and
Drake's contact pushes it out at up to ~1 m/s (it leaves the table within 0.2 s). So the
station places every object **from its collision geometry** (:func:`object_footprint`):

* **height**: the lowest point of the collision geometry (convex pieces, primitives and the
  1 mm support spheres, turned by the entry's ``rpy_deg``) goes to the entry's z above the
  table top (0: resting on it), plus :data:`SETTLE_HEIGHT`; offsets under 1 µm are ignored, so
  the built-ins (frame O at the centre of the bottom face by construction) start exactly where
  they always did;
* **free spots** (entries without a ``position``): the object's true footprint — the convex
  hull of its collision geometry projected on the table, at its orientation, wherever its
  origin is — is centred on a random point of the workspace and must clear every footprint
  placed before it by :data:`FREE_SPOT_CLEARANCE` (separating-axis test of convex polygons),
  so no object starts inside another; the random draws are those of the earlier circle test;
* **stable poses**: :func:`stable_orientations` lists the orientations an object can rest in
  (``trimesh.poses.compute_stable_poses`` on the hull of its collision geometry, with their
  quasi-static probabilities); the unseen-table generator (:mod:`oac_drake.object_sets`) draws
  from them.

After settling (:func:`placement_issues`, pure): an object that fell or slid off the table,
moved or turned a lot (it was not resting in a stable pose, or started inside another body),
or lies outside the stereo cameras' view is reported by name with the reason.
:class:`PlacementWatch` (in every station) checks this at :data:`WATCH_TIME` and warns
(:class:`PlacementWarning`); :func:`settle_scenario` simulates the objects alone on the table
(no robot) and returns the same report. Both are ground truth: evaluation and the user's
information, never an input of the robot.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from oac_drake.errors import ScenarioError

#: objects start this far above their resting height and settle
SETTLE_HEIGHT = 0.0005
#: footprints of objects placed at free spots keep at least this gap (m)
FREE_SPOT_CLEARANCE = 0.01
#: the region of the table where free spots are drawn (centre of the footprint), W
FREE_SPOT_LO, FREE_SPOT_HI = (-0.25, -0.15), (0.25, 0.22)
#: the table top (1.2 m × 0.8 m, centred at the origin, top at z = 0)
TABLE_HALF = (0.6, 0.4)
#: when :class:`PlacementWatch` checks the objects (s): after settling, before the robot can
#: have reached anything (it observes at ~0.1 s and needs > 1 s to reach the table)
WATCH_TIME = 0.5
#: a settled object that moved farther (m) or turned more (deg) than this is reported
MOVED_DISTANCE = 0.02
TURNED_DEG = 25.0
_NEGLIGIBLE = 1e-6


class PlacementWarning(UserWarning):
    """An object did not stay where the scenario put it (fell off, moved, out of view)."""


@dataclass(frozen=True)
class Footprint:
    """An object's collision geometry at one orientation, relative to its frame origin.

    ``R_WO``: the orientation; ``lowest``: z of the lowest point (in W axes, relative to the
    origin); ``height``: its vertical extent; ``hull_xy``: (K, 2) convex polygon (counter-
    clockwise) of its projection on the table, relative to the origin; ``centre_xy``: centre
    of that polygon's bounding box."""

    R_WO: np.ndarray
    lowest: float
    height: float
    hull_xy: np.ndarray
    centre_xy: np.ndarray

    @property
    def radius(self) -> float:
        """Radius of the footprint about ``centre_xy``."""
        return float(np.linalg.norm(self.hull_xy - self.centre_xy, axis=1).max())


@dataclass(frozen=True)
class PlacementIssue:
    """An object that did not stay put: its name, a short ``kind`` (``fell_off``,
    ``off_table``, ``moved``, ``out_of_view``, ``inside``) and a sentence saying why."""

    name: str
    kind: str
    reason: str

    def as_dict(self) -> dict:
        return dict(name=self.name, kind=self.kind, reason=self.reason)


def rpy_matrix(rpy_deg) -> np.ndarray:
    """R = Rz(yaw) · Ry(pitch) · Rx(roll) of (roll, pitch, yaw) in degrees, computed by Drake's
    ``RollPitchYaw`` (bit for bit the rotation the station used before placement from
    geometry; numpy when pydrake is absent)."""
    try:
        from pydrake.math import RollPitchYaw

        return RollPitchYaw(np.deg2rad(np.asarray(rpy_deg, float))).ToRotationMatrix().matrix()
    except ImportError:  # pragma: no cover - pydrake is a dependency
        pass
    r, p, y = np.deg2rad(np.asarray(rpy_deg, float))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def rpy_deg_of(R: np.ndarray) -> list[float]:
    """(roll, pitch, yaw) in degrees of a rotation matrix (inverse of :func:`rpy_matrix`)."""
    R = np.asarray(R, float)
    pitch = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    if abs(np.cos(pitch)) > 1e-9:
        roll = np.arctan2(R[2, 1], R[2, 2])
        yaw = np.arctan2(R[1, 0], R[0, 0])
    else:                                   # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = np.arctan2(-R[0, 1], R[1, 1])
    return [float(np.degrees(a)) for a in (roll, pitch, yaw)]


_POINTS: dict = {}


def collision_points(spec, scale: float = 1.0) -> np.ndarray:
    """(N, 3) points in O (scaled) whose hull is the object's collision geometry: the vertices
    of its collision meshes (convex pieces / primitives) and the lowest points of its support
    spheres. Memoised per (spec, scale)."""
    from oac_drake.objects import SUPPORT_RADIUS, _support_points, collision_meshes

    key = (spec, float(scale))
    pts = _POINTS.get(key)
    if pts is None:
        parts = [np.asarray(m.vertices, float) for m in collision_meshes(spec, scale)]
        sp = _support_points(spec, scale)
        if len(sp):
            # a sphere's extreme points along ±x, ±y, ±z: enough for its lowest point in any
            # orientation within 0.3 mm (radius 1 mm)
            d = np.vstack([np.eye(3), -np.eye(3)]) * SUPPORT_RADIUS
            parts.append((sp[:, None, :] + d[None]).reshape(-1, 3))
        if not parts:
            raise ScenarioError(f"object '{spec.name}' has no collision geometry to rest on")
        allp = np.vstack(parts)
        try:
            from scipy.spatial import ConvexHull

            allp = allp[ConvexHull(allp).vertices]
        except Exception:  # noqa: BLE001 - flat or degenerate: keep every point
            pass
        pts = allp
        pts.setflags(write=False)
        _POINTS[key] = pts
    return pts


def convex_hull_2d(p: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (K, 2) of 2D points (monotone chain)."""
    pts = np.unique(np.round(np.asarray(p, float), 9), axis=0)
    if len(pts) <= 2:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    for q in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.asarray(lower[:-1] + upper[:-1], float)


def object_footprint(spec, scale: float = 1.0, rpy_deg=(0.0, 0.0, 0.0)) -> Footprint:
    """The :class:`Footprint` of ``spec`` at ``scale`` turned by ``rpy_deg``."""
    R = rpy_matrix(rpy_deg)
    p = collision_points(spec, scale) @ R.T
    lo, hi = float(p[:, 2].min()), float(p[:, 2].max())
    hull = convex_hull_2d(p[:, :2])
    c = (hull.min(axis=0) + hull.max(axis=0)) / 2
    return Footprint(R, lo, hi - lo, hull, c)


def resting_height(fp: Footprint, z: float = 0.0) -> float:
    """z of the object's origin that puts its lowest point at ``z`` above the table top (a
    shift under 1 µm is ignored)."""
    off = -fp.lowest
    return float(z) + (0.0 if abs(off) < _NEGLIGIBLE else off)


def polygons_clear(a: np.ndarray, b: np.ndarray, clearance: float = 0.0) -> bool:
    """True if the convex polygons ``a`` and ``b`` (K, 2) are at least ``clearance`` apart
    along some edge normal of either (separating-axis test; a sufficient condition for their
    distance to be >= ``clearance``)."""
    for poly in (a, b):
        n = len(poly)
        if n < 2:
            continue
        for i in range(n):
            e = poly[(i + 1) % n] - poly[i]
            nrm = np.array([e[1], -e[0]])
            L = np.linalg.norm(nrm)
            if L < 1e-12:
                continue
            nrm /= L
            pa, pb = a @ nrm, b @ nrm
            if pb.min() - pa.max() >= clearance or pa.min() - pb.max() >= clearance:
                return True
    if len(a) < 3 and len(b) < 3:    # points or segments: plain distance of the centres
        return bool(np.linalg.norm(a.mean(0) - b.mean(0)) >= clearance)
    return False


def spec_of_entry(entry):
    """The :class:`~oac_drake.objects.ObjectSpec` of a scenario entry (built-in or mesh):
    :func:`oac_drake.objects.spec_of_entry`, imported lazily."""
    from oac_drake.objects import spec_of_entry as spec

    return spec(entry)


def placement_poses(scenario) -> dict[str, np.ndarray]:
    """Initial pose X_WO (4×4) of every object of ``scenario`` (see the module docstring):
    lowest point at the entry's z (0: on the table) + :data:`SETTLE_HEIGHT`; entries without
    a position at a free spot (drawn with the scenario's seed) whose footprint clears the
    others'. Raises :class:`~oac_drake.errors.ScenarioError` naming the object when no free
    spot is found."""
    rng = np.random.default_rng(scenario.seed)
    fps = {o.name: object_footprint(spec_of_entry(o), o.scale, o.rpy_deg)
           for o in scenario.objects}
    placed, out = [], {}
    for o in scenario.objects:
        if o.position is not None:
            placed.append(fps[o.name].hull_xy + np.asarray(o.position[:2], float))
    for o in scenario.objects:
        fp = fps[o.name]
        if o.position is None:
            xy = None
            for _ in range(2000):
                c = np.array([rng.uniform(FREE_SPOT_LO[0], FREE_SPOT_HI[0]),
                              rng.uniform(FREE_SPOT_LO[1], FREE_SPOT_HI[1])])
                poly = fp.hull_xy - fp.centre_xy + c
                if all(polygons_clear(poly, q, FREE_SPOT_CLEARANCE) for q in placed):
                    xy = c - fp.centre_xy          # where the origin goes
                    break
            if xy is None:
                raise ScenarioError(f"{scenario.source}: no free spot on the table for object "
                                    f"'{o.name}' (footprint {2 * fp.radius * 100:.0f} cm across); "
                                    f"give it a position or take objects away")
            placed.append(fp.hull_xy + xy)
            p = np.r_[xy, 0.0]
        else:
            p = np.asarray(o.position, float).copy()
            c = fp.centre_xy + p[:2]
            if abs(c[0]) > TABLE_HALF[0] or abs(c[1]) > TABLE_HALF[1]:
                off = float(np.linalg.norm(fp.centre_xy))
                warnings.warn(f"{scenario.source}: object '{o.name}' is placed off the table: "
                              f"its geometry's centre is at x = {c[0]:.2f}, y = {c[1]:.2f} m "
                              f"(position x, y is where its frame origin goes, {off:.2f} m "
                              f"from its geometry)", PlacementWarning, stacklevel=3)
        X = np.eye(4)
        X[:3, :3] = fp.R_WO
        X[:3, 3] = [p[0], p[1], resting_height(fp, p[2]) + SETTLE_HEIGHT]
        out[o.name] = X
    return out


def support_down(entry, R_WO: np.ndarray):
    """The direction (in O) the object of ``entry`` rests in at orientation ``R_WO``, for its
    support spheres (:func:`oac_drake.objects.object_sdf`): None (the bottom of its frame, as
    the built-ins are made) for a built-in that stands upright, else ``R_WOᵀ · (0, 0, -1)``."""
    R = np.asarray(R_WO, float)
    if entry.model is not None and abs(R[2, 2] - 1.0) < 1e-9:
        return None
    return R.T @ np.array([0.0, 0.0, -1.0])


def placements(scenario) -> dict:
    """:func:`placement_poses` as ``RigidTransform`` (what the station builder sets)."""
    from pydrake.math import RigidTransform

    return {n: RigidTransform(X) for n, X in placement_poses(scenario).items()}


_STABLE: dict = {}


def stability_margin(spec, scale: float, R_WO: np.ndarray) -> float:
    """How far (m) the centre of mass, projected on the table, lies inside the polygon the
    object rests on at orientation ``R_WO`` (its collision points within 1 mm of the lowest);
    negative: outside (it tips over)."""
    from oac_drake.objects import object_mass_properties

    R = np.asarray(R_WO, float)
    p = collision_points(spec, scale) @ R.T
    foot = p[p[:, 2] < p[:, 2].min() + 1e-3][:, :2]
    com = R @ object_mass_properties(spec, scale).com
    poly = convex_hull_2d(foot)
    if len(poly) < 3:
        return -float(np.linalg.norm(foot.mean(axis=0) - com[:2])) if len(foot) else -1.0
    d = np.inf
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        e = b - a
        n = np.array([-e[1], e[0]]) / max(np.linalg.norm(e), 1e-12)   # inward (CCW polygon)
        d = min(d, float((com[:2] - a) @ n))
    return d


def stable_orientations(spec, scale: float = 1.0, min_probability: float = 0.02,
                        max_poses: int = 8, min_margin: float = 0.003
                        ) -> list[tuple[np.ndarray, float]]:
    """Orientations R_WO (3×3) in which the object rests on a plane, with their quasi-static
    probabilities (``trimesh.poses.compute_stable_poses`` on the hull of the collision
    geometry, uniform density), most probable first; poses below ``min_probability`` or whose
    centre of mass lies less than ``min_margin`` (m) inside the face it rests on
    (:func:`stability_margin`: a polygonal cylinder on its side, a cone on its tip) are
    dropped. The yaw of each is arbitrary (turn it about z freely)."""
    import trimesh

    key = (spec, float(scale), float(min_probability), int(max_poses), float(min_margin))
    if key in _STABLE:
        return _STABLE[key]
    hull = trimesh.convex.convex_hull(collision_points(spec, scale))
    try:
        T, prob = trimesh.poses.compute_stable_poses(hull, threshold=min_probability)
    except Exception:  # noqa: BLE001 - degenerate hull: its own orientation only
        T, prob = [np.eye(4)], [1.0]
    out = [(np.asarray(t, float)[:3, :3], float(q)) for t, q in zip(T, prob)
           if stability_margin(spec, scale, np.asarray(t, float)[:3, :3]) >= min_margin]
    out = out[:max_poses]
    if not out:       # nothing clearly stable: the most probable pose
        out = [(np.asarray(T[0], float)[:3, :3], 1.0)] if len(T) else [(np.eye(3), 1.0)]
    _STABLE[key] = out
    return out


# ------------------------------------------------------------------------------ after settling
def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def in_view(camera, p_W: np.ndarray, margin: int = 0) -> bool:
    """True if ``p_W`` projects inside ``camera``'s image (``margin`` pixels in), in front."""
    uv, z = camera.project(np.asarray(p_W, float).reshape(1, 3))
    u, v = uv[0]
    return bool(z[0] > 0 and margin <= u < camera.width - margin
                and margin <= v < camera.height - margin)


def placement_issues(initial: dict, settled: dict, centres_O: dict | None = None,
                     cameras=(), *, moved: float = MOVED_DISTANCE,
                     turned_deg: float = TURNED_DEG) -> list[PlacementIssue]:
    """Objects that did not stay put between ``initial`` and ``settled`` (name → X_WO 4×4).

    ``centres_O`` (name → (3,) centre of the object's geometry in O; default the origin) is
    the point checked against the table and the cameras: a mesh whose origin lies far outside
    it is judged by where its geometry is. Reasons, first that applies: fell off the table
    (below the table top), off the table (outside its edges), out of the view of a camera of
    ``cameras`` (:class:`~oac_drake.perception.types.CameraCalibration`), moved more than
    ``moved`` m or turned more than ``turned_deg`` (it was not resting in a stable pose, or
    was pushed out of another body)."""
    out = []
    for name, X0 in initial.items():
        X1 = settled.get(name)
        if X1 is None:
            continue
        c = np.r_[np.asarray((centres_O or {}).get(name, np.zeros(3)), float), 1.0]
        p0, p1 = (np.asarray(X0) @ c)[:3], (np.asarray(X1) @ c)[:3]
        d = float(np.linalg.norm(p1[:2] - p0[:2]))
        a = _angle_deg(np.asarray(X0)[:3, :3], np.asarray(X1)[:3, :3])
        if p1[2] < -0.03:
            out.append(PlacementIssue(name, "fell_off", f"'{name}' fell off the table while "
                                      f"settling (its centre is at z = {p1[2]:.2f} m, the table "
                                      f"top at 0; it moved {d * 100:.0f} cm)"))
        elif abs(p1[0]) > TABLE_HALF[0] or abs(p1[1]) > TABLE_HALF[1]:
            out.append(PlacementIssue(name, "off_table", f"'{name}' left the table top while "
                                      f"settling (now at x = {p1[0]:.2f}, y = {p1[1]:.2f} m)"))
        elif cameras and not all(in_view(cam, p1) for cam in cameras):
            gone = [cam.name for cam in cameras if not in_view(cam, p1)]
            how = ("was placed outside" if not all(in_view(cam, p0) for cam in cameras)
                   else "moved out of")
            out.append(PlacementIssue(name, "out_of_view", f"'{name}' {how} the view of the "
                                      f"{', '.join(gone)} camera(s): the robot cannot see all "
                                      f"of it (centre at {np.round(p1, 3).tolist()})"))
        elif d > moved or a > turned_deg:
            out.append(PlacementIssue(name, "moved", f"'{name}' moved {d * 100:.1f} cm and "
                                      f"turned {a:.0f}° while settling: it was not resting in a "
                                      f"stable pose, or was pushed out of another body"))
    return out


def geometry_centre(spec, scale: float = 1.0) -> np.ndarray:
    """Centre (in O) of the bounding box of the object's collision geometry."""
    p = collision_points(spec, scale)
    return (p.min(axis=0) + p.max(axis=0)) / 2


@dataclass
class SettleResult:
    """What :func:`settle_scenario` saw: initial and settled X_WO (name → 4×4) and the issues."""

    initial: dict
    settled: dict
    issues: list
    seconds: float

    def moved_m(self, name: str) -> float:
        return float(np.linalg.norm(self.settled[name][:3, 3] - self.initial[name][:3, 3]))


@dataclass
class PlacedObjects:
    """What :func:`add_scenario_objects` added, by object name: the plant's bodies, the
    centres of the collision geometry's bounding boxes in O, each body frame's pose in O
    (``X_OB``, 4×4; ``objects.X_OB``) and its inverse ``X_BO``; the model instances in order."""

    bodies: dict
    centres: dict
    X_OB: dict
    X_BO: dict
    instances: list


def add_scenario_objects(plant, parser, scenario, poses) -> PlacedObjects:
    """Add every object of ``scenario`` to ``plant`` (not yet finalised) as a free body at
    its pose ``poses[name]`` (RigidTransform X_WO, :func:`placements`): its SDF from
    ``objects.object_sdf`` with the body frame at the centre of mass for far mesh origins
    (``body_at_com``, so X_WB = X_WO · X_OB) and support spheres on the face it rests on. The
    one way the station builder and :func:`settle_scenario` build objects."""
    from pydrake.math import RigidTransform

    from oac_drake.objects import X_BO, X_OB, object_sdf, spec_of_entry

    out = PlacedObjects({}, {}, {}, {}, [])
    for o in scenario.objects:
        spec = spec_of_entry(o)
        sdf = object_sdf(spec, model_name=o.name, scale=o.scale, color=o.color, mass=o.mass,
                         support_down=support_down(o, poses[o.name].rotation().matrix()),
                         body_at_com=True)
        (inst,) = parser.AddModelsFromString(sdf, "sdf")
        body = plant.GetBodyByName("body", inst)
        out.X_OB[o.name], out.X_BO[o.name] = X_OB(spec, o.scale), X_BO(spec, o.scale)
        plant.SetDefaultFloatingBaseBodyPose(body, poses[o.name] @ RigidTransform(out.X_OB[o.name]))
        out.bodies[o.name] = body
        out.centres[o.name] = geometry_centre(spec, o.scale)
        out.instances.append(inst)
    return out


def settle_scenario(scenario, seconds: float = 1.0, *, cameras: bool = True) -> SettleResult:
    """Simulate the scenario's objects alone on the table (the station's plant settings, no
    robot, no rendering) for ``seconds`` and report which objects did not stay put
    (:func:`placement_issues`; ``cameras``: also check the stereo cameras' view). Ground truth:
    for tests, the unseen-table generator and evaluation."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from oac_drake.station.models import TABLE_SDF_PATH

    b = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=scenario.time_step, discrete_contact_approximation="sap",
        contact_model=scenario.contact_model, sap_near_rigid_threshold=0.0), b)
    parser = Parser(plant)
    parser.AddModels(str(TABLE_SDF_PATH))
    poses = placements(scenario)
    placed = add_scenario_objects(plant, parser, scenario, poses)
    bodies, centres = placed.bodies, placed.centres
    plant.Finalize()
    diagram = b.Build()
    sim = Simulator(diagram)
    pctx = plant.GetMyContextFromRoot(sim.get_context())

    def poses_O():
        return {n: plant.EvalBodyPoseInWorld(pctx, bd).GetAsMatrix4() @ placed.X_BO[n]
                for n, bd in bodies.items()}

    X0 = poses_O()
    sim.AdvanceTo(float(seconds))
    X1 = poses_O()
    cams = ()
    if cameras:
        from oac_drake.station.cameras import stereo_calibration

        st = stereo_calibration(scenario)
        cams = (st.left, st.right)
    return SettleResult(X0, X1, placement_issues(X0, X1, centres, cams), float(seconds))


def _penetrations(plant, scene_graph, plant_context, sg_context, names, depth: float):
    """(object, other body, depth m) of object bodies that penetrate anything by > ``depth``."""
    qo = scene_graph.get_query_output_port().Eval(sg_context)
    insp = qo.inspector()
    out = []
    for pen in qo.ComputePointPairPenetration():
        if pen.depth <= depth:
            continue
        a = plant.GetBodyFromFrameId(insp.GetFrameId(pen.id_A))
        b = plant.GetBodyFromFrameId(insp.GetFrameId(pen.id_B))
        na = plant.GetModelInstanceName(a.model_instance())
        nb = plant.GetModelInstanceName(b.model_instance())
        for x, y in ((na, nb), (nb, na)):
            if x in names and x != y:
                out.append((x, y, float(pen.depth)))
    return out


def _make_watch():
    from pydrake.common.value import AbstractValue
    from pydrake.math import RigidTransform
    from pydrake.systems.framework import EventStatus, LeafSystem

    class PlacementWatch(LeafSystem):
        """Checks, once at ``watch_time``, that every object stayed where the station put it
        (:func:`placement_issues` against the cameras ``cameras``) and warns
        (:class:`PlacementWarning`) naming each object that left and why; the issues are also
        appended to :attr:`issues`. Ground truth for
        the user, never an input of the robot. Input: the plant's ``body_poses``."""

        def __init__(self, bodies: dict, initial: dict, centres: dict, cameras=(),
                     watch_time: float = WATCH_TIME, X_BO: dict | None = None):
            super().__init__()
            self._idx = {n: int(b.index()) for n, b in bodies.items()}
            # O in each body frame (objects.X_BO: object_sdf's body_at_com); None: B = O
            self._X_BO = {n: np.asarray(X, float) for n, X in (X_BO or {}).items()}
            self._X0 = {n: np.asarray(X, float) for n, X in initial.items()}
            self._centres = centres
            self._cameras = tuple(cameras)
            self.issues: list[PlacementIssue] = []
            self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
            self.DeclarePeriodicPublishEvent(1e6, float(watch_time), self._check)

        def _check(self, context):
            if context.get_time() > 1e5:
                return EventStatus.DidNothing()
            poses = self.get_input_port(0).Eval(context)
            X1 = {n: poses[i].GetAsMatrix4() @ self._X_BO.get(n, np.eye(4))
                  for n, i in self._idx.items()}
            found = placement_issues(self._X0, X1, self._centres, self._cameras)
            for iss in found:
                self.issues.append(iss)
                warnings.warn(f"placement: {iss.reason}", PlacementWarning, stacklevel=2)
            return EventStatus.Succeeded()

    return PlacementWatch


_WATCH = None


def placement_watch(*args, **kw):
    """A :class:`PlacementWatch` LeafSystem (see :func:`_make_watch`; made lazily so this
    module imports without pydrake for its pure functions)."""
    global _WATCH
    if _WATCH is None:
        _WATCH = _make_watch()
    return _WATCH(*args, **kw)


def initial_penetrations(plant, scene_graph, root_context, names, depth: float = 0.001):
    """(object, other body, depth) of objects that penetrate another body by more than
    ``depth`` (m) in ``root_context`` (a fresh context: the initial placements)."""
    pctx = plant.GetMyContextFromRoot(root_context)
    sgctx = scene_graph.GetMyContextFromRoot(root_context)
    return _penetrations(plant, scene_graph, pctx, sgctx, set(names), depth)
