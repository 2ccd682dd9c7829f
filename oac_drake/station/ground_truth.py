"""Ground truth of the simulated station: true object poses and surfaces. **Evaluation only.**

The robot (the sequencers, the perception and grasping systems) never reads this module; the
evaluation of an episode does (model accuracy against the true surface, which object was
lifted, which objects a failed grasp moved). Code that uses it for a decision (e.g. the scripted
top-down grasp of ``oac-drake station``) says so in its help and docs.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import Diagram, LeafSystem

from oac_drake.errors import ScenarioError
from oac_drake.objects import object_mesh
from oac_drake.scenario import Scenario


class GroundTruth:
    """True poses and meshes of the objects of a station built by
    :func:`~oac_drake.station.builder.build_station` from ``scenario``.

    Every method takes the **root** context of the diagram the station lives in (the station's
    own, or that of an enclosing diagram)."""

    def __init__(self, station: Diagram, scenario: Scenario):
        from oac_drake.objects import X_BO, X_OB, spec_of_entry

        self.station = station
        self.plant = station.GetSubsystemByName("plant")
        self.scene_graph = station.GetSubsystemByName("scene_graph")
        self._objects = {}
        self._X_OB, self._X_BO = {}, {}
        for o in scenario.objects:
            inst = self.plant.GetModelInstanceByName(o.name)
            spec = spec_of_entry(o)
            self._objects[o.name] = (spec, float(o.scale), self.plant.GetBodyByName("body", inst))
            # a far mesh origin's body frame B is at the centre of mass (object_sdf's
            # body_at_com; else B = O): X_WO = X_WB · X_BO
            self._X_OB[o.name], self._X_BO[o.name] = X_OB(spec, o.scale), X_BO(spec, o.scale)
        self.source = scenario.source

    def X_OB(self, name: str) -> np.ndarray:
        """The pose (4×4) of object ``name``'s body frame B in its frame O."""
        self._get(name)
        return self._X_OB[name].copy()

    def X_BO(self, name: str) -> np.ndarray:
        """The pose (4×4) of object ``name``'s frame O in its body frame B (``X_OB``'s inverse)."""
        self._get(name)
        return self._X_BO[name].copy()

    @property
    def object_names(self) -> list[str]:
        return list(self._objects)

    def body_index(self, name: str) -> int:
        return int(self._get(name)[2].index())

    def _get(self, name: str):
        if name not in self._objects:
            raise ScenarioError(f"no object named '{name}' in {self.source}; objects: "
                                f"{', '.join(self._objects) or '(none)'}")
        return self._objects[name]

    def X_WO(self, root_context, name: str) -> np.ndarray:
        """True pose of object ``name`` (4×4)."""
        ctx = self.plant.GetMyContextFromRoot(root_context)
        X_WB = self.plant.EvalBodyPoseInWorld(ctx, self._get(name)[2]).GetAsMatrix4()
        return X_WB @ self._X_BO[name]

    def poses(self, root_context) -> dict[str, np.ndarray]:
        return {n: self.X_WO(root_context, n) for n in self._objects}

    def set_object_pose(self, root_context, name: str, X_WO: np.ndarray) -> None:
        """Teleport an object at rest (the experimenter re-placing it)."""
        ctx = self.plant.GetMyMutableContextFromRoot(root_context)
        body = self._get(name)[2]
        self.plant.SetFloatingBaseBodyPoseInWorldFrame(
            ctx, body, RigidTransform(np.asarray(X_WO, float) @ self._X_OB[name]))
        self.plant.SetFreeBodySpatialVelocity(ctx, body, SpatialVelocity(np.zeros(3), np.zeros(3)))

    def object_mesh_O(self, name: str):
        """True surface of object ``name`` in its own frame O (trimesh)."""
        spec, scale, _ = self._get(name)
        return object_mesh(spec, scale)

    def object_mesh_W(self, root_context, name: str):
        """True surface of object ``name`` at its current pose in W (trimesh)."""
        m = self.object_mesh_O(name)
        m.apply_transform(self.X_WO(root_context, name))
        return m

    def nearest_object(self, root_context, p_W, max_distance: float = 0.15) -> str | None:
        """The object whose frame origin is nearest to ``p_W`` (e.g. the grasp centre), if
        within ``max_distance``."""
        if not self._objects:
            return None
        d = {n: float(np.linalg.norm(self.X_WO(root_context, n)[:3, 3] - np.asarray(p_W)))
             for n in self._objects}
        name = min(d, key=d.get)
        return name if d[name] <= max_distance else None

    def object_in_hand(self, root_context, p_WG, max_distance: float = 0.03) -> str | None:
        """The object whose true surface passes nearest the grasp centre ``p_WG`` (the object
        between the jaws), if within ``max_distance``; unlike :meth:`nearest_object` it finds a
        tall or long object held far from its frame origin."""
        import trimesh

        best, best_d = None, np.inf
        p = np.asarray(p_WG, float).reshape(1, 3)
        for n in self._objects:
            m = self.object_mesh_W(root_context, n)
            d = float(trimesh.proximity.closest_point(m, p)[1][0])
            if d < best_d:
                best, best_d = n, d
        return best if best_d <= max_distance else None

    def scene_meshes_W(self, root_context) -> list:
        """Every perceived geometry (objects, table, robot) as a trimesh in W."""

        return scene_surface_meshes(self.scene_graph, root_context)


