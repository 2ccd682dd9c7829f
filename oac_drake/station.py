"""The simulated robot station (paper E's set-up) as one Drake diagram.

A 6-DOF arm in the class of the Stäubli RX60 (:mod:`oac_drake.arm`) with a Schunk PG 70 gripper
(:mod:`oac_drake.gripper`) on a table (top at z = 0), the scenario's objects, a calibrated stereo
head (two parallel cameras, baseline ≈ 0.1 m) and an RGBD camera, all rendered with
RenderEngineVtk (headless EGL).

Control: the arm's six joints and the two jaws are PD-controlled actuators solved implicitly by
SAP (``PdControllerGains``); the arm tracks a joint trajectory (cubic, from IK waypoints) and gets
a gravity feed-forward; each jaw is driven towards its target with a force limit (the SDF
``<effort>``), so closing on an object stops at the object's width.

Diagram output ports: ``left.rgb_image``, ``right.rgb_image``, ``rgbd.rgb_image``,
``rgbd.depth_image``, ``rgbd.point_cloud_W``, ``gripper.width_measured``,
``arm.position_measured``, ``X_WG`` (RigidTransform), ``body_poses``, ``plant_state``.

:class:`Station` also offers the motion helpers a script or a supervisor uses: ``solve_ik``,
``move_to``, ``move_linear``, ``open_gripper``, ``close_gripper``, ``lift``, ``advance``, and
ground truth (``X_WO``, ``object_mesh_W``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.geometry import (ClippingRange, CollisionFilterDeclaration, ColorRenderCamera,
                              DepthRange, DepthRenderCamera, GeometrySet, MakeRenderEngineVtk,
                              Meshcat, MeshcatVisualizer, MeshcatVisualizerParams,
                              RenderCameraCore, RenderEngineVtkParams, Role, SceneGraph)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import BodyIndex, PdControllerGains
from pydrake.perception import BaseField, DepthImageToPointCloud
from pydrake.solvers import Solve
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource, LogVectorOutput
from pydrake.systems.sensors import CameraInfo, PixelType, RgbdSensor
from pydrake.trajectories import PiecewisePolynomial

from oac_drake import arm as arm_model
from oac_drake import gripper as pg70
from oac_drake.errors import IkError, ScenarioError
from oac_drake.objects import ObjectSpec, get_object, mesh_object_spec, object_mesh, object_sdf
from oac_drake.perception.types import CameraCalibration, StereoCalibration
from oac_drake.scenario import TABLE_SIZE, CameraConfig, Scenario
from oac_drake.station_models import ARM_BASE_XY, TABLE_SDF_PATH, stereo_head_sdf_string

RESERVED_NAMES = {"table", "arm", "pg70", "stereo_head", "WorldModelInstance",
                  "DefaultModelInstance"}
ARM_KP = np.array([6000.0, 6000.0, 4000.0, 600.0, 600.0, 200.0])
ARM_KD = np.array([300.0, 300.0, 200.0, 25.0, 25.0, 8.0])
JAW_KP = 4000.0   # N/m; with the 40 N effort limit the jaw force saturates at 10 mm of error
JAW_KD = 40.0
# The arm base is turned so that j1 = 0 faces the table (+y of W).
X_W_ARMBASE = RigidTransform(RollPitchYaw(0, 0, np.pi / 2), [ARM_BASE_XY[0], ARM_BASE_XY[1], 0.0])


def look_at(position, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """4×4 pose X_WC of a camera at ``position`` looking at ``target``: +z_C along the view
    direction, +x_C right, +y_C down (Drake's camera convention)."""
    p = np.asarray(position, float)
    z = np.asarray(target, float) - p
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:  # looking straight along `up`
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.c_[x, y, z]
    T[:3, 3] = p
    return T


def camera_info(cfg: CameraConfig) -> CameraInfo:
    return CameraInfo(width=cfg.width, height=cfg.height, fov_y=np.deg2rad(cfg.fov_y_deg))


def calibration_from(info: CameraInfo, X_WC: np.ndarray, name: str) -> CameraCalibration:
    K = np.array([[info.focal_x(), 0.0, info.center_x()],
                  [0.0, info.focal_y(), info.center_y()],
                  [0.0, 0.0, 1.0]])
    return CameraCalibration(K=K, X_WC=X_WC, width=info.width(), height=info.height(), name=name)


def stereo_poses(cfg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """X_WH (head), X_WL, X_WR for a StereoConfig: two parallel cameras ±baseline/2 along x_H."""
    X_WH = look_at(cfg.camera.position, cfg.camera.look_at, cfg.camera.up)
    X_WL, X_WR = X_WH.copy(), X_WH.copy()
    X_WL[:3, 3] = X_WH[:3, 3] - X_WH[:3, 0] * cfg.baseline / 2
    X_WR[:3, 3] = X_WH[:3, 3] + X_WH[:3, 0] * cfg.baseline / 2
    return X_WH, X_WL, X_WR


def filter_arm_collisions(plant: MultibodyPlant, scene_graph: SceneGraph, arm_instance,
                          gripper_instance) -> None:
    """Exclude collisions within the proximal (base..link3) and within the distal (link3..gripper)
    groups of the arm: neighbouring links overlap at the joints by construction. Pairs across the
    groups (wrist or gripper against base and shoulder) stay, so self-collision is still seen."""
    def geoms(bodies):
        ids = []
        for b in bodies:
            ids += plant.GetCollisionGeometriesForBody(b)
        return GeometrySet(ids)

    a = lambda n: plant.GetBodyByName(n, arm_instance)
    g = [plant.GetBodyByName(n, gripper_instance) for n in ("pg70_body", "left_jaw", "right_jaw")]
    proximal = [a("base"), a("link1"), a("link2"), a("link3")]
    distal = [a("link3"), a("link4"), a("link5"), a("link6")] + g
    mgr = scene_graph.collision_filter_manager()
    mgr.Apply(CollisionFilterDeclaration().ExcludeWithin(geoms(proximal)))
    mgr.Apply(CollisionFilterDeclaration().ExcludeWithin(geoms(distal)))


# --------------------------------------------------------------------------------------------
# Small LeafSystems of the station
# --------------------------------------------------------------------------------------------

class ArmTrajectorySource(LeafSystem):
    """Outputs the arm's desired state [q(t), q̇(t)] from a joint trajectory held in abstract
    state (replace it with :meth:`set_trajectory`); holds the last knot after the end."""

    def __init__(self, q0: np.ndarray):
        super().__init__()
        self._n = len(q0)
        traj = PiecewisePolynomial.ZeroOrderHold([0.0, 1.0], np.c_[q0, q0])
        self._traj_index = self.DeclareAbstractState(AbstractValue.Make(traj))
        self.DeclareVectorOutputPort("desired_state", 2 * self._n, self._calc)

    def _calc(self, context, output):
        traj = context.get_abstract_state(self._traj_index).get_value()
        t = float(np.clip(context.get_time(), traj.start_time(), traj.end_time()))
        q = traj.value(t).ravel()
        if context.get_time() >= traj.end_time() or traj.get_number_of_segments() == 0:
            v = np.zeros(self._n)
        else:
            v = traj.EvalDerivative(t, 1).ravel()
        output.SetFromVector(np.r_[q, v])

    def set_trajectory(self, context, traj: PiecewisePolynomial) -> None:
        context.get_mutable_abstract_state(self._traj_index).set_value(traj)

    def trajectory(self, context) -> PiecewisePolynomial:
        return context.get_abstract_state(self._traj_index).get_value()


class GripperCommandSource(LeafSystem):
    """Desired state of the two jaws [q_l, q_r, 0, 0] for a commanded width (discrete state)."""

    def __init__(self, width0: float):
        super().__init__()
        self._w = self.DeclareDiscreteState([width0])
        self.DeclareVectorOutputPort("desired_state", 4, self._calc)

    def _calc(self, context, output):
        w = float(np.clip(context.get_discrete_state(self._w).value()[0], 0.0, pg70.MAX_OPENING))
        output.SetFromVector([w / 2, w / 2, 0.0, 0.0])

    def set_width(self, context, width: float) -> None:
        context.get_mutable_discrete_state(self._w).SetFromVector([width])


class ArmGravityCompensation(LeafSystem):
    """Feed-forward torque u = -τ_g(q) for the arm's joints (gravity of arm and gripper)."""

    def __init__(self, plant: MultibodyPlant, arm_instance):
        super().__init__()
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()
        self._arm = arm_instance
        self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self.DeclareVectorOutputPort("actuation", plant.num_actuated_dofs(arm_instance), self._calc)

    def _calc(self, context, output):
        x = self.get_input_port(0).Eval(context)
        self._plant.SetPositionsAndVelocities(self._ctx, x)
        g = self._plant.CalcGravityGeneralizedForces(self._ctx)
        output.SetFromVector(-self._plant.GetVelocitiesFromArray(self._arm, g))


class JawWidth(LeafSystem):
    """``width_measured`` = q_left + q_right from the gripper's state [q_l, q_r, v_l, v_r]."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("gripper_state", 4)
        self.DeclareVectorOutputPort("width_measured", 1, self._calc)

    def _calc(self, context, output):
        x = self.get_input_port(0).Eval(context)
        output.SetFromVector([x[0] + x[1]])


class GripperPose(LeafSystem):
    """``X_WG``: pose of the grasp frame G in W, from the plant's body poses."""

    def __init__(self, body_index: int, X_BG: RigidTransform):
        super().__init__()
        self._i = int(body_index)
        self._X_BG = X_BG
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort("X_WG", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc)

    def _calc(self, context, output):
        poses = self.get_input_port(0).Eval(context)
        output.set_value(poses[self._i] @ self._X_BG)


class PeriodicImageEvaluator(LeafSystem):
    """Evaluates its image inputs at a fixed rate (the cost of cameras running at ``rate_hz``)."""

    def __init__(self, n_inputs: int, rate_hz: float, example_values):
        super().__init__()
        for i in range(n_inputs):
            self.DeclareAbstractInputPort(f"image_{i}", example_values[i])
        self.frames = 0
        self.DeclarePeriodicPublishEvent(1.0 / rate_hz, 0.0, self._publish)

    def _publish(self, context):
        for i in range(self.num_input_ports()):
            self.get_input_port(i).Eval(context)
        self.frames += 1


# --------------------------------------------------------------------------------------------
# The station
# --------------------------------------------------------------------------------------------

@dataclass
class PlacedObject:
    name: str
    spec: ObjectSpec
    scale: float
    X_WO0: RigidTransform
    body_index: int
    instance: object


class Station:
    """Builds the station diagram of a :class:`~oac_drake.scenario.Scenario` and runs it.

    Args:
        scenario: the loaded scenario.
        meshcat: a ``pydrake.geometry.Meshcat`` to draw in (optional; needed for recordings).
        cameras: add the stereo head and the RGBD camera (rendering happens only when an image
            port is evaluated, or at ``render_rate_hz`` if that is > 0).
        render_rate_hz: if > 0, a periodic event evaluates all camera images at this rate.
        coupled_jaws: couple the two jaws (q_left = q_right, a SAP coupler constraint) as the
            real PG 70's single drive does; a closing gripper then centres what it grasps.
    """

    def __init__(self, scenario: Scenario, meshcat: Meshcat | None = None, cameras: bool = True,
                 render_rate_hz: float = 0.0, coupled_jaws: bool = True):
        self.scenario = scenario
        self.meshcat = meshcat
        self._rng = np.random.default_rng(scenario.seed)
        builder = DiagramBuilder()
        config = MultibodyPlantConfig(time_step=scenario.time_step,
                                      discrete_contact_approximation="sap",
                                      contact_model=scenario.contact_model,
                                      sap_near_rigid_threshold=0.0)
        plant, scene_graph = AddMultibodyPlant(config, builder)
        self.plant: MultibodyPlant = plant
        self.scene_graph: SceneGraph = scene_graph
        parser = Parser(plant)
        self._add_robot(parser, plant)
        self.objects: dict[str, PlacedObject] = {}
        self._add_objects(parser, plant)
        self._set_gains(plant)
        if coupled_jaws:
            # The PG 70's jaws are driven by one motor through a rack and pinion: q_l = q_r.
            plant.AddCouplerConstraint(
                plant.GetJointByName("left_jaw_joint", self.gripper_instance),
                plant.GetJointByName("right_jaw_joint", self.gripper_instance), 1.0, 0.0)
        self.coupled_jaws = coupled_jaws
        plant.Finalize()
        filter_arm_collisions(plant, scene_graph, self.arm_instance, self.gripper_instance)
        self.q_home = np.deg2rad(np.asarray(scenario.arm_home_deg, float))
        self._build_controls(builder, plant)
        self._build_cameras(builder, scene_graph, cameras, render_rate_hz)
        self.visualizer = None
        if meshcat is not None:
            meshcat.SetCameraPose(np.array([1.1, 0.9, 0.75]), np.array([0.0, -0.1, 0.1]))
            meshcat.SetProperty("/Grid", "visible", False)
            self.visualizer = MeshcatVisualizer.AddToBuilder(
                builder, scene_graph, meshcat,
                MeshcatVisualizerParams(role=Role.kIllustration, prefix="station"))
        self.width_logger = LogVectorOutput(self._jaw_width.get_output_port(), builder,
                                            publish_period=0.01)
        self.diagram = builder.Build()
        self.diagram.set_name("oac_station")
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self._init_state()
        self.simulator.Initialize()
        self._ik = _IkHelper(scenario)

    # ---------------------------------------------------------------- building
    def _add_robot(self, parser: Parser, plant: MultibodyPlant) -> None:
        (self.table_instance,) = parser.AddModels(str(TABLE_SDF_PATH))  # static: welded to W
        (self.arm_instance,) = parser.AddModels(str(arm_model.ARM_SDF_PATH))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", self.arm_instance),
                         X_W_ARMBASE)
        (self.gripper_instance,) = parser.AddModels(str(pg70.PG70_SDF_PATH))
        plant.WeldFrames(plant.GetFrameByName("flange", self.arm_instance),
                         plant.GetFrameByName("pg70_body", self.gripper_instance))
        self.G_frame = plant.GetFrameByName("grasp_frame", self.gripper_instance)
        self.gripper_body = plant.GetBodyByName("pg70_body", self.gripper_instance)

    def _add_objects(self, parser: Parser, plant: MultibodyPlant) -> None:
        sc = self.scenario
        placed_xy: list[tuple[np.ndarray, float]] = []
        for o in sc.objects:
            if o.name in RESERVED_NAMES:
                raise ScenarioError(f"{sc.source}: object name '{o.name}' is reserved "
                                    f"({', '.join(sorted(RESERVED_NAMES))})")
        # objects with a position first, so free spots avoid them
        for o in sc.objects:
            spec = get_object(o.model) if o.model else mesh_object_spec(o.name, o.mesh)
            sdf = object_sdf(spec, model_name=o.name, scale=o.scale, color=o.color, mass=o.mass)
            (inst,) = parser.AddModelsFromString(sdf, "sdf")
            body = plant.GetBodyByName("body", inst)
            self.objects[o.name] = PlacedObject(o.name, spec, o.scale, RigidTransform(),
                                                int(body.index()), inst)
        lo_hi = {}
        for o in sc.objects:
            spec = self.objects[o.name].spec
            lo, hi = spec.bounds
            lo_hi[o.name] = (lo * o.scale, hi * o.scale)
        for o in sc.objects:
            if o.position is not None:
                lo, hi = lo_hi[o.name]
                placed_xy.append((np.asarray(o.position[:2], float),
                                  0.5 * float(np.linalg.norm((hi - lo)[:2]))))
        for o in sc.objects:
            lo, hi = lo_hi[o.name]
            R = RollPitchYaw(np.deg2rad(o.rpy_deg))
            if o.position is None:
                radius = 0.5 * float(np.linalg.norm((hi - lo)[:2]))
                xy = self._free_spot(radius, placed_xy, o.name)
                placed_xy.append((xy, radius))
                p = np.r_[xy, 0.0]
            else:
                p = np.asarray(o.position, float)
            X = RigidTransform(R, p + [0, 0, 0.0005])
            self.objects[o.name].X_WO0 = X
            plant.SetDefaultFloatingBaseBodyPose(plant.get_body(BodyIndex(self.objects[o.name].body_index)), X)

    def _free_spot(self, radius: float, placed, name: str) -> np.ndarray:
        """A random free (x, y) in the workspace in front of the arm, clear of placed objects."""
        for _ in range(2000):
            xy = np.array([self._rng.uniform(-0.25, 0.25), self._rng.uniform(-0.15, 0.22)])
            if all(np.linalg.norm(xy - c) > radius + r + 0.01 for c, r in placed):
                return xy
        raise ScenarioError(f"{self.scenario.source}: no free spot on the table for object "
                            f"'{name}'; give it a position")

    def _set_gains(self, plant: MultibodyPlant) -> None:
        for i, name in enumerate(arm_model.JOINT_NAMES):
            act = plant.GetJointActuatorByName(name, self.arm_instance)
            act.set_controller_gains(PdControllerGains(p=ARM_KP[i], d=ARM_KD[i]))
        for name in ("left_jaw_joint", "right_jaw_joint"):
            act = plant.GetJointActuatorByName(name, self.gripper_instance)
            act.set_controller_gains(PdControllerGains(p=JAW_KP, d=JAW_KD))

    def _build_controls(self, builder, plant) -> None:
        self._arm_source = builder.AddSystem(ArmTrajectorySource(self.q_home))
        self._arm_source.set_name("arm_trajectory")
        builder.Connect(self._arm_source.get_output_port(),
                        plant.get_desired_state_input_port(self.arm_instance))
        self._grip_source = builder.AddSystem(GripperCommandSource(pg70.MAX_OPENING))
        self._grip_source.set_name("gripper_command")
        builder.Connect(self._grip_source.get_output_port(),
                        plant.get_desired_state_input_port(self.gripper_instance))
        grav = builder.AddSystem(ArmGravityCompensation(plant, self.arm_instance))
        grav.set_name("arm_gravity_compensation")
        builder.Connect(plant.get_state_output_port(), grav.get_input_port(0))
        builder.Connect(grav.get_output_port(), plant.get_actuation_input_port(self.arm_instance))
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
        builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(self.gripper_instance))
        self._jaw_width = builder.AddSystem(JawWidth())
        self._jaw_width.set_name("jaw_width")
        builder.Connect(plant.get_state_output_port(self.gripper_instance),
                        self._jaw_width.get_input_port(0))
        builder.ExportOutput(self._jaw_width.get_output_port(), "gripper.width_measured")
        from pydrake.systems.primitives import Demultiplexer
        demux = builder.AddSystem(Demultiplexer([6, 6]))
        builder.Connect(plant.get_state_output_port(self.arm_instance), demux.get_input_port(0))
        builder.ExportOutput(demux.get_output_port(0), "arm.position_measured")
        X_BG = RigidTransform(pg70.X_BG())
        gp = builder.AddSystem(GripperPose(int(self.gripper_body.index()), X_BG))
        gp.set_name("gripper_pose")
        builder.Connect(plant.get_body_poses_output_port(), gp.get_input_port(0))
        builder.ExportOutput(gp.get_output_port(), "X_WG")
        builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
        builder.ExportOutput(plant.get_state_output_port(), "plant_state")

    def _build_cameras(self, builder, scene_graph, cameras: bool, render_rate_hz: float) -> None:
        sc = self.scenario
        self.cameras = cameras
        X_WH, X_WL, X_WR = stereo_poses(sc.stereo)
        info_s = camera_info(sc.stereo.camera)
        info_d = camera_info(sc.rgbd)
        X_WD = look_at(sc.rgbd.position, sc.rgbd.look_at, sc.rgbd.up)
        self.stereo_calibration = StereoCalibration(calibration_from(info_s, X_WL, "left"),
                                                    calibration_from(info_s, X_WR, "right"))
        self.rgbd_calibration = calibration_from(info_d, X_WD, "rgbd")
        self.X_WH = X_WH
        if not cameras:
            return
        scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
        qport = scene_graph.get_query_output_port()

        def sensor(name, info, cfg, X_WC):
            core = RenderCameraCore("vtk", info, ClippingRange(cfg.near, cfg.far), RigidTransform())
            s = RgbdSensor(parent_id=scene_graph.world_frame_id(), X_PB=RigidTransform(X_WC),
                           color_camera=ColorRenderCamera(core, False),
                           depth_camera=DepthRenderCamera(core, DepthRange(cfg.near * 1.01, cfg.far)))
            s.set_name(name)
            builder.AddSystem(s)
            builder.Connect(qport, s.query_object_input_port())
            return s

        left = sensor("left_camera", info_s, sc.stereo.camera, X_WL)
        right = sensor("right_camera", info_s, sc.stereo.camera, X_WR)
        rgbd = sensor("rgbd_camera", info_d, sc.rgbd, X_WD)
        builder.ExportOutput(left.color_image_output_port(), "left.rgb_image")
        builder.ExportOutput(right.color_image_output_port(), "right.rgb_image")
        builder.ExportOutput(rgbd.color_image_output_port(), "rgbd.rgb_image")
        builder.ExportOutput(rgbd.depth_image_32F_output_port(), "rgbd.depth_image")
        to_cloud = builder.AddSystem(DepthImageToPointCloud(
            info_d, PixelType.kDepth32F, 1.0, BaseField.kXYZs | BaseField.kRGBs))
        to_cloud.set_name("rgbd_point_cloud")
        builder.Connect(rgbd.depth_image_32F_output_port(), to_cloud.depth_image_input_port())
        builder.Connect(rgbd.color_image_output_port(), to_cloud.color_image_input_port())
        pose = builder.AddSystem(ConstantValueSource(AbstractValue.Make(RigidTransform(X_WD))))
        builder.Connect(pose.get_output_port(), to_cloud.camera_pose_input_port())
        builder.ExportOutput(to_cloud.point_cloud_output_port(), "rgbd.point_cloud_W")
        self.image_evaluator = None
        if render_rate_hz > 0:
            ports = [left.color_image_output_port(), right.color_image_output_port(),
                     rgbd.depth_image_32F_output_port()]
            ev = builder.AddSystem(PeriodicImageEvaluator(
                3, render_rate_hz, [p.Allocate() for p in ports]))
            ev.set_name("periodic_image_evaluator")
            for i, p in enumerate(ports):
                builder.Connect(p, ev.get_input_port(i))
            self.image_evaluator = ev

    def _init_state(self) -> None:
        plant, ctx = self.plant, self.plant_context
        plant.SetPositions(ctx, self.arm_instance, self.q_home)
        plant.SetPositions(ctx, self.gripper_instance, [pg70.MAX_OPENING / 2] * 2)
        arm_ctx = self._arm_source.GetMyMutableContextFromRoot(self.context)
        traj = PiecewisePolynomial.ZeroOrderHold([0.0, 1.0], np.c_[self.q_home, self.q_home])
        self._arm_source.set_trajectory(arm_ctx, traj)

    # ---------------------------------------------------------------- state & sensing
    @property
    def time(self) -> float:
        return float(self.context.get_time())

    @property
    def object_names(self) -> list[str]:
        return list(self.objects)

    def q_arm(self) -> np.ndarray:
        return self.plant.GetPositions(self.plant_context, self.arm_instance).copy()

    def X_WG(self) -> np.ndarray:
        return self.diagram.GetOutputPort("X_WG").Eval(self.context).GetAsMatrix4()

    def gripper_width(self) -> float:
        return float(self.diagram.GetOutputPort("gripper.width_measured").Eval(self.context)[0])

    def jaw_positions(self) -> np.ndarray:
        """(q_left, q_right) in metres: each jaw's travel from closed (proprioception)."""
        return self.plant.GetPositions(self.plant_context, self.gripper_instance).copy()

    def collisions(self, q_arm: np.ndarray, jaw_opening: float | None = None,
                   margin: float = 0.0) -> list[tuple[str, str]]:
        """Body pairs of the robot in collision with the table, the floor or itself at arm joints
        ``q_arm`` (objects are not included), or closer than ``margin``; empty if free."""
        w = self.gripper_width() if jaw_opening is None else float(jaw_opening)
        return self._ik.collisions(np.asarray(q_arm, float), w, margin)

    def X_WO(self, name: str) -> np.ndarray:
        obj = self._object(name)
        body = self.plant.get_body(BodyIndex(obj.body_index))
        return self.plant.EvalBodyPoseInWorld(self.plant_context, body).GetAsMatrix4()

    def set_object_pose(self, name: str, X_WO: np.ndarray) -> None:
        """Teleport an object (e.g. to randomise a scene between episodes)."""
        obj = self._object(name)
        self.plant.SetFloatingBaseBodyPoseInWorldFrame(self.plant_context, self.plant.get_body(BodyIndex(obj.body_index)),
                                   RigidTransform(np.asarray(X_WO)))
        self.plant.SetFreeBodySpatialVelocity(self.plant_context,
                                              self.plant.get_body(BodyIndex(obj.body_index)),
                                              _zero_spatial_velocity())

    def object_mesh_W(self, name: str):
        """Ground-truth surface of object ``name`` (trimesh) at its current pose in W."""
        obj = self._object(name)
        m = object_mesh(obj.spec, obj.scale)
        m.apply_transform(self.X_WO(name))
        return m

    def scene_meshes_W(self) -> list:
        """Every perceived geometry (objects, table, robot) as a trimesh in W at the current
        state (ground truth for perception accuracy)."""
        from oac_drake.systems.stereo_primitives import scene_surface_meshes

        return scene_surface_meshes(self.scene_graph, self.context)

    def object_spec(self, name: str) -> ObjectSpec:
        return self._object(name).spec

    def _object(self, name: str) -> PlacedObject:
        if name not in self.objects:
            raise ScenarioError(f"no object named '{name}' in {self.scenario.source}; "
                                f"objects: {', '.join(self.objects) or '(none)'}")
        return self.objects[name]

    def _require_cameras(self):
        if not self.cameras:
            raise ScenarioError("this Station was built with cameras=False")

    def render_stereo(self) -> tuple[np.ndarray, np.ndarray]:
        """The stereo pair at the current state: two (H, W, 3) uint8 RGB images."""
        self._require_cameras()
        left = self.diagram.GetOutputPort("left.rgb_image").Eval(self.context)
        right = self.diagram.GetOutputPort("right.rgb_image").Eval(self.context)
        return np.array(left.data[:, :, :3]), np.array(right.data[:, :, :3])

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        """RGBD camera: colour (H, W, 3) uint8 and depth (H, W) float32 metres (inf = nothing)."""
        self._require_cameras()
        rgb = self.diagram.GetOutputPort("rgbd.rgb_image").Eval(self.context)
        return np.array(rgb.data[:, :, :3]), self.render_depth()

    def render_depth(self) -> np.ndarray:
        self._require_cameras()
        d = self.diagram.GetOutputPort("rgbd.depth_image").Eval(self.context)
        return np.array(d.data[:, :, 0], dtype=np.float32)

    def point_cloud_W(self) -> tuple[np.ndarray, np.ndarray]:
        """The RGBD camera's point cloud in W: xyz (N, 3) and rgb (N, 3) uint8, finite points only."""
        self._require_cameras()
        pc = self.diagram.GetOutputPort("rgbd.point_cloud_W").Eval(self.context)
        xyz = pc.xyzs().T.copy()
        rgb = pc.rgbs().T.copy()
        ok = np.all(np.isfinite(xyz), axis=1)
        return xyz[ok], rgb[ok]

    # ---------------------------------------------------------------- motion
    def solve_ik(self, X_WG, q_seed: np.ndarray | None = None, *, position_tol: float = 5e-4,
                 angle_tol_deg: float = 0.5, check_collision: bool = True,
                 jaw_opening: float | None = None) -> np.ndarray:
        """Arm joint angles (6,) that put the grasp frame G at ``X_WG`` (4×4 or RigidTransform).

        Avoids collisions with the table/floor and the arm itself; raises :class:`IkError`
        (naming the pose) if no solution is found.
        """
        seed = self.q_arm() if q_seed is None else np.asarray(q_seed, float)
        w = self.gripper_width() if jaw_opening is None else jaw_opening
        return self._ik.solve(X_WG, seed, self.q_home, position_tol=position_tol,
                              angle_tol_deg=angle_tol_deg, check_collision=check_collision,
                              jaw_opening=w)

    def _commanded_q(self) -> np.ndarray:
        ctx = self._arm_source.GetMyContextFromRoot(self.context)
        traj = self._arm_source.trajectory(ctx)
        return traj.value(min(self.time, traj.end_time())).ravel()

    def _duration(self, q0, q1, speed_scale=0.35) -> float:
        dq = np.abs(np.asarray(q1) - np.asarray(q0))
        return float(max(0.4, np.max(dq / (arm_model.VELOCITY_LIMITS * speed_scale)) * 1.5))

    def execute_joint_path(self, qs: list[np.ndarray], times: list[float], settle: float = 0.25,
                           monitor=None) -> None:
        """Track the cubic through joint knots ``qs`` at relative ``times`` (first = now)."""
        t0 = self.time
        Q = np.column_stack(qs)
        T = t0 + np.asarray(times, float)
        zeros = np.zeros(6)
        traj = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(T, Q, zeros, zeros)
        self._arm_source.set_trajectory(self._arm_source.GetMyMutableContextFromRoot(self.context),
                                        traj)
        self.advance(T[-1] - t0 + settle, monitor=monitor)

    def move_joints(self, q: np.ndarray, duration: float | None = None, **kw) -> None:
        q0 = self._commanded_q()
        d = self._duration(q0, q) if duration is None else float(duration)
        self.execute_joint_path([q0, np.asarray(q, float)], [0.0, d], **kw)

    def move_to(self, X_WG, duration: float | None = None, **kw) -> np.ndarray:
        """Joint-space move to the IK solution of ``X_WG``; returns the target joints."""
        q = self.solve_ik(X_WG, self._commanded_q())
        self.move_joints(q, duration, **kw)
        return q

    def plan_linear(self, X_WG_target, steps: int | None = None, speed: float = 0.08):
        """IK waypoints of a straight-line motion of G from the commanded pose to the target
        (position interpolated, orientation slerped); returns (qs, times)."""
        q0 = self._commanded_q()
        X0 = self._ik.fk(q0)
        X1 = RigidTransform(np.asarray(X_WG_target)) if not isinstance(X_WG_target, RigidTransform) \
            else X_WG_target
        dist = float(np.linalg.norm(X1.translation() - X0.translation()))
        n = steps or max(2, int(np.ceil(dist / 0.02)))
        qs, q = [q0], q0
        R0 = X0.rotation().ToQuaternion()
        R1 = X1.rotation().ToQuaternion()
        for k in range(1, n + 1):
            s = k / n
            p = (1 - s) * X0.translation() + s * X1.translation()
            R = RotationMatrix(R0.slerp(s, R1))
            q = self.solve_ik(RigidTransform(R, p), q)
            qs.append(q)
        d = max(0.3, dist / speed)
        return qs, list(np.linspace(0, d, n + 1))

    def move_linear(self, X_WG_target, speed: float = 0.08, **kw) -> None:
        qs, ts = self.plan_linear(X_WG_target, speed=speed)
        self.execute_joint_path(qs, ts, **kw)

    def set_gripper(self, width: float) -> None:
        self._grip_source.set_width(self._grip_source.GetMyMutableContextFromRoot(self.context),
                                    float(width))

    def open_gripper(self, width: float = pg70.MAX_OPENING, duration: float = 0.5) -> float:
        self.set_gripper(width)
        self.advance(duration)
        return self.gripper_width()

    def close_gripper(self, max_duration: float = 1.0) -> float:
        """Close with the force limit until the jaws stop; returns the measured width (m)."""
        self.set_gripper(0.0)
        t_end = self.time + max_duration
        last = self.gripper_width()
        self.advance(0.15)
        while self.time < t_end:
            self.advance(0.05)
            w = self.gripper_width()
            if abs(w - last) < 1e-4:
                break
            last = w
        return self.gripper_width()

    def lift(self, dz: float = 0.1, speed: float = 0.08) -> None:
        X = self._ik.fk(self._commanded_q())
        target = RigidTransform(X.rotation(), X.translation() + [0, 0, dz])
        self.move_linear(target, speed=speed)

    def advance(self, dt: float, monitor=None) -> None:
        """Simulate ``dt`` seconds; ``monitor(station)`` is called every 0.1 s if given."""
        t_end = self.time + float(dt)
        if monitor is None:
            self.simulator.AdvanceTo(t_end)
            return
        while self.time < t_end - 1e-9:
            self.simulator.AdvanceTo(min(t_end, self.time + 0.1))
            monitor(self)

    # ---------------------------------------------------------------- meshcat
    def start_recording(self) -> None:
        if self.visualizer is None:
            raise ScenarioError("no Meshcat: build the Station with meshcat=Meshcat() to record")
        self.visualizer.StartRecording(False)

    def save_html(self, path: str | Path) -> Path:
        """Publish the recording (if one is running) and write Meshcat's self-contained HTML."""
        if self.visualizer is None:
            raise ScenarioError("no Meshcat: build the Station with meshcat=Meshcat() to save HTML")
        self.visualizer.StopRecording()
        self.visualizer.PublishRecording()
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(self.meshcat.StaticHtml())
        return p


