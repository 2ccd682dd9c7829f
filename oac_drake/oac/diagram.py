"""The OAC diagram: the station and every module of the five papers as one Drake ``Diagram``.

:func:`build_oac_diagram` returns an :class:`OacDiagram` whose ``.diagram`` holds, with these
subsystem names (:data:`SUBSYSTEMS`), the ``station``
(:func:`~oac_drake.station.builder.build_station`), the ``frame_grabber`` (cameras sampled on
request), ``stereo_primitives`` (paper E §2), ``ega_proposer`` (E §3), ``grasp_success_monitor``
(E §3.1: the success and slip rules), ``accumulator`` (E §4), ``mvbb_planner`` (paper C, on the
born model), ``object_memory`` (the knowledge base), ``scene_segmenter``, ``attention``,
``gaze_controller`` (paper B, NIM-CLASS^TD), ``gng_memory`` (paper D), ``pose_estimator``
(paper A), the ``recogniser``, the ``task_planner`` (PDDL), the ``grasp_executor`` (the reflex's
motion; the arm's only commander), the ``birth_sequencer`` (present/rotate/capture) and the
``task_sequencer`` (birth / explore, or recognise: it asks the others for one action at a
time), all connected through ports::

    station cameras ─► frame_grabber ─► stereo_primitives ─► ega_proposer ─► task_sequencer
    task_sequencer ─► grasp_executor (grasp / place / release) ─► station arm and gripper
    station jaw width ─► grasp_success_monitor (grasp_outcome, holding) ─► grasp_executor
    task_sequencer ─► birth_sequencer ─► grasp_executor (moves), accumulator (session)
    stereo_primitives + frame_grabber ─► accumulator (object_model_O) ─► birth_sequencer
    accumulator ─► mvbb_planner ─► object_memory ◄─ task_sequencer (learning)
    frame + primitives + RGBD ─► scene_segmenter ─► recogniser ─► attention
    attention ─► gaze_controller, gng_memory, pose_estimator ─► recogniser ─► task_sequencer
    task_sequencer ─► task_planner ─► task_sequencer

Time advances only inside a ``Simulator``::

    from oac_drake import build_oac_diagram, load_scenario
    from oac_drake.oac.episode import simulate_episode
    oac = build_oac_diagram(load_scenario("simple_plane"))
    sim, result = simulate_episode(oac, 120.0)      # stops at a terminal mode
    oac.mode(sim.get_context()), oac.objects_born(sim.get_context())   # 'born', 1

The diagram exports ``mode`` and ``objects_born`` (the task sequencer's) and the station's
sensor outputs. To add a system of your own, either put ``oac.diagram`` into a bigger diagram and
use its exported ports, or call :func:`add_oac_systems` on your own ``DiagramBuilder``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder

from oac_drake.grasping.mvbb_pipeline import MvbbParams
from oac_drake.oac.config import OacConfig
from oac_drake.scenario import Scenario
from oac_drake.station.builder import StationInfo, build_station

SUBSYSTEMS = ("station", "frame_grabber", "stereo_primitives", "ega_proposer",
              "grasp_success_monitor", "accumulator", "mvbb_planner", "object_memory",
              "scene_segmenter", "attention", "gaze_controller", "gng_memory", "pose_estimator",
              "recogniser", "task_planner", "grasp_executor", "birth_sequencer",
              "task_sequencer")
STATION_OUTPUTS = ("left.rgb_image", "right.rgb_image", "rgbd.rgb_image", "rgbd.depth_image",
                   "rgbd.point_cloud_W", "gripper.width_measured", "arm.position_measured",
                   "X_WG", "query_object", "body_poses", "plant_state")


@dataclass
class OacSystems:
    """Handles of the systems :func:`add_oac_systems` added to a builder (by subsystem name)."""

    info: StationInfo
    config: OacConfig
    systems: dict = field(default_factory=dict)
    meshcat: Meshcat | None = None

    def __getitem__(self, name: str):
        return self.systems[name]

    @property
    def station(self) -> Diagram:
        return self.systems["station"]

    @property
    def sequencer(self):
        return self.systems["task_sequencer"]


def add_oac_systems(builder: DiagramBuilder, scenario: Scenario, *,
                    config: OacConfig | None = None, meshcat: Meshcat | None = None,
                    grasp_candidates=None, knowledge=None,
                    progress: Callable[[str], None] | None = None) -> OacSystems:
    """Add the station and the OAC systems (named as in :data:`SUBSYSTEMS`) to ``builder`` and
    connect them; returns their handles. ``config``: an :class:`~oac_drake.oac.config.OacConfig`
    (its ``task`` chooses the task sequencer); ``grasp_candidates``:
    :class:`~oac_drake.grasping.ega.Egas` fed to the task sequencer's ``grasp_candidates``
    input (with ``config.explore.grasp_source="given"``); ``knowledge``: the object memory's
    initial :class:`~oac_drake.cognition.knowledge.KnowledgeBase` (e.g. loaded from a
    directory); ``progress``: a ``callable(str)`` told of the task sequencer's decisions."""
    from pydrake.systems.primitives import Multiplexer

    from oac_drake.cognition.knowledge import default_nim_feature_params
    from oac_drake.systems.accumulator import Accumulator
    from oac_drake.systems.attention import AttentionWindow
    from oac_drake.systems.birth_sequencer import BirthSequencer
    from oac_drake.systems.ega_proposer import EgaProposer
    from oac_drake.systems.explore_sequencer import ExploreSequencer
    from oac_drake.systems.frame_grabber import FrameGrabber
    from oac_drake.systems.gaze_controller import GazeController
    from oac_drake.systems.gng_memory import GngMemory
    from oac_drake.systems.grasp_executor import GraspExecutor
    from oac_drake.systems.grasp_success_monitor import GraspSuccessMonitor
    from oac_drake.systems.mvbb_planner import MvbbPlanner
    from oac_drake.systems.object_memory import ObjectMemory
    from oac_drake.systems.pose_estimator import PoseEstimator
    from oac_drake.systems.recognise_sequencer import RecogniseSequencer
    from oac_drake.systems.recogniser import Recogniser
    from oac_drake.systems.scene_segmenter import SceneSegmenter
    from oac_drake.systems.stereo_primitives import StereoPrimitiveExtractor
    from oac_drake.systems.task_planner import TaskPlanner

    cfg = config or OacConfig()
    station_diagram, info = build_station(scenario, meshcat=meshcat, cameras=True)
    S = OacSystems(info=info, config=cfg, meshcat=meshcat)
    add = lambda name, system: S.systems.setdefault(name, builder.AddNamedSystem(name, system))
    st = add("station", station_diagram)
    stereo = info.stereo
    size = (stereo.left.width, stereo.left.height)
    grab = add("frame_grabber", FrameGrabber(*size, period=cfg.frame_period, num_requesters=3))
    extractor = add("stereo_primitives", StereoPrimitiveExtractor(stereo))
    ex = cfg.executor
    proposer = add("ega_proposer", EgaProposer(
        stereo, cfg.proposal, q_home=info.q_home, pregrasp_distance=ex.pregrasp_distance,
        side_pregrasp_distance=ex.side_pregrasp_distance, max_ik_checks=cfg.max_ik_checks,
        ik_seed=cfg.ik_seed))
    monitor = add("grasp_success_monitor", GraspSuccessMonitor(
        cfg.rules, slip_tolerance=cfg.slip_tolerance))
    acc = add("accumulator", Accumulator(stereo, cfg.accumulation, frame_period=ex.period,
                                         min_observations=cfg.model_min_observations,
                                         offset=0.001))
    mvbb = add("mvbb_planner", MvbbPlanner(MvbbParams(table_z=None), source="model"))
    memory = add("object_memory", ObjectMemory(stereo, knowledge, period=ex.period))
    # the whole table: the workspace and the destinations, where put-down objects are checked
    from oac_drake.station.models import ARM_BASE_XY

    seg = add("scene_segmenter", SceneSegmenter((-0.58, -0.38, -0.005), (0.58, 0.38, 0.30),
                                                exclude_discs=((*ARM_BASE_XY, 0.13),)))
    attention = add("attention", AttentionWindow(stereo))
    gaze = add("gaze_controller", GazeController(None, default_nim_feature_params(),
                                                 top_down=True,
                                                 period=cfg.recogniser.saccade_period,
                                                 seed=scenario.seed, max_classes=16))
    gng = add("gng_memory", GngMemory())
    pose = add("pose_estimator", PoseEstimator(None, refine=cfg.pose_refine))
    recog = add("recogniser", Recogniser(cfg.recogniser))
    planner = add("task_planner", TaskPlanner())
    executor = add("grasp_executor", GraspExecutor(info.q_home, ex, ik_seed=cfg.ik_seed,
                                                   frame_size=size))
    birth = add("birth_sequencer", BirthSequencer(replace(
        cfg.birth, n_fix=cfg.accumulation.n_fix, frames=cfg.explore.frames)))
    if cfg.task == "recognise":
        seq = add("task_sequencer", RecogniseSequencer(cfg.recognise, size, progress))
    else:
        seq = add("task_sequencer", ExploreSequencer(cfg.explore, size, progress))
    grabs = add("grab_requests", Multiplexer([1, 1, 1]))

    c = builder.Connect
    port = lambda sys, name: sys.GetOutputPort(name)
    inp = lambda sys, name: sys.GetInputPort(name)
    links = [
        (st, "left.rgb_image", grab, "left.rgb_image"),
        (st, "right.rgb_image", grab, "right.rgb_image"),
        (st, "X_WG", grab, "X_WG"),
        (st, "gripper.width_measured", grab, "gripper.width_measured"),
        (st, "gripper.jaw_positions", grab, "gripper.jaw_positions"),
        (grabs, None, grab, "grab_request"),
        (grab, "left.rgb_image", extractor, "left_color_image"),
        (grab, "right.rgb_image", extractor, "right_color_image"),
        (extractor, "primitives_3d_W", proposer, "primitives_3d_W"),
        (extractor, "primitives_2d_left", acc, "primitives_2d_left"),
        (extractor, "primitives_2d_right", acc, "primitives_2d_right"),
        (extractor, "primitives_3d_W", acc, "primitives_3d_W"),
        (grab, "X_WG", acc, "X_WG"), (grab, "gripper.width_measured", acc,
                                      "gripper.width_measured"),
        (grab, "jaw_offset", acc, "jaw_offset"), (grab, "frame_id", acc, "frame_id"),
        (birth, "accumulation_session", acc, "session"),
        (acc, "object_model_O", mvbb, "object_model_O"),
        # the grasp reflex: executor ⇄ monitor, executor → station
        (st, "gripper.width_measured", monitor, "gripper.width_measured"),
        (executor, "ega_type", monitor, "ega_type"),
        (executor, "held_ega_type", monitor, "held_ega_type"),
        (monitor, "grasp_outcome", executor, "grasp_outcome"),
        (monitor, "width_settled", executor, "width_settled"),
        (monitor, "width_trace", executor, "width_trace"),
        (monitor, "holding", executor, "holding"),
        (st, "gripper.width_measured", executor, "gripper.width_measured"),
        (grab, "frame", executor, "frame"),
        (executor, "arm.desired_state", st, "arm.desired_state"),
        (executor, "gripper.width_command", st, "gripper.width_command"),
        # the birth: birth sequencer ⇄ executor, accumulator, monitor
        (birth, "motion_request", executor, "motion_request"),
        (executor, "motion_result", birth, "motion_result"),
        (monitor, "holding", birth, "holding"),
        (grab, "frame", birth, "frame"),
        (acc, "accumulation_state", birth, "accumulation_state"),
        (acc, "reports", birth, "accumulation_reports"),
        (acc, "object_model_O", birth, "object_model_O"),
        # the object memory learns from the frames, the accumulation and the boxes
        (grab, "frame", memory, "frame"),
        (mvbb, "box_tree_O", memory, "box_tree_O"),
        (mvbb, "box_grasps_O", memory, "box_grasps_O"),
        (memory, "view_memory", gng, "view_memory"),
        (memory, "nim_memory", gaze, "nim_memory"),
        # recognition: segmenter → recogniser ⇄ attention, gaze, GNG, pose
        (grab, "frame", seg, "frame"), (extractor, "primitives_3d_W", seg, "primitives_3d_W"),
        (st, "rgbd.point_cloud_W", seg, "rgbd.point_cloud_W"),
        (seg, "scene_hypotheses", recog, "scene_hypotheses"),
        (memory, "knowledge", recog, "knowledge"),
        (recog, "attention", attention, "attention"),
        (grab, "frame", attention, "frame"),
        (extractor, "primitives_3d_W", attention, "primitives_3d_W"),
        (memory, "knowledge", attention, "knowledge"),
        (attention, "color_image", gaze, "color_image"),
        (attention, "attention_serial", gaze, "attention_serial"),
        (attention, "color_image", gng, "color_image"),
        (attention, "primitives_3d_W", pose, "primitives_3d_W"),
        (attention, "pose_model", pose, "pose_model"),
        (attention, "points_W", pose, "extent_points_W"),
        (gaze, "gaze_state", recog, "gaze_state"),
        (gng, "candidates", recog, "gng_candidates"),
        (pose, "X_WO", recog, "X_WO"), (pose, "spread", recog, "pose_spread"),
        # the task sequencer
        (grab, "frame", seq, "frame"),
        (executor, "grasp_result", seq, "grasp_result"),
        (seq, "grasp_request", executor, "grasp_request"),
        (seq, "learning", memory, "learning"),
        (memory, "knowledge", seq, "knowledge"),
    ]
    if cfg.task == "recognise":
        links += [(seq, "recognition_request", recog, "recognition_request"),
                  (recog, "scene_belief", seq, "scene_belief"),
                  (seq, "planning_request", planner, "planning_request"),
                  (planner, "plan", seq, "plan"),
                  (seq, "transferred_grasps_W", proposer, "candidates_W"),
                  (proposer, "candidates_reduced", seq, "candidates_reduced")]
    else:
        links += [(proposer, "proposal", seq, "proposal"),
                  (seq, "relaxation", proposer, "relaxation"),
                  (extractor, "primitives_2d_left", seq, "primitives_2d_left"),
                  (extractor, "primitives_2d_right", seq, "primitives_2d_right"),
                  (seq, "birth_request", birth, "birth_request"),
                  (birth, "birth_result", seq, "birth_result")]
        if cfg.seen_collision:
            links += [(st, "rgbd.point_cloud_W", proposer, "rgbd.point_cloud_W")]
    for a, pa, b, pb in links:
        c(a.get_output_port() if pa is None else port(a, pa), inp(b, pb))
    for k, sys in enumerate((seq, executor, birth)):
        c(port(sys, "grab_request"), grabs.get_input_port(k))
    if grasp_candidates is not None:
        from pydrake.common.value import AbstractValue
        from pydrake.systems.primitives import ConstantValueSource

        src = add("grasp_candidates", ConstantValueSource(AbstractValue.Make(grasp_candidates)))
        c(src.get_output_port(), inp(seq, "grasp_candidates"))
    if meshcat is not None:
        from oac_drake.systems.oac_visualizer import OacVisualizer

        vis = add("oac_visualizer", OacVisualizer(meshcat))
        c(port(extractor, "primitives_3d_W"), inp(vis, "primitives_3d_W"))
        c(port(executor, "egas_W"), inp(vis, "egas_W"))
        c(port(acc, "object_model_O"), inp(vis, "object_model_O"))
        c(port(st, "X_WG"), inp(vis, "X_WG"))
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
    def sequencer(self):
        """The task sequencer (:class:`~oac_drake.systems.explore_sequencer.ExploreSequencer`
        or :class:`~oac_drake.systems.recognise_sequencer.RecogniseSequencer`)."""
        return self.systems.sequencer

    @property
    def config(self) -> OacConfig:
        return self.systems.config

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
        """The task sequencer's :class:`~oac_drake.systems.sequencing.Episode`: observations,
        attempts, births, the born object, the log, ..."""
        return self.sequencer.episode(self.subsystem_context("task_sequencer", root_context))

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


