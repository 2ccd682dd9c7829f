"""The OAC diagram: the supervisor's transitions through its ports (fixed inputs), the whole
diagram simulated with one AdvanceTo (the README's Python API), its structure, and packaging."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from oac_drake.grasping.ega import Egas, GraspOutcome, Proposal, ReductionTable
from oac_drake.cognition.records import AttemptRecord, Observation
from oac_drake.perception.types import Primitives3D
from oac_drake.station import RobotIk
from oac_drake.station import planning as plan
from oac_drake.systems.frame_grabber import CapturedFrame
from oac_drake.systems.supervisor import OacSupervisor, SupervisorConfig, SupervisorState

REPO = Path(__file__).resolve().parents[1]
Q_HOME = np.deg2rad([0.0, -20.0, 110.0, 0.0, 80.0, 0.0])


class _Cam:
    width, height = 64, 48


class _Stereo:
    left = right = _Cam()


def _frame(frame_id: int, value: int = 100, square: bool = False) -> CapturedFrame:
    img = np.full((48, 64, 4), value, np.uint8)
    if square:
        img[10:20, 10:20, :3] = 250
    return CapturedFrame(frame_id, 0.0, img, img.copy(), np.eye(4), 0.05, 0.0)


def _two_egas() -> Egas:
    Xs = [plan.grasp_pose_top_down([x, 0.0, 0.05], [1, 0, 0]) for x in (0.0, 0.05)]
    return Egas(np.array(Xs), [0.06, 0.06], [4, 4], [[0, 1], [1, 0]], [0, 1], [1.0, 0.9])


@pytest.fixture(scope="module")
def ik():
    return RobotIk(seed=1)


def _supervisor(ik, cfg=SupervisorConfig()):
    sup = OacSupervisor(ik, Q_HOME, _Stereo(), cfg)
    ctx = sup.CreateDefaultContext()
    egas = _two_egas()
    table = ReductionTable()
    table.add("given", 2, 2)
    fixed = {"proposal": Proposal(Primitives3D.empty(), np.zeros((1, 2), int), egas, egas, table,
                                  np.zeros(0, int)),
             "width_settled": [1.0], "width_trace": (0.06, 0.03, 0.0, 0.0),
             "gripper.width_measured": [0.0], "frame": _frame(1000),
             "grasp_outcome": GraspOutcome(False, "fully closed: nothing between the jaws", 0.0,
                                           4, True)}
    for name, value in fixed.items():
        sup.GetInputPort(name).FixValue(ctx, value)
    return sup, ctx, egas


def _judging(egas, t=0.0) -> SupervisorState:
    """A state as after closing on EGA 0 of an observation whose frame is _frame(1)."""
    obs = Observation(0, 0.0, _frame(1), 10, 10, Primitives3D.empty(), np.zeros((1, 2), int),
                      egas, egas, ReductionTable(), np.arange(2), 0.0)
    return SupervisorState(mode="judge", mode_start=t, traj=plan.hold(Q_HOME), observations=(obs,),
                           current=0, order_position=1, attempt_start=0.0, ega_type=4,
                           gripper_width=0.0)


def _run_until(sup, ctx, pred, t_max=30.0, step=0.02):
    """Simulate the supervisor alone (fixed inputs) until ``pred(state)`` holds; returns the
    modes it went through. Plays the frame grabber: a raised ``grab_request`` is answered with
    the fixed frame's images under the next frame id."""
    sim = Simulator(sup, ctx)
    modes = [sup.state(ctx).mode]
    t = ctx.get_time()
    served = sup.state(ctx).grab_request
    while t < t_max:
        t += step
        sim.AdvanceTo(t)
        s = sup.state(ctx)
        if s.grab_request > served:
            served = s.grab_request
            f = sup.GetInputPort("frame").Eval(ctx)
            sup.GetInputPort("frame").FixValue(ctx, replace(f, frame_id=f.frame_id + 1))
        if s.mode != modes[-1]:
            modes.append(s.mode)
        if pred(s):
            return modes
    raise AssertionError(f"condition not reached; modes {modes}")


