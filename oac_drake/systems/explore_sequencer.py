"""``ExploreSequencer``: paper E's two OACs in sequence — the birth of an object, and birth after
birth (the explore phase of the life cycle).

**B1**, the object-independent grasp reflex (trigger: co-planar primitives → EGAs; evaluation:
the jaw width, §3.1), then **B2**, accumulation (trigger: B1's success; the object turned 5° per
frame, what moves with the hand confirmed: "the birth of the object", §4.1). Modes::

    settle → observe → propose → grasp (executor) → birth (birth sequencer) → born   (birth)
                                                   → learn → place → observe …        (explore)
    a failed grasp, a slip while turning, a false success or too small a model
        → release → observe again (a patient reflex: the next EGAs, a new look)
    no EGA after the reductions → the reductions relaxed (wider region, other pairs), then a
        new look; the budget (attempts, observations, simulated seconds per object) used up
        → failed (birth) / explored (explore)

It asks the ``ega_proposer`` (its ``proposal``, at a ``relaxation`` level), the
``grasp_executor`` (a GRASP request with the ranked EGAs, candidates near ones that already
failed last), the ``birth_sequencer`` and the ``object_memory`` (``learning``) for one thing at a
time. ``task="birth"`` with ``until="grasped"`` stops at the lift (with ``verify_frames`` after a
short turn that shows the object moves with the hand).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
from pydrake.common.value import AbstractValue

from oac_drake.cognition.exploration import (Budget, nothing_to_try, place_grasp_pose,
                                             trial_order)
from oac_drake.cognition.records import ObjectBorn, OacRecord, Observation, Stage
from oac_drake.grasping import ega as E
from oac_drake.perception.types import Primitives2D, Primitives3D
from oac_drake.systems.messages import (Action, BirthRequest, BirthResult, BirthStatus,
                                        GraspRequest, Status)
from oac_drake.systems.sequencing import SequencerBase

# the known-objects area: free spots at the table's right side, reachable, outside the workspace
PARKING = ((0.34, -0.25), (0.34, -0.13), (0.34, -0.01), (0.34, 0.09), (0.26, -0.28),
           (0.42, -0.19))


class Mode(str, Enum):
    SETTLE = "settle"
    OBSERVE = "observe"
    PROPOSE = "propose"
    GRASP = "grasp"
    BIRTH = "accumulate"
    RELEASE = "release"
    LEARN = "learn"
    PLACE = "place"
    BORN = "born"
    GRASPED = "grasped"
    FAILED = "failed"
    EXPLORED = "explored"


@dataclass(frozen=True)
class ExploreConfig:
    """The birth / explore task and the patient reflex's budget (per object; s are simulated).
    The budget was chosen on development tables (docs/birth.md)."""

    task: str = "birth"                   # "birth" (one object) or "explore" (birth after birth)
    until: str = "born"                   # "born" (B1 + B2) or "grasped" (B1 only)
    grasp_source: str = "egas"            # "egas", or "given": the grasp_candidates input
    verify_frames: int = 0                # until="grasped": turn this many frames to verify
    frames: int = 36                      # accumulation frames
    max_attempts: int = 12
    max_observations: int = 10           # looks (frames); relaxed proposals on one frame: one
    max_seconds: float = 300.0
    max_relaxation: int = 2               # ProposalParams.relaxed levels tried
    settle_time: float = 0.1
    max_objects: int = 6                  # explore: births at most
    parking_spots: tuple = PARKING        # explore: where born objects are put down
    period: float = 0.02

    def __post_init__(self):
        from oac_drake.errors import InputError

        for name, allowed in (("task", ("birth", "explore")), ("until", ("born", "grasped")),
                              ("grasp_source", ("egas", "given"))):
            if getattr(self, name) not in allowed:
                raise InputError(f"ExploreConfig.{name}: expected one of {allowed}, got "
                                 f"{getattr(self, name)!r}")
        for name in ("max_attempts", "max_observations", "frames"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"ExploreConfig.{name}: expected >= 1, got "
                                 f"{getattr(self, name)}")


@dataclass(frozen=True)
class _Work:
    grasp_request: GraspRequest = GraspRequest()
    birth_request: BirthRequest = BirthRequest()
    learning: object = None               # LearnCommand (output)
    grab_request: int = 0
    awaited_frame: int = 0
    relaxation: int = 0
    attempts0: int = 0                    # attempts / observations / time at the object's start
    observations0: int = 0
    t0: float = 0.0
    held: object = None                   # the ExecutorResult that holds the object
    spots_used: tuple = ()
    learning_id: str = ""
    regions: tuple = ()                   # explore: (x, y) of regions given up

    def __deepcopy__(self, memo):
        return self


class ExploreSequencer(SequencerBase):
    """See the module docstring. Extra ports: inputs ``proposal``, ``primitives_2d_left``,
    ``primitives_2d_right``, ``grasp_candidates`` (Egas, with ``grasp_source="given"``),
    ``birth_result``, ``knowledge``; outputs ``relaxation``, ``birth_request``,
    ``learning``."""

    Mode = Mode

    def __init__(self, config: ExploreConfig = ExploreConfig(), frame_size=(640, 480),
                 progress=None, offset: float = 0.003):
        from oac_drake.systems.object_memory import LearnCommand

        self._cfg = config
        self._budget = Budget(config.max_attempts, config.max_observations, config.max_seconds)
        super().__init__(_Work(learning=LearnCommand()), config.period, offset, frame_size,
                         progress)
        empty = E.Proposal(Primitives3D.empty(), np.zeros((0, 2), int), E.Egas.empty(),
                           E.Egas.empty(), E.ReductionTable(), np.zeros(0, int))
        self._prop = self.DeclareAbstractInputPort("proposal", AbstractValue.Make(empty))
        self._p2 = [self.DeclareAbstractInputPort(n, AbstractValue.Make(Primitives2D.empty()))
                    for n in ("primitives_2d_left", "primitives_2d_right")]
        self._given = self.DeclareAbstractInputPort("grasp_candidates",
                                                    AbstractValue.Make(E.Egas.empty()))
        self._bres = self.DeclareAbstractInputPort("birth_result",
                                                   AbstractValue.Make(BirthResult()))
        self._kb = self.DeclareAbstractInputPort("knowledge", AbstractValue.Make(None))
        self.declare_state_output("relaxation", None, lambda c: self.work(c).relaxation, 1)
        self.declare_state_output("birth_request", BirthRequest(),
                                  lambda c: self.work(c).birth_request)
        self.declare_state_output("learning", LearnCommand(), lambda c: self.work(c).learning)

    @property
    def config(self) -> ExploreConfig:
        return self._cfg

    def _knowledge(self, context):
        return self._kb.Eval(context) if self._kb.HasValue(context) else None

    # ------------------------------------------------------------------ observe, propose
    def _do_settle(self, context, t, ep, wk):
        if t < self._cfg.settle_time:
            return None
        return Mode.OBSERVE, ep, replace(self.request_frame(context, wk), t0=t)

    def _do_observe(self, context, t, ep, wk):
        frame = self.frame_ready(context, wk)
        if frame is None:
            return None
        return Mode.PROPOSE, ep, wk

    def _budget_left(self, ep, wk, t, observe: bool = True) -> str | None:
        """Why the object's budget is used up (:meth:`Budget.used_up`); None when it is not."""
        looks = len({o.frame.frame_id for o in ep.observations[wk.observations0:]})
        return self._budget.used_up(len(ep.attempts) - wk.attempts0, looks, t - wk.t0, observe)

    def _do_propose(self, context, t, ep, wk):
        cfg = self._cfg
        frame = self._frame.Eval(context)
        w0 = _time.perf_counter()
        if cfg.grasp_source == "given":
            given = self._given.Eval(context)
            table = E.ReductionTable()
            table.add("given grasp candidates", len(given), len(given))
            prop = E.Proposal(Primitives3D.empty(), np.zeros((1, 2), int), given, given, table,
                              np.zeros(0, int))
        else:
            prop = self._prop.Eval(context)
        n2 = [len(p.Eval(context)) if p.HasValue(context) else 0 for p in self._p2]
        tried = [ep.observations[a.observation].reduced.X_WG[a.candidate]   # failed, this object
                 for a in ep.attempts[wk.attempts0:] if not a.success]
        parked = tuple(self._cfg.parking_spots[k] for k in wk.spots_used)
        order, n_last = trial_order(prop.reduced.X_WG, tried, wk.regions, parked,
                                    prop.primitives.X)
        obs = Observation(len(ep.observations), t, frame, n2[0], n2[1], prop.primitives,
                          prop.pairs, prop.egas, prop.reduced, prop.table, order,
                          _time.perf_counter() - w0, prop.seen_hits)
        ep = replace(ep, observations=ep.observations + (obs,))
        ep = self.say(ep, t, f"observation {obs.index} (relaxation {wk.relaxation}): "
                             f"{n2[0]}/{n2[1]} 2D, {len(prop.primitives)} 3D primitives, "
                             f"{len(prop.pairs)} co-planar pairs, {len(prop.egas)} EGAs, "
                             f"{len(prop.reduced)} after reduction"
                             + (f" ({n_last} near tried ones, last)" if n_last else ""))
        ep = self.say(ep, t, prop.table.format())
        if len(order) - n_last == 0:
            return self._nothing_to_try(context, ep, wk, t, prop, len(order) - n_last)
        if (why := self._budget_left(ep, wk, t, observe=False)) is not None:
            return self._give_up(context, ep, wk, t, f"every EGA failed ({why})", Stage.BUDGET)
        cand = prop.reduced.subset(order)
        wk = self.ask_executor(wk, action=Action.GRASP, candidates=cand,
                               candidate_ids=tuple(int(i) for i in order),
                               max_attempts=cfg.max_attempts - (len(ep.attempts) - wk.attempts0),
                               attempt_base=len(ep.attempts), observation=obs.index,
                               reference_rgb=frame.left_rgb)
        return Mode.GRASP, ep, wk

    def _nothing_to_try(self, context, ep, wk, t, prop, fresh):
        """Nothing new to try: relax the reductions, then look again (an earlier attempt may
        have moved something), within budget."""
        cfg = self._cfg
        stage, detail = nothing_to_try(prop, fresh, cfg.grasp_source == "given")
        ep = self.say(ep, t, detail)
        if wk.relaxation < cfg.max_relaxation and cfg.grasp_source == "egas" \
                and len(prop.pairs) > 0:
            wk = replace(wk, relaxation=wk.relaxation + 1)
            ep = self.say(ep, t, f"relaxing the reductions (level {wk.relaxation})")
            return Mode.PROPOSE, ep, wk
        if self._budget_left(ep, wk, t) is None:
            ep = self.say(ep, t, "looking again")
            return Mode.OBSERVE, ep, replace(self.request_frame(context, wk), relaxation=0)
        return self._give_up(context, ep, wk, t, detail, stage)

    # ------------------------------------------------------------------ grasp, birth
    def _do_grasp(self, context, t, ep, wk):
        res = self.executor_answer(context, wk)
        if res is None:
            return None
        ep = self._take_attempts(ep, res, t)
        if res.status == Status.HELD:
            return self._held(context, ep, replace(wk, held=res), t, res)
        why = self._budget_left(ep, wk, t)
        if why is not None:
            return self._give_up(context, ep, wk, t, f"every EGA failed ({why})", Stage.BUDGET)
        if res.status == Status.SCENE_CHANGED:
            ep = self.say(ep, t, "the scene changed: observing again")
            return Mode.OBSERVE, ep, replace(self.request_frame(context, wk), relaxation=0)
        ep = self.say(ep, t, "every candidate of this observation failed: observing again")
        return Mode.OBSERVE, ep, replace(self.request_frame(context, wk),
                                         relaxation=min(wk.relaxation + 1,
                                                        self._cfg.max_relaxation))

    def _take_attempts(self, ep, res, t):
        for a in res.attempts:
            ep = self.say(ep, t, f"attempt {a.index}: EGA{a.ega_type} → "
                                 f"{'success' if a.success else 'failure'} ({a.reason})")
            ep = replace(ep, oac_records=ep.oac_records + (OacRecord(
                "grasp_reflex", f"co-planar pair → EGA{a.ega_type}",
                f"EGA{a.ega_type} {np.round(a.params, 3).tolist()}",
                "jaw width between closed and open limits", a.reason, bool(a.success)),))
        return replace(ep, attempts=ep.attempts + tuple(res.attempts))

    def _held(self, context, ep, wk, t, res):
        cfg = self._cfg
        if cfg.until == "grasped" and cfg.verify_frames <= 0:
            return self._end(ep, wk, t, Mode.GRASPED, "grasped and lifted (accumulation not run)")
        verify = cfg.until == "grasped"
        session = wk.birth_request.session + 1
        req = BirthRequest(wk.birth_request.serial + 1, session, res.X_WG_now,
                           cfg.verify_frames if verify else cfg.frames, verify)
        wk = replace(wk, birth_request=req)
        if cfg.task == "explore":             # the frames teach the object memory too
            kb = self._knowledge(context)
            wk = replace(wk, learning=replace(wk.learning, mode="collect", session=session,
                                              object_id=kb.next_id() if kb is not None else ""))
        return Mode.BIRTH, ep, wk

    def _do_accumulate(self, context, t, ep, wk):
        res = self._bres.Eval(context)
        if res.serial != wk.birth_request.serial or not res.done:
            return None
        cfg = self._cfg
        att = ep.attempts[-1]
        ep = self.say(ep, t, res.message)
        ep = replace(ep, frames=res.frames, images=res.images)
        if res.status == BirthStatus.VERIFIED:
            return self._end(ep, wk, t, Mode.GRASPED, res.message)
        if res.status in (BirthStatus.BORN, BirthStatus.NOT_BORN):
            held = wk.held
            born = ObjectBorn(att.ega_type, att.index, res.model, len(res.frames),
                              held.grasp_width, res.stop_reason, held.X_WG_grasp)
            ok = res.status == BirthStatus.BORN
            ep = replace(ep, object_born=born, objects_born=ep.objects_born + int(ok),
                         oac_records=ep.oac_records + (OacRecord(
                             "accumulation", "grasp reflex succeeded",
                             f"rotate 5°/frame, {len(res.frames)} frames",
                             "features moving with the hand are confirmed", res.stop_reason,
                             ok),))
            if ok and cfg.task == "birth":
                return self._end(ep, wk, t, Mode.BORN, "object born: " + res.stop_reason)
            if ok:
                return self._learn(context, ep, wk, t, born)
        # not a birth: the attempt failed after all; let go and try again
        stage = {BirthStatus.SLIPPED: Stage.SLIPPED_TURNING,
                 BirthStatus.FALSE_SUCCESS: Stage.FALSE_SUCCESS}.get(res.status,
                                                                      Stage.MODEL_TOO_SMALL)
        att2 = replace(att, success=False, reason=res.message, stage=stage.value,
                       false_success=res.status == BirthStatus.FALSE_SUCCESS)
        ep = replace(ep, attempts=ep.attempts[:-1] + (att2,),
                     false_successes=ep.false_successes + int(att2.false_success))
        ep = self.say(ep, t, f"attempt {att.index}: {res.message}; letting go")
        wk = replace(wk, held=None, learning=replace(wk.learning, mode="idle"))
        return Mode.RELEASE, ep, self.ask_executor(wk, action=Action.RELEASE)

    def _do_release(self, context, t, ep, wk):
        if self.executor_answer(context, wk) is None:
            return None
        why = self._budget_left(ep, wk, t)
        if why is not None:
            return self._give_up(context, ep, wk, t, f"no object born ({why})", Stage.BUDGET)
        return Mode.OBSERVE, ep, replace(self.request_frame(context, wk), relaxation=0)

    # ------------------------------------------------------------------ explore: learn, place
    def _learn(self, context, ep, wk, t, born):
        kb = self._knowledge(context)
        oid = kb.next_id() if kb is not None else f"object_{ep.objects_born}"
        held = wk.held
        obs = ep.observations[ep.attempts[-1].observation]
        learning = replace(wk.learning, mode="commit", object_id=oid, session=wk.birth_request.
                           session, commit_serial=wk.learning.commit_serial + 1,
                           model_O=born.model, X_WG_grasp=held.X_WG_grasp,
                           ega_type=int(born.ega_type),
                           opening=float(obs.reduced.opening[held.held]), born_at=t)
        ep = self.say(ep, t, f"{oid} born: learning its views, NIM samples, pose model, boxes")
        ep = replace(ep, births=ep.births + ((oid, ep.attempts[-1].index),))
        return Mode.LEARN, ep, replace(wk, learning=learning, learning_id=oid)

    def _do_learn(self, context, t, ep, wk):
        kb = self._knowledge(context)
        if kb is None or wk.learning_id not in kb.ids:
            return None                           # the object memory commits at its next tick
        rec = kb.get(wk.learning_id)
        ep = self.say(ep, t, f"{rec.id}: {len(rec.model_O)} primitives, {len(rec.view_images)} "
                             f"views, {len(rec.study_images)} NIM study images, "
                             f"{len(rec.boxes.get('extents', []))} boxes, {len(rec.grasps)} "
                             f"grasps, pose model {'yes' if rec.pose_model is not None else 'no'}")
        ep = replace(ep, known=ep.known + (rec.id,))
        spots = tuple(p for k, p in enumerate(self._cfg.parking_spots) if k not in wk.spots_used)
        X_place, up = place_grasp_pose(wk.held.X_WG_grasp, wk.learning.model_O.X)
        wk = replace(wk, learning=replace(wk.learning, mode="idle"))
        wk = self.ask_executor(wk, action=Action.PLACE, spots=spots, X_WG_grasp=X_place)
        return Mode.PLACE, self.say(ep, t, "placing it in the known-objects area" + (
            f" ({up * 1000:.0f} mm higher: it slid down in the jaws)" if up >= 5e-4 else "")), wk

    def _do_place(self, context, t, ep, wk):
        res = self.executor_answer(context, wk)
        if res is None:
            return None
        if res.status != Status.PLACED:
            return self._end(ep, wk, t, Mode.FAILED, f"cannot place: {res.message}")
        free = [k for k in range(len(self._cfg.parking_spots)) if k not in wk.spots_used]
        wk = replace(wk, spots_used=wk.spots_used + (free[res.spot],), held=None)
        ep = self._close_round(ep, wk, t, True, "", "born")
        if ep.objects_born >= self._cfg.max_objects:
            return self._end(ep, wk, t, Mode.EXPLORED, f"explored: {ep.objects_born} objects "
                                                       f"born (the limit)")
        wk = replace(self.request_frame(context, wk), attempts0=len(ep.attempts),
                     observations0=len(ep.observations), t0=t, relaxation=0)
        return Mode.OBSERVE, ep, wk

    # ------------------------------------------------------------------ ends
    def _close_round(self, ep, wk, t, born, stage, outcome):
        """One object round (explore: the next object's tries) for the attribution of
        failures: its attempts, observations, time and how it ended."""
        r = dict(index=len(ep.rounds), attempts=(wk.attempts0, len(ep.attempts)),
                 observations=(wk.observations0, len(ep.observations)), t_start=wk.t0, t_end=t,
                 born=bool(born), stage=stage, outcome=outcome)
        return replace(ep, rounds=ep.rounds + (r,))

    def _give_up(self, context, ep, wk, t, outcome, stage):
        """The budget of this object is used up. Birth: failed. Explore: the region of its
        failed attempts is given up and the robot turns to the rest of the table (a new round,
        a new budget); explored when a round had nothing to try at all."""
        ep = self._close_round(ep, wk, t, False, stage.value, outcome)
        tried = [a.params[:2] for a in ep.attempts[wk.attempts0:]]
        if self._cfg.task != "explore":
            return self._end(ep, wk, t, Mode.FAILED, outcome, stage)
        if not tried or len(wk.regions) >= 3 * self._cfg.max_objects:
            return self._end(ep, wk, t, Mode.EXPLORED, f"explored: {ep.objects_born} objects "
                                                       f"born; then {outcome}", stage)
        c = tuple(float(v) for v in np.mean(np.asarray(tried, float), axis=0))
        ep = self.say(ep, t, f"{outcome}: giving up around ({c[0]:.2f}, {c[1]:.2f}); trying "
                             f"the rest of the table")
        return Mode.OBSERVE, ep, replace(self.request_frame(context, wk), regions=wk.regions + (
            c,), attempts0=len(ep.attempts), observations0=len(ep.observations), t0=t,
            relaxation=0)

    def _end(self, ep, wk, t, mode, outcome, stage=Stage.NONE):
        if mode in (Mode.BORN, Mode.GRASPED):
            ep = self._close_round(ep, wk, t, mode == Mode.BORN, "", outcome)
        mode, ep = self.finish(ep, t, mode, outcome, stage.value)
        return mode, ep, wk
