"""The OAC diagram: the station and every module of the five papers as one Drake ``Diagram``.

:func:`build_oac_diagram` returns an :class:`OacDiagram` whose ``.diagram`` holds, with these
subsystem names, the ``station`` (:func:`~oac_drake.station.builder.build_station`), the
``frame_grabber`` (cameras sampled at a frame rate), ``stereo_primitives`` (paper E §2),
``ega_proposer`` (E §3), ``grasp_success_monitor`` (E §3.1), ``accumulator`` (E §4),
``mvbb_planner`` (paper C, on the born model), ``gaze_controller`` (paper B, NIM-CLASS^TD),
``gng_memory`` (paper D), ``pose_estimator`` (paper A) and the ``oac_supervisor`` that sequences
them, all connected through ports::

    station cameras ─► frame_grabber ─► stereo_primitives ─► ega_proposer ─► oac_supervisor
    station jaw width ─► grasp_success_monitor ─► oac_supervisor
    stereo_primitives + frame_grabber (X_WG, width) ─► accumulator ─► oac_supervisor
    accumulator (object_model_O) ─► mvbb_planner
    frame + mvbb_planner + supervisor (learning: the born model) ─► object_memory (knowledge base)
    frame + stereo_primitives + object_memory + supervisor (attention) ─► attention
    attention (masked region) ─► gaze_controller (NIM-CLASS^TD), gng_memory (GNG recall)
    attention (the region's primitives, the object's pose model) ─► pose_estimator
    oac_supervisor ─► station (arm.desired_state, gripper.width_command), grab_request, ...

Time advances only inside a ``Simulator``::

    from pydrake.systems.analysis import Simulator
    from oac_drake import build_oac_diagram, load_scenario
    oac = build_oac_diagram(load_scenario("simple_plane"))
    sim = Simulator(oac.diagram); sim.AdvanceTo(60.0)
    oac.mode(sim.get_context()), oac.objects_born(sim.get_context())   # 'born', 1

The diagram exports ``mode`` and ``objects_born`` (the supervisor's) and the station's sensor
outputs. To add a system of your own, either put ``oac.diagram`` into a bigger diagram and use
its exported ports, or call :func:`add_oac_systems` on your own ``DiagramBuilder``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder

from oac_drake.grasping.mvbb_pipeline import MvbbParams
from oac_drake.scenario import Scenario
from oac_drake.station.builder import StationInfo, build_station
from oac_drake.station.planning import IkFeasibility
from oac_drake.systems.supervisor import OacSupervisor, SupervisorConfig

SUBSYSTEMS = ("station", "frame_grabber", "stereo_primitives", "ega_proposer",
              "grasp_success_monitor", "accumulator", "mvbb_planner", "object_memory",
              "attention", "gaze_controller", "gng_memory", "pose_estimator", "oac_supervisor")
STATION_OUTPUTS = ("left.rgb_image", "right.rgb_image", "rgbd.rgb_image", "rgbd.depth_image",
                   "rgbd.point_cloud_W", "gripper.width_measured", "arm.position_measured",
                   "X_WG", "query_object", "body_poses", "plant_state")


@dataclass
class OacSystems:
    """Handles of the systems :func:`add_oac_systems` added to a builder (by subsystem name)."""

    info: StationInfo
    systems: dict = field(default_factory=dict)
    meshcat: Meshcat | None = None

    def __getitem__(self, name: str):
        return self.systems[name]

    @property
    def station(self) -> Diagram:
        return self.systems["station"]

    @property
    def supervisor(self) -> OacSupervisor:
        return self.systems["oac_supervisor"]


def add_oac_systems(builder: DiagramBuilder, scenario: Scenario, *,
                    config: SupervisorConfig | None = None, meshcat: Meshcat | None = None,
                    frame_period: float = 0.05, grasp_candidates=None, knowledge=None,
                    progress: Callable[[str], None] | None = None) -> OacSystems:
    """Add the station and the OAC systems (named as in :data:`SUBSYSTEMS`) to ``builder`` and
    connect them; returns their handles. ``frame_period``: the frame grabber's period (s);
    ``grasp_candidates``: :class:`~oac_drake.grasping.ega.Egas` fed to the supervisor's
    ``grasp_candidates`` input (used with ``config.grasp_source="given"``); ``knowledge``: the
    object memory's initial :class:`~oac_drake.cognition.knowledge.KnowledgeBase` (e.g. loaded from a
    directory)."""
    from oac_drake.cognition.knowledge import default_nim_feature_params
    from oac_drake.systems.attention import AttentionWindow
    from oac_drake.systems.object_memory import ObjectMemory
    from oac_drake.systems.accumulator import Accumulator
    from oac_drake.systems.ega_proposer import EgaProposer
    from oac_drake.systems.frame_grabber import FrameGrabber
    from oac_drake.systems.gaze_controller import GazeController
    from oac_drake.systems.gng_memory import GngMemory
    from oac_drake.systems.grasp_success_monitor import GraspSuccessMonitor
    from oac_drake.systems.mvbb_planner import MvbbPlanner
    from oac_drake.systems.pose_estimator import PoseEstimator
    from oac_drake.systems.stereo_primitives import StereoPrimitiveExtractor

    cfg = config or SupervisorConfig()
    station_diagram, info = build_station(scenario, meshcat=meshcat, cameras=True)
    S = OacSystems(info=info, meshcat=meshcat)
    add = lambda name, system: S.systems.setdefault(name, builder.AddNamedSystem(name, system))
    st = add("station", station_diagram)
    stereo = info.stereo
    grab = add("frame_grabber", FrameGrabber(stereo.left.width, stereo.left.height,
                                             period=frame_period))
    extractor = add("stereo_primitives", StereoPrimitiveExtractor(stereo))
    feas = IkFeasibility(info.ik, info.q_home, cfg.pregrasp_distance, cfg.side_pregrasp_distance)
    proposer = add("ega_proposer", EgaProposer(stereo, cfg.proposal, feas.reachable,
                                               feas.self_collision_free, cfg.max_ik_checks))
    monitor = add("grasp_success_monitor", GraspSuccessMonitor(cfg.rules))
    acc = add("accumulator", Accumulator(stereo, cfg.accumulation, frame_period=cfg.period,
                                         min_observations=cfg.model_min_observations,
                                         offset=0.001))
    mvbb = add("mvbb_planner", MvbbPlanner(MvbbParams(table_z=None), source="model"))
    memory = add("object_memory", ObjectMemory(stereo, knowledge, period=cfg.period))
    attention = add("attention", AttentionWindow(stereo))
    gaze = add("gaze_controller", GazeController(None, default_nim_feature_params(),
                                                 top_down=True, period=cfg.saccade_period,
                                                 seed=scenario.seed, max_classes=16))
    gng = add("gng_memory", GngMemory())
    pose = add("pose_estimator", PoseEstimator(None, refine_planar=True))
    sup = add("oac_supervisor", OacSupervisor(info.ik, info.q_home, stereo, cfg, progress))

    c = builder.Connect
    for name in ("left.rgb_image", "right.rgb_image", "X_WG", "gripper.width_measured",
                 "gripper.jaw_positions"):
        c(st.GetOutputPort(name), grab.GetInputPort(name))
    c(sup.GetOutputPort("grab_request"), grab.GetInputPort("grab_request"))
    c(grab.GetOutputPort("left.rgb_image"), extractor.GetInputPort("left_color_image"))
    c(grab.GetOutputPort("right.rgb_image"), extractor.GetInputPort("right_color_image"))
    c(extractor.GetOutputPort("primitives_3d_W"), proposer.GetInputPort("primitives_3d_W"))
    c(proposer.GetOutputPort("proposal"), sup.GetInputPort("proposal"))
    for name in ("primitives_2d_left", "primitives_2d_right"):
        c(extractor.GetOutputPort(name), sup.GetInputPort(name))
        c(extractor.GetOutputPort(name), acc.GetInputPort(name))
    c(extractor.GetOutputPort("primitives_3d_W"), acc.GetInputPort("primitives_3d_W"))
    c(st.GetOutputPort("gripper.width_measured"), monitor.GetInputPort("gripper.width_measured"))
    c(sup.GetOutputPort("ega_type"), monitor.GetInputPort("ega_type"))
    for name in ("grasp_outcome", "width_settled", "width_trace"):
        c(monitor.GetOutputPort(name), sup.GetInputPort(name))
    for name in ("X_WG", "gripper.width_measured", "jaw_offset", "frame_id"):
        c(grab.GetOutputPort(name), acc.GetInputPort(name))
    c(sup.GetOutputPort("accumulation_session"), acc.GetInputPort("session"))
    c(acc.GetOutputPort("accumulation_state"), sup.GetInputPort("accumulation_state"))
    c(acc.GetOutputPort("reports"), sup.GetInputPort("accumulation_reports"))
    c(acc.GetOutputPort("object_model_O"), mvbb.GetInputPort("object_model_O"))
    # the object memory learns from the frames, the accumulation and the boxes
    c(grab.GetOutputPort("frame"), memory.GetInputPort("frame"))
    c(mvbb.GetOutputPort("box_tree_O"), memory.GetInputPort("box_tree_O"))
    c(mvbb.GetOutputPort("box_grasps_O"), memory.GetInputPort("box_grasps_O"))
    c(sup.GetOutputPort("learning"), memory.GetInputPort("learning"))
    c(memory.GetOutputPort("knowledge"), sup.GetInputPort("knowledge"))
    c(memory.GetOutputPort("view_memory"), gng.GetInputPort("view_memory"))
    c(memory.GetOutputPort("nim_memory"), gaze.GetInputPort("nim_memory"))
    # attention: one object hypothesis of the held frame, for recognition and pose
    c(grab.GetOutputPort("frame"), attention.GetInputPort("frame"))
    c(extractor.GetOutputPort("primitives_3d_W"), attention.GetInputPort("primitives_3d_W"))
    c(memory.GetOutputPort("knowledge"), attention.GetInputPort("knowledge"))
    c(sup.GetOutputPort("attention"), attention.GetInputPort("attention"))
    c(attention.GetOutputPort("color_image"), gaze.GetInputPort("color_image"))
    c(attention.GetOutputPort("color_image"), gng.GetInputPort("color_image"))
    c(attention.GetOutputPort("primitives_3d_W"), pose.GetInputPort("primitives_3d_W"))
    c(attention.GetOutputPort("pose_model"), pose.GetInputPort("pose_model"))
    c(attention.GetOutputPort("points_W"), pose.GetInputPort("extent_points_W"))
    c(extractor.GetOutputPort("primitives_3d_W"), sup.GetInputPort("primitives_3d_W"))
    c(st.GetOutputPort("rgbd.point_cloud_W"), sup.GetInputPort("rgbd.point_cloud_W"))
    c(gaze.GetOutputPort("gaze_state"), sup.GetInputPort("gaze_state"))
    c(gng.GetOutputPort("candidates"), sup.GetInputPort("gng_candidates"))
    c(pose.GetOutputPort("X_WO"), sup.GetInputPort("X_WO"))
    c(pose.GetOutputPort("spread"), sup.GetInputPort("pose_spread"))
    c(grab.GetOutputPort("frame"), sup.GetInputPort("frame"))
    c(st.GetOutputPort("gripper.width_measured"), sup.GetInputPort("gripper.width_measured"))
    c(sup.GetOutputPort("arm.desired_state"), st.GetInputPort("arm.desired_state"))
    c(sup.GetOutputPort("gripper.width_command"), st.GetInputPort("gripper.width_command"))
    if grasp_candidates is not None:
        from pydrake.common.value import AbstractValue
        from pydrake.systems.primitives import ConstantValueSource

        src = add("grasp_candidates", ConstantValueSource(AbstractValue.Make(grasp_candidates)))
        c(src.get_output_port(), sup.GetInputPort("grasp_candidates"))
    if meshcat is not None:
        from oac_drake.systems.oac_visualizer import OacVisualizer

        vis = add("oac_visualizer", OacVisualizer(meshcat))
        c(extractor.GetOutputPort("primitives_3d_W"), vis.GetInputPort("primitives_3d_W"))
        c(sup.GetOutputPort("egas_W"), vis.GetInputPort("egas_W"))
        c(acc.GetOutputPort("object_model_O"), vis.GetInputPort("object_model_O"))
        c(st.GetOutputPort("X_WG"), vis.GetInputPort("X_WG"))
    return S


@dataclass
class OacDiagram:
    """The built OAC diagram (:func:`build_oac_diagram`): ``diagram`` plus handles."""

    diagram: Diagram
    systems: OacSystems
    scenario: Scenario

    @property
    def info(self) -> StationInfo:
        return self.systems.info

    @property
    def station(self) -> Diagram:
        return self.systems.station

    @property
    def supervisor(self) -> OacSupervisor:
        return self.systems.supervisor

    @property
    def meshcat(self) -> Meshcat | None:
        return self.systems.meshcat

    def subsystem_context(self, name: str, root_context):
        return self.diagram.GetSubsystemByName(name).GetMyContextFromRoot(root_context)

    def mode(self, root_context) -> str:
        return self.diagram.GetOutputPort("mode").Eval(root_context)

    def objects_born(self, root_context) -> int:
        return int(self.diagram.GetOutputPort("objects_born").Eval(root_context)[0])

    def episode(self, root_context):
        """The supervisor's state: mode, observations, attempts, the born object, ..."""
        return self.supervisor.state(self.subsystem_context("oac_supervisor", root_context))

    def knowledge(self, root_context):
        """The object memory's knowledge base now."""
        m = self.diagram.GetSubsystemByName("object_memory")
        return m.knowledge(m.GetMyContextFromRoot(root_context))

    def accumulator_state(self, root_context):
        acc = self.diagram.GetSubsystemByName("accumulator")
        return acc.accumulation_state(acc.GetMyContextFromRoot(root_context))

    def accumulator_reports(self, root_context) -> tuple:
        acc = self.diagram.GetSubsystemByName("accumulator")
        return acc.reports(acc.GetMyContextFromRoot(root_context))

    def logger(self):
        """The evaluation logger (``evaluation_logger=True``), else None."""
        return self.systems.systems.get("ground_truth_logger")

    def ground_truth(self):
        """Evaluation only: :class:`~oac_drake.station.ground_truth.GroundTruth`."""
        from oac_drake.station.ground_truth import GroundTruth

        return GroundTruth(self.station, self.scenario)

    def visualizer(self):
        """The station's ``MeshcatVisualizer`` (None without Meshcat)."""
        if self.meshcat is None:
            return None
        return self.station.GetSubsystemByName("meshcat_visualizer")