def build_oac_diagram(scenario: Scenario, *, config: OacConfig | None = None,
                      meshcat: Meshcat | None = None, grasp_candidates=None, knowledge=None,
                      evaluation_logger: bool = False,
                      progress: Callable[[str], None] | None = None) -> OacDiagram:
    """The whole OAC diagram of ``scenario`` (see the module docstring); ``config`` an
    :class:`~oac_drake.oac.config.OacConfig` (default: the birth task), ``progress`` a
    ``callable(str)`` told of the task sequencer's decisions. ``evaluation_logger`` adds a
    :class:`~oac_drake.station.ground_truth.StationLogger` named ``ground_truth_logger``
    (true object positions, X_WG, jaw width every 20 ms) for evaluation code."""
    builder = DiagramBuilder()
    S = add_oac_systems(builder, scenario, config=config, meshcat=meshcat,
                        grasp_candidates=grasp_candidates, knowledge=knowledge,
                        progress=progress)
    if evaluation_logger:
        from oac_drake.station.ground_truth import GroundTruth, StationLogger

        log = builder.AddNamedSystem("ground_truth_logger", StationLogger(
            GroundTruth(S.station, scenario)))
        for name in ("body_poses", "X_WG", "gripper.width_measured"):
            builder.Connect(S.station.GetOutputPort(name), log.GetInputPort(name))
        S.systems["ground_truth_logger"] = log
    builder.ExportOutput(S.sequencer.GetOutputPort("mode"), "mode")
    builder.ExportOutput(S.sequencer.GetOutputPort("objects_born"), "objects_born")
    for name in STATION_OUTPUTS:
        builder.ExportOutput(S.station.GetOutputPort(name), name)
    diagram = builder.Build()
    diagram.set_name("oac_diagram")
    return OacDiagram(diagram, S, scenario)