def test_failed_grasp_moves_to_the_next_ega(ik):
    """A grasp judged 'fully closed' is recorded as a failure; the supervisor retreats (opens,
    backs off, goes home), sees an unchanged scene and tries the next EGA of the ranking."""
    sup, ctx, egas = _supervisor(ik)
    ctx.get_mutable_abstract_state(0).set_value(_judging(egas))
    modes = _run_until(sup, ctx, lambda s: s.mode == "open")
    s = sup.state(ctx)
    assert modes[:4] == ["judge", "retreat", "check_scene", "open"]
    assert len(s.attempts) == 1 and not s.attempts[0].success
    assert s.attempts[0].reason.startswith("fully closed")
    assert s.current == 1 and len(s.observations) == 1      # the second EGA, same observation
    assert s.gripper_width == pytest.approx(0.06)          # opened to its δ for the approach
    # during the retreat the arm command followed a trajectory that ends at home
    np.testing.assert_allclose(plan.end_position(s.traj), Q_HOME, atol=1e-9)


def test_scene_change_re_observes(ik):
    """After a failure, a changed left image (an object moved) makes the supervisor observe
    again: a new observation is made from the new frame instead of trying the next EGA."""
    sup, ctx, egas = _supervisor(ik)
    sup.GetInputPort("frame").FixValue(ctx, _frame(1000, square=True))
    ctx.get_mutable_abstract_state(0).set_value(_judging(egas))
    modes = _run_until(sup, ctx, lambda s: len(s.observations) == 2)
    s = sup.state(ctx)
    assert "propose" in modes and s.observations[1].frame.frame_id == 1001  # grabbed after the retreat
    assert any("scene changed" in m for _, m in s.log)
    assert s.order_position == 1 and s.current == 0   # the new observation's first EGA next


def test_slip_stops_the_accumulation(ik):
    """While the object is turned, a jaw width that dropped to fully closed is a slip: the
    accumulation stops and says so; with no frame accumulated nothing is born."""
    sup, ctx, egas = _supervisor(ik)
    att = AttemptRecord(0, 0, 4, [0.0] * 7, True, "holding", 0.05)
    s0 = replace(_judging(egas), mode="rotate", attempts=(att,), width0=0.05, motion_end=0.0,
                 session=1, frame_index=3, schedule=tuple([np.eye(3)] * 36))
    ctx.get_mutable_abstract_state(0).set_value(s0)
    from oac_drake.accumulation.accumulator import AccumulationState

    sup.GetInputPort("accumulation_state").FixValue(ctx, AccumulationState.empty())
    sup.GetInputPort("gripper.width_measured").FixValue(ctx, [0.0005])
    _run_until(sup, ctx, lambda s: s.terminal)
    s = sup.state(ctx)
    assert s.mode == "failed" and "slipped at frame 3" in s.outcome
    assert s.objects_born == 0 and s.object_born is not None


def test_false_success_when_nothing_moves_with_the_hand(ik):
    """A grasp judged a success whose first accumulation frames confirm no primitive is a false
    success: recorded on the attempt (not a birth), and the robot lets go and retreats."""
    from oac_drake.accumulation.accumulator import AccumulationState, FrameReport

    cfg = SupervisorConfig(false_success_frames=3)
    sup, ctx, egas = _supervisor(ik, cfg)
    e = np.zeros(0, int)
    rep = FrameReport(3, e, np.zeros(0, bool), np.arange(4), np.zeros(4, bool), e,
                      np.zeros((0, 3)), e, 0, 0, 0, 12, 0)
    acc = replace(AccumulationState.empty(), frame=3)
    sup.GetInputPort("accumulation_state").FixValue(ctx, acc)
    sup.GetInputPort("accumulation_reports").FixValue(ctx, (rep, rep, rep))
    att = AttemptRecord(0, 0, 4, [0.0] * 7, True, "holding", 0.05)
    s0 = replace(_judging(egas), mode="capture", attempts=(att,), width0=0.05, session=1,
                 frame_index=2, awaited_frame=5, schedule=tuple([np.eye(3)] * 36))
    ctx.get_mutable_abstract_state(0).set_value(s0)
    _run_until(sup, ctx, lambda s: s.mode == "retreat")
    s = sup.state(ctx)
    assert s.false_successes == 1 and s.attempts[0].false_success
    assert not s.attempts[0].success and "false success" in s.attempts[0].reason
    assert s.objects_born == 0 and s.gripper_width == pytest.approx(0.070)  # let go