def build_oac_diagram(scenario: Scenario, *, config: SupervisorConfig | None = None,
                      meshcat: Meshcat | None = None, frame_period: float = 0.05,
                      grasp_candidates=None, knowledge=None, evaluation_logger: bool = False,
                      progress: Callable[[str], None] | None = None) -> OacDiagram:
    """The whole OAC diagram of ``scenario`` (see the module docstring); ``config`` is the
    supervisor's :class:`~oac_drake.systems.supervisor.SupervisorConfig`, ``progress`` a
    ``callable(str)`` told of its decisions. ``evaluation_logger`` adds a
    :class:`~oac_drake.station.ground_truth.StationLogger` named ``ground_truth_logger``
    (true object positions, X_WG, jaw width every 20 ms) for evaluation code."""
    builder = DiagramBuilder()
    S = add_oac_systems(builder, scenario, config=config, meshcat=meshcat,
                        frame_period=frame_period, grasp_candidates=grasp_candidates,
                        knowledge=knowledge, progress=progress)
    if evaluation_logger:
        from oac_drake.station.ground_truth import GroundTruth, StationLogger

        log = builder.AddNamedSystem("ground_truth_logger", StationLogger(
            GroundTruth(S.station, scenario)))
        for name in ("body_poses", "X_WG", "gripper.width_measured"):
            builder.Connect(S.station.GetOutputPort(name), log.GetInputPort(name))
        S.systems["ground_truth_logger"] = log
    builder.ExportOutput(S.supervisor.GetOutputPort("mode"), "mode")
    builder.ExportOutput(S.supervisor.GetOutputPort("objects_born"), "objects_born")
    for name in STATION_OUTPUTS:
        builder.ExportOutput(S.station.GetOutputPort(name), name)
    diagram = builder.Build()
    diagram.set_name("oac_diagram")
    return OacDiagram(diagram, S, scenario)
