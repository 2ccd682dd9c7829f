"""The simulated robot station (paper E's set-up) as a Drake diagram with exported ports.

:func:`build_station` works like ``MakeHardwareStation`` of the manipulation course: it builds the
plant (SAP, the scenario's time step), the scene graph, a 6-DOF arm in the class of the Stäubli
RX60 (:mod:`oac_drake.arm`) with a Schunk PG 70 (:mod:`oac_drake.gripper`) on a table (top at
z = 0), the scenario's objects, a calibrated stereo head (two parallel cameras, baseline ≈ 0.1 m)
and an RGBD camera rendered with RenderEngineVtk (headless), and returns a ``Diagram`` whose ports
are the robot's interface, plus a :class:`StationInfo` with what a controller may know.

Control: the arm's six joints and the two jaws are PD-controlled actuators solved implicitly by
SAP (``PdControllerGains``) with a gravity feed-forward for the arm; each jaw is driven towards
half the commanded width with the force limit of the SDF ``<effort>``, so closing on an object
stops at the object's width (paper E §3.1 reads success from that width). The PG 70's jaws are
coupled (q_left = q_right, a SAP coupler constraint) like the real gripper's single drive.

Input ports (unconnected inputs hold the arm at home and the gripper open)
  ``arm.desired_state``     [q (6), v (6)] of the arm joints (``arm_command="desired_state"``), or
  ``arm.position_command``  q (6) with zero velocity reference (``arm_command="position"``)
  ``gripper.width_command`` desired jaw width (m, clipped to 0 … 70 mm)
Output ports
  ``left.rgb_image``, ``right.rgb_image`` (stereo pair), ``rgbd.rgb_image``, ``rgbd.depth_image``
  (32F, m), ``rgbd.point_cloud_W`` (cameras=True only); ``gripper.width_measured`` (1),
  ``gripper.jaw_positions`` (q_left, q_right), ``arm.position_measured`` (6),
  ``arm.velocity_estimated`` (6), ``X_WG`` (RigidTransform of the grasp frame G: forward
  kinematics of the measured joint angles); simulation only (visualisers, evaluation code, never
  the robot's decisions): ``query_object``, ``body_poses``, ``plant_state``. An object's body
  frame B is O, except for a mesh whose origin lies outside its bounding sphere about its centre
  of mass: there B is at that centre of mass (``object_sdf(body_at_com=True)``, ``objects.body_origin_O``). Its ``body_poses``
  entry is X_WB; its pose is X_WO = X_WB · X_BO (``GroundTruth.X_WO``, ``objects.X_BO``).

Cameras render only when their port is evaluated; :class:`oac_drake.systems.frame_grabber.FrameGrabber`
samples them at a frame rate in the OAC diagram. Ground truth (true object poses and meshes) is not
a port of the robot's interface: :mod:`oac_drake.station.ground_truth` reads it for evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (ClippingRange, CollisionFilterDeclaration, ColorRenderCamera,
                              DepthRange, DepthRenderCamera, GeometrySet, MakeRenderEngineVtk,
                              Meshcat, MeshcatVisualizer, MeshcatVisualizerParams,
                              RenderCameraCore, RenderEngineVtkParams, Role, SceneGraph)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import PdControllerGains
from pydrake.perception import BaseField, DepthImageToPointCloud
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.primitives import (ConstantValueSource, ConstantVectorSource, Demultiplexer,
                                        MatrixGain, PassThrough)
from pydrake.systems.sensors import PixelType, RgbdSensor

from oac_drake import arm as arm_model
from oac_drake import gripper as pg70
from oac_drake.errors import ScenarioError
from oac_drake.objects import spec_of_entry
from oac_drake.perception.types import CameraCalibration, StereoCalibration
from oac_drake.scenario import Scenario
from oac_drake.station.cameras import (calibration_from, camera_info, look_at,  # noqa: F401
                                      stereo_calibration, stereo_poses)
from oac_drake.station.contact import apply_finger_contact, plant_config
from oac_drake.station.ik import RobotIk, X_W_ARMBASE, add_robot, filter_arm_collisions
# where objects start (from their collision geometry, any mesh origin): oac_drake/station/placement.py
from oac_drake.station.placement import (SETTLE_HEIGHT, PlacementWarning,  # noqa: F401
                                         add_scenario_objects, initial_penetrations,
                                         placement_watch, placements)

RESERVED_NAMES = {"table", "arm", "pg70", "stereo_head", "WorldModelInstance",
                  "DefaultModelInstance"}
ARM_KP = np.array([6000.0, 6000.0, 4000.0, 600.0, 600.0, 200.0])
ARM_KD = np.array([300.0, 300.0, 200.0, 25.0, 25.0, 8.0])
JAW_KP = 4000.0   # N/m; with the 40 N effort limit the jaw force saturates at 10 mm of error
JAW_KD = 40.0


# --------------------------------------------------------------------------------------------
# Cameras
# --------------------------------------------------------------------------------------------
# look_at, camera_info, calibration_from, stereo_poses, stereo_calibration: station/cameras.py


# --------------------------------------------------------------------------------------------
# Small LeafSystems of the station
# --------------------------------------------------------------------------------------------
class ArmCommand(Diagram):
    """The arm's command input → the plant's PD desired state [q, v], in C++ systems only (it
    is evaluated at every plant step).

    ``mode="desired_state"``: input ``desired_state`` (12) is passed on (a ``PassThrough``);
    ``mode="position"``: input ``position`` (6), velocity reference 0 (a ``PassThrough`` then
    a ``MatrixGain`` [I; 0]). Unconnected: hold ``q_hold`` (home): the pass-through's default."""

    def __init__(self, q_hold: np.ndarray, mode: str = "desired_state"):
        super().__init__()
        if mode not in ("desired_state", "position"):
            raise ScenarioError(f"arm_command: expected 'desired_state' or 'position', got {mode!r}")
        q = np.asarray(q_hold, float).copy()
        n = q.size
        b = DiagramBuilder()
        if mode == "desired_state":
            hold = b.AddNamedSystem("hold", PassThrough(np.r_[q, np.zeros(n)]))
            b.ExportInput(hold.get_input_port(), mode)
            b.ExportOutput(hold.get_output_port(), "plant_desired_state")
        else:
            hold = b.AddNamedSystem("hold", PassThrough(q))
            pad = b.AddNamedSystem("zero_velocity", MatrixGain(np.r_[np.eye(n),
                                                                     np.zeros((n, n))]))
            b.Connect(hold.get_output_port(), pad.get_input_port())
            b.ExportInput(hold.get_input_port(), mode)
            b.ExportOutput(pad.get_output_port(), "plant_desired_state")
        b.BuildInto(self)


