"""Physics evaluation of one grasp hypothesis: the PG 70 on a free-floating gantry in Drake.

Paper C §VI-A executes each box grasp in GraspIt! with the hand "mounted on a freely movable
'Euler' robot". Here the Schunk PG 70 (``models/pg70/pg70.sdf``) is carried by a gantry of three
PD-controlled prismatic joints (x, y, z of the flange) whose last link is welded to the gripper
body at the grasp orientation, so the gripper translates freely with a fixed orientation (the
orientation is set per trial; gravity is disabled on gripper and gantry, as for a robot arm that
compensates it). One object from :mod:`oac_drake.objects` rests on a table (top at z = 0).

A trial (:func:`simulate_grasp`): start ``approach_distance`` behind the grasp pose along the
approach axis with the jaws at the pre-grasp opening, move to the grasp pose, close the jaws
(force-limited: each jaw's actuator saturates at the SDF effort limit), lift by ``lift_height``,
shake (a 3 Hz +-2 cm oscillation along x and y), and report success if the object has risen with
the gripper and is still held between the jaws.

Discrete SAP, time step 2 ms, point contact (see NOTES: ~10x faster than hydroelastic here).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from oac_drake import gripper as pg70
from oac_drake.errors import InputError, ModelError


@dataclass(frozen=True)
class GraspTrialResult:
    """Outcome of one physics trial."""

    success: bool
    lift_achieved: float      # m, object height gained at the end (target: lift_height)
    final_width: float        # m, measured jaw width at the end
    object_offset: float      # m, object displacement relative to the gripper during lift+shake
    wall_seconds: float
    sim_seconds: float
    reason: str

    def as_dict(self) -> dict:
        """JSON-ready (NaN -> None)."""
        out = {}
        for k, v in self.__dict__.items():
            if isinstance(v, (float, np.floating)):
                v = float(v) if np.isfinite(v) else None
            out[k] = v
        return out


@dataclass(frozen=True)
class TrialParams:
    time_step: float = 0.002
    approach_distance: float = 0.08
    approach_time: float = 0.5
    close_time: float = 0.45
    lift_height: float = 0.10
    lift_time: float = 0.5
    shake_time: float = 0.6
    shake_amplitude: float = 0.02
    shake_hz: float = 3.0
    gantry_kp: float = 6000.0
    gantry_kd: float = 300.0
    jaw_kp: float = 3000.0
    jaw_kd: float = 30.0
    table_friction: float = 0.5
    success_lift_fraction: float = 0.6


def _table_sdf(size=(0.8, 0.8, 0.05), mu=0.5) -> str:
    return f"""<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu"><model name="table"><static>true</static>
