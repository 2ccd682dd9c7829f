"""``RecogniseSequencer``: the life cycle's second phase — recognise, localise, plan, execute and
watch the plan's effects (paper E's hand-off to the planning side).

In a new scene: ``observe`` → ``recognise`` (the recogniser: each object hypothesis a known
object or unknown, the known ones localised) → ``plan`` (the task planner, from the belief:
the known objects at their estimated poses, the unknown ones as obstacles) → each step with
the OACs:

* ``pick``: after other actions, ``look`` → ``relocalise`` (the object again, in a fresh
  frame); its grasps transferred (X_WG = X_WO · X_OG, the planned one first) through the
  proposer's reachability filters (``filter``) → the grasp executor tries them (``pick``);
* ``place`` / ``stack``: the executor puts the held object where the step says (``put``),
  then the robot looks (``check``): is the object where the action put it?

On any failure — a pick whose grasps all failed, an object not where it was, one not where it
was put — the belief is re-estimated from the cameras (observe → recognise) and the planner is
called again, excluding what failed (``replan``, at most ``max_replans`` times). Every grasp's
result goes to the object memory as a try (``learning`` feedback). Every planner call, its plan
and why it was made, and every check are in the episode (``plans``, ``checks``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from pydrake.common.value import AbstractValue

from oac_drake.cognition import plan_execution as X
from oac_drake.cognition.records import Observation
from oac_drake.cognition.task_planning import Plan, PlanningRequest, no_plan
from oac_drake.cognition.task_state import Failure, default_destinations
from oac_drake.grasping import ega as E
from oac_drake.perception.types import Primitives3D
from oac_drake.station.models import ARM_BASE_XY
from oac_drake.systems.messages import Action, GraspRequest, RecognitionRequest, SceneBelief, Status
from oac_drake.systems.sequencing import SequencerBase

Mode = Enum("Mode", [(m.upper(), m) for m in (
    "settle observe recognise plan look relocalise filter pick put verify check done "
    "failed").split()],
    type=str)


@dataclass(frozen=True)
class RecogniseConfig:
    """The recognise task (m, rad, s). ``goal``: a PDDL goal over the known objects'
    ids and the destinations (``""``: every known object in the bin within its capacity, the
    rest in the tray; docs/planning.md); ``planner``: ``"planner"`` or ``"fixed-order"`` (the
    baseline loop, not re-planned)."""

    goal: str = ""
    planner: str = "planner"
    bin_capacity: int | None = None
    max_attempts: int = 6                 # transferred grasps tried per pick
    grasp_choice: str = "density"         # or "record" (plan_execution.pick_candidates)
    density_samples: int = 64
    density_seed: int = 0
    max_replans: int = 6
    # a later pick localises the object again in the hypothesis nearest to where it was
    # (horizontally, within this radius); 0: never
    relocalise_radius: float = 0.06
    effect_tolerance: float = 0.03        # a put-down object must be seen this near its target
    # side-grasp pre-grasp distances, the first clear one used (planning.rank_side_pregrasps)
    transfer_side_distances: tuple = (0.04, 0.06, 0.08, 0.10)
    # a straight-line approach whose IK jumps more than this on one joint is refused
    max_joint_step: float | None = 0.6
    settle_time: float = 0.1
    period: float = 0.02

    def __post_init__(self):
        X.check_recognise_config(self)


@dataclass(frozen=True)
class _Work:
    grasp_request: GraspRequest = GraspRequest()
    recognition_request: RecognitionRequest = RecognitionRequest()
    planning_request: object = None
    learning: object = None
    transferred: E.Egas = field(default_factory=E.Egas.empty)   # output to the proposer
    grab_request: int = 0
    awaited_frame: int = 0
    belief: SceneBelief = SceneBelief()
    plan: Plan = field(default_factory=no_plan)
    step: int = 0
    relocalised: int = -1                 # the step a re-localisation was done for
    resume: bool = False                  # ... after a failed grasp of the same pick
    poses: tuple = ()                     # (object id, X_WO): the latest estimates
    picking: str = ""
    pick_attempts0: int = 0
    tried: tuple = ()                     # memory grasp indices tried in this pick
    draws: object = None                  # plan_execution.PickCandidates of this pick
    holding: str = ""
    X_WG_held: np.ndarray | None = None
    X_WO_picked: np.ndarray | None = None
    failures: tuple = ()                  # Failure: excluded from the next plans
    replans: int = 0
    why: str = "the scene as recognised"

    def __deepcopy__(self, memo):
        return self


class RecogniseSequencer(SequencerBase):
    """See the module docstring. Extra ports: inputs ``knowledge``, ``scene_belief``,
    ``plan``, ``candidates_reduced``; outputs ``recognition_request``, ``planning_request``,
    ``transferred_grasps_W``, ``learning``."""

    Mode = Mode

    def __init__(self, config: RecogniseConfig = RecogniseConfig(), frame_size=(640, 480),
                 progress=None, offset: float = 0.003):
        from oac_drake.systems.object_memory import LearnCommand

        self._cfg = config
        super().__init__(_Work(learning=LearnCommand()), config.period, offset, frame_size,
                         progress)
        empty = E.Proposal(Primitives3D.empty(), np.zeros((0, 2), int), E.Egas.empty(),
                           E.Egas.empty(), E.ReductionTable(), np.zeros(0, int))
        self._kb = self.DeclareAbstractInputPort("knowledge", AbstractValue.Make(None))
        self._belief = self.DeclareAbstractInputPort("scene_belief",
                                                     AbstractValue.Make(SceneBelief()))
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(no_plan()))
        self._filtered = self.DeclareAbstractInputPort("candidates_reduced",
                                                       AbstractValue.Make(empty))
        w0 = _Work(learning=LearnCommand())
        for name in ("recognition_request", "planning_request", "transferred", "learning"):
            self.declare_state_output("transferred_grasps_W" if name == "transferred" else name,
                                      getattr(w0, name), lambda c, n=name: getattr(
                                          self.work(c), n))

    @property
    def config(self) -> RecogniseConfig:
        return self._cfg

    def _kbase(self, context):
        return self._kb.Eval(context) if self._kb.HasValue(context) else None

    def _answer(self, context, wk) -> SceneBelief | None:
        b = self._belief.Eval(context)
        return b if b.serial == wk.recognition_request.serial and b.done else None

    def _ask(self, wk, kind, frame_id, oid="", near=(), radius=0.06):
        return replace(wk, recognition_request=RecognitionRequest(
            wk.recognition_request.serial + 1, kind, frame_id, oid, tuple(float(v) for v in near),
            radius))

    def _pose(self, wk, oid):
        return dict(wk.poses).get(oid)

    # ------------------------------------------------------------------ look, recognise, plan
    def _do_settle(self, context, t, ep, wk):
        if t < self._cfg.settle_time:
            return None
        return Mode.OBSERVE, ep, self.request_frame(context, wk)

    def _do_observe(self, context, t, ep, wk):
        frame = self.frame_ready(context, wk)
        if frame is None:
            return None
        return Mode.RECOGNISE, ep, self._ask(wk, "scene", frame.frame_id)

    def _do_recognise(self, context, t, ep, wk):
        b = self._answer(context, wk)
        if b is None:
            return None
        for _, msg in b.log:
            ep = self.say(ep, t, msg)
        frame = self._frame.Eval(context)
        obs = Observation(len(ep.observations), t, frame, 0, 0, b.primitives or
                          Primitives3D.empty("W"), np.zeros((0, 2), int), E.Egas.empty(),
                          E.Egas.empty(), E.ReductionTable(), np.zeros(0, int), 0.0)
        ep = replace(ep, observations=ep.observations + (obs,))
        if not ep.hypotheses:                 # the first look is the scene's record
            ep = replace(ep, hypotheses=b.hypotheses, recognitions=b.recognitions,
                         poses=b.poses)
        wk = replace(wk, belief=b, poses=tuple((o, np.asarray(Xo)) for o, Xo, _ in b.poses))
        kb = self._kbase(context)
        try:
            state = X.belief_from_scene(kb, b.poses, b.hypotheses, b.recognitions,
                                        excluded=wk.failures, holding=wk.holding,
                                        destinations=default_destinations(self._cfg.bin_capacity))
        except Exception as e:                # noqa: BLE001 — a belief the planner cannot use
            return self._done(ep, wk, t, f"no belief to plan from: {e}")
        if not state.objects:
            return self._done(ep, wk, t, "no known object recognised and localised: nothing "
                                         "to plan")
        req = PlanningRequest(self._serial(wk), state, X.pddl_goal(self._cfg.goal),
                              reason=wk.why, mode=self._cfg.planner)
        return Mode.PLAN, ep, replace(wk, planning_request=req)

    @staticmethod
    def _serial(wk) -> int:
        return (wk.planning_request.serial if wk.planning_request is not None else 0) + 1

    def _do_plan(self, context, t, ep, wk):
        p = self._plan.Eval(context)
        if wk.planning_request is None or p.serial != wk.planning_request.serial:
            return None
        ep = self.say(ep, t, p.as_text())
        ep = replace(ep, problem=p.problem_pddl, plan_steps=ep.plan_steps + p.steps,
                     plans=ep.plans + (dict(p.as_dict(), text=p.as_text(), t=round(t, 3)),))
        if not p.solved:
            return self._done(ep, wk, t, f"no plan: {p.reason}")
        return self._next(context, ep, replace(wk, plan=p, step=0), t)

    def _replan(self, context, ep, wk, t, why, failure=None):
        """Something failed: look again, re-estimate the belief, plan again without it."""
        fails = wk.failures + ((failure,) if failure is not None else ())
        ep = self.say(ep, t, f"re-planning: {why}")
        if self._cfg.planner != "planner" or wk.replans >= self._cfg.max_replans:
            return self._next(context, ep, replace(wk, failures=fails, step=wk.step + 1), t)
        wk = replace(self.request_frame(context, wk), failures=fails, replans=wk.replans + 1,
                     why=why, relocalised=-1)
        return Mode.OBSERVE, ep, wk

    # ------------------------------------------------------------------ execute the plan
    def _next(self, context, ep, wk, t):
        steps = wk.plan.steps
        while wk.step < len(steps):
            step = steps[wk.step]
            if step.action == "pick":
                if wk.holding:                # a pick while holding: put the held one back
                    wk = replace(wk, step=wk.step + 1)
                    continue
                if (wk.step > 0 or wk.replans) and wk.relocalised != wk.step \
                        and self._cfg.relocalise_radius > 0:
                    return self._look(context, ep, replace(wk, resume=False), t)
                return self._start_pick(context, ep, wk, t)
            if wk.holding == step.object_id:
                return self._start_put(context, ep, wk, t, step)
            wk = replace(wk, step=wk.step + 1)    # a put-down whose pick failed: skipped
        n = sum(1 for r in ep.step_results if r[1])
        return self._done(ep, wk, t, f"plan executed: {len(ep.plan_steps)} steps in "
                                     f"{len(ep.plans)} plan(s), {n} picks succeeded")

    def _done(self, ep, wk, t, outcome):
        mode, ep = self.finish(ep, t, Mode.DONE, outcome)
        return mode, ep, wk

    def _look(self, context, ep, wk, t):
        return Mode.LOOK, ep, replace(self.request_frame(context, wk), relocalised=wk.step)

    def _do_look(self, context, t, ep, wk):
        frame = self.frame_ready(context, wk)
        if frame is None:
            return None
        oid = wk.plan.steps[wk.step].object_id
        X_old = self._pose(wk, oid)
        c = self._kbase(context).get(oid).axis_point_W(X_old)[:2]
        return Mode.RELOCALISE, ep, self._ask(wk, "relocalise", frame.frame_id, oid, c,
                                              self._cfg.relocalise_radius)

    def _do_relocalise(self, context, t, ep, wk):
        b = self._answer(context, wk)
        if b is None:
            return None
        oid = wk.plan.steps[wk.step].object_id
        for _, msg in b.log:
            ep = self.say(ep, t, msg)
        found = [Xo for o, Xo, _ in b.poses if o == oid]
        old = self._pose(wk, oid)
        if not found or np.linalg.norm(found[0][:2, 3] - old[:2, 3]) > self._cfg.relocalise_radius:
            return self._replan(context, ep, wk, t, f"{oid} is not where it was seen")
        wk = replace(wk, poses=wk.poses + ((oid, np.asarray(found[0])),),
                     belief=replace(wk.belief, hypotheses=b.hypotheses or wk.belief.hypotheses))
        return self._start_pick(context, ep, wk, t, resume=wk.resume)

    def _start_pick(self, context, ep, wk, t, resume: bool = False):
        """The pick OAC: the object's grasps transferred into W (plan_execution.pick_candidates)."""
        step = wk.plan.steps[wk.step]
        rec = self._kbase(context).get(step.object_id)
        X_WO = self._pose(wk, step.object_id)
        bad = {f.grasp_index for f in wk.failures if f.kind == "grasp"
               and f.object_id == step.object_id} | (set(wk.tried) if resume else set())
        c = X.pick_candidates(rec, X_WO, step.grasp_index, bad, choice=self._cfg.grasp_choice,
                              n_samples=self._cfg.density_samples, seed=(
                                  self._cfg.density_seed, len(ep.attempts), wk.step),
                              base_xy=ARM_BASE_XY, symmetry=rec.yaw_symmetry(),
                              id_offset=1000 * len(ep.attempts))
        egas = E.Egas(c.X_WG, c.openings, c.ega_types, np.zeros((len(c), 2), int), c.ids,
                      np.ones(len(c)))
        wk = replace(wk, picking=step.object_id, transferred=egas, draws=c,
                     tried=wk.tried if resume else (),
                     pick_attempts0=wk.pick_attempts0 if resume else len(ep.attempts))
        ep = self.say(ep, t, f"pick {rec.id}: {len(egas)} grasps ({self._cfg.grasp_choice}) "
                             f"transferred (X_WG = X_WO · X_OG)")
        if not len(egas):
            return self._pick_failed(context, ep, wk, t)
        return Mode.FILTER, ep, wk

    def _do_filter(self, context, t, ep, wk):
        prop = self._filtered.Eval(context)
        if not np.array_equal(prop.egas.pair_id, wk.transferred.pair_id):
            return None                            # the proposer sees the new input next tick
        kept = prop.reduced
        ep = self.say(ep, t, f"{len(kept)} of {len(prop.egas)} transferred grasps pass the "
                             f"reachability and collision filters")
        left = self._cfg.max_attempts - (len(ep.attempts) - wk.pick_attempts0)
        if not len(kept) or left <= 0:
            return self._pick_failed(context, ep, wk, t)
        frame = self._frame.Eval(context)
        obs = Observation(len(ep.observations), t, frame, 0, 0, Primitives3D.empty(),
                          np.zeros((0, 2), int), prop.egas, kept, prop.table,
                          np.arange(len(kept)), 0.0)
        wk = self.ask_executor(wk, action=Action.GRASP, candidates=kept,
                               candidate_ids=tuple(int(i) for i in kept.pair_id),
                               max_attempts=left, attempt_base=len(ep.attempts),
                               observation=obs.index, reference_rgb=frame.left_rgb,
                               known_points_W=X.known_points_W(
                                   self._kbase(context).get(wk.picking),
                                   self._pose(wk, wk.picking), wk.belief.hypotheses),
                               side_distances=tuple(self._cfg.transfer_side_distances),
                               max_joint_step=self._cfg.max_joint_step)
        return Mode.PICK, replace(ep, observations=ep.observations + (obs,)), wk

    def _do_pick(self, context, t, ep, wk):
        res = self.executor_answer(context, wk)
        if res is None:
            return None
        for a in res.attempts:
            ep = self.say(ep, t, f"attempt {a.index}: EGA{a.ega_type} → "
                                 f"{'success' if a.success else 'failure'} ({a.reason})")
        ep = replace(ep, attempts=ep.attempts + tuple(res.attempts))
        fb = tuple(wk.draws.feedback(wk.picking, int(a.candidate), bool(a.success))
                   for a in res.attempts)
        n_fb = wk.learning.feedback_serial + 1
        wk = replace(wk, tried=wk.tried + tuple(int(a.candidate) for a in res.attempts), learning=(
            replace(wk.learning, feedback_serial=n_fb, feedback=fb) if fb else wk.learning))
        if res.status == Status.HELD:
            n = len(ep.attempts) - wk.pick_attempts0
            ep = replace(ep, step_results=ep.step_results + ((wk.picking, True, n),))
            wk = replace(wk, holding=wk.picking, X_WG_held=res.X_WG_grasp, picking="",
                         X_WO_picked=self._pose(wk, wk.picking), step=wk.step + 1)
            return self._next(context, ep, wk, t)
        left = self._cfg.max_attempts - (len(ep.attempts) - wk.pick_attempts0)
        if res.status == Status.SCENE_CHANGED and left > 0 and self._cfg.relocalise_radius > 0:
            ep = self.say(ep, t, f"the scene changed: localising {wk.picking} again")
            return Mode.LOOK, ep, replace(self.request_frame(context, wk), resume=True,
                                          relocalised=wk.step)
        return self._pick_failed(context, ep, wk, t)

    def _pick_failed(self, context, ep, wk, t):
        n = len(ep.attempts) - wk.pick_attempts0
        oid = wk.picking
        ep = replace(ep, step_results=ep.step_results + ((oid, False, n),))
        wk = replace(wk, picking="", failures=wk.failures + tuple(
            Failure("grasp", oid, int(g), note="failed in execution") for g in wk.tried))
        return self._replan(context, ep, wk, t, f"every grasp of {oid} tried failed")

    # ------------------------------------------------------------------ put down, check
    def _start_put(self, context, ep, wk, t, step):
        poses = X.put_down_poses(step.X_WO_target, wk.X_WO_picked, wk.X_WG_held)
        ep = self.say(ep, t, str(step))
        return Mode.PUT, ep, self.ask_executor(wk, action=Action.PLACE, place_poses=tuple(poses))

    def _do_put(self, context, t, ep, wk):
        res = self.executor_answer(context, wk)
        if res is None:
            return None
        step = wk.plan.steps[wk.step]
        if res.status != Status.PLACED:
            return self._replan(context, ep, wk, t, f"cannot put {step.object_id} down there "
                                                    f"({res.message})", X.failure_of(step))
        wk = replace(self.request_frame(context, wk), holding="")
        return Mode.VERIFY, ep, replace(wk, poses=wk.poses + ((step.object_id,
                                                              step.X_WO_target),))

    def _do_verify(self, context, t, ep, wk):
        """After a put-down the robot looks (a fresh frame), for the object where it put it."""
        frame = self.frame_ready(context, wk)
        if frame is None:
            return None
        step = wk.plan.steps[wk.step]
        return Mode.CHECK, ep, self._ask(wk, "relocalise", frame.frame_id, step.object_id,
                                         np.asarray(step.X_WO_target)[:2, 3],
                                         2 * self._cfg.effect_tolerance)

    def _do_check(self, context, t, ep, wk):
        """Is the object where the action put it? If not: re-plan without that placement."""
        b = self._answer(context, wk)
        if b is None:
            return None
        step = wk.plan.steps[wk.step]
        seen = [Xo for o, Xo, _ in b.poses if o == step.object_id]
        rec = self._kbase(context).get(step.object_id)
        ok = X.effect_seen(seen[0] if seen else None, step.X_WO_target,
                           self._cfg.effect_tolerance, b.hypotheses, rec.height)
        ep = replace(ep, checks=ep.checks + (dict(step=str(step), ok=ok, t=round(t, 3),
                                                  seen=None if not seen else np.round(
                                                      seen[0][:3, 3], 4).tolist()),))
        ep = self.say(ep, t, f"check: {step.object_id} {'is' if ok else 'is NOT'} where it was put")
        if seen:
            wk = replace(wk, poses=wk.poses + ((step.object_id, np.asarray(seen[0])),))
        if not ok:
            return self._replan(context, ep, wk, t, f"{step.object_id} is not where it was put",
                                X.failure_of(step))
        return self._next(context, ep, replace(wk, step=wk.step + 1), t)
