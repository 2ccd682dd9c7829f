"""``OacSupervisor``: the sequencing of paper E's two OACs as a mode machine inside the simulator.

Paper E has two Object-Action Complexes: **B1**, the object-independent grasp reflex (trigger:
co-planar primitives → elementary grasping actions, EGAs; evaluation: the jaw width, §3.1), and
**B2**, accumulation (trigger: B1's success; the object is turned 5° per frame in front of the
stereo head and the primitives that move as the hand's motion predicts are confirmed, §4.1:
"the birth of the object"). This LeafSystem runs them, the way the manipulation course's
``Planner`` runs a pick-and-place: the mode and everything decided so far live in one abstract
state (:class:`SupervisorState`), advanced by a periodic unrestricted update; the outputs are
the station's commands.

Modes (``mode`` output)::

    settle → observe → propose → open → pregrasp → approach → close → judge → lift
      → present → capture → (rotate → capture) × frames → born            (terminal)
    judge/lift failure → retreat → check_scene → next EGA (pregrasp) or observe again
    nothing to try / every EGA failed → failed                            (terminal)
    with ``until="grasped"``: a successful lift ends in ``grasped``        (terminal)

What it decides, as the scripted episode did: re-observe when a failed attempt changed the scene
(the left image differs from the observed one by more than ``scene_change_fraction`` of its
pixels), stop accumulating when the jaw width says the object slipped, side approaches through
a waypoint above the pre-grasp, the attempt and observation limits, and a grasp judged a success
whose object does not move with the hand (no primitive confirmed during the first
``false_success_frames`` accumulation frames) counted as a **false success**, not a birth. It
never reads ground truth: its inputs are the robot's perception and proprioception. In a terminal
mode it holds its last command; a simulator monitor (:func:`oac_drake.oac.episode.
terminal_monitor`) can stop the simulation there.

It pulls perception when it needs it (the EGA proposal only in ``propose``), asks the frame
grabber for a frame by raising ``grab_request`` and waits for ``frame_id`` to reach it.

Input ports: ``proposal`` (:class:`~oac_drake.grasping.ega.Proposal`), ``primitives_2d_left``,
``primitives_2d_right``, ``grasp_outcome``, ``width_settled``, ``width_trace``,
``gripper.width_measured``,
``frame`` (:class:`~oac_drake.systems.frame_grabber.CapturedFrame`), ``accumulation_state``,
``accumulation_reports``.
Output ports: ``arm.desired_state`` (12), ``gripper.width_command`` (1), ``ega_type`` (1: the
EGA type being monitored, 0 = none), ``grab_request`` (1), ``accumulation_session`` (1),
``egas_W`` (the current observation's ranked EGAs), ``mode`` (str), ``objects_born`` (1),
``episode`` (:class:`SupervisorState`).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from oac_drake import gripper as pg70
from oac_drake.accumulation.accumulator import AccumulationParams, AccumulationState
from oac_drake.errors import IkError, InputError
from oac_drake.grasping import ega as E
from oac_drake.cognition.records import AttemptRecord, ObjectBorn, OacRecord, Observation
from oac_drake.perception.types import Primitives2D, Primitives3D
from oac_drake.station import planning as plan
from oac_drake.systems.supervisor_lifecycle import LifecycleModes

TERMINAL = ("born", "failed", "grasped", "explored", "done")
# the known-objects area: free spots at the table's right side, reachable, outside the workspace
PARKING = ((0.34, -0.25), (0.34, -0.13), (0.34, -0.01), (0.34, 0.09), (0.26, -0.28),
           (0.42, -0.19))


@dataclass(frozen=True)
class SupervisorConfig:
    """Parameters of the episode (distances m, angles deg, times s)."""

    # "birth": paper E's episode (until "born" or "grasped"); "explore": birth after birth,
    # learning and placing each object, until no EGA succeeds; "recognise": recognise, localise,
    # plan and execute with the object memory (supervisor_lifecycle.py)
    task: str = "birth"
    until: str = "born"                   # "born" (B1 + B2) or "grasped" (B1 only)
    # "egas": grasp the reflex's EGAs (paper E); "given": the ``grasp_candidates`` input (e.g. a
    # scripted grasp, or a grasp transferred from memory), tried in its order
    grasp_source: str = "egas"
    max_attempts: int = 6                 # EGAs tried in total
    max_observations: int = 6             # a failure that changed the scene → observe again
    max_ik_checks: int = 100              # EGAs (best ranked first) sent to the IK stage
    settle_time: float = 0.1              # objects settle before the first observation
    period: float = 0.02                  # of the mode machine's update
    pregrasp_distance: float = 0.08
    side_pregrasp_distance: float = 0.04  # side approaches: the arm's reach is short there
    # not in the paper: a side approach goes to a point this high above the grasp, over the
    # pre-grasp, and descends to it in a straight line (see planning.approach_waypoint)
    side_approach_height: float | None = 0.10
    # not in the paper: recognise task, a transferred side grasp descends to the first of these
    # pre-grasp distances whose descent clears the object's model and the perceived scene
    # (planning.rank_side_pregrasps); () = side_pregrasp_distance always
    transfer_side_distances: tuple = (0.04, 0.06, 0.08, 0.10)
    # a straight-line approach (to the pre-grasp and the grasp) whose IK jumps more than this
    # (rad) on one joint between two waypoints is refused (planning.linear_path); None: not
    # checked (the reflex benchmarks were
    # published without the check; the life cycle's recognise task sets it)
    max_joint_step: float | None = None
    # recognise: a pick after other actions first localises the object again in a fresh frame,
    # in the hypothesis nearest (horizontally, within this radius, m) to where it was; 0: never
    relocalise_radius: float = 0.06
    approach_speed: float = 0.10
    lift_height: float = 0.12
    lift_speed: float = 0.08
    open_seconds: float = 0.4
    motion_settle_seconds: float = 0.25
    close_timeout: float = 1.5
    # hold at measured width - this; None: keep commanding "closed" (force-limited). With the
    # coupled PG 70 jaws a squeeze only adds false "lost" verdicts (docs/birth.md)
    hold_squeeze: float | None = None
    frames: int = 36                      # accumulation frames (incl. the first)
    step_deg: float = 5.0
    frame_move_seconds: float | None = None   # None: planning.move_duration
    frame_settle_seconds: float = 0.25
    yaw_fraction: float = 0.67            # part of the frames turning about the vertical axis
    present_position: tuple = (0.0, 0.02, 0.26)
    scene_change_fraction: float = 0.002  # of pixels changed by > 25 grey levels → re-observe
    min_model_primitives: int = 5         # fewer confirmed features: nothing was born
    model_min_observations: int = 2       # not in the paper: also re-reconstructed by stereo
    # a grasp judged a success whose first this-many accumulation frames confirm no primitive
    # moved with the hand: a false success (the jaws stopped on something that did not follow)
    false_success_frames: int = 8
    # until="grasped": after the lift, turn the object this many frames (5° each) and count the
    # grasp only if predictions are confirmed (honest judgement: 0 = the jaw width alone)
    verify_frames: int = 0
    keep_images: int = 4                  # accumulation frames kept for the figures
    proposal: E.ProposalParams = E.ProposalParams()
    rules: E.SuccessRules = E.SuccessRules()
    accumulation: AccumulationParams = AccumulationParams()
    # the life cycle
    max_objects: int = 6                  # explore: births at most
    parking_spots: tuple = PARKING        # explore: where born objects are put down ("bin")
    place_clearance: float = 0.004        # G this much higher than at the grasp when placing
    place_approach: float = 0.08          # placing: from this high above, straight down
    place_speed: float = 0.05
    saccades: int = 12                    # recognise: NIM-CLASS^TD fixations per hypothesis
    saccade_period: float = 0.05          # (the gaze controller's period in the diagram)
    goal: str = "all-in:bin"              # recognise: the planner's goal (oac_drake.cognition.pddl)
    locations: dict = field(default_factory=lambda: {
        "bin": PARKING, "left": ((-0.22, -0.22), (-0.30, -0.12)),
        "right": ((0.20, -0.24), (0.12, -0.28))})

    def __post_init__(self):
        if self.task not in ("birth", "explore", "recognise"):
            raise InputError(f"SupervisorConfig.task: expected 'birth', 'explore' or "
                             f"'recognise', got {self.task!r}")
        if self.grasp_source not in ("egas", "given"):
            raise InputError(f"SupervisorConfig.grasp_source: expected 'egas' or 'given', got "
                             f"{self.grasp_source!r}")
        if self.until not in ("born", "grasped"):
            raise InputError(f"SupervisorConfig.until: expected 'born' or 'grasped', got "
                             f"{self.until!r}")
        for name in ("max_attempts", "max_observations", "frames"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"SupervisorConfig.{name}: expected >= 1, got "
                                 f"{getattr(self, name)}")


@dataclass(frozen=True)
class AccumulationFrame:
    """Proprioception and counts at one accumulation frame (for the figures and JSON)."""

    frame: int
    time: float
    X_WG: np.ndarray
    width: float
    jaw_offset: float
    num_accumulated: int
    num_model: int
    eliminated_gripper: int


@dataclass(frozen=True)
class SupervisorState:
    """The mode machine's state: the mode, the motion being tracked and the episode so far.

    Immutable: each update makes a new one with :func:`dataclasses.replace`; its arrays and
    records are shared, never changed, so the simulator's state copies cost nothing."""

    mode: str = "settle"
    mode_start: float = 0.0
    traj: object = None                   # PiecewisePolynomial being tracked
    motion_end: float = 0.0               # when the current motion (+ settle) is over
    next_mode: str = ""                   # after the motion
    gripper_width: float = pg70.MAX_OPENING
    ega_type: int = 0                     # monitored EGA type
    grab_request: int = 0
    awaited_frame: int = 0
    session: int = 0                      # accumulation session (object being born)
    # the episode so far
    observations: tuple = ()
    order_position: int = 0               # next index into the current observation's order
    attempts: tuple = ()
    attempt_start: float = 0.0
    attempt_wall: float = 0.0
    judge_time: float = 0.0
    width_trace: tuple = ()               # jaw widths sampled while closing
    current: int = -1                     # index of the EGA being tried
    grasp_width: float = 0.0
    width0: float = 0.0                   # at the start of accumulation
    frame_index: int = 0                  # accumulation frame k
    schedule: tuple = ()                  # orientations of G for the accumulation frames
    schedule_alt: tuple = ()              # ... turning the other way (when one is unreachable)
    verifying: bool = False               # until="grasped": the verify frames are running
    frames: tuple = ()
    images: tuple = ()                    # (k, left_rgb, predicted uv, μ) for a few frames
    stop_reason: str = ""
    oac_records: tuple = ()
    objects_born: int = 0
    false_successes: int = 0
    object_born: ObjectBorn | None = None
    outcome: str = ""
    log: tuple = ()                       # (time, message)
    timings: tuple = ()                   # (name, wall seconds)
    # the life cycle (supervisor_lifecycle.py)
    learning: object = None               # LearnCommand (output to the object memory)
    learning_id: str = ""
    known: tuple = ()                     # ids committed by this episode
    births: tuple = ()                    # (object id, index of the attempt that picked it)
    attempts_base: int = 0                # attempts / observations before the current object
    observations_base: int = 0
    place_grasp: object = None            # X_WG at the grasp of the held object
    place_pose: object = None
    spots_used: tuple = ()
    hypotheses: tuple = ()                # recognise: object hypotheses of the scene
    scene: object = None                  # the scene's 3D primitives
    hyp_index: int = 0
    recognitions: tuple = ()
    attention: object = None              # AttentionCommand (output)
    to_localise: tuple = ()
    localising: str = ""
    poses: tuple = ()                     # (object id, X_WO, spread)
    problem: str = ""
    plan_steps: tuple = ()
    step_index: int = 0
    step_results: tuple = ()              # (object id, picked, attempts)
    picking: object = None                # object id being picked
    holding: object = None
    # recognise: before a pick that follows other actions, the object is localised again in a
    # fresh frame (the earlier ones may have moved it): the step it was done for, the new
    # segmentation, and the new estimates (object id, X_WO; the latest counts)
    relocalised_step: int = -1
    relocalise_resume: bool = False       # ... after a failed attempt of the same pick
    fresh_hypotheses: tuple = ()
    pick_poses: tuple = ()

    def __deepcopy__(self, memo):
        return self

    @property
    def terminal(self) -> bool:
        return self.mode in TERMINAL