<link name="top"><pose>0 0 {-size[2] / 2} 0 0 0</pose>
<collision name="c"><geometry><box><size>{size[0]} {size[1]} {size[2]}</size></box></geometry>
<drake:proximity_properties>
<drake:mu_dynamic>{mu}</drake:mu_dynamic><drake:mu_static>{mu}</drake:mu_static>
<drake:point_contact_stiffness>2e5</drake:point_contact_stiffness>
<drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
</drake:proximity_properties></collision>
<visual name="v"><geometry><box><size>{size[0]} {size[1]} {size[2]}</size></box></geometry>
<material><diffuse>0.6 0.5 0.4 1</diffuse></material></visual></link></model></sdf>"""


def _object_spec(obj):
    from oac_drake.objects import ObjectSpec, get_object

    if isinstance(obj, ObjectSpec):
        return obj
    if isinstance(obj, str):
        return get_object(obj)
    raise InputError(f"object: expected a built-in object name or an ObjectSpec, got {type(obj)}")


def build_trial_diagram(obj, R_WG: np.ndarray, params: TrialParams, meshcat=None):
    """Diagram with table, object and gantry-carried PG 70 welded at orientation ``R_WG``.

    Returns ``(diagram, plant, handles)``; ``handles`` has the model instances, the object body,
    the gantry joints and the two trajectory-source systems (``gantry_source``, ``jaw_source``)
    whose trajectories are set by :func:`simulate_grasp`.
    """
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.multibody.tree import (JointActuatorIndex, PdControllerGains, PrismaticJoint,
                                        SpatialInertia, UnitInertia, WeldJoint)
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from oac_drake.objects import object_sdf

    if not pg70.PG70_SDF_PATH.is_file():
        raise ModelError(f"{pg70.PG70_SDF_PATH}: the PG 70 model is missing")
    spec = _object_spec(obj)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=params.time_step, discrete_contact_approximation="sap",
                             contact_model="point"), builder)
    parser = Parser(plant)
    parser.AddModelsFromString(_table_sdf(mu=params.table_friction), "sdf")
    # as in the station: a far mesh origin's body frame at the centre of mass (object_sdf's
    # body_at_com; else B = O)
    (obj_inst,) = parser.AddModelsFromString(object_sdf(spec, "object", body_at_com=True),
                                             "sdf")
    (grip_inst,) = parser.AddModels(str(pg70.PG70_SDF_PATH))
    gantry = plant.AddModelInstance("gantry")
    inertia = SpatialInertia(0.05, np.zeros(3), UnitInertia.SolidBox(0.02, 0.02, 0.02))
    links = [plant.AddRigidBody(f"gantry_{a}", gantry, inertia) for a in "xyz"]
    joints = []
    parent = plant.world_frame()
    for axis, link in zip(np.eye(3), links):
        j = plant.AddJoint(PrismaticJoint(f"gantry_{'xyz'[len(joints)]}_joint", parent,
                                          link.body_frame(), axis, -2.0, 2.0))
        joints.append(j)
        parent = link.body_frame()
    body = plant.GetBodyByName("pg70_body", grip_inst)
    R_WB = np.asarray(R_WG)  # X_BG is a pure translation, so R_WB = R_WG
    plant.AddJoint(WeldJoint("gantry_to_pg70", links[-1].body_frame(), body.body_frame(),
                             RigidTransform(RotationMatrix(R_WB), np.zeros(3))))
    for j in joints:
        act = plant.AddJointActuator(f"{j.name()}_act", j, 1e4)
        act.set_controller_gains(PdControllerGains(p=params.gantry_kp, d=params.gantry_kd))
    for i in range(plant.num_actuators()):  # the SDF-created jaw actuators
        act = plant.get_joint_actuator(JointActuatorIndex(i))
        if act.model_instance() == grip_inst:
            act.set_controller_gains(PdControllerGains(p=params.jaw_kp, d=params.jaw_kd))
    plant.set_gravity_enabled(gantry, False)
    plant.set_gravity_enabled(grip_inst, False)
    plant.Finalize()
    zero = PiecewisePolynomial(np.zeros((3, 1)))
    gantry_src = builder.AddSystem(TrajectorySource(zero, output_derivative_order=1))
    jaw_src = builder.AddSystem(TrajectorySource(PiecewisePolynomial(np.zeros((2, 1))),
                                                 output_derivative_order=1))
    builder.Connect(gantry_src.get_output_port(), plant.get_desired_state_input_port(gantry))
    builder.Connect(jaw_src.get_output_port(), plant.get_desired_state_input_port(grip_inst))
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer

        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    handles = dict(object=obj_inst, gripper=grip_inst, gantry=gantry,
                   object_body=plant.GetBodyByName("body", obj_inst), joints=joints,
                   gantry_source=gantry_src, jaw_source=jaw_src, spec=spec)
    return diagram, plant, handles


def simulate_grasp(obj, X_WG: np.ndarray, opening: float = pg70.MAX_OPENING,
                   X_WO: np.ndarray | None = None, params: TrialParams | None = None,
                   meshcat=None) -> GraspTrialResult:
    """Execute one grasp at pose ``X_WG`` (4x4; G's +z approach, +y closing) on ``obj`` resting
    at ``X_WO`` (default: the object frame at the world origin on the table) and report the
    outcome. ``opening`` is the pre-grasp jaw width."""
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator
    from pydrake.trajectories import PiecewisePolynomial

    from oac_drake.objects import X_OB

    p = params or TrialParams()
    X = np.asarray(X_WG, dtype=np.float64)
    if X.shape != (4, 4) or not np.isfinite(X).all():
        raise InputError(f"X_WG: expected a finite 4x4 pose, got shape {X.shape}")
    R_WG = X[:3, :3]
    if np.abs(R_WG.T @ R_WG - np.eye(3)).max() > 1e-6:
        raise InputError("X_WG: the rotation part is not orthonormal")
    X_WO = np.eye(4) if X_WO is None else np.asarray(X_WO, dtype=np.float64)
    half_open = float(np.clip(opening, 0.0, pg70.MAX_OPENING)) / 2
    t_wall = time.perf_counter()
    diagram, plant, h = build_trial_diagram(obj, R_WG, p, meshcat)

    # flange position p_WB = p_WG - R_WG @ p_BG
    p_WB = X[:3, 3] - R_WG @ np.array([0.0, 0.0, pg70.FLANGE_TO_GRASP])
    z_G = R_WG[:, 2]
    start = p_WB - p.approach_distance * z_G
    t1 = p.approach_time
    t2 = t1 + p.close_time
    t3 = t2 + p.lift_time
    t4 = t3 + p.shake_time
    lift = np.array([0.0, 0.0, p.lift_height])
    ts = [0.0, t1, t2, t3]
    qs = [start, p_WB, p_WB, p_WB + lift]
    n_shake = max(2, int(p.shake_time * p.shake_hz * 4))
    for k in range(1, n_shake + 1):
        tk = t3 + p.shake_time * k / n_shake
        ph = 2 * np.pi * p.shake_hz * (tk - t3)
        qs.append(p_WB + lift + p.shake_amplitude * np.array([np.sin(ph), np.sin(2 * ph), 0.0])
                  * (1 if k < n_shake else 0))
        ts.append(tk)
    t_end = t4 + 0.15
    ts.append(t_end)
    qs.append(p_WB + lift)
    gantry_traj = PiecewisePolynomial.FirstOrderHold(ts, np.array(qs).T)
    jaw_traj = PiecewisePolynomial.FirstOrderHold(
        [0.0, t1, t1 + 0.6 * p.close_time, t_end],
        np.array([[half_open] * 2, [half_open] * 2, [0.0, 0.0], [0.0, 0.0]]).T)
    h["gantry_source"].UpdateTrajectory(gantry_traj)
    h["jaw_source"].UpdateTrajectory(jaw_traj)

    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    for j, v in zip(h["joints"], start):
        j.set_translation(pc, float(v))
    for name in ("left_jaw_joint", "right_jaw_joint"):
        plant.GetJointByName(name, h["gripper"]).set_translation(pc, half_open)
    body = h["object_body"]
    X_WB_rt = RigidTransform(np.asarray(X_WO, float) @ X_OB(h["spec"]))
    plant.SetFreeBodyPose(pc, body, RigidTransform(X_WB_rt.rotation(),
                                                   X_WB_rt.translation() + [0, 0, 0.0005]))
    sim.Initialize()

    def obj_pos():
        return plant.EvalBodyPoseInWorld(pc, body).translation().copy()

    def grip_pos():
        return np.array([j.get_translation(pc) for j in h["joints"]])

    def width():
        return sum(plant.GetJointByName(n, h["gripper"]).get_translation(pc)
                   for n in ("left_jaw_joint", "right_jaw_joint"))

    try:
        sim.AdvanceTo(t2)
        z0 = obj_pos()[2]
        rel0 = obj_pos() - grip_pos()
        sim.AdvanceTo(t3)
        max_off = float(np.linalg.norm(obj_pos() - grip_pos() - rel0))
        t = t3
        while t < t_end - 1e-9:
            t = min(t + 0.1, t_end)
            sim.AdvanceTo(t)
            max_off = max(max_off, float(np.linalg.norm(obj_pos() - grip_pos() - rel0)))
    except RuntimeError as e:
        return GraspTrialResult(False, 0.0, float("nan"), float("nan"),
                                time.perf_counter() - t_wall, sim.get_context().get_time(),
                                f"simulation failed: {e}")
    dz = float(obj_pos()[2] - z0)
    w = float(width())
    ok_lift = dz >= p.success_lift_fraction * p.lift_height
    ok_width = w > 0.001
    if ok_lift and ok_width:
        reason = "held"
    elif not ok_width:
        reason = "jaws closed on nothing"
    else:
        reason = f"object not lifted (rose {dz * 100:.1f} cm)"
    return GraspTrialResult(bool(ok_lift and ok_width), dz, w, max_off,
                            time.perf_counter() - t_wall, float(t_end), reason)