class GripperWidthCommand(LeafSystem):
    """``width_command`` (m) → desired state of the two jaws [w/2, w/2, 0, 0] (w clipped to
    0 … MAX_OPENING; not finite: open). Unconnected: fully open. The output depends on the input
    alone, so it is recomputed only when the command changes, not at every plant step."""

    def __init__(self):
        super().__init__()
        self._in = self.DeclareVectorInputPort("width_command", 1)
        self.DeclareVectorOutputPort("jaw_desired_state", 4, self._calc, {self._in.ticket()})

    def _calc(self, context, output: BasicVector):
        w = float(self._in.Eval(context)[0]) if self._in.HasValue(context) else pg70.MAX_OPENING
        w = float(np.clip(w, 0.0, pg70.MAX_OPENING)) if np.isfinite(w) else pg70.MAX_OPENING
        output.SetFromVector([w / 2, w / 2, 0.0, 0.0])


class JawWidth(LeafSystem):
    """``width_measured`` = q_left + q_right and ``jaw_positions`` (q_left, q_right) from the
    gripper's state [q_l, q_r, v_l, v_r] (proprioception)."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("gripper_state", 4)
        self.DeclareVectorOutputPort("width_measured", 1, self._calc_width)
        self.DeclareVectorOutputPort("jaw_positions", 2, self._calc_jaws)

    def _calc_width(self, context, output):
        x = self.get_input_port(0).Eval(context)
        output.SetFromVector([x[0] + x[1]])

    def _calc_jaws(self, context, output):
        output.SetFromVector(self.get_input_port(0).Eval(context)[:2])


class GripperForwardKinematics(LeafSystem):
    """``X_WG`` from the measured arm joint angles: forward kinematics of the grasp frame G on a
    robot-only plant (arm + PG 70, no objects), as a real controller computes it from its
    encoders, not the simulator's body pose. The plant and its context are this system's own
    (a cache of the calculation, never shared)."""

    def __init__(self):
        super().__init__()
        from pydrake.multibody.plant import MultibodyPlant as _Plant

        plant = _Plant(0.0)
        arm, grip = add_robot(plant, Parser(plant))
        plant.Finalize()
        self._plant, self._arm = plant, arm
        self._ctx = plant.CreateDefaultContext()
        self._G = plant.GetFrameByName("grasp_frame", grip)
        self._q = self.DeclareVectorInputPort("arm.position_measured", 6)
        self.DeclareAbstractOutputPort("X_WG", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc, {self._q.ticket()})

    def _calc(self, context, output):
        self._plant.SetPositions(self._ctx, self._arm, self._q.Eval(context))
        output.set_value(self._plant.CalcRelativeTransform(self._ctx, self._plant.world_frame(),
                                                           self._G))


# --------------------------------------------------------------------------------------------
# What a controller may know about the station
# --------------------------------------------------------------------------------------------
@dataclass
class StationInfo:
    """What the robot knows of its station: calibration, the names of the objects in the
    scenario (not where they are), the home posture and a robot-only IK (:class:`RobotIk`: arm,
    gripper, table; no objects). Ground truth is in :mod:`oac_drake.station.ground_truth`."""

    scenario: Scenario
    stereo: StereoCalibration
    rgbd: CameraCalibration
    X_WH: np.ndarray
    q_home: np.ndarray
    ik: RobotIk
    object_names: tuple[str, ...]
    cameras: bool
    time_step: float
    arm_command: str = "desired_state"
    meshcat: Meshcat | None = field(default=None, repr=False)

    @property
    def stereo_calibration(self) -> StereoCalibration:
        return self.stereo


object_spec_of = spec_of_entry  # the ObjectSpec of a scenario entry (objects.spec_of_entry)


# --------------------------------------------------------------------------------------------
# The builder
# --------------------------------------------------------------------------------------------
def build_station(scenario: Scenario, meshcat: Meshcat | None = None, *, cameras: bool = True,
                  coupled_jaws: bool = True, arm_command: str = "desired_state"
                  ) -> tuple[Diagram, StationInfo]:
    """Build the station of ``scenario``; returns ``(diagram, info)``.

    Args:
        scenario: a loaded :class:`~oac_drake.scenario.Scenario`.
        meshcat: draw the illustration geometry in this Meshcat (a ``MeshcatVisualizer`` named
            ``meshcat_visualizer`` inside the station; start a recording on it for a static HTML).
        cameras: add the stereo head and the RGBD camera (and their output ports).
        coupled_jaws: couple the two jaws (q_left = q_right) as the real PG 70's single drive
            does; a closing gripper then centres what it grasps.
        arm_command: ``"desired_state"`` (input ``arm.desired_state``) or ``"position"``
            (input ``arm.position_command``).

    The diagram is named ``station``; its plant is the subsystem ``plant`` and its scene graph
    ``scene_graph``. Every fresh context starts with the arm at home, the gripper open and the
    objects at their placements (the plant's default state), so ``Simulator(diagram)`` works as is.
    """
    for o in scenario.objects:
        if o.name in RESERVED_NAMES:
            raise ScenarioError(f"{scenario.source}: object name '{o.name}' is reserved "
                                f"({', '.join(sorted(RESERVED_NAMES))})")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(plant_config(scenario), builder)
    parser = Parser(plant)
    arm, grip = add_robot(plant, parser)
    q_home = np.deg2rad(np.asarray(scenario.arm_home_deg, float))
    poses = placements(scenario)
    # every object a free body; far mesh origins get their body frame at the centre of mass
    # (object_sdf's body_at_com: a far origin would make the turning body drift)
    placed = add_scenario_objects(plant, parser, scenario, poses)
    bodies, centres, objects = placed.bodies, placed.centres, placed.instances
    for i, name in enumerate(arm_model.JOINT_NAMES):
        plant.GetJointActuatorByName(name, arm).set_controller_gains(
            PdControllerGains(p=ARM_KP[i], d=ARM_KD[i]))
        plant.GetJointByName(name, arm).set_default_angle(float(q_home[i]))
    for name in ("left_jaw_joint", "right_jaw_joint"):
        plant.GetJointActuatorByName(name, grip).set_controller_gains(
            PdControllerGains(p=JAW_KP, d=JAW_KD))
        plant.GetJointByName(name, grip).set_default_translation(pg70.MAX_OPENING / 2)
    if coupled_jaws:
        # The PG 70's jaws are driven by one motor through a rack and pinion: q_l = q_r.
        plant.AddCouplerConstraint(plant.GetJointByName("left_jaw_joint", grip),
                                   plant.GetJointByName("right_jaw_joint", grip), 1.0, 0.0)
    plant.Finalize()
    filter_arm_collisions(plant, scene_graph, arm, grip)
    apply_finger_contact(plant, scene_graph, grip, objects, scenario)

    # arm: command adapter, gravity feed-forward, measured state
    cmd = builder.AddNamedSystem("arm_command", ArmCommand(q_home, arm_command))
    builder.Connect(cmd.get_output_port(), plant.get_desired_state_input_port(arm))
    builder.ExportInput(cmd.get_input_port(), "arm." + ("desired_state" if arm_command ==
                                                       "desired_state" else "position_command"))
    # gravity feed-forward u = -τ_g(q) (C++ InverseDynamics of the whole plant; the arm's rows)
    grav = builder.AddNamedSystem("arm_gravity_compensation", InverseDynamics(
        plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    builder.Connect(plant.get_state_output_port(), grav.get_input_port_estimated_state())
    rows = np.zeros((plant.num_actuated_dofs(arm), plant.num_velocities()))
    for k, name in enumerate(arm_model.JOINT_NAMES):
        rows[k, plant.GetJointByName(name, arm).velocity_start()] = 1.0
    pick = builder.AddNamedSystem("arm_gravity_rows", MatrixGain(rows))
    builder.Connect(grav.get_output_port_generalized_force(), pick.get_input_port())
    builder.Connect(pick.get_output_port(), plant.get_actuation_input_port(arm))
    demux = builder.AddNamedSystem("arm_state_demux", Demultiplexer([6, 6]))
    builder.Connect(plant.get_state_output_port(arm), demux.get_input_port(0))
    builder.ExportOutput(demux.get_output_port(0), "arm.position_measured")
    builder.ExportOutput(demux.get_output_port(1), "arm.velocity_estimated")
    # gripper: width command, measured width, pose of G
    gcmd = builder.AddNamedSystem("gripper_command", GripperWidthCommand())
    builder.Connect(gcmd.get_output_port(), plant.get_desired_state_input_port(grip))
    builder.ExportInput(gcmd.get_input_port(), "gripper.width_command")
    zero = builder.AddNamedSystem("gripper_feedforward", ConstantVectorSource(np.zeros(2)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(grip))
    jaw = builder.AddNamedSystem("jaw_width", JawWidth())
    builder.Connect(plant.get_state_output_port(grip), jaw.get_input_port(0))
    builder.ExportOutput(jaw.GetOutputPort("width_measured"), "gripper.width_measured")
    builder.ExportOutput(jaw.GetOutputPort("jaw_positions"), "gripper.jaw_positions")
    fk = builder.AddNamedSystem("gripper_forward_kinematics", GripperForwardKinematics())
    builder.Connect(demux.get_output_port(0), fk.get_input_port(0))
    builder.ExportOutput(fk.get_output_port(), "X_WG")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")

    X_WH, X_WL, X_WR = stereo_poses(scenario.stereo)
    info_s, info_d = camera_info(scenario.stereo.camera), camera_info(scenario.rgbd)
    X_WD = look_at(scenario.rgbd.position, scenario.rgbd.look_at, scenario.rgbd.up)
    stereo = stereo_calibration(scenario)
    # ground truth for the user (never the robot): warn when an object left its placement
    watch = builder.AddNamedSystem("placement_watch", placement_watch(
        bodies, {n: X.GetAsMatrix4() for n, X in poses.items()}, centres,
        (stereo.left, stereo.right), X_BO=placed.X_BO))
    builder.Connect(plant.get_body_poses_output_port(), watch.get_input_port(0))
    if cameras:
        _add_cameras(builder, scene_graph, scenario, info_s, info_d, X_WL, X_WR, X_WD)
    if meshcat is not None:
        meshcat.SetCameraPose(np.array([1.1, 0.9, 0.75]), np.array([0.0, -0.1, 0.1]))
        meshcat.SetProperty("/Grid", "visible", False)
        vis = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat,
            MeshcatVisualizerParams(role=Role.kIllustration, prefix="station"))
        vis.set_name("meshcat_visualizer")
    diagram = builder.Build()
    diagram.set_name("station")
    if scenario.objects:
        _warn_inside(diagram, plant, scene_graph, [o.name for o in scenario.objects],
                     scenario.source)
    info = StationInfo(scenario=scenario, stereo=stereo,
                       rgbd=calibration_from(info_d, X_WD, "rgbd"), X_WH=X_WH, q_home=q_home,
                       ik=RobotIk(seed=scenario.seed + 1), object_names=tuple(
                           o.name for o in scenario.objects), cameras=cameras,
                       time_step=scenario.time_step, arm_command=arm_command, meshcat=meshcat)
    return diagram, info


def _warn_inside(diagram, plant, scene_graph, names, source) -> None:
    """Warn (:class:`PlacementWarning`) about every object that starts more than 1 mm inside
    another body (given positions that overlap: the contact would push them apart)."""
    import warnings

    seen = set()
    for a, b, depth in initial_penetrations(plant, scene_graph, diagram.CreateDefaultContext(),
                                            names):
        if (b, a) in seen or (a, b) in seen:
            continue
        seen.add((a, b))
        warnings.warn(f"{source}: object '{a}' starts {depth * 1000:.1f} mm inside '{b}'; "
                      f"contact will push it out (give it another position)", PlacementWarning,
                      stacklevel=3)


def _add_cameras(builder, scene_graph: SceneGraph, sc: Scenario, info_s, info_d, X_WL, X_WR,
                 X_WD) -> None:
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    qport = scene_graph.get_query_output_port()

    def sensor(name, info, cfg, X_WC):
        core = RenderCameraCore("vtk", info, ClippingRange(cfg.near, cfg.far), RigidTransform())
        s = RgbdSensor(parent_id=scene_graph.world_frame_id(), X_PB=RigidTransform(X_WC),
                       color_camera=ColorRenderCamera(core, False),
                       depth_camera=DepthRenderCamera(core, DepthRange(cfg.near * 1.01, cfg.far)))
        builder.AddNamedSystem(name, s)
        builder.Connect(qport, s.query_object_input_port())
        return s

    left = sensor("left_camera", info_s, sc.stereo.camera, X_WL)
    right = sensor("right_camera", info_s, sc.stereo.camera, X_WR)
    rgbd = sensor("rgbd_camera", info_d, sc.rgbd, X_WD)
    builder.ExportOutput(left.color_image_output_port(), "left.rgb_image")
    builder.ExportOutput(right.color_image_output_port(), "right.rgb_image")
    builder.ExportOutput(rgbd.color_image_output_port(), "rgbd.rgb_image")
    builder.ExportOutput(rgbd.depth_image_32F_output_port(), "rgbd.depth_image")
    to_cloud = builder.AddNamedSystem("rgbd_point_cloud", DepthImageToPointCloud(
        info_d, PixelType.kDepth32F, 1.0, BaseField.kXYZs | BaseField.kRGBs))
    builder.Connect(rgbd.depth_image_32F_output_port(), to_cloud.depth_image_input_port())
    builder.Connect(rgbd.color_image_output_port(), to_cloud.color_image_input_port())
    pose = builder.AddNamedSystem("rgbd_pose", ConstantValueSource(
        AbstractValue.Make(RigidTransform(X_WD))))
    builder.Connect(pose.get_output_port(), to_cloud.camera_pose_input_port())
    builder.ExportOutput(to_cloud.point_cloud_output_port(), "rgbd.point_cloud_W")