class OacSupervisor(LifecycleModes, LeafSystem):
    """The mode machine of paper E's grasp-reflex and accumulation OACs (module docstring).

    Args:
        ik: the station's robot-only IK (:class:`~oac_drake.station.ik.RobotIk`).
        q_home: home joints (6).
        stereo: the stereo calibration (image size).
        config: :class:`SupervisorConfig`.
        progress: optional ``callable(str)`` told of each decision (e.g. ``print``).
        offset: phase of the periodic update (after the frame grabber's and the monitor's
            ticks at the same instant, so it sees their new values).
    """

    def __init__(self, ik, q_home, stereo, config: SupervisorConfig = SupervisorConfig(),
                 progress: Callable[[str], None] | None = None, offset: float = 0.002):
        super().__init__()
        self._ik = ik
        self._q_home = np.asarray(q_home, float).copy()
        self._cfg = config
        self._progress = progress
        self._size = (stereo.left.width, stereo.left.height)
        self._state = self.DeclareAbstractState(AbstractValue.Make(
            SupervisorState(traj=plan.hold(self._q_home))))
        from oac_drake.systems.frame_grabber import CapturedFrame

        w, h = self._size
        empty_frame = CapturedFrame(0, 0.0, np.zeros((h, w, 4), np.uint8),
                                    np.zeros((h, w, 4), np.uint8), np.eye(4), 0.0, 0.0)
        empty_prop = E.Proposal(Primitives3D.empty(), np.zeros((0, 2), int), E.Egas.empty(),
                              E.Egas.empty(), E.ReductionTable(), np.zeros(0, int))
        self._in = {
            "proposal": self.DeclareAbstractInputPort("proposal", AbstractValue.Make(empty_prop)),
            "p2l": self.DeclareAbstractInputPort("primitives_2d_left",
                                                 AbstractValue.Make(Primitives2D.empty())),
            "p2r": self.DeclareAbstractInputPort("primitives_2d_right",
                                                 AbstractValue.Make(Primitives2D.empty())),
            "outcome": self.DeclareAbstractInputPort(
                "grasp_outcome", AbstractValue.Make(E.GraspOutcome(False, "", 0.0, 0, False))),
            "settled": self.DeclareVectorInputPort("width_settled", 1),
            "trace": self.DeclareAbstractInputPort("width_trace", AbstractValue.Make(())),
            "width": self.DeclareVectorInputPort("gripper.width_measured", 1),
            "frame": self.DeclareAbstractInputPort("frame", AbstractValue.Make(empty_frame)),
            "acc": self.DeclareAbstractInputPort(
                "accumulation_state", AbstractValue.Make(AccumulationState.empty())),
            "reports": self.DeclareAbstractInputPort("accumulation_reports",
                                                     AbstractValue.Make(())),
            "given": self.DeclareAbstractInputPort("grasp_candidates",
                                                   AbstractValue.Make(E.Egas.empty())),
            # the life cycle
            "knowledge": self.DeclareAbstractInputPort("knowledge", AbstractValue.Make(None)),
            "p3": self.DeclareAbstractInputPort("primitives_3d_W",
                                                AbstractValue.Make(Primitives3D.empty("W"))),
            "gaze": self.DeclareAbstractInputPort("gaze_state", AbstractValue.Make(None)),
            "gng": self.DeclareAbstractInputPort("gng_candidates", AbstractValue.Make(None)),
            "X_WO": self.DeclareAbstractInputPort("X_WO", AbstractValue.Make(RigidTransform())),
            "pose_spread": self.DeclareVectorInputPort("pose_spread", 3),
            "cloud": self.DeclareAbstractInputPort("rgbd.point_cloud_W",
                                                   AbstractValue.Make(PointCloud(0))),
        }
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.period, offset, self._update)
        state_only = {self.all_state_ticket()}
        self.DeclareVectorOutputPort("arm.desired_state", 2 * self._q_home.size, self._calc_arm,
                                     {self.time_ticket(), self.all_state_ticket()})
        self.DeclareVectorOutputPort("gripper.width_command", 1,
                                     lambda c, o: o.SetAtIndex(0, self.state(c).gripper_width),
                                     state_only)
        self.DeclareVectorOutputPort("ega_type", 1,
                                     lambda c, o: o.SetAtIndex(0, self.state(c).ega_type),
                                     state_only)
        self.DeclareVectorOutputPort("grab_request", 1,
                                     lambda c, o: o.SetAtIndex(0, self.state(c).grab_request),
                                     state_only)
        self.DeclareVectorOutputPort("accumulation_session", 1,
                                     lambda c, o: o.SetAtIndex(0, self.state(c).session),
                                     state_only)
        self.DeclareAbstractOutputPort("egas_W", lambda: AbstractValue.Make(E.Egas.empty()),
                                       self._calc_egas, state_only)
        self.DeclareAbstractOutputPort("mode", lambda: AbstractValue.Make(""),
                                       lambda c, o: o.set_value(self.state(c).mode), state_only)
        self.DeclareVectorOutputPort("objects_born", 1,
                                     lambda c, o: o.SetAtIndex(0, self.state(c).objects_born),
                                     state_only)
        self.DeclareAbstractOutputPort("episode", lambda: AbstractValue.Make(SupervisorState()),
                                       lambda c, o: o.set_value(self.state(c)), state_only)
        from oac_drake.systems.attention import AttentionCommand
        from oac_drake.systems.object_memory import LearnCommand

        self.DeclareAbstractOutputPort(
            "learning", lambda: AbstractValue.Make(LearnCommand()),
            lambda c, o: o.set_value(self.state(c).learning or LearnCommand()), state_only)
        self.DeclareAbstractOutputPort(
            "attention", lambda: AbstractValue.Make(AttentionCommand()),
            lambda c, o: o.set_value(self.state(c).attention or AttentionCommand()), state_only)

    # ------------------------------------------------------------------ outputs
    @property
    def config(self) -> SupervisorConfig:
        return self._cfg

    def state(self, context) -> SupervisorState:
        return context.get_abstract_state(self._state).get_value()

    def _calc_arm(self, context, output: BasicVector):
        output.SetFromVector(plan.desired_state(self.state(context).traj, context.get_time()))

    def _calc_egas(self, context, output):
        s = self.state(context)
        output.set_value(s.observations[-1].reduced if s.observations else E.Egas.empty())

    # ------------------------------------------------------------------ helpers
    def _say(self, s: SupervisorState, t: float, msg: str) -> SupervisorState:
        if self._progress is not None:
            self._progress(msg)
        return replace(s, log=s.log + ((round(t, 3), msg),))

    def _enter(self, s: SupervisorState, mode: str, t: float, **kw) -> SupervisorState:
        return replace(s, mode=mode, mode_start=t, **kw)

    def _commanded_q(self, s: SupervisorState) -> np.ndarray:
        return plan.end_position(s.traj)

    def _move(self, s, t, traj, next_mode, settle=None, mode="moving") -> SupervisorState:
        settle = self._cfg.motion_settle_seconds if settle is None else settle
        return replace(s, traj=traj, motion_end=traj.end_time() + settle, next_mode=next_mode,
                       mode=s.mode if mode == "moving" else mode, mode_start=t)

    def _joint_move_to(self, s, t, X_WG, duration=None):
        q0 = self._commanded_q(s)
        q = self._ik.solve(X_WG, q0, self._q_home, jaw_opening=s.gripper_width)
        return plan.joint_move(q0, q, t, duration)

    def _linear_to(self, s, t, X_WG, speed, t0=None, approach: bool = False):
        """A straight-line motion to X_WG; ``approach`` (towards a grasp): refused on an IK
        jump when ``max_joint_step`` is set."""
        return plan.linear_path(self._ik, self._commanded_q(s), X_WG, t if t0 is None else t0,
                                speed=speed, q_home=self._q_home, jaw_opening=s.gripper_width,
                                max_joint_step=self._cfg.max_joint_step if approach else None)

    def _request_frame(self, s: SupervisorState, frame_id: int) -> SupervisorState:
        return replace(s, grab_request=s.grab_request + 1, awaited_frame=frame_id + 1)

    # ------------------------------------------------------------------ the update
    def _update(self, context, state):
        s = self.state(context)
        if s.terminal:
            return EventStatus.DidNothing()
        t = float(context.get_time())
        handler = getattr(self, "_mode_" + s.mode)
        new = handler(context, s, t)
        if new is s:
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(self._state).set_value(new)
        return EventStatus.Succeeded()

    # motions: every moving mode waits for the end of its trajectory (+ settle)
    def _motion_done(self, s, t) -> bool:
        return t >= s.motion_end - 1e-9

    def _mode_settle(self, context, s, t):
        if t < self._cfg.settle_time:
            return s
        return self._start_observation(context, s, t)

    # -------------------------------------------------------------- B1: observe, propose
    def _start_observation(self, context, s, t):
        frame = self._in["frame"].Eval(context)
        return self._enter(self._request_frame(s, frame.frame_id), "observe", t, ega_type=0)

    def _mode_observe(self, context, s, t):
        frame = self._in["frame"].Eval(context)
        if frame.frame_id < s.awaited_frame:
            return s
        if self._cfg.task == "recognise":
            return self._mode_segment(context, s, t)
        return self._enter(s, "propose", t)

    def _mode_propose(self, context, s, t):
        cfg = self._cfg
        frame = self._in["frame"].Eval(context)
        w0 = _time.perf_counter()
        if cfg.grasp_source == "given":
            given = self._in["given"].Eval(context)
            table = E.ReductionTable()
            table.add("given grasp candidates", len(given), len(given))
            prop = E.Proposal(Primitives3D.empty(), np.zeros((1, 2), int), given, given, table,
                              np.zeros(0, int))
        else:
            prop = self._in["proposal"].Eval(context)
        n2 = [len(self._in[k].Eval(context)) if self._in[k].HasValue(context) else 0
              for k in ("p2l", "p2r")]
        obs = Observation(len(s.observations), t, frame, n2[0], n2[1], prop.primitives,
                          prop.pairs, prop.egas, prop.reduced, prop.table,
                          np.arange(len(prop.reduced)), _time.perf_counter() - w0)
        s = replace(s, observations=s.observations + (obs,), order_position=0)
        s = self._say(s, t, f"observation {obs.index}: {obs.num_2d_left}/{obs.num_2d_right} 2D, "
                            f"{len(prop.primitives)} 3D primitives, {len(prop.pairs)} co-planar "
                            f"pairs, {len(prop.egas)} EGAs, {len(prop.reduced)} after reduction")
        s = self._say(s, t, prop.table.format())
        if len(prop.pairs) == 0:
            return self._fail(s, t, "no co-planar pairs of primitives: nothing to propose")
        if len(prop.reduced) == 0:
            return self._fail(s, t, "no EGA survived the reductions (none reachable / "
                                    "collision free)")
        return self._next_ega(context, s, t)

    def _next_ega(self, context, s, t):
        cfg = self._cfg
        obs = s.observations[-1]
        if (len(s.attempts) - s.attempts_base >= cfg.max_attempts
                or s.order_position >= len(obs.order)):
            if cfg.task == "recognise":
                return self._pick_failed(context, s, t)
            return self._fail(s, t, f"every EGA failed ({len(s.attempts) - s.attempts_base} "
                                    f"attempts, {len(s.observations) - s.observations_base} "
                                    f"observations)")
        i = int(obs.order[s.order_position])
        typ = int(obs.reduced.ega_type[i])
        delta = float(obs.reduced.opening[i])
        s = replace(s, current=i, order_position=s.order_position + 1, attempt_start=t,
                    judge_time=-1.0,
                    attempt_wall=_time.perf_counter(),
                    gripper_width=(delta if typ != 2 else 0.0), ega_type=0)
        return self._enter(s, "open", t)

    # -------------------------------------------------------------- B1: execute an EGA
    def _ega(self, s):
        obs = s.observations[-1]
        return (int(obs.reduced.ega_type[s.current]), obs.reduced.X_WG[s.current],
                float(obs.reduced.opening[s.current]))

    def _mode_open(self, context, s, t):
        if t < s.mode_start + self._cfg.open_seconds:
            return s
        cfg = self._cfg
        typ, X, _ = self._ega(s)
        distances = [cfg.side_pregrasp_distance]
        if (cfg.task == "recognise" and s.picking is not None and cfg.transfer_side_distances
                and plan.is_side_approach(X)):
            # a transferred side grasp: the pre-grasp whose descent clears what is known to be
            # there (the object's model at its estimated pose, the scene's perceived points)
            ranked = plan.rank_side_pregrasps(X, self._known_points_W(context, s),
                                              s.gripper_width, cfg.transfer_side_distances,
                                              cfg.side_approach_height)
            distances = [d for d, _ in ranked]
        for k, d in enumerate(distances):
            pre = plan.pregrasp_pose(X, cfg.pregrasp_distance, d)
            above = plan.approach_waypoint(X, pre, cfg.side_approach_height)
            try:
                if above is not None:
                    first = self._joint_move_to(s, t, above)
                    s1 = self._move(s, t, first, "approach")
                    # then straight down to the pre-grasp, twice the approach speed
                    second = plan.linear_path(self._ik, plan.end_position(first), pre,
                                              s1.motion_end, speed=2 * cfg.approach_speed,
                                              q_home=self._q_home, jaw_opening=s.gripper_width,
                                              max_joint_step=cfg.max_joint_step)
                    # the settle between the two segments: hold, then the linear segment
                    traj = plan.with_pause(first, s1.motion_end, second)
                else:
                    traj = self._joint_move_to(s, t, pre)
                break
            except IkError as e:
                if k + 1 == len(distances):
                    return self._attempt_failed(context, s, t, f"motion failed: {e}",
                                                float(self._in["width"].Eval(context)[0]), ())
        return self._move(self._enter(s, "pregrasp", t), t, traj, "approach")

    def _mode_pregrasp(self, context, s, t):
        if not self._motion_done(s, t):
            return s
        typ, X, _ = self._ega(s)
        try:
            traj = self._linear_to(s, t, X, self._cfg.approach_speed, approach=True)
        except IkError as e:
            return self._attempt_failed(context, s, t, f"motion failed: {e}",
                                        float(self._in["width"].Eval(context)[0]), ())
        return self._move(self._enter(s, "approach", t), t, traj, "close")

    def _mode_approach(self, context, s, t):
        if not self._motion_done(s, t):
            return s
        typ, _, _ = self._ega(s)
        # force-limited close (open, for EGA2 from inside), monitored by the jaw width
        return self._enter(s, "close", t, ega_type=typ,
                           gripper_width=pg70.MAX_OPENING if typ == 2 else 0.0)

    def _mode_close(self, context, s, t):
        settled = self._in["settled"].Eval(context)[0] > 0.5
        if not settled and t < s.mode_start + self._cfg.close_timeout:
            return s
        return self._enter(s, "judge", t)

    def _mode_judge(self, context, s, t):
        cfg = self._cfg
        typ, _, _ = self._ega(s)
        out = self._in["outcome"].Eval(context)
        trace = tuple(self._in["trace"].Eval(context))
        if not out.success:
            return self._attempt_failed(context, s, t, out.reason, out.final_width, trace)
        s = replace(s, grasp_width=out.final_width, ega_type=0, judge_time=t, width_trace=trace)
        if cfg.hold_squeeze is not None:
            # hold at a width just inside (outside, EGA2) the measured one instead of "closed"
            s = replace(s, gripper_width=(max(0.0, out.final_width - cfg.hold_squeeze) if typ != 2
                                          else min(pg70.MAX_OPENING,
                                                   out.final_width + cfg.hold_squeeze)))
        try:
            X = plan.lifted_pose(self._ik.fk(self._commanded_q(s)).GetAsMatrix4(),
                                 cfg.lift_height)
            traj = self._linear_to(s, t, X, cfg.lift_speed)
        except IkError as e:
            return self._attempt_failed(context, s, t, f"motion failed: {e}", out.final_width,
                                        trace)
        return self._move(self._enter(s, "lift", t), t, traj, "present")

    def _mode_lift(self, context, s, t):
        if not self._motion_done(s, t):
            return s
        cfg = self._cfg
        typ, _, _ = self._ega(s)
        w = float(self._in["width"].Eval(context)[0])
        # the paper's rule again after the lift: nothing between the jaws means they reached
        # their command (fully closed / fully open, or the hold target)
        gone = not E.still_holding(typ, s.grasp_width, w, cfg.rules, slip_tolerance=np.inf)
        if cfg.hold_squeeze is not None:
            gone |= abs(w - s.gripper_width) < cfg.rules.settle_tolerance + 0.0005
        if gone:
            return self._attempt_failed(context, s, t, f"lost during the lift (width "
                                                       f"{w * 1000:.1f} mm)", s.grasp_width,
                                        s.width_trace)
        s = self._record_attempt(s, t, True, "holding", s.grasp_width, s.width_trace)
        if cfg.task == "recognise":
            return self._picked(context, s, t)
        verify = cfg.until == "grasped" and cfg.task == "birth" and cfg.verify_frames > 0
        if cfg.until == "grasped" and cfg.task == "birth" and not verify:
            return self._finish(s, t, "grasped", "grasped and lifted (accumulation not run)")
        # B2: accumulation, a new session of the accumulator (with until="grasped" and
        # verify_frames: a few frames only, to see whether the object moves with the hand)
        X_WG = self._ik.fk(self._commanded_q(s)).GetAsMatrix4()
        n = cfg.verify_frames if verify else cfg.frames
        sched = [tuple(plan.rotation_schedule(X_WG[:3, :3], n, sgn * cfg.step_deg,
                                              cfg.yaw_fraction)) for sgn in (1.0, -1.0)]
        s = replace(s, session=s.session + 1, width0=w, frame_index=0, frames=(), images=(),
                    stop_reason="", schedule=sched[0], schedule_alt=sched[1],
                    verifying=verify)
        if cfg.task == "explore":             # the frames teach the object memory too
            kb = self._kb(context)
            s = replace(s, learning=self._learning(
                s, mode="collect", session=s.session,
                object_id=kb.next_id() if kb is not None else ""))
        return self._goto_frame(context, s, t, 0, "present")

    # -------------------------------------------------------------- B2: accumulate
    def _goto_frame(self, context, s, t, k, mode):
        cfg = self._cfg
        T = np.eye(4)
        T[:3, :3] = s.schedule[k]
        T[:3, 3] = cfg.present_position
        try:
            traj = self._joint_move_to(s, t, T, cfg.frame_move_seconds)
        except IkError as e:
            if k > 0 and s.schedule_alt:       # not in the paper: turn the other way instead
                s = self._say(s, t, f"frame {k} unreachable: turning the other way")
                return self._goto_frame(context, replace(s, schedule=s.schedule_alt,
                                                         schedule_alt=()), t, k, mode)
            return self._end_accumulation(context, replace(s, stop_reason=(
                f"rotation stopped at frame {k}: pose unreachable ({str(e)[:80]})")), t)
        return self._move(self._enter(s, mode, t, frame_index=k), t, traj, "capture",
                          settle=cfg.frame_settle_seconds)

    def _mode_present(self, context, s, t):
        return self._mode_rotate(context, s, t)

    def _mode_rotate(self, context, s, t):
        if not self._motion_done(s, t):
            return s
        cfg = self._cfg
        typ = s.attempts[-1].ega_type
        w = float(self._in["width"].Eval(context)[0])
        k = s.frame_index
        if not E.still_holding(typ, s.width0, w, cfg.rules):
            if s.verifying:                   # lost while verifying: this grasp failed
                att = s.attempts[-1]
                reason = (f"lost while turning to verify (frame {k}: jaw width "
                          f"{s.width0 * 1000:.1f} → {w * 1000:.1f} mm)")
                s = replace(s, attempts=s.attempts[:-1] + (replace(att, success=False,
                                                                   reason=reason),),
                            verifying=False)
                s = self._say(s, t, f"attempt {att.index}: {reason}")
                return self._start_retreat(context, s, t, typ)
            return self._end_accumulation(context, replace(s, stop_reason=(
                f"object slipped at frame {k}: jaw width {s.width0 * 1000:.1f} → "
                f"{w * 1000:.1f} mm; accumulation stopped")), t)
        frame = self._in["frame"].Eval(context)
        return self._enter(self._request_frame(s, frame.frame_id), "capture", t)

    def _mode_capture(self, context, s, t):
        cfg = self._cfg
        frame = self._in["frame"].Eval(context)
        acc = self._in["acc"].Eval(context)
        if frame.frame_id < s.awaited_frame or acc.frame < s.frame_index + 1:
            return s            # the grabber and then the accumulator have not caught up yet
        reports = self._in["reports"].Eval(context)
        rep = reports[-1]
        k = s.frame_index
        rec = AccumulationFrame(k, t, frame.X_WG, frame.width, frame.jaw_offset,
                                rep.num_accumulated, rep.num_model, rep.eliminated_gripper)
        keep = set(np.linspace(0, cfg.frames - 1, cfg.keep_images).round().astype(int).tolist())
        images = s.images + ((k, frame.left_rgb, rep.predicted_uv_left,
                              rep.predicted_mu_left),) if k in keep else s.images
        s = replace(s, frames=s.frames + (rec,), images=images)
        if k + 1 == cfg.false_success_frames and not _any_confirmed(reports):
            return self._false_success(context, s, t, k + 1)
        if s.verifying and k + 1 >= cfg.verify_frames:
            if not _any_confirmed(reports):
                return self._false_success(context, s, t, k + 1)
            return self._finish(replace(s, learning=None), t, "grasped",
                                f"grasped, lifted and verified: "
                                f"{_confirmed(reports)} predictions confirmed moving with the "
                                f"hand in {k + 1} frames")
        if k + 1 >= cfg.frames:
            return self._end_accumulation(context, replace(s, stop_reason="completed"), t)
        return self._goto_frame(context, s, t, k + 1, "rotate")

    def _end_accumulation(self, context, s, t):
        cfg = self._cfg
        if s.verifying:                       # the verify frames ended early (unreachable)
            reports = self._in["reports"].Eval(context)
            if not _any_confirmed(reports):
                return self._false_success(context, replace(s, verifying=False), t,
                                           len(s.frames))
            return self._finish(replace(s, verifying=False), t, "grasped",
                                f"grasped, lifted and verified: {_confirmed(reports)} "
                                f"predictions confirmed moving with the hand in "
                                f"{len(s.frames)} frames ({s.stop_reason})")
        acc = self._in["acc"].Eval(context)
        model = acc.model(cfg.accumulation.keep_confidence,
                          min_observations=cfg.model_min_observations)
        att = s.attempts[-1]
        obs = s.observations[att.observation]
        used = len(s.frames)
        s = self._say(s, t, f"accumulation: {used} frames, {len(acc)} accumulated, {len(model)} "
                            f"in the model ({s.stop_reason})")
        born = ObjectBorn(att.ega_type, att.index, model, used, s.width0, s.stop_reason,
                          obs.reduced.X_WG[s.current])
        ok = used >= max(2, cfg.accumulation.n_fix + 1) and len(model) >= cfg.min_model_primitives
        rec = OacRecord("accumulation", "grasp reflex succeeded",
                        f"rotate {cfg.step_deg}°/frame, {used} frames",
                        "features moving with the hand are confirmed", s.stop_reason, ok)
        s = replace(s, object_born=born, oac_records=s.oac_records + (rec,),
                    objects_born=s.objects_born + int(ok))
        if cfg.task == "explore":
            if ok:
                return self._start_learning(context, s, t, born)
            s = self._say(s, t, "grasped but no object: " + s.stop_reason + "; letting go")
            s = replace(s, learning=self._learning(s, mode="idle"))
            return self._start_retreat(context, s, t, att.ega_type)
        if ok:
            return self._finish(s, t, "born", "object born: " + s.stop_reason)
        return self._finish(s, t, "failed", "grasped but no object: " + s.stop_reason)

    def _false_success(self, context, s, t, frames):
        """The jaws said "holding" but nothing moved with the hand: not a birth (issue: honest
        grasp judgement). Recorded on the attempt; the robot lets go and tries the next EGA."""
        att = s.attempts[-1]
        reason = (f"false success: no primitive confirmed in {frames} accumulation frames (the "
                  f"object did not move with the hand)")
        att2 = replace(att, success=False, reason=reason, false_success=True)
        s = replace(s, attempts=s.attempts[:-1] + (att2,), false_successes=s.false_successes + 1,
                    verifying=False,
                    learning=self._learning(s, mode="idle") if s.learning is not None else None)
        s = self._say(s, t, f"attempt {att.index}: {reason}")
        return self._start_retreat(context, s, t, att.ega_type)

    # -------------------------------------------------------------- failures, retreat
    def _record_attempt(self, s, t, success, reason, width, trace):
        typ, _, _ = self._ega(s)
        obs = s.observations[-1]
        att = AttemptRecord(len(s.attempts), obs.index, typ,
                            obs.reduced.params[s.current].round(5).tolist(), bool(success),
                            reason, float(width), list(trace), [],
                            _time.perf_counter() - s.attempt_wall, t_start=s.attempt_start,
                            t_judge=s.judge_time if s.judge_time >= s.attempt_start else t,
                            t_end=t)
        rec = OacRecord("grasp_reflex", f"co-planar pair → EGA{typ}",
                        f"EGA{typ} {np.round(att.params, 3).tolist()}",
                        "jaw width between closed and open limits", reason, bool(success))
        s = replace(s, attempts=s.attempts + (att,), oac_records=s.oac_records + (rec,))
        return self._say(s, t, f"attempt {att.index}: EGA{typ} → "
                               f"{'success' if success else 'failure'} ({reason})")

    def _attempt_failed(self, context, s, t, reason, width, trace):
        typ, _, _ = self._ega(s)
        s = self._record_attempt(s, t, False, reason, width, trace)
        if self._cfg.task == "recognise":
            s = self._feedback(s, False)
        return self._start_retreat(context, s, t, typ)

    def _start_retreat(self, context, s, t, typ):
        return self._enter(s, "retreat", t, ega_type=0,
                           gripper_width=0.0 if typ == 2 else pg70.MAX_OPENING, next_mode="")

    def _mode_retreat(self, context, s, t):
        if s.next_mode == "":
            if t < s.mode_start + self._cfg.open_seconds:
                return s
            X = plan.retreat_pose(self._ik.fk(self._commanded_q(s)).GetAsMatrix4(),
                                  self._cfg.pregrasp_distance)
            q0 = self._commanded_q(s)
            try:
                back = self._joint_move_to(s, t, X)
                s1 = self._move(s, t, back, "home")
                home = plan.joint_move(plan.end_position(back), self._q_home, s1.motion_end)
                traj = plan.with_pause(back, s1.motion_end, home)
            except IkError:
                traj = plan.joint_move(q0, self._q_home, t)
            return self._move(s, t, traj, "check_scene")
        if not self._motion_done(s, t):
            return s
        frame = self._in["frame"].Eval(context)
        return self._enter(self._request_frame(s, frame.frame_id), "check_scene", t,
                           session=s.session)

    def _mode_check_scene(self, context, s, t):
        cfg = self._cfg
        frame = self._in["frame"].Eval(context)
        if frame.frame_id < s.awaited_frame:
            return s
        if cfg.task == "recognise":           # the next transferred grasp of the same object
            obs = s.observations[-1]
            if (cfg.relocalise_radius > 0 and s.picking is not None
                    and len(s.attempts) - s.attempts_base < cfg.max_attempts
                    and s.order_position < len(obs.order)
                    and scene_changed(frame.left_rgb, obs.left_rgb, cfg.scene_change_fraction)):
                s = self._say(s, t, f"the scene changed: localising {s.picking} again")
                return self._start_relocalise(context, s, t, s.plan_steps[s.step_index],
                                              resume=True)
            return self._next_ega(context, s, t)
        if len(s.attempts) - s.attempts_base >= cfg.max_attempts:
            return self._fail(s, t, f"every EGA failed ({len(s.attempts) - s.attempts_base} "
                                    f"attempts, {len(s.observations) - s.observations_base} "
                                    f"observations)")
        if (scene_changed(frame.left_rgb, s.observations[-1].left_rgb, cfg.scene_change_fraction)
                and len(s.observations) - s.observations_base < cfg.max_observations):
            s = self._say(s, t, "the scene changed: observing again")
            return self._enter(s, "propose", t)   # the frame just grabbed is the new observation
        return self._next_ega(context, s, t)

    # -------------------------------------------------------------- terminal
    def _fail(self, s, t, outcome):
        if self._cfg.task == "explore":       # nothing more can be picked up: explored
            return self._finish(s, t, "explored", f"explored: {s.objects_born} objects born; "
                                                  f"then {outcome}")
        return self._finish(s, t, "failed", outcome)

    def _finish(self, s, t, mode, outcome):
        s = self._say(s, t, outcome)
        return self._enter(s, mode, t, outcome=outcome, ega_type=0)


def _confirmed(reports) -> int:
    """Predictions confirmed (μ = 1) in the accumulation frames so far."""
    return int(sum(int(np.sum(r.all_tested_mu)) for r in reports))


def _any_confirmed(reports, at_least: int = 3) -> bool:
    """At least ``at_least`` predictions were confirmed in the accumulation frames so far (a
    chance coincidence of a static edge with a prediction is one, not three)."""
    return _confirmed(reports) >= at_least


def scene_changed(a: np.ndarray, b: np.ndarray, fraction: float) -> bool:
    """More than ``fraction`` of the pixels changed by > 25 grey levels between two RGB images."""
    ga = a.astype(np.int16).mean(axis=2)
    gb = b.astype(np.int16).mean(axis=2)
    return float(np.mean(np.abs(ga - gb) > 25)) > fraction
