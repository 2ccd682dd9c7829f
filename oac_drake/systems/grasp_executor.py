"""``GraspExecutor``: the one place the grasp reflex's motion lives (paper E §3: executing an
EGA), and the arm's only commander. A sequencer asks for one action at a time (``grasp_request``,
a :class:`~oac_drake.systems.messages.GraspRequest` with a new serial), answered on
``grasp_result`` (an :class:`~oac_drake.systems.messages.ExecutorResult`, serial echoed):

* ``GRASP``: the candidates (EGAs, or grasps transferred from memory) in order, each open →
  pre-grasp → approach → force-limited close, judged by the monitor from the jaw width → lift;
  a failed attempt (an :class:`~oac_drake.cognition.records.AttemptRecord` with its
  :class:`Stage`) lets go, goes home, looks, and tries the next candidate unless the scene
  changed (``SCENE_CHANGED``: observe again) — until one holds (``HELD``) or the budget or the
  candidates run out (``EXHAUSTED``).
* ``PLACE``: the held object down at the first reachable spot; ``RELEASE``: let go, go home.

While holding, the birth sequencer moves the object (``motion_request`` → ``motion_result``).
Whether the object is still held is the monitor's ``holding`` (the slip rule lives there); the
executor tells it what it closes on (``ega_type``) and holds (``held_ega_type``). It owns its
IK; its state is its mode, the motion tracked and the request's bookkeeping.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from pydrake.common.value import AbstractValue

from oac_drake import gripper as pg70
from oac_drake.cognition.records import AttemptRecord, Stage, judged_stage
from oac_drake.errors import IkError
from oac_drake.grasping.ega import Egas, GraspOutcome
from oac_drake.station import planning as plan
from oac_drake.station.ik import RobotIk
from oac_drake.systems.messages import (Action, ExecutorResult, GraspRequest, MotionRequest,
                                        MotionResult, Status)
from oac_drake.systems.mode_machine import ModeMachine


Mode = Enum("Mode", [(m.upper(), m) for m in (
    "idle open pregrasp approach close judge lift retreat back check_scene holding move place "
    "lower release withdraw").split()], type=str)


#: modes that wait for the motion (or the jaws' opening) to end before their handler runs
_WAITS = {Mode.OPEN, Mode.PREGRASP, Mode.APPROACH, Mode.LIFT, Mode.RETREAT, Mode.BACK,
          Mode.MOVE, Mode.PLACE, Mode.LOWER, Mode.RELEASE, Mode.WITHDRAW}


@dataclass(frozen=True)
class ExecutorConfig:
    """Motion and timing of the grasp reflex (m, m/s, s)."""

    pregrasp_distance: float = 0.08
    side_pregrasp_distance: float = 0.04  # side approaches: the arm's reach is short there
    # not in the paper: a side approach goes to a point this high above the grasp, over the
    # pre-grasp, and descends to it in a straight line (planning.approach_waypoint)
    side_approach_height: float | None = 0.10
    approach_speed: float = 0.10
    lift_height: float = 0.12
    lift_speed: float = 0.08
    open_seconds: float = 0.4
    motion_settle_seconds: float = 0.25
    min_turn_seconds: float = plan.MIN_MOVE_SECONDS   # shortest motion_request move (5° turns)
    close_timeout: float = 1.5
    scene_change_fraction: float = 0.002  # of pixels changed by > 25 grey levels
    place_clearance: float = 0.004        # G this much higher than at the grasp when placing
    place_approach: float = 0.08          # placing: from this high above, straight down
    place_speed: float = 0.05
    period: float = 0.02


@dataclass(frozen=True)
class _Motion:
    traj: object = None                   # PiecewisePolynomial being tracked
    end: float = 0.0                      # when it (and its settle) is over
    gripper_width: float = pg70.MAX_OPENING
    ega_type: int = 0                     # monitored while closing
    held_type: int = 0                    # EGA type of the held object (0: none)
    grab_request: int = 0
    awaited_frame: int = 0
    mode_start: float = 0.0

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class _Work:
    request: GraspRequest = field(default_factory=GraspRequest)
    position: int = 0                     # next index into the candidates
    current: int = -1                     # the candidate being tried
    attempts: tuple = ()
    t_start: float = 0.0
    t_judge: float = -1.0
    wall: float = 0.0
    outcome: GraspOutcome | None = None
    place_pose: np.ndarray | None = None
    spot: int = -1
    result: ExecutorResult = field(default_factory=ExecutorResult)
    motion_serial: int = 0
    motion_result: MotionResult = field(default_factory=MotionResult)

    def __deepcopy__(self, memo):
        return self


class GraspExecutor(ModeMachine):
    """See the module docstring. ``q_home``: the arm's home joints (6); ``ik_seed``: seed of
    its own IK's restarts."""

    def __init__(self, q_home, config: ExecutorConfig = ExecutorConfig(), ik_seed: int = 1,
                 frame_size=(640, 480), offset: float = 0.002):
        from oac_drake.systems.frame_grabber import CapturedFrame

        self._q_home = np.asarray(q_home, float).copy()
        super().__init__(Mode.IDLE, (_Motion(traj=plan.hold(self._q_home)), _Work()),
                         config.period, offset)
        self._cfg = config
        self._ik = RobotIk(seed=ik_seed)
        self._arm = plan.ArmMotions(self._ik, self._q_home, config.motion_settle_seconds)
        blank = CapturedFrame.blank(*frame_size)
        self._req = self.DeclareAbstractInputPort("grasp_request",
                                                  AbstractValue.Make(GraspRequest()))
        self._mreq = self.DeclareAbstractInputPort("motion_request",
                                                   AbstractValue.Make(MotionRequest()))
        self._outcome = self.DeclareAbstractInputPort(
            "grasp_outcome", AbstractValue.Make(GraspOutcome(False, "", 0.0, 0, False)))
        self._settled = self.DeclareVectorInputPort("width_settled", 1)
        self._trace = self.DeclareAbstractInputPort("width_trace", AbstractValue.Make(()))
        self._holding = self.DeclareVectorInputPort("holding", 1)
        self._width = self.DeclareVectorInputPort("gripper.width_measured", 1)
        self._frame = self.DeclareAbstractInputPort("frame", AbstractValue.Make(blank))
        st = {self.all_state_ticket()}
        m, w_ = (lambda c: self.part(c, 0)), (lambda c: self.part(c, 1))
        self.DeclareVectorOutputPort("arm.desired_state", 12, lambda c, o: o.SetFromVector(
            plan.desired_state(m(c).traj, c.get_time())), {self.time_ticket(), *st})
        for name, get in (("gripper.width_command", lambda c: m(c).gripper_width),
                          ("ega_type", lambda c: m(c).ega_type),
                          ("held_ega_type", lambda c: m(c).held_type),
                          ("grab_request", lambda c: m(c).grab_request)):
            self.declare_state_output(name, None, get, size=1)
        self.declare_state_output("grasp_result", ExecutorResult(), lambda c: w_(c).result)
        self.declare_state_output("motion_result", MotionResult(), lambda c: w_(c).motion_result)
        self.declare_state_output("mode", "", lambda c: self.mode(c).value)
        self.declare_state_output("egas_W", Egas.empty(),
                                  lambda c: w_(c).request.candidates or Egas.empty())

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _q(m: _Motion) -> np.ndarray:
        return plan.end_position(m.traj)

    def X_WG_commanded(self, m: _Motion) -> np.ndarray:
        return self._arm.fk(self._q(m))

    def _move(self, m: _Motion, traj, settle=None) -> _Motion:
        settle = self._cfg.motion_settle_seconds if settle is None else settle
        return replace(m, traj=traj, end=traj.end_time() + settle)

    def _joint_to(self, m, t, X, duration=None, min_seconds=plan.MIN_MOVE_SECONDS):
        return self._arm.joint_to(self._q(m), X, t, m.gripper_width, duration, min_seconds)

    def _linear_to(self, m, t, X, speed, max_joint_step=None):
        return self._arm.linear_to(self._q(m), X, t, m.gripper_width, speed, max_joint_step)

    def _home_via(self, m, t, X_away, speed=None):
        return self._arm.home_via(self._q(m), X_away, t, m.gripper_width, speed)

    def _candidate(self, w: _Work):
        c = w.request.candidates
        return int(c.ega_type[w.current]), c.X_WG[w.current], float(c.opening[w.current])

    def _cand_id(self, w: _Work, i: int) -> int:
        ids = w.request.candidate_ids
        return int(ids[i]) if len(ids) else int(i)

    # ------------------------------------------------------------------ the update
    def step(self, context, t, mode, m, w):
        req = self._req.Eval(context) if self._req.HasValue(context) else GraspRequest()
        mreq = self._mreq.Eval(context) if self._mreq.HasValue(context) else MotionRequest()
        if mode in (Mode.IDLE, Mode.HOLDING):
            if req.serial > w.request.serial and req.action != Action.IDLE:
                new = self._accept(context, mode, m, w, req, t)
            elif mode == Mode.HOLDING and mreq.serial > w.motion_serial:
                new = self._start_motion(m, w, mreq, t)
            else:
                return None
        elif mode in _WAITS and t < m.end - 1e-9:
            return None                       # a motion (or the jaws' opening) is under way
        else:
            new = getattr(self, "_do_" + mode.value)(context, t, m, w)
        if new is not None and new[0] != mode:
            new = (new[0], replace(new[1], mode_start=t), new[2])
        return new

    def _accept(self, context, mode, m, w, req, t):
        w = replace(_Work(motion_serial=w.motion_serial, motion_result=w.motion_result),
                    request=req, result=ExecutorResult(req.serial), t_start=t)
        if req.action == Action.GRASP:
            if mode == Mode.HOLDING:
                return self._finish(mode, m, w, Status.EXHAUSTED, "already holding an object")
            return self._next_candidate(context, m, w, t)
        if req.action == Action.RELEASE:
            return self._start_release(m, w, t)
        if mode != Mode.HOLDING:
            return self._finish(mode, m, w, Status.PLACE_FAILED, "holding nothing to place")
        return self._start_place(m, w, t)

    def _finish(self, mode, m, w, status, message="", **kw):
        res = ExecutorResult(w.request.serial, True, status, w.attempts,
                             X_WG_now=self.X_WG_commanded(m), message=message, **kw)
        return mode, m, replace(w, result=res)

    # ------------------------------------------------------------------ grasp attempts
    def _next_candidate(self, context, m, w, t):
        req = w.request
        n = len(req.candidates) if req.candidates is not None else 0
        if len(w.attempts) >= req.max_attempts or w.position >= n:
            return self._finish(Mode.IDLE, m, w, Status.EXHAUSTED,
                                f"{len(w.attempts)} attempts, {n} candidates")
        i = w.position
        typ = int(req.candidates.ega_type[i])
        w = replace(w, current=i, position=i + 1, t_start=t, t_judge=-1.0,
                    wall=_time.perf_counter(), outcome=None)
        m = replace(m, gripper_width=(float(req.candidates.opening[i]) if typ != 2 else 0.0),
                    ega_type=0, end=t + self._cfg.open_seconds)
        return Mode.OPEN, m, w

    def _do_open(self, context, t, m, w):
        cfg, req = self._cfg, w.request
        _, X, _ = self._candidate(w)
        try:
            traj = plan.pregrasp_motion(
                self._ik, self._q(m), X, t, q_home=self._q_home, jaw_opening=m.gripper_width,
                distance=cfg.pregrasp_distance, side_distance=cfg.side_pregrasp_distance,
                side_height=cfg.side_approach_height, speed=2 * cfg.approach_speed,
                settle=cfg.motion_settle_seconds, max_joint_step=req.max_joint_step,
                known_points_W=req.known_points_W, side_distances=req.side_distances)
        except IkError as e:
            return self._attempt_failed(context, m, w, t, f"motion failed: {e}", Stage.MOTION)
        return Mode.PREGRASP, self._move(m, traj), w

    def _do_pregrasp(self, context, t, m, w):
        _, X, _ = self._candidate(w)
        try:
            traj = self._linear_to(m, t, X, self._cfg.approach_speed, w.request.max_joint_step)
        except IkError as e:
            return self._attempt_failed(context, m, w, t, f"motion failed: {e}", Stage.MOTION)
        return Mode.APPROACH, self._move(m, traj), w

    def _do_approach(self, context, t, m, w):
        typ, _, _ = self._candidate(w)
        # force-limited close (open, for EGA2 from inside), monitored by the jaw width
        return Mode.CLOSE, replace(m, ega_type=typ, gripper_width=pg70.MAX_OPENING if typ == 2
                                   else 0.0), w

    def _do_close(self, context, t, m, w):
        settled = self._settled.Eval(context)[0] > 0.5
        if not settled and t < m.mode_start + self._cfg.close_timeout:
            return None
        return Mode.JUDGE, m, w

    def _do_judge(self, context, t, m, w):
        typ, _, _ = self._candidate(w)
        out = self._outcome.Eval(context)
        w = replace(w, outcome=out, t_judge=t)
        if not out.success:
            return self._attempt_failed(context, m, w, t, out.reason, judged_stage(out.reason))
        m = replace(m, ega_type=0, held_type=typ)          # the monitor latches the width
        try:
            X = plan.lifted_pose(self.X_WG_commanded(m), self._cfg.lift_height)
            traj = self._linear_to(m, t, X, self._cfg.lift_speed)
        except IkError as e:
            return self._attempt_failed(context, m, w, t, f"motion failed: {e}", Stage.MOTION)
        return Mode.LIFT, self._move(m, traj), w

    def _do_lift(self, context, t, m, w):
        if self._holding.Eval(context)[0] < 0.5:
            wm = float(self._width.Eval(context)[0])
            return self._attempt_failed(context, m, w, t, f"lost during the lift (width "
                                                          f"{wm * 1000:.1f} mm)",
                                        Stage.LOST_AT_LIFT)
        w = self._record(w, t, True, "holding", Stage.NONE)
        typ, X, _ = self._candidate(w)
        return self._finish(Mode.HOLDING, m, w, Status.HELD, "holding",
                            held=self._cand_id(w, w.current), grasp_width=w.outcome.final_width,
                            X_WG_grasp=np.asarray(X, float))

    def _record(self, w, t, success, reason, stage):
        req = w.request
        typ, _, _ = self._candidate(w)
        out = w.outcome
        width = float(out.final_width) if out is not None and np.isfinite(out.final_width) \
            else 0.0
        att = AttemptRecord(req.attempt_base + len(w.attempts), req.observation, typ,
                            req.candidates.params[w.current].round(5).tolist(), bool(success),
                            reason, width, [], [], _time.perf_counter() - w.wall,
                            t_start=w.t_start, t_judge=w.t_judge if w.t_judge >= 0 else t,
                            t_end=t, stage=stage.value if stage != Stage.NONE else "",
                            candidate=self._cand_id(w, w.current))
        return replace(w, attempts=w.attempts + (att,))

    def _attempt_failed(self, context, m, w, t, reason, stage):
        trace = tuple(self._trace.Eval(context)) if self._trace.HasValue(context) else ()
        w = self._record(w, t, False, reason, stage)
        att = w.attempts[-1]
        att.width_trace.extend(float(x) for x in trace)
        typ, _, _ = self._candidate(w)
        m = replace(m, ega_type=0, held_type=0, end=t + self._cfg.open_seconds,
                    gripper_width=0.0 if typ == 2 else pg70.MAX_OPENING)
        return Mode.RETREAT, m, w

    # ------------------------------------------------------------------ retreat, look
    def _do_retreat(self, context, t, m, w):
        """The jaws have let go: back along the approach, then home."""
        X = plan.retreat_pose(self.X_WG_commanded(m), self._cfg.pregrasp_distance)
        return Mode.BACK, self._move(m, self._home_via(m, t, X)), w

    def _do_back(self, context, t, m, w):
        if w.request.action == Action.RELEASE:
            return self._finish(Mode.IDLE, m, w, Status.RELEASED, "let go")
        frame = self._frame.Eval(context)
        m = replace(m, grab_request=m.grab_request + 1, awaited_frame=frame.frame_id + 1)
        return Mode.CHECK_SCENE, m, w

    def _do_check_scene(self, context, t, m, w):
        frame = self._frame.Eval(context)
        if frame.frame_id < m.awaited_frame:
            return None
        req = w.request
        more = (len(w.attempts) < req.max_attempts and req.candidates is not None
                and w.position < len(req.candidates))
        if more and req.reference_rgb is not None and scene_changed(
                frame.left_rgb, req.reference_rgb, self._cfg.scene_change_fraction):
            return self._finish(Mode.IDLE, m, w, Status.SCENE_CHANGED,
                                "a failed attempt changed the scene")
        return self._next_candidate(context, m, w, t)

    # ------------------------------------------------------------------ holding: moves
    def _start_motion(self, m, w, mreq, t):
        w = replace(w, motion_serial=mreq.serial, motion_result=MotionResult(mreq.serial))
        try:
            traj = self._joint_to(m, t, mreq.X_WG, mreq.duration, self._cfg.min_turn_seconds)
        except IkError as e:
            return Mode.HOLDING, m, replace(w, motion_result=MotionResult(
                mreq.serial, True, False, str(e)[:160]))
        return Mode.MOVE, self._move(m, traj, mreq.settle), w

    def _do_move(self, context, t, m, w):
        return Mode.HOLDING, m, replace(w, motion_result=MotionResult(w.motion_serial, True,
                                                                      True, "moved"))

    # ------------------------------------------------------------------ place, release
    def _start_place(self, m, w, t):
        cfg, req = self._cfg, w.request
        cands = list(enumerate(req.place_poses)) if len(req.place_poses) else \
            plan.place_poses(req.X_WG_grasp, req.spots, cfg.place_clearance)
        try:
            traj, X, k = plan.place_motion(self._ik, self._q(m), cands, t, q_home=self._q_home,
                                           jaw_opening=m.gripper_width,
                                           approach=cfg.place_approach)
        except IkError as e:
            return self._finish(Mode.HOLDING, m, w, Status.PLACE_FAILED, str(e))
        return Mode.PLACE, self._move(m, traj), replace(w, place_pose=X, spot=k)

    def _do_place(self, context, t, m, w):
        try:
            traj = self._linear_to(m, t, w.place_pose, self._cfg.place_speed)
        except IkError as e:
            return self._finish(Mode.HOLDING, m, w, Status.PLACE_FAILED,
                                f"cannot lower the object: {e}")
        return Mode.LOWER, self._move(m, traj), w

    def _do_lower(self, context, t, m, w):
        return Mode.RELEASE, replace(m, held_type=0, end=t + self._cfg.open_seconds,
                                     gripper_width=0.0 if m.held_type == 2
                                     else pg70.MAX_OPENING), w

    def _do_release(self, context, t, m, w):
        up = plan.lifted_pose(w.place_pose, self._cfg.place_approach)
        traj = self._home_via(m, t, up, 2 * self._cfg.place_speed)
        return Mode.WITHDRAW, self._move(m, traj), w

    def _do_withdraw(self, context, t, m, w):
        return self._finish(Mode.IDLE, m, w, Status.PLACED, f"placed at spot {w.spot}",
                            spot=w.spot)

    def _start_release(self, m, w, t):
        """Let go of whatever is held (or nothing) where the hand is, then back and home."""
        m = replace(m, ega_type=0, held_type=0, end=t + self._cfg.open_seconds,
                    gripper_width=0.0 if m.held_type == 2 else pg70.MAX_OPENING)
        return Mode.RETREAT, m, w


def scene_changed(a: np.ndarray, b: np.ndarray, fraction: float) -> bool:
    """More than ``fraction`` of the pixels changed by > 25 grey levels between two RGB images."""
    return float(np.mean(np.abs(a.astype(np.int16).mean(axis=2) - b.astype(np.int16).mean(
        axis=2)) > 25)) > fraction
