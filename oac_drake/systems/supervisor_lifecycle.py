"""The OAC life cycle modes of the :class:`~oac_drake.systems.supervisor.OacSupervisor`.

Beyond one birth (paper E), the supervisor lives the cycle the PACO-PLUS system is about:

**explore** (``task="explore"``) — birth after birth: every born object is committed to the
object memory (``learn``: views, NIM study samples, pose model, boxes, the grasp that worked;
:class:`~oac_drake.systems.object_memory.ObjectMemory`) and put down in a free spot of the
"known objects" area (``place`` → ``lower`` → ``release`` → ``withdraw``), and the robot observes
again, until no EGA succeeds (terminal ``explored``) or ``max_objects`` were born.

**recognise** (``task="recognise"``) — in a new scene: ``observe`` → ``segment`` (object
hypotheses from the 3D primitives) → for each hypothesis ``attend`` (the attention window masks
its image region; the gaze controller makes NIM-CLASS^TD saccades, the GNG memory recalls) and
``identify`` (:func:`oac_drake.cognition.recognition.fuse`: a known object or unknown) → ``localise``
(the pose estimator with the object's learned model: X_WO) → ``plan`` (the memory and scene as
PDDL, solved by pyperplan: :mod:`oac_drake.cognition.pddl`) → execute each step with the OACs: a
``pick`` transfers the object's grasps (X_WG = X_WO · X_OG, best first, box grasps as
alternatives) and runs the grasp modes (open … judge, lift), its result going back to the memory
as a try/success; a ``place`` puts the object down at the step's location → terminal ``done``.
A pick that follows other actions first looks again (``relocate``: a fresh frame, segmented;
``relocalise``: the pose estimator on the hypothesis nearest to where the object was), since a
failed grasp or a placed object may have moved it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from oac_drake import gripper as pg70
from oac_drake.errors import IkError
from oac_drake.grasping import ega as E
from oac_drake.cognition.records import Observation
from oac_drake.perception.types import Primitives3D
from oac_drake.station import planning as plan
from oac_drake.station.models import ARM_BASE_XY


def _yaw(deg: float) -> np.ndarray:
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class LifecycleModes:
    """Mode handlers of the explore and recognise tasks (mixed into OacSupervisor)."""

    # ------------------------------------------------------------------ helpers
    def _kb(self, context):
        port = self._in["knowledge"]
        return port.Eval(context) if port.HasValue(context) else None

    def _learning(self, s, **kw):
        from oac_drake.systems.object_memory import LearnCommand

        return replace(s.learning if s.learning is not None else LearnCommand(), **kw)

    # ================================================================== explore
    def _start_learning(self, context, s, t, born):
        """The object was born: commit it to the memory (with the grasp that worked)."""
        kb = self._kb(context)
        oid = kb.next_id() if kb is not None else f"object_{s.objects_born}"
        obs = s.observations[s.attempts[-1].observation]
        X_grasp = obs.reduced.X_WG[s.current]
        learning = self._learning(s, mode="commit", object_id=oid, session=s.session,
                                  commit_serial=s.learning.commit_serial + 1 if s.learning
                                  else 1, model_O=born.model, X_WG_grasp=X_grasp,
                                  ega_type=int(born.ega_type),
                                  opening=float(obs.reduced.opening[s.current]), born_at=t)
        s = self._say(s, t, f"{oid} born: learning its views, NIM samples, pose model, boxes")
        return self._enter(replace(s, learning=learning, learning_id=oid, place_grasp=X_grasp,
                                   births=s.births + ((oid, s.attempts[-1].index),)), "learn", t)

    def _mode_learn(self, context, s, t):
        kb = self._kb(context)
        if kb is None or s.learning_id not in kb.ids:
            return s                              # the object memory commits at its next tick
        rec = kb.get(s.learning_id)
        s = self._say(s, t, f"{rec.id}: {len(rec.model_O)} primitives, {len(rec.view_images)} "
                            f"views, {len(rec.study_images)} NIM study images, "
                            f"{len(rec.boxes.get('extents', []))} boxes, {len(rec.grasps)} "
                            f"grasps, pose model {'yes' if rec.pose_model is not None else 'no'}")
        s = replace(s, learning=self._learning(s, mode="idle"), known=s.known + (rec.id,))
        return self._start_place(context, s, t, self._cfg.parking_spots, "the known-objects area")

    # ------------------------------------------------------------------ place
    def _start_place(self, context, s, t, spots, where):
        """Put the held object down at the first reachable free spot of ``spots``: the grasp's
        orientation (turned about the vertical if needed), G as high above the table as at the
        grasp, so the object stands on the table as it stood when it was picked."""
        cfg = self._cfg
        X_g = np.asarray(s.place_grasp, float)
        used = set(s.spots_used)
        for k, (x, y) in enumerate(spots):
            if (where, k) in used:
                continue
            for yaw in (0.0, 90.0, -90.0, 180.0, 45.0, -45.0):
                X = np.eye(4)
                X[:3, :3] = _yaw(yaw) @ X_g[:3, :3]
                X[:3, 3] = [x, y, X_g[2, 3] + cfg.place_clearance]
                above = plan.lifted_pose(X, cfg.place_approach)
                try:
                    traj = self._joint_move_to(s, t, above)
                    q_above = plan.end_position(traj)
                    self._ik.solve(X, q_above, self._q_home, jaw_opening=s.gripper_width)
                except IkError:
                    continue
                s = self._say(s, t, f"placing in {where} at ({x:.2f}, {y:.2f})")
                s = replace(s, spots_used=s.spots_used + ((where, k),), place_pose=X)
                return self._move(self._enter(s, "place", t), t, traj, "lower")
        s = self._say(s, t, f"no reachable free spot in {where}: holding the object")
        return self._finish(s, t, "failed", f"cannot place: no reachable free spot in {where}")

    def _mode_place(self, context, s, t):
        if not self._motion_done(s, t):
            return s
        try:
            traj = self._linear_to(s, t, s.place_pose, self._cfg.place_speed)
        except IkError as e:
            return self._finish(s, t, "failed", f"cannot lower the object: {e}")
        return self._move(self._enter(s, "lower", t), t, traj, "release")

    def _mode_lower(self, context, s, t):
        if not self._motion_done(s, t):
            return s
        typ = s.attempts[-1].ega_type if s.attempts else 4
        return self._enter(s, "release", t, gripper_width=0.0 if typ == 2 else pg70.MAX_OPENING)

    def _mode_release(self, context, s, t):
        if t < s.mode_start + self._cfg.open_seconds:
            return s
        try:
            up = self._linear_to(s, t, plan.lifted_pose(s.place_pose, self._cfg.place_approach),
                                 2 * self._cfg.place_speed)
            s1 = self._move(s, t, up, "")
            home = plan.joint_move(plan.end_position(up), self._q_home, s1.motion_end)
            traj = plan.with_pause(up, s1.motion_end, home)
        except IkError:
            traj = plan.joint_move(self._commanded_q(s), self._q_home, t)
        return self._move(self._enter(s, "withdraw", t), t, traj, "")

    def _mode_withdraw(self, context, s, t):
        if not self._motion_done(s, t):
            return s
        cfg = self._cfg
        if cfg.task == "recognise":
            return self._next_step(context, replace(s, step_index=s.step_index + 1), t)
        if s.objects_born >= cfg.max_objects:
            return self._finish(s, t, "explored", f"explored: {s.objects_born} objects born "
                                                  f"(the limit)")
        # observe the table again, with a fresh attempt budget for the next object
        s = replace(s, attempts_base=len(s.attempts), observations_base=len(s.observations))
        return self._start_observation(context, s, t)

    # ================================================================== recognise
    def _segment(self, context):
        """The held frame's 3D primitives and the object hypotheses of them and the RGBD cloud
        (:func:`oac_drake.cognition.recognition.segment_objects`)."""
        from oac_drake.cognition.recognition import segment_objects

        cfg = self._cfg
        P = self._in["p3"].Eval(context) if self._in["p3"].HasValue(context) \
            else Primitives3D.empty("W")
        cloud = None
        if self._in["cloud"].HasValue(context):      # the RGBD camera, now (arm at home)
            xyz = self._in["cloud"].Eval(context).xyzs().T
            cloud = xyz[np.all(np.isfinite(xyz), axis=1)]
        return P, segment_objects(P, cloud, roi_lo=cfg.proposal.roi_lo,
                                  roi_hi=cfg.proposal.roi_hi)

    def _mode_segment(self, context, s, t):
        P, hyps = self._segment(context)
        s = self._say(s, t, f"{len(P)} 3D primitives → {len(hyps)} object hypotheses")
        frame = self._in["frame"].Eval(context)
        obs = Observation(len(s.observations), t, frame, 0, 0, P, np.zeros((0, 2), int),
                          E.Egas.empty(), E.Egas.empty(), E.ReductionTable(), np.zeros(0, int),
                          0.0)
        s = replace(s, observations=s.observations + (obs,), hypotheses=tuple(hyps),
                    scene=P, hyp_index=0, recognitions=())
        if not hyps:
            return self._plan(context, s, t)
        return self._attend(s, t, 0, "")

    def _attend(self, s, t, k, object_id):
        from oac_drake.systems.attention import AttentionCommand

        h = s.hypotheses[k]
        cmd = AttentionCommand(h.primitives, object_id, s.attention.serial + 1
                               if s.attention is not None else 1, h.points)
        mode = "attend" if not object_id else "localise"
        return self._enter(replace(s, attention=cmd, hyp_index=k), mode, t)

    def _mode_attend(self, context, s, t):
        from oac_drake.cognition.recognition import fuse

        cfg = self._cfg
        kb = self._kb(context)
        gaze = self._in["gaze"].Eval(context) if self._in["gaze"].HasValue(context) else None
        need_nim = kb is not None and kb.nim_memory is not None
        waited = t - s.mode_start
        fix = gaze.n_fixations if gaze is not None else 0
        if need_nim and fix < cfg.saccades and waited < cfg.saccades * cfg.saccade_period * 3:
            return s                              # the eyes are still looking
        gng = self._in["gng"].Eval(context) if self._in["gng"].HasValue(context) else None
        probs = gaze.probabilities if (need_nim and gaze is not None and fix) else []
        rec = (fuse(kb, gng, probs, fix, s.hypotheses[s.hyp_index])
               if kb is not None and len(kb) else None)
        if rec is not None:
            s = self._say(s, t, f"hypothesis {s.hyp_index} (centroid "
                                f"{np.round(s.hypotheses[s.hyp_index].centroid_W, 3).tolist()}):"
                                f" {rec.object_id or 'unknown'} (GNG {rec.gng_object}, "
                                f"d²={rec.gng_sq_distance:.0f}; NIM {rec.nim_object} after "
                                f"{fix} fixations)")
            s = replace(s, recognitions=s.recognitions + (rec,))
        if s.hyp_index + 1 < len(s.hypotheses):
            return self._attend(s, t, s.hyp_index + 1, "")
        return self._start_localising(context, s, t)

    def _start_localising(self, context, s, t):
        # one hypothesis per known object: the best-scoring one
        best = {}
        for r in s.recognitions:
            if r.object_id is None:
                continue
            sc = r.scores.get(r.object_id, 0.0)
            if r.object_id not in best or sc > best[r.object_id][1]:
                best[r.object_id] = (r.hypothesis, sc)
        todo = tuple((oid, h) for oid, (h, _) in sorted(best.items()))
        s = replace(s, to_localise=todo, poses=())
        return self._next_localise(context, s, t)

    def _next_localise(self, context, s, t):
        if not s.to_localise:
            return self._plan(context, s, t)
        oid, h = s.to_localise[0]
        return self._attend(replace(s, to_localise=s.to_localise[1:], localising=oid), t, h, oid)

    def _mode_localise(self, context, s, t):
        X = self._in["X_WO"].Eval(context).GetAsMatrix4()
        spread = np.asarray(self._in["pose_spread"].Eval(context), float)
        ok = bool(np.isfinite(spread[0]) and spread[2] > 0)
        s = self._say(s, t, f"{s.localising}: X_WO at {np.round(X[:3, 3], 3).tolist()}"
                            + (f" (δt {spread[0] * 1000:.1f} mm, {spread[1]:.1f}°, "
                               f"{spread[2]:.2f} explained)" if ok else " (no estimate)"))
        if ok:
            s = replace(s, poses=s.poses + ((s.localising, X, spread),))
        return self._next_localise(context, s, t)

    # ------------------------------------------------------------------ plan
    def _plan(self, context, s, t):
        from oac_drake.errors import InputError
        from oac_drake.cognition import pddl

        kb = self._kb(context)
        posed = {oid: X for oid, X, _ in s.poses}
        objects = {oid: len(kb.get(oid).grasps) for oid in posed if kb.get(oid).grasps}
        s = replace(s, attention=None)
        if not objects:
            return self._finish(s, t, "done", "no known object recognised and localised: "
                                              "nothing to plan")
        try:
            problem = pddl.problem_pddl(objects, self._cfg.goal)
        except InputError as e:
            return self._finish(s, t, "done", f"goal not plannable: {e}")
        steps = tuple(pddl.solve(pddl.DOMAIN, problem))
        s = self._say(s, t, f"plan for {self._cfg.goal} ({len(steps)} steps): "
                            + " ".join(str(x) for x in steps))
        s = replace(s, problem=problem, plan_steps=steps, step_index=0)
        if not steps:
            return self._finish(s, t, "done", "the planner found no plan")
        return self._next_step(context, s, t)

    def _next_step(self, context, s, t):
        while s.step_index < len(s.plan_steps):
            step = s.plan_steps[s.step_index]
            if step.action == "pick":
                if (s.step_index > 0 and s.relocalised_step != s.step_index
                        and self._cfg.relocalise_radius > 0):
                    return self._start_relocalise(context, s, t, step)
                return self._start_pick(context, s, t, step)
            if step.action == "place":
                if s.holding != step.object_id:
                    s = replace(s, step_index=s.step_index + 1)  # its pick failed: skip
                    continue
                spots = self._cfg.locations.get(step.location, self._cfg.parking_spots)
                return self._start_place(context, s, t, spots, step.location)
            s = replace(s, step_index=s.step_index + 1)
        return self._finish(s, t, "done", f"plan executed: {len(s.plan_steps)} steps, "
                                          f"{sum(1 for r in s.step_results if r[1])} picks "
                                          f"succeeded")

    def _pose_for_pick(self, s, object_id):
        """The latest estimate of X_WO: from the re-localisation if there was one."""
        latest = dict((oid, X) for oid, X, _ in s.poses)
        latest.update(dict(s.pick_poses))
        return latest[object_id]

    def _start_relocalise(self, context, s, t, step, resume: bool = False):
        """The actions since the scene was localised may have moved this object (a failed
        grasp pushes, a placed object lands nearby): look again before picking it
        (``resume``: before its next grasp, after a failed one changed the scene)."""
        frame = self._in["frame"].Eval(context)
        s = replace(s, relocalised_step=s.step_index, localising=step.object_id,
                    relocalise_resume=bool(resume))
        return self._enter(self._request_frame(s, frame.frame_id), "relocate", t)

    def _mode_relocate(self, context, s, t):
        from oac_drake.systems.attention import AttentionCommand

        frame = self._in["frame"].Eval(context)
        if frame.frame_id < s.awaited_frame:
            return s
        oid = s.localising
        step = s.plan_steps[s.step_index]
        _, hyps = self._segment(context)
        kb = self._kb(context)
        X_old = self._pose_for_pick(s, oid)
        c_old = kb.get(oid).axis_point_W(X_old)[:2]
        d = [float(np.linalg.norm(h.centroid_W[:2] - c_old)) for h in hyps]
        s = replace(s, fresh_hypotheses=tuple(hyps))
        if not d or min(d) > self._cfg.relocalise_radius:
            s = self._say(s, t, f"{oid}: no hypothesis within "
                                f"{self._cfg.relocalise_radius * 100:.0f} cm of where it was "
                                f"({len(hyps)} hypotheses): picking at the earlier estimate")
            if s.relocalise_resume:
                return self._next_ega(context, s, t)
            return self._start_pick(context, s, t, step)
        h = hyps[int(np.argmin(d))]
        cmd = AttentionCommand(h.primitives, oid, s.attention.serial + 1
                               if s.attention is not None else 1, h.points)
        return self._enter(replace(s, attention=cmd), "relocalise", t)

    def _mode_relocalise(self, context, s, t):
        X = self._in["X_WO"].Eval(context).GetAsMatrix4()
        spread = np.asarray(self._in["pose_spread"].Eval(context), float)
        oid = s.localising
        moved = float(np.linalg.norm(X[:3, 3] - self._pose_for_pick(s, oid)[:3, 3]))
        if np.isfinite(spread[0]) and spread[2] > 0 and moved <= self._cfg.relocalise_radius:
            s = self._say(s, t, f"{oid} localised again: X_WO at "
                                f"{np.round(X[:3, 3], 3).tolist()} ({moved * 1000:.0f} mm from "
                                f"the earlier estimate, {spread[2]:.2f} explained)")
            s = replace(s, pick_poses=s.pick_poses + ((oid, X),))
        else:
            # its hypothesis is where the object was, so an estimate far from there is a wrong fit
            s = self._say(s, t, f"{oid}: no consistent new estimate ({moved * 1000:.0f} mm from "
                                f"the earlier one); picking at the earlier one")
        return self._start_pick(context, replace(s, attention=None), t,
                                s.plan_steps[s.step_index], resume=s.relocalise_resume)

    def _start_pick(self, context, s, t, step, resume: bool = False):
        """The pick OAC on a localised object: its grasps transferred into W, tried in order
        (the planned one first, then the others by their record; those the arm cannot reach
        there — no IK solution for the pre-grasp or the grasp — last). ``resume``: the same
        pick after a re-localisation, its attempt budget kept and the grasps tried skipped."""
        kb = self._kb(context)
        rec = kb.get(step.object_id)
        tried = set()
        if resume:
            last = s.observations[-1]
            tried = {int(last.reduced.pair_id[last.order[k]]) for k in range(s.order_position)}
        X_WO = self._pose_for_pick(s, step.object_id)
        sym = rec.yaw_symmetry()      # the turns about its axis that map its model onto itself
        ranked = rec.ranked_grasps()
        order = [step.grasp_index] + [k for k in range(len(ranked)) if k != step.grasp_index]
        Xs, opening, types, idx = [], [], [], []
        for k in order:
            g = ranked[k]
            gi = next(i for i, x in enumerate(rec.grasps) if x is g)   # its index in the memory
            if gi in tried:
                continue
            Xs.append(rec.transfer_grasp(g, X_WO, base_xy=ARM_BASE_XY, symmetry=sym))
            opening.append(g.opening)
            types.append(g.ega_type if g.ega_type in (1, 2, 3, 4) else 4)
            idx.append(gi)
        if not Xs:                                # (resume) every grasp was tried
            return self._pick_failed(context, s, t)
        # the reachable ones first (pre-grasp and grasp have IK solutions), keeping the order
        feas = plan.IkFeasibility(self._ik, self._q_home, self._cfg.pregrasp_distance,
                                  self._cfg.side_pregrasp_distance)
        ok = [feas.reachable(X, w) for X, w in zip(Xs, opening)]
        perm = [k for k in range(len(Xs)) if ok[k]] + [k for k in range(len(Xs)) if not ok[k]]
        Xs, opening, types, idx = ([v[k] for k in perm] for v in (Xs, opening, types, idx))
        egas = E.Egas(np.array(Xs), opening, types, np.zeros((len(Xs), 2), int),
                      np.array(idx), np.ones(len(Xs)))
        table = E.ReductionTable()
        table.add(f"grasps of {rec.id} transferred by X_WO", len(egas), len(egas))
        frame = self._in["frame"].Eval(context)
        obs = Observation(len(s.observations), t, frame, 0, 0, Primitives3D.empty(),
                          np.zeros((0, 2), int), egas, egas, table, np.arange(len(egas)), 0.0)
        s = self._say(s, t, f"pick {rec.id}: {len(egas)} grasps transferred "
                            f"(X_WG = X_WO · X_OG"
                            + ((", any turn about its axis fits its model" if sym[0] else
                                f", turns {'/'.join(f'{a:.0f}' for a in sym[1])}° fit its "
                                f"model") + ": met from the side that worked"
                               if sym[0] or len(sym[1]) > 1 else "")
                            + f"), {sum(ok)} reachable; planned grasp first among them")
        s = replace(s, observations=s.observations + (obs,), order_position=0,
                    picking=step.object_id,
                    attempts_base=s.attempts_base if resume else len(s.attempts),
                    observations_base=s.observations_base if resume else len(s.observations))
        return self._next_ega(context, s, t)

    def _known_points_W(self, context, s) -> np.ndarray:
        """What the robot knows is on the table while it picks ``s.picking``: the object's
        model placed by its estimated X_WO, and every hypothesis's perceived points (W)."""
        parts = [np.zeros((0, 3))]
        kb = self._kb(context)
        X_WO = self._pose_for_pick(s, s.picking)
        if kb is not None and len(kb.get(s.picking).model_O):
            parts.append(kb.get(s.picking).model_O.transformed(X_WO, "W").X)
        parts += [np.asarray(h.points, float).reshape(-1, 3)
                  for h in (s.fresh_hypotheses or s.hypotheses)]
        return np.concatenate(parts)

    def _feedback(self, s, success: bool):
        """The result of the current (transferred) grasp, for the object memory."""
        if s.picking is None:
            return s
        gi = int(s.observations[-1].reduced.pair_id[s.current])
        serial = (s.learning.feedback_serial if s.learning is not None else 0) + 1
        return replace(s, learning=self._learning(s, mode="idle", feedback_serial=serial,
                                                  feedback=(s.picking, gi, bool(success))))

    def _picked(self, context, s, t):
        """A transferred grasp lifted the object: tell the memory, then do the plan's place."""
        s = self._feedback(s, True)
        obs = s.observations[-1]
        s = replace(s, holding=s.picking, place_grasp=obs.reduced.X_WG[s.current],
                    step_results=s.step_results + ((s.picking, True, len(s.attempts)
                                                    - s.attempts_base),),
                    picking=None, step_index=s.step_index + 1)
        return self._next_step(context, s, t)

    def _pick_failed(self, context, s, t):
        """Every transferred grasp of this object failed: the step (and its place) fail."""
        s = replace(s, step_results=s.step_results + ((s.picking, False, len(s.attempts)
                                                       - s.attempts_base),),
                    picking=None, holding=None, step_index=s.step_index + 1)
        return self._next_step(context, s, t)