class StationLogger(LeafSystem):
    """Records, every ``period`` s (a publish event), the true object positions, the gripper
    pose X_WG and the jaw width, for evaluation: :meth:`moved_between` says which objects an
    action moved, :meth:`at` reads the log at a time. Connect ``body_poses``, ``X_WG`` and
    ``gripper.width_measured`` to the station's outputs of those names."""

    def __init__(self, ground_truth: GroundTruth, period: float = 0.02):
        super().__init__()
        self._names = ground_truth.object_names
        self._idx = [ground_truth.body_index(n) for n in self._names]
        # p_BO: where O's origin is in each body frame (X_WO = X_WB · X_BO, a translation)
        self._p_BO = [ground_truth.X_BO(n)[:3, 3] for n in self._names]
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractInputPort("X_WG", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorInputPort("gripper.width_measured", 1)
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []     # (n_objects, 3) per sample
        self.rotations: list[np.ndarray] = []     # (n_objects, 3, 3) per sample
        self.X_WG: list[np.ndarray] = []
        self.width: list[float] = []
        self.DeclarePeriodicPublishEvent(period, 0.0, self._log)

    def _log(self, context):
        poses = self.get_input_port(0).Eval(context)
        self.times.append(float(context.get_time()))
        self.positions.append(np.array([poses[i].multiply(p) for i, p in
                                        zip(self._idx, self._p_BO)]).reshape(-1, 3))
        self.rotations.append(np.array([poses[i].rotation().matrix() for i in self._idx]
                                       ).reshape(-1, 3, 3))
        self.X_WG.append(self.get_input_port(1).Eval(context).GetAsMatrix4())
        self.width.append(float(self.get_input_port(2).Eval(context)[0]))

    def index_at(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.times, t), 0, len(self.times) - 1))

    def positions_at(self, t: float) -> dict[str, np.ndarray]:
        if not self.times:
            return {}
        return dict(zip(self._names, self.positions[self.index_at(t)]))

    def poses_at(self, t: float) -> dict[str, np.ndarray]:
        """True X_WO (4×4) of every object at the sample nearest ``t``."""
        if not self.times:
            return {}
        k = self.index_at(t)
        out = {}
        for i, n in enumerate(self._names):
            X = np.eye(4)
            X[:3, :3] = self.rotations[k][i]
            X[:3, 3] = self.positions[k][i]
            out[n] = X
        return out

    def moved_between(self, t0: float, t1: float, tolerance: float = 0.005) -> list[str]:
        a, b = self.positions_at(t0), self.positions_at(t1)
        return [n for n in a if np.linalg.norm(b[n] - a[n]) > tolerance]


