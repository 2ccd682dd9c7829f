"""``RecogniseSequencer``: the life cycle's second phase — recognise, localise, plan, execute.

In a new scene (the experiment re-placed the objects): ``observe`` → ``recognise`` (the
recogniser attends to each object hypothesis: a known object or unknown, and localises the
known ones) → ``plan`` (the task planner, from what the robot recognised and knows) → each
step with the OACs: a ``pick`` first looks again when other actions came before
(``look`` → ``relocalise``: the recogniser on the hypothesis nearest to where the object was),
then transfers the object's grasps (X_WG = X_WO · X_OG, through the proposer's reachability
filters: ``filter``) and asks the grasp executor to try them (``pick``); a failed grasp that
changed the scene is followed by another look and the untried grasps; every result goes back
to the object memory as a try (``learning`` feedback); a ``place`` puts the object down at the
step's location → terminal ``done``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from pydrake.common.value import AbstractValue

from oac_drake.cognition.records import Observation
from oac_drake.grasping import ega as E
from oac_drake.perception.types import Primitives3D
from oac_drake.station.models import ARM_BASE_XY
from oac_drake.systems.explore_sequencer import PARKING
from oac_drake.systems.messages import (Action, GraspRequest, RecognitionRequest, SceneBelief,
                                        Status)
from oac_drake.systems.sequencing import SequencerBase
from oac_drake.systems.task_planner import Plan, PlanningRequest


class Mode(str, Enum):
    SETTLE = "settle"
    OBSERVE = "observe"
    RECOGNISE = "recognise"
    PLAN = "plan"
    LOOK = "look"
    RELOCALISE = "relocalise"
    FILTER = "filter"
    PICK = "pick"
    PLACE = "place"
    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class RecogniseConfig:
    """The recognise task (m, rad, s)."""

    goal: str = "all-in:bin"              # the planner's goal (oac_drake.cognition.pddl)
    max_attempts: int = 6                 # transferred grasps tried per pick
    # a pick after other actions first localises the object again in a fresh frame, in the
    # hypothesis nearest (horizontally, within this radius) to where it was; 0: never
    relocalise_radius: float = 0.06
    # a transferred side grasp descends at the first of these pre-grasp distances whose
    # descent clears the object's model and the perceived scene (planning.rank_side_pregrasps)
    transfer_side_distances: tuple = (0.04, 0.06, 0.08, 0.10)
    # a straight-line approach whose IK jumps more than this on one joint is refused
    max_joint_step: float | None = 0.6
    settle_time: float = 0.1
    locations: dict = field(default_factory=lambda: {
        "bin": PARKING, "left": ((-0.22, -0.22), (-0.30, -0.12)),
        "right": ((0.20, -0.24), (0.12, -0.28))})
    period: float = 0.02


@dataclass(frozen=True)
class _Work:
    grasp_request: GraspRequest = GraspRequest()
    recognition_request: RecognitionRequest = RecognitionRequest()
    planning_request: PlanningRequest = PlanningRequest()
    learning: object = None
    transferred: E.Egas = field(default_factory=E.Egas.empty)   # output to the proposer
    grab_request: int = 0
    awaited_frame: int = 0
    belief: SceneBelief = SceneBelief()
    step: int = 0
    relocalised: int = -1                 # the step a re-localisation was done for
    resume: bool = False                  # ... after a failed grasp of the same pick
    pick_poses: tuple = ()                # (object id, X_WO) from re-localisations
    picking: str = ""
    pick_attempts0: int = 0
    tried: tuple = ()                     # memory grasp indices tried in this pick
    holding: str = ""
    X_WG_held: np.ndarray | None = None
    spots_used: tuple = ()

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
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(Plan()))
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

    def _knowledge(self, context):
        return self._kb.Eval(context) if self._kb.HasValue(context) else None

    # ------------------------------------------------------------------ look, recognise, plan
    def _do_settle(self, context, t, ep, wk):
        if t < self._cfg.settle_time:
            return None
        return Mode.OBSERVE, ep, self.request_frame(context, wk)

    def _do_observe(self, context, t, ep, wk):
        frame = self.frame_ready(context, wk)
        if frame is None:
            return None
        req = RecognitionRequest(wk.recognition_request.serial + 1, "scene", frame.frame_id)
        return Mode.RECOGNISE, ep, replace(wk, recognition_request=req)

    def _answer(self, context, wk) -> SceneBelief | None:
        b = self._belief.Eval(context)
        return b if b.serial == wk.recognition_request.serial and b.done else None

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
        ep = replace(ep, observations=ep.observations + (obs,), hypotheses=b.hypotheses,
                     recognitions=b.recognitions, poses=b.poses)
        kb = self._knowledge(context)
        objects = tuple((oid, len(kb.get(oid).grasps)) for oid, _, _ in b.poses
                        if kb.get(oid).grasps)
        if not objects:
            mode, ep = self.finish(ep, t, Mode.DONE, "no known object recognised and "
                                                     "localised: nothing to plan")
            return mode, ep, replace(wk, belief=b)
        req = PlanningRequest(wk.planning_request.serial + 1, objects, self._cfg.goal,
                              "the scene as recognised")
        return Mode.PLAN, ep, replace(wk, belief=b, planning_request=req)

    def _do_plan(self, context, t, ep, wk):
        p = self._plan.Eval(context)
        if p.serial != wk.planning_request.serial or not p.done:
            return None
        ep = self.say(ep, t, f"plan for {self._cfg.goal} ({len(p.steps)} steps): "
                             + " ".join(str(x) for x in p.steps))
        ep = replace(ep, problem=p.problem, plan_steps=p.steps, plans=ep.plans + (dict(
            reason=p.reason, steps=[str(x) for x in p.steps], message=p.message),))
        if not p.steps:
            mode, ep = self.finish(ep, t, Mode.DONE, p.message)
            return mode, ep, wk
        return self._next_step(context, ep, replace(wk, step=0), t)

    # ------------------------------------------------------------------ execute the plan
    def _next_step(self, context, ep, wk, t):
        while wk.step < len(ep.plan_steps):
            step = ep.plan_steps[wk.step]
            if step.action == "pick":
                if wk.step > 0 and wk.relocalised != wk.step and self._cfg.relocalise_radius > 0:
                    return self._look(context, ep, replace(wk, resume=False), t)
                return self._start_pick(context, ep, wk, t)
            if step.action == "place" and wk.holding == step.object_id:
                spots = self._cfg.locations.get(step.location, PARKING)
                free = tuple(p for k, p in enumerate(spots) if (step.location, k)
                             not in wk.spots_used)
                ep = self.say(ep, t, f"placing {step.object_id} in {step.location}")
                wk = self.ask_executor(wk, action=Action.PLACE, spots=free,
                                       X_WG_grasp=wk.X_WG_held)
                return Mode.PLACE, ep, wk
            wk = replace(wk, step=wk.step + 1)    # a place whose pick failed: skipped
        n = sum(1 for r in ep.step_results if r[1])
        mode, ep = self.finish(ep, t, Mode.DONE, f"plan executed: {len(ep.plan_steps)} steps, "
                                                 f"{n} picks succeeded")
        return mode, ep, wk

    def _pose(self, wk, oid):
        latest = dict((o, X) for o, X, _ in wk.belief.poses)
        latest.update(dict(wk.pick_poses))
        return latest[oid]

    def _look(self, context, ep, wk, t):
        """Actions since the scene was localised may have moved this object: look again."""
        return Mode.LOOK, ep, replace(self.request_frame(context, wk), relocalised=wk.step)

    def _do_look(self, context, t, ep, wk):
        frame = self.frame_ready(context, wk)
        if frame is None:
            return None
        oid = ep.plan_steps[wk.step].object_id
        c = self._knowledge(context).get(oid).axis_point_W(self._pose(wk, oid))[:2]
        req = RecognitionRequest(wk.recognition_request.serial + 1, "relocalise",
                                 frame.frame_id, oid, tuple(float(v) for v in c),
                                 self._cfg.relocalise_radius)
        return Mode.RELOCALISE, ep, replace(wk, recognition_request=req)

    def _do_relocalise(self, context, t, ep, wk):
        b = self._answer(context, wk)
        if b is None:
            return None
        oid = ep.plan_steps[wk.step].object_id
        for _, msg in b.log:
            ep = self.say(ep, t, msg)
        old = self._pose(wk, oid)
        for o, X, spread in b.poses:
            moved = float(np.linalg.norm(X[:3, 3] - old[:3, 3]))
            if o == oid and moved <= self._cfg.relocalise_radius:
                ep = self.say(ep, t, f"{oid} localised again, {moved * 1000:.0f} mm from the "
                                     f"earlier estimate")
                wk = replace(wk, pick_poses=wk.pick_poses + ((oid, X),))
                break
        else:
            ep = self.say(ep, t, f"{oid}: no consistent new estimate; picking at the earlier one")
        wk = replace(wk, belief=replace(wk.belief, hypotheses=b.hypotheses or
                                        wk.belief.hypotheses))
        return self._start_pick(context, ep, wk, t, resume=wk.resume)

    def _start_pick(self, context, ep, wk, t, resume: bool = False):
        """The pick OAC: the object's grasps transferred into W (the planned one first, then
        the others by their record), untried ones only when resuming."""
        step = ep.plan_steps[wk.step]
        rec = self._knowledge(context).get(step.object_id)
        X_WO = self._pose(wk, step.object_id)
        sym = rec.yaw_symmetry()
        ranked = rec.ranked_grasps()
        tried = set(wk.tried) if resume else set()
        order = [step.grasp_index] + [k for k in range(len(ranked)) if k != step.grasp_index]
        Xs, opening, types, idx = [], [], [], []
        for k in order:
            g = ranked[k]
            gi = next(i for i, x in enumerate(rec.grasps) if x is g)   # its index in memory
            if gi in tried:
                continue
            Xs.append(rec.transfer_grasp(g, X_WO, base_xy=ARM_BASE_XY, symmetry=sym))
            opening.append(g.opening)
            types.append(g.ega_type if g.ega_type in (1, 2, 3, 4) else 4)
            idx.append(gi)
        egas = E.Egas(np.array(Xs).reshape(-1, 4, 4), opening, types,
                      np.zeros((len(Xs), 2), int), np.array(idx, int), np.ones(len(Xs)))
        wk = replace(wk, picking=step.object_id, transferred=egas,
                     pick_attempts0=wk.pick_attempts0 if resume else len(ep.attempts),
                     tried=tuple(tried))
        ep = self.say(ep, t, f"pick {rec.id}: {len(egas)} grasps transferred (X_WG = X_WO · "
                             f"X_OG{', turned by its symmetry to the side that worked' if sym[0] or len(sym[1]) > 1 else ''})")
        if not len(egas):
            return self._pick_failed(context, ep, wk, t)
        return Mode.FILTER, ep, wk

    def _do_filter(self, context, t, ep, wk):
        prop = self._filtered.Eval(context)
        if len(prop.egas) != len(wk.transferred) or not np.array_equal(
                prop.egas.pair_id, wk.transferred.pair_id):
            return None                            # the proposer sees the new input next tick
        kept = prop.reduced
        ep = self.say(ep, t, f"{len(kept)} of {len(prop.egas)} transferred grasps pass the "
                             f"reachability and collision filters")
        left = self._cfg.max_attempts - (len(ep.attempts) - wk.pick_attempts0)
        if not len(kept) or left <= 0:
            return self._pick_failed(context, ep, wk, t)
        frame = self._frame.Eval(context)
        table = E.ReductionTable()
        table.rows = list(prop.table.rows)
        obs = Observation(len(ep.observations), t, frame, 0, 0, Primitives3D.empty(),
                          np.zeros((0, 2), int), prop.egas, kept, table,
                          np.arange(len(kept)), 0.0)
        ep = replace(ep, observations=ep.observations + (obs,))
        known = self._known_points(context, wk)
        wk = self.ask_executor(wk, action=Action.GRASP, candidates=kept,
                               candidate_ids=tuple(int(i) for i in kept.pair_id),
                               max_attempts=left, attempt_base=len(ep.attempts),
                               observation=obs.index, reference_rgb=frame.left_rgb,
                               known_points_W=known,
                               side_distances=tuple(self._cfg.transfer_side_distances),
                               max_joint_step=self._cfg.max_joint_step)
        return Mode.PICK, ep, wk

    def _known_points(self, context, wk) -> np.ndarray:
        """What the robot knows is on the table: the object's model at its estimated pose and
        every hypothesis's perceived points (W)."""
        rec = self._knowledge(context).get(wk.picking)
        parts = [np.zeros((0, 3))]
        if len(rec.model_O):
            parts.append(rec.model_O.transformed(self._pose(wk, wk.picking), "W").X)
        parts += [np.asarray(h.points, float).reshape(-1, 3) for h in wk.belief.hypotheses
                  if h.points is not None]
        return np.concatenate(parts)

    def _do_pick(self, context, t, ep, wk):
        res = self.executor_answer(context, wk)
        if res is None:
            return None
        for a in res.attempts:
            ep = self.say(ep, t, f"attempt {a.index}: EGA{a.ega_type} → "
                                 f"{'success' if a.success else 'failure'} ({a.reason})")
        ep = replace(ep, attempts=ep.attempts + tuple(res.attempts))
        fb = tuple((wk.picking, int(a.candidate), bool(a.success)) for a in res.attempts)
        wk = replace(wk, tried=wk.tried + tuple(int(a.candidate) for a in res.attempts),
                     learning=replace(wk.learning, feedback_serial=wk.learning.feedback_serial
                                      + 1, feedback=fb) if fb else wk.learning)
        if res.status == Status.HELD:
            n = len(ep.attempts) - wk.pick_attempts0
            ep = replace(ep, step_results=ep.step_results + ((wk.picking, True, n),))
            wk = replace(wk, holding=wk.picking, X_WG_held=res.X_WG_grasp, picking="",
                         step=wk.step + 1)
            return self._next_step(context, ep, wk, t)
        left = self._cfg.max_attempts - (len(ep.attempts) - wk.pick_attempts0)
        if res.status == Status.SCENE_CHANGED and left > 0 and self._cfg.relocalise_radius > 0:
            ep = self.say(ep, t, f"the scene changed: localising {wk.picking} again")
            return Mode.LOOK, ep, replace(self.request_frame(context, wk), resume=True)
        return self._pick_failed(context, ep, wk, t)

    def _pick_failed(self, context, ep, wk, t):
        n = len(ep.attempts) - wk.pick_attempts0
        ep = replace(ep, step_results=ep.step_results + ((wk.picking, False, n),))
        return self._next_step(context, ep, replace(wk, picking="", holding="",
                                                    step=wk.step + 1), t)

    def _do_place(self, context, t, ep, wk):
        res = self.executor_answer(context, wk)
        if res is None:
            return None
        step = ep.plan_steps[wk.step]
        if res.status != Status.PLACED:
            mode, ep = self.finish(ep, t, Mode.FAILED, f"cannot place {step.object_id} in "
                                                       f"{step.location}: {res.message}")
            return mode, ep, wk
        spots = self._cfg.locations.get(step.location, PARKING)
        free = [k for k in range(len(spots)) if (step.location, k) not in wk.spots_used]
        wk = replace(wk, spots_used=wk.spots_used + ((step.location, free[res.spot]),),
                     holding="", step=wk.step + 1)
        return self._next_step(context, ep, wk, t)
