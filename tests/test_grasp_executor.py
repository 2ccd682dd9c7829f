"""The grasp executor, the birth sequencer and the recogniser driven through their ports with
fixed inputs (no station): each transition of the grasp reflex, the accumulation sequence and
recognition, as the systems' own contracts state them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from oac_drake.grasping.ega import Egas, GraspOutcome
from oac_drake.station import planning as plan
from oac_drake.systems.frame_grabber import CapturedFrame
from oac_drake.systems.grasp_executor import GraspExecutor, Mode
from oac_drake.systems.messages import Action, GraspRequest, MotionRequest, Status

Q_HOME = np.deg2rad([0.0, -20.0, 110.0, 0.0, 80.0, 0.0])
FAILED = GraspOutcome(False, "fully closed: nothing between the jaws", 0.0, 4, True)


def _frame(frame_id: int, value: int = 100, square: bool = False) -> CapturedFrame:
    img = np.full((48, 64, 4), value, np.uint8)
    if square:
        img[10:20, 10:20, :3] = 250
    return CapturedFrame(frame_id, 0.0, img, img.copy(), np.eye(4), 0.05, 0.0)


def _egas(n: int = 2) -> Egas:
    Xs = [plan.grasp_pose_top_down([x, 0.0, 0.05], [1, 0, 0]) for x in np.linspace(0, 0.05, n)]
    return Egas(np.array(Xs), [0.06] * n, [4] * n, [[0, 1]] * n, list(range(n)), [1.0] * n)


@pytest.fixture(scope="module")
def executor():
    return GraspExecutor(Q_HOME, frame_size=(64, 48))


def _fixed(ex, outcome=FAILED, holding=0.0, width=0.0):
    ctx = ex.CreateDefaultContext()
    for name, value in {"width_settled": [1.0], "width_trace": (0.06, 0.03, 0.0, 0.0),
                        "gripper.width_measured": [width], "frame": _frame(1000),
                        "grasp_outcome": outcome, "holding": [holding],
                        "grasp_request": GraspRequest(),
                        "motion_request": MotionRequest()}.items():
        ex.GetInputPort(name).FixValue(ctx, value)
    return ctx


def _run_until(ex, ctx, pred, t_max=40.0, step=0.02, scene=None):
    """Simulate the executor alone until ``pred(result)`` holds; returns the modes it went
    through. Plays the frame grabber: a raised ``grab_request`` is answered by the next frame
    id (``scene``: the frame's image then)."""
    sim = Simulator(ex, ctx)
    mode = lambda: ex.GetOutputPort("mode").Eval(ctx)
    modes = [mode()]
    served = ex.GetOutputPort("grab_request").Eval(ctx)[0]
    t = ctx.get_time()
    while t < t_max:
        t += step
        sim.AdvanceTo(t)
        g = ex.GetOutputPort("grab_request").Eval(ctx)[0]
        if g > served:
            served = g
            f = ex.GetInputPort("frame").Eval(ctx)
            new = scene if scene is not None else f
            ex.GetInputPort("frame").FixValue(ctx, replace(new, frame_id=f.frame_id + 1))
        if mode() != modes[-1]:
            modes.append(mode())
        res = ex.GetOutputPort("grasp_result").Eval(ctx)
        if pred(res):
            return modes
    raise AssertionError(f"condition not reached; modes {modes}")


def test_a_failed_grasp_is_recorded_and_the_next_candidate_tried(executor):
    """A grasp judged 'fully closed' is an attempt with stage 'closed on nothing'; the executor
    lets go, retreats home, looks (the scene unchanged) and tries the next candidate; with both
    failed and no more candidates the request ends EXHAUSTED with both attempts, numbered from
    attempt_base."""
    ctx = _fixed(executor)
    ref = _frame(1).left_rgb
    executor.GetInputPort("grasp_request").FixValue(ctx, GraspRequest(
        1, Action.GRASP, _egas(), (7, 3), max_attempts=5, attempt_base=10, observation=2,
        reference_rgb=ref))
    modes = _run_until(executor, ctx, lambda r: r.serial == 1 and r.done)
    res = executor.GetOutputPort("grasp_result").Eval(ctx)
    assert res.status == Status.EXHAUSTED and len(res.attempts) == 2
    assert [a.index for a in res.attempts] == [10, 11]
    assert [a.candidate for a in res.attempts] == [7, 3]
    assert all(a.stage == "closed on nothing" and not a.success for a in res.attempts)
    for m in ("open", "pregrasp", "approach", "close", "judge", "retreat", "back", "check_scene"):
        assert m in modes, m
    assert modes.count("open") == 2 and modes[-1] == "idle"
    # the gripper was told what it closes on, and nothing is held now
    assert executor.GetOutputPort("held_ega_type").Eval(ctx)[0] == 0


def test_a_failure_that_changed_the_scene_ends_the_request(executor):
    """After a failed attempt the executor looks; when more than the threshold of pixels
    changed (an object moved), it stops with SCENE_CHANGED so the sequencer observes again,
    instead of trying the next EGA computed from the old image."""
    ctx = _fixed(executor)
    executor.GetInputPort("grasp_request").FixValue(ctx, GraspRequest(
        1, Action.GRASP, _egas(3), max_attempts=5, reference_rgb=_frame(1).left_rgb))
    _run_until(executor, ctx, lambda r: r.done, scene=_frame(0, square=True))
    res = executor.GetOutputPort("grasp_result").Eval(ctx)
    assert res.status == Status.SCENE_CHANGED and len(res.attempts) == 1


def test_a_held_object_lost_during_the_lift_is_a_failed_attempt(executor):
    """Judged holding, but the monitor's `holding` is 0 after the lift: the attempt fails at
    stage 'lost at lift' (the slip rule is the monitor's), the next candidate is tried."""
    ctx = _fixed(executor, outcome=GraspOutcome(True, "holding", 0.03, 4, True), holding=0.0)
    executor.GetInputPort("grasp_request").FixValue(ctx, GraspRequest(
        1, Action.GRASP, _egas(1), max_attempts=3))
    modes = _run_until(executor, ctx, lambda r: r.done)
    res = executor.GetOutputPort("grasp_result").Eval(ctx)
    assert res.status == Status.EXHAUSTED
    assert res.attempts[0].stage == "lost at lift" and "lift" in modes


def test_a_held_object_is_kept_and_moved_on_request(executor):
    """Holding after the lift: the request ends HELD with the grasp pose and the held EGA type
    on `held_ega_type` (the monitor latches the width from it); a motion request then moves G
    and is answered with its serial; a second grasp request while holding is refused."""
    ctx = _fixed(executor, outcome=GraspOutcome(True, "holding", 0.03, 4, True), holding=1.0)
    eg = _egas(1)
    executor.GetInputPort("grasp_request").FixValue(ctx, GraspRequest(
        1, Action.GRASP, eg, max_attempts=3))
    _run_until(executor, ctx, lambda r: r.done)
    res = executor.GetOutputPort("grasp_result").Eval(ctx)
    assert res.status == Status.HELD and res.held == 0 and res.attempts[0].success
    np.testing.assert_allclose(res.X_WG_grasp, eg.X_WG[0])
    assert executor.GetOutputPort("held_ega_type").Eval(ctx)[0] == 4
    assert executor.GetOutputPort("mode").Eval(ctx) == Mode.HOLDING.value
    X = np.array(res.X_WG_now, copy=True)
    X[2, 3] += 0.03
    executor.GetInputPort("motion_request").FixValue(ctx, MotionRequest(5, X, None, 0.1))
    sim = Simulator(executor, ctx)
    t = ctx.get_time()
    while not executor.GetOutputPort("motion_result").Eval(ctx).done and t < ctx.get_time() + 10:
        t += 0.02
        sim.AdvanceTo(t)
    mr = executor.GetOutputPort("motion_result").Eval(ctx)
    assert mr.serial == 5 and mr.ok
    q = executor.GetOutputPort("arm.desired_state").Eval(ctx)[:6]
    np.testing.assert_allclose(executor._ik.fk(q).translation(), X[:3, 3], atol=2e-3)
    executor.GetInputPort("grasp_request").FixValue(ctx, GraspRequest(2, Action.GRASP, eg))
    sim.AdvanceTo(t + 0.1)
    res2 = executor.GetOutputPort("grasp_result").Eval(ctx)
    assert res2.serial == 2 and res2.status == Status.EXHAUSTED and not res2.attempts


# ------------------------------------------------------------------------------ birth sequencer
def _report(k: int, confirmed: int):
    from oac_drake.accumulation.accumulator import FrameReport

    z = np.zeros(0, int)
    return FrameReport(k, z, z, np.arange(confirmed), np.ones(confirmed, bool), z,
                       np.zeros((0, 3)), z, 0, 0, 0, 10 * (k + 1), 5 * k)


def _drive_birth(request, holding_until: int | None, confirmed_per_frame: int, model_size=30,
                 t_max=30.0):
    """Run the birth sequencer alone, playing the executor (every motion done at once), the
    frame grabber, the accumulator (one report per frame) and the monitor (holding until frame
    ``holding_until``); returns the result and the sequencer's modes."""
    from oac_drake.accumulation.accumulator import AccumulationState
    from oac_drake.perception.types import Primitives3D
    from oac_drake.systems.birth_sequencer import BirthSequencer
    from oac_drake.systems.messages import MotionResult

    b = BirthSequencer()
    ctx = b.CreateDefaultContext()
    n = model_size
    model = Primitives3D(np.zeros((n, 3)), np.tile([1.0, 0, 0], (n, 1)), np.zeros(n),
                         np.zeros((n, 3, 3)), np.ones(n), np.ones(n), "O")
    fixed = {"birth_request": request, "motion_result": MotionResult(), "holding": [1.0],
             "frame": _frame(0), "accumulation_state": AccumulationState.empty(),
             "accumulation_reports": (), "object_model_O": model}
    for k, v in fixed.items():
        b.GetInputPort(k).FixValue(ctx, v)
    sim = Simulator(b, ctx)
    t, reports, modes, served = 0.0, (), [], 0
    while t < t_max:
        t += 0.02
        sim.AdvanceTo(t)
        mr = b.GetOutputPort("motion_request").Eval(ctx)
        if mr.serial and b.GetInputPort("motion_result").Eval(ctx).serial != mr.serial:
            b.GetInputPort("motion_result").FixValue(ctx, MotionResult(mr.serial, True, True))
        g = b.GetOutputPort("grab_request").Eval(ctx)[0]
        if g > served:                      # the grabber, then the accumulator, take a frame
            served = g
            k = len(reports)
            if holding_until is not None and k + 1 >= holding_until:
                b.GetInputPort("holding").FixValue(ctx, [0.0])
            b.GetInputPort("frame").FixValue(ctx, _frame(int(g)))
            reports = reports + (_report(k, confirmed_per_frame),)
            b.GetInputPort("accumulation_reports").FixValue(ctx, reports)
            b.GetInputPort("accumulation_state").FixValue(ctx, replace(
                AccumulationState.empty(), frame=len(reports)))
        modes.append(b.GetOutputPort("mode").Eval(ctx))
        res = b.GetOutputPort("birth_result").Eval(ctx)
        if res.done and res.serial == request.serial:
            return res, modes, b, ctx
    raise AssertionError("no birth result")


def _request(frames=8, verify=False):
    from oac_drake.systems.messages import BirthRequest

    return BirthRequest(1, 3, plan.grasp_pose_top_down([0, 0, 0.2], [1, 0, 0]), frames, verify)


def test_birth_turns_captures_and_returns_the_accumulators_model():
    """Every frame: a move, a grabbed frame, the accumulator's report; at the end BORN with the
    accumulator's own object_model_O; the accumulator session is the request's while turning
    and 0 after (so the accumulator keeps the model)."""
    from oac_drake.systems.messages import BirthStatus

    res, modes, b, ctx = _drive_birth(_request(8), None, 2)
    assert res.status == BirthStatus.BORN and len(res.frames) == 8 and len(res.model) == 30
    assert [f.frame for f in res.frames] == list(range(8))
    assert "rotate" in modes and "capture" in modes
    assert b.GetOutputPort("accumulation_session").Eval(ctx)[0] == 0


def test_a_slip_while_turning_ends_the_birth_as_slipped():
    """The monitor's `holding` drops after frame 2 was taken: at the move to frame 3 the
    result is SLIPPED at that frame, not a birth from the frames taken."""
    from oac_drake.systems.messages import BirthStatus

    res, _, _, _ = _drive_birth(_request(10), 3, 2)
    assert res.status == BirthStatus.SLIPPED and len(res.frames) == 3
    assert "slipped at frame 3" in res.message


def test_false_success_when_nothing_moves_with_the_hand():
    """No prediction confirmed in the first false_success_frames (8) frames: FALSE_SUCCESS —
    the jaws held nothing that moved with the hand; with verify, a few confirmed predictions
    make it VERIFIED."""
    from oac_drake.systems.messages import BirthStatus

    res, _, _, _ = _drive_birth(_request(36), None, 0)
    assert res.status == BirthStatus.FALSE_SUCCESS and len(res.frames) == 8
    res, _, _, _ = _drive_birth(_request(6, verify=True), None, 1)
    assert res.status == BirthStatus.VERIFIED and len(res.frames) == 6
    res, _, _, _ = _drive_birth(_request(6, verify=True), None, 0)
    assert res.status == BirthStatus.FALSE_SUCCESS


# ------------------------------------------------------------------------------ recogniser
class _Rec:
    height, footprint = 0.05, 0.05


class _Kb:
    """The few things fuse() reads of a knowledge base: two known objects of one size."""

    ids = ["object_1", "object_2"]
    nim_class_ids = ("object_1", "object_2")
    nim_memory = object()

    def __len__(self):
        return 2

    def get(self, oid):
        return _Rec()


def test_the_gaze_result_of_one_hypothesis_is_never_fused_into_another():
    """Two hypotheses; the gaze controller answers late (0.4 s after each attention command)
    and until then still shows the previous hypothesis's beliefs. The recogniser fuses only
    beliefs whose serial echoes its current attention command, so hypothesis 0 is object_1 and
    hypothesis 1 object_2 — without the serial check, hypothesis 1 would get object_1's
    beliefs (the race of the old supervisor)."""
    from oac_drake.cognition.recognition import Hypothesis
    from oac_drake.perception.types import Primitives3D
    from oac_drake.systems.gaze_controller import GazeState
    from oac_drake.systems.messages import RecognitionRequest, SceneHypotheses
    from oac_drake.systems.recogniser import Recogniser

    hyps = tuple(Hypothesis(k, np.arange(4), np.array([0.1 * k, 0, 0.02]), 0.05, 0.05,
                            np.zeros((40, 3))) for k in range(2))
    r = Recogniser()
    ctx = r.CreateDefaultContext()
    probs = {0: np.array([0.9, 0.1]), 1: np.array([0.1, 0.9])}
    for k, v in {"recognition_request": RecognitionRequest(1, "scene", 1),
                 "scene_hypotheses": SceneHypotheses(1, Primitives3D.empty("W"), hyps),
                 "knowledge": _Kb(), "gaze_state": None, "gng_candidates": None,
                 "X_WO": __import__("pydrake.math", fromlist=["RigidTransform"]).RigidTransform(),
                 "pose_spread": [np.inf, np.inf, 0.0]}.items():
        r.GetInputPort(k).FixValue(ctx, v)
    sim = Simulator(r, ctx)
    t, seen, shown = 0.0, {}, None
    while t < 20.0:
        t += 0.02
        sim.AdvanceTo(t)
        cmd = r.GetOutputPort("attention").Eval(ctx)
        if cmd.serial and cmd.serial not in seen:
            seen[cmd.serial] = t
        # the lagging eyes: the newest command older than 0.4 s is what they show
        ready = [s for s, t0 in seen.items() if t - t0 >= 0.4]
        if ready and max(ready) != shown:
            shown = max(ready)
            h = sorted(seen).index(shown)
            r.GetInputPort("gaze_state").FixValue(ctx, GazeState(
                b"k", probs[h], np.arange(12), np.zeros((12, 2)), probs[h], int(np.argmax(
                    probs[h])), shown))
        res = r.GetOutputPort("scene_belief").Eval(ctx)
        if res.done:
            break
    assert res.done and [x.object_id for x in res.recognitions] == ["object_1", "object_2"]
    assert all(x.fixations == 12 for x in res.recognitions)