def top_down_grasp_for(gt: GroundTruth, root_context, name: str, approach_height: float = 0.12):
    """A top-down grasp of object ``name`` planned from its **true** pose and size (a scripted
    grasp for ``oac-drake station``, which says so): closes along the object's narrower
    horizontal axis that fits the PG 70 and grasps near the top.

    Returns (X_WG_pregrasp, X_WG_grasp, object_width_along_closing_axis)."""
    from oac_drake import gripper as pg70
    from oac_drake.station.planning import grasp_pose_top_down

    R = gt.X_WO(root_context, name)[:3, :3]
    v = np.asarray(gt.object_mesh_W(root_context, name).vertices)
    best = None
    for k in (0, 1):    # the object's own horizontal axes, as they lie in W
        axis = R[:, k].copy()
        axis[2] = 0.0
        if np.linalg.norm(axis) < 1e-6:
            continue
        axis /= np.linalg.norm(axis)
        width = float(np.ptp(v @ axis))
        if width < pg70.MAX_OPENING - 0.008 and (best is None or width < best[1]):
            best = (axis, width)
    if best is None:
        raise ScenarioError(f"object '{name}' is wider than the PG 70's "
                            f"{pg70.MAX_OPENING * 1000:.0f} mm opening along both horizontal "
                            f"axes; no top-down grasp")
    axis, width = best
    top, bottom = float(v[:, 2].max()), float(v[:, 2].min())
    z = bottom + max(pg70.PAD_DEPTH / 2 + 0.004, top - bottom - pg70.PAD_DEPTH / 2 - 0.008)
    perp = np.array([-axis[1], axis[0], 0.0])
    c_ax = (v @ axis).max() / 2 + (v @ axis).min() / 2
    c_pp = (v @ perp).max() / 2 + (v @ perp).min() / 2
    centre = np.r_[(axis * c_ax + perp * c_pp)[:2], z]
    X_grasp = grasp_pose_top_down(centre, axis)
    X_pre = X_grasp.copy()
    X_pre[2, 3] += approach_height
    return X_pre, X_grasp, width


def scene_surface_meshes(scene_graph, root_context, role=None,
                         exclude_prefixes: tuple[str, ...] = ()) -> list:
    """Trimesh (in W) of every ``role`` geometry (default: perception) of ``scene_graph`` at
    ``root_context`` (ground truth, for evaluation: :mod:`oac_drake.perception.evaluation`).

    Boxes, cylinders, spheres, capsules, ellipsoids and mesh/convex files are supported; other
    shapes are skipped. Geometry names starting with one of ``exclude_prefixes`` are skipped.
    """
    import trimesh
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Role, Sphere

    role = Role.kPerception if role is None else role
    ctx = scene_graph.GetMyContextFromRoot(root_context)
    query = scene_graph.get_query_output_port().Eval(ctx)
    inspector = query.inspector()
    out = []
    for gid in inspector.GetAllGeometryIds(role):
        name = inspector.GetName(gid)
        if any(name.startswith(p) for p in exclude_prefixes):
            continue
        s = inspector.GetShape(gid)
        if isinstance(s, Box):
            m = trimesh.creation.box(extents=(s.width(), s.depth(), s.height()))
        elif isinstance(s, Cylinder):
            m = trimesh.creation.cylinder(radius=s.radius(), height=s.length(), sections=64)
        elif isinstance(s, Sphere):
            m = trimesh.creation.icosphere(subdivisions=3, radius=s.radius())
        elif isinstance(s, Capsule):
            m = trimesh.creation.capsule(height=s.length(), radius=s.radius())
        elif isinstance(s, Ellipsoid):
            m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
            m.apply_scale((s.a(), s.b(), s.c()))
        elif isinstance(s, (Mesh, Convex)):
            src = s.source()
            if not src.is_path():
                continue
            m = trimesh.load(str(src.path()), force="mesh")
            m.apply_scale(np.asarray(s.scale3()))
            if isinstance(s, Convex):
                m = m.convex_hull
        else:
            continue
        m.apply_transform(query.GetPoseInWorld(gid).GetAsMatrix4())
        out.append(m)
    return out