def test_supervisor_outputs_follow_its_state(ik):
    sup, ctx, egas = _supervisor(ik)
    q1 = Q_HOME + 0.2
    traj = plan.joint_move(Q_HOME, q1, 0.0, 2.0)
    ctx.get_mutable_abstract_state(0).set_value(replace(_judging(egas), traj=traj,
                                                        objects_born=2, grab_request=7))
    ctx.SetTime(1.0)
    x = sup.GetOutputPort("arm.desired_state").Eval(ctx)
    np.testing.assert_allclose(x[:6], traj.value(1.0).ravel())
    np.testing.assert_allclose(x[6:], traj.EvalDerivative(1.0, 1).ravel())
    assert sup.GetOutputPort("mode").Eval(ctx) == "judge"
    assert sup.GetOutputPort("objects_born").Eval(ctx)[0] == 2
    assert sup.GetOutputPort("grab_request").Eval(ctx)[0] == 7
    assert sup.GetOutputPort("ega_type").Eval(ctx)[0] == 4


def test_the_diagram_holds_every_module_connected():
    """build_oac_diagram: one Diagram with the named subsystems, every input of every module
    connected (none left for the user but what they add), and the exported ports."""
    from oac_drake import build_oac_diagram, load_scenario
    from oac_drake.oac.diagram import SUBSYSTEMS

    oac = build_oac_diagram(load_scenario("simple_plane"))
    d = oac.diagram
    names = {s.get_name() for s in d.GetSystems()}
    assert set(SUBSYSTEMS) <= names
    graph = d.GetGraphvizString(max_depth=1)
    for a, b in [("frame_grabber", "stereo_primitives"), ("stereo_primitives", "ega_proposer"),
                 ("ega_proposer", "oac_supervisor"), ("grasp_success_monitor", "oac_supervisor"),
                 ("accumulator", "oac_supervisor"), ("accumulator", "mvbb_planner"),
                 ("attention", "pose_estimator"), ("attention", "gaze_controller"),
                 ("attention", "gng_memory"), ("frame_grabber", "attention"),
                 ("stereo_primitives", "attention"), ("frame_grabber", "object_memory"),
                 ("mvbb_planner", "object_memory"), ("object_memory", "oac_supervisor"),
                 ("object_memory", "gng_memory"), ("object_memory", "gaze_controller"),
                 ("oac_supervisor", "object_memory"), ("oac_supervisor", "attention"),
                 ("gaze_controller", "oac_supervisor"), ("gng_memory", "oac_supervisor"),
                 ("pose_estimator", "oac_supervisor"), ("oac_supervisor", "station")]:
        ia = d.GetSubsystemByName(a)
        ib = d.GetSubsystemByName(b)
        assert any(d.AreConnected(ia.get_output_port(i), ib.get_input_port(j))
                   for i in range(ia.num_output_ports()) for j in range(ib.num_input_ports())), \
            f"{a} -> {b} not connected"
    assert "oac_supervisor" in graph
    assert d.HasOutputPort("mode") and d.HasOutputPort("objects_born")
    assert d.num_input_ports() == 0