def _zero_spatial_velocity():
    from pydrake.multibody.math import SpatialVelocity
    return SpatialVelocity(np.zeros(3), np.zeros(3))


class _IkHelper:
    """Inverse kinematics on a robot-only plant (arm + PG 70 + table) with collision checks."""

    def __init__(self, scenario: Scenario):
        builder = DiagramBuilder()
        plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
        parser = Parser(plant)
        parser.AddModels(str(TABLE_SDF_PATH))  # static model: welded to W
        arm = parser.AddModels(str(arm_model.ARM_SDF_PATH))[0]
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm), X_W_ARMBASE)
        grip = parser.AddModels(str(pg70.PG70_SDF_PATH))[0]
        plant.WeldFrames(plant.GetFrameByName("flange", arm), plant.GetFrameByName("pg70_body", grip))
        plant.Finalize()
        self.plant, self.sg, self.arm, self.grip = plant, sg, arm, grip
        filter_arm_collisions(plant, sg, arm, grip)   # the same filters as the station
        self.diagram = builder.Build()
        self.ctx = self.diagram.CreateDefaultContext()
        self.pctx = plant.GetMyMutableContextFromRoot(self.ctx)
        self.sgctx = sg.GetMyContextFromRoot(self.ctx)
        self.G = plant.GetFrameByName("grasp_frame", grip)
        self.lower = np.deg2rad(arm_model.JOINT_LIMITS_DEG[:, 0])
        self.upper = np.deg2rad(arm_model.JOINT_LIMITS_DEG[:, 1])
        self.rng = np.random.default_rng(scenario.seed + 1)

    def _set(self, q_arm, jaw_opening):
        self.plant.SetPositions(self.pctx, self.arm, q_arm)
        self.plant.SetPositions(self.pctx, self.grip, [jaw_opening / 2] * 2)

    def fk(self, q_arm, jaw_opening: float = 0.0) -> RigidTransform:
        self._set(q_arm, jaw_opening)
        return self.plant.CalcRelativeTransform(self.pctx, self.plant.world_frame(), self.G)

    def collisions(self, q_arm, jaw_opening: float, margin: float = 0.0) -> list[tuple[str, str]]:
        """Pairs of bodies in collision (penetration, or closer than ``margin``) at ``q_arm``."""
        self._set(q_arm, jaw_opening)
        qo = self.sg.get_query_output_port().Eval(self.sgctx)
        insp = qo.inspector()
        out = []
        for pair in qo.ComputeSignedDistancePairwiseClosestPoints(max_distance=margin + 1e-6):
            if pair.distance < margin:
                a = self.plant.GetBodyFromFrameId(insp.GetFrameId(pair.id_A)).name()
                b = self.plant.GetBodyFromFrameId(insp.GetFrameId(pair.id_B)).name()
                out.append((a, b))
        return out

    def solve(self, X_WG, q_seed, q_home, *, position_tol, angle_tol_deg, check_collision,
              jaw_opening, restarts: int = 6) -> np.ndarray:
        X = X_WG if isinstance(X_WG, RigidTransform) else RigidTransform(np.asarray(X_WG, float))
        p = X.translation()
        if not np.all(np.isfinite(X.GetAsMatrix4())):
            raise IkError(f"solve_ik: target pose is not finite: {X.GetAsMatrix4()}")
        # quick reach test: wrist centre farther than the arm can stretch
        shoulder = X_W_ARMBASE.translation() + [0, 0, arm_model.SHOULDER_HEIGHT]
        flange = p - X.rotation().matrix()[:, 2] * pg70.FLANGE_TO_GRASP
        wrist = flange - X.rotation().matrix()[:, 2] * arm_model.WRIST_TO_FLANGE
        if np.linalg.norm(wrist - shoulder) > arm_model.UPPER_ARM + arm_model.FOREARM + 1e-3:
            raise IkError(f"solve_ik: gripper pose at p_WG = {np.round(p, 3).tolist()} is out of "
                          f"reach (wrist centre {np.linalg.norm(wrist - shoulder):.3f} m from the "
                          f"shoulder; the arm reaches {arm_model.UPPER_ARM + arm_model.FOREARM:.2f} m)")
        seeds = [np.asarray(q_seed, float), np.asarray(q_home, float)]
        seeds += [self.rng.uniform(self.lower * 0.8, self.upper * 0.8) for _ in range(restarts)]
        best, best_cost, reason = None, np.inf, "no solver result"
        for k, seed in enumerate(seeds):
            q, ok = self._solve_once(X, seed, q_seed, position_tol, angle_tol_deg, jaw_opening,
                                     min_distance=(0.003 if k >= 2 and check_collision else None))
            if not ok:
                reason = "the solver found no joint angles meeting the pose"
                continue
            if check_collision:
                col = self.collisions(q, jaw_opening)
                if col:
                    reason = f"every solution collides ({col[0][0]} with {col[0][1]})"
                    continue
            cost = float(np.sum((q - q_seed) ** 2))
            if cost < best_cost:
                best, best_cost = q, cost
            if k == 0 or cost < 0.5:
                break
        if best is None:
            raise IkError(f"solve_ik: no collision-free solution for p_WG = "
                          f"{np.round(p, 3).tolist()}, rpy = "
                          f"{np.round(np.rad2deg(RollPitchYaw(X.rotation()).vector()), 1).tolist()} deg: "
                          f"{reason}")
        return best

    def _solve_once(self, X, seed, q_nominal, position_tol, angle_tol_deg, jaw_opening,
                    min_distance=None):
        plant = self.plant
        self._set(seed, jaw_opening)
        ik = InverseKinematics(plant, self.pctx, with_joint_limits=True)
        p = X.translation()
        tol = np.full(3, position_tol)
        ik.AddPositionConstraint(self.G, np.zeros(3), plant.world_frame(), p - tol, p + tol)
        ik.AddOrientationConstraint(plant.world_frame(), X.rotation(), self.G, RotationMatrix(),
                                    np.deg2rad(angle_tol_deg))
        if min_distance is not None:
            ik.AddMinimumDistanceLowerBoundConstraint(min_distance, 0.02)
        prog = ik.get_mutable_prog()
        qv = ik.q()
        arm_idx = [plant.GetJointByName(n, self.arm).position_start() for n in arm_model.JOINT_NAMES]
        jaw_idx = [plant.GetJointByName(n, self.grip).position_start()
                   for n in ("left_jaw_joint", "right_jaw_joint")]
        for i in jaw_idx:
            prog.AddBoundingBoxConstraint(jaw_opening / 2, jaw_opening / 2, qv[i])
        q_full0 = plant.GetPositions(self.pctx).copy()
        prog.AddQuadraticErrorCost(np.eye(6) * 0.1, np.asarray(q_nominal, float), qv[arm_idx])
        prog.SetInitialGuess(qv, q_full0)
        result = Solve(prog)
        q = result.GetSolution(qv)[arm_idx]
        if not result.is_success():
            return q, False
        err = self.fk(q, jaw_opening)
        if np.linalg.norm(err.translation() - p) > max(2 * position_tol, 1e-3):
            return q, False
        return q, True


def grasp_pose_top_down(p_WG, closing_axis_W) -> np.ndarray:
    """X_WG for a vertical top-down grasp at ``p_WG`` closing along the horizontal
    ``closing_axis_W``: z_G = -z_W, y_G = closing axis (projected to horizontal)."""
    y = np.asarray(closing_axis_W, float).copy()
    y[2] = 0.0
    if np.linalg.norm(y) < 1e-9:
        raise IkError("grasp_pose_top_down: closing axis must have a horizontal component")
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, -1.0])
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.c_[x, y, z]
    T[:3, 3] = p_WG
    return T