def test_user_script_births_the_plate():
    """The README's Python API, as a user types it: build, one plain Simulator.AdvanceTo, read
    the supervisor's ports — born, one object — and the model lies on the board (ground truth,
    evaluation only: ≥ 95 % of its primitives within 5 mm)."""
    from pydrake.systems.analysis import Simulator

    from oac_drake import build_oac_diagram, load_scenario
    oac = build_oac_diagram(load_scenario("simple_plane"))
    sim = Simulator(oac.diagram); sim.AdvanceTo(60.0)
    ctx = sim.get_context()
    assert oac.mode(ctx) == "born"
    assert oac.objects_born(ctx) == 1
    from oac_drake.oac.episode import episode_result, evaluate_birth

    res = episode_result(oac, ctx)
    ev = evaluate_birth(oac, ctx, res)
    assert ev["grasped_object"] == "plate"
    assert len(res.object_born.model) >= 20 and ev["model_within_5mm_fraction"] >= 0.95


def test_a_user_adds_a_system_to_the_diagram():
    """add_oac_systems puts everything into the user's builder; the user's own system (here a
    logger of the jaw width) is wired to the station's ports and records during the episode."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import VectorLogSink

    from oac_drake.oac.diagram import add_oac_systems
    from oac_drake.scenario import scenario_from_string
    from oac_drake.systems.supervisor import SupervisorConfig

    b = DiagramBuilder()
    S = add_oac_systems(b, scenario_from_string("objects: []"),
                        config=SupervisorConfig(max_attempts=1))
    sink = b.AddSystem(VectorLogSink(1, publish_period=0.1))
    b.Connect(S.station.GetOutputPort("gripper.width_measured"), sink.get_input_port())
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(2.0)
    log = sink.FindLog(sim.get_context())
    assert log.num_samples() >= 19 and log.data()[0, -1] == pytest.approx(0.07, abs=0.002)
    assert S.supervisor.state(S.supervisor.GetMyContextFromRoot(sim.get_context())).mode == "failed"


def test_wheel_carries_models_scenarios_and_benchmarks(tmp_path):
    """A built wheel holds the package data (models, scenarios, benchmarks), so a non-editable
    install works from any directory."""
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(tmp_path), str(REPO)], check=True)
    (whl,) = tmp_path.glob("oac_drake-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    for f in ("oac_drake/models/pg70/pg70.sdf", "oac_drake/models/arm/rx60_like.sdf",
              "oac_drake/models/station/table.sdf", "oac_drake/models/objects/mug_body.obj",
              "oac_drake/models/shapes/bunny_like.ply", "oac_drake/scenarios/default.yaml",
              "oac_drake/scenarios/simple_plane.yaml", "oac_drake/benchmarks/reflex.py"):
        assert f in names, f


def test_a_grasp_lost_while_verifying_is_a_failed_attempt(ik):
    """With until="grasped" and verify_frames, an object that falls out while it is turned to
    be verified makes that attempt a failure (not "grasped"): the robot retreats and goes on."""
    from oac_drake.accumulation.accumulator import AccumulationState

    cfg = SupervisorConfig(until="grasped", verify_frames=6)
    sup, ctx, egas = _supervisor(ik, cfg)
    att = AttemptRecord(0, 0, 4, [0.0] * 7, True, "holding", 0.05)
    s0 = replace(_judging(egas), mode="rotate", attempts=(att,), width0=0.05, motion_end=0.0,
                 session=1, frame_index=2, schedule=tuple([np.eye(3)] * 6), verifying=True)
    ctx.get_mutable_abstract_state(0).set_value(s0)
    sup.GetInputPort("accumulation_state").FixValue(ctx, AccumulationState.empty())
    sup.GetInputPort("gripper.width_measured").FixValue(ctx, [0.0005])
    _run_until(sup, ctx, lambda s: s.mode == "retreat")
    s = sup.state(ctx)
    assert not s.attempts[0].success and "lost while turning to verify" in s.attempts[0].reason
    assert not s.terminal
