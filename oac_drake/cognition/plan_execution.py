"""Executing a plan, as pure functions (no Drake): the belief from what the robot saw, the
grasps and put-down poses of a step, and the check of an action's effect against a new look.

The recognise sequencer (:mod:`oac_drake.systems.recognise_sequencer`) executes the planner's
steps (:class:`~oac_drake.cognition.pddl.TaskStep`) with the OACs and, after each, looks: the
effect is checked against the new observation (:func:`effect_seen`), and on a failure the
belief is re-estimated from the cameras (:func:`belief_from_scene`) and the planner called
again, excluding what failed (:class:`~oac_drake.cognition.task_state.Failure`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from oac_drake.cognition.task_state import TaskState, box_from_points, state_from_knowledge


def belief_from_scene(kb, poses, hypotheses=(), recognitions=(), *, destinations=None,
                      excluded=(), holding: str = "", min_points: int = 10) -> TaskState:
    """The planner's belief of a scene as the robot recognised it: the known objects at their
    estimated poses (``poses``: (object id, X_WO, spread) of the recogniser, the last estimate
    of an object wins), and every hypothesis recognised as unknown (``recognitions``) as an
    obstacle box of its perceived points — something that is there and cannot be planned
    with. Objects without grasps are left out (nothing to pick them with)."""
    latest = {}
    for oid, X, *_ in poses:
        if oid in kb.ids and kb.get(oid).grasps:
            latest[oid] = np.asarray(X, float)
    if holding and holding not in latest and holding in kb.ids:
        latest[holding] = np.asarray(kb.get(holding).X_WO_ref, float)
    unknown = {r.hypothesis for r in recognitions if r.object_id is None}
    obstacles = []
    for h in hypotheses:
        if h.index in unknown and h.points is not None and len(h.points) >= min_points:
            obstacles.append(box_from_points(np.asarray(h.points, float)))
    state = state_from_knowledge(kb, latest, destinations=destinations,
                                 obstacles=tuple(obstacles), excluded=tuple(excluded))
    return replace(state, holding=holding) if holding else state


def grasp_order(rec, planned: int) -> list[int]:
    """The memory indices of an object's grasps in the order a pick tries them: the planned
    one, then the others by their record (:meth:`ObjectRecord.ranked_grasps`)."""
    ranked = [next(i for i, x in enumerate(rec.grasps) if x is g) for g in rec.ranked_grasps()]
    return ([planned] if planned in ranked else []) + [i for i in ranked if i != planned]


def put_down_poses(X_WO_target: np.ndarray, X_WO_picked: np.ndarray, X_WG_grasp: np.ndarray,
                   clearance: float = 0.004, turns_deg=(0.0, 180.0)) -> list[np.ndarray]:
    """Poses of G that put the held object at ``X_WO_target``: the grasp relative to the object
    as it was picked (X_OG = X_WO_picked⁻¹ · X_WG_grasp), at the target, ``clearance`` higher
    (it is let go just above its resting pose); then the same turned about the object's
    vertical axis by ``turns_deg`` (a parallel-jaw grasp turned by 180° holds the same way)."""
    X_OG = np.linalg.inv(np.asarray(X_WO_picked, float)) @ np.asarray(X_WG_grasp, float)
    T = np.asarray(X_WO_target, float)
    out = []
    for a in np.deg2rad(turns_deg):
        R = np.eye(4)
        R[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        X = T @ R @ X_OG
        X[2, 3] += clearance
        out.append(X)
    return out


def effect_seen(X_est: np.ndarray | None, X_expected: np.ndarray, tol_m: float = 0.03,
                hypotheses=(), height: float | None = None, height_tol: float = 0.3) -> bool:
    """Did the action have its effect? The object's new estimate lies within ``tol_m``
    (horizontally) of where the action was to put it; without an estimate (too few primitives
    there for the pose model), an object hypothesis of the RGBD camera there, as tall as the
    object (± ``height_tol``), counts as the object seen there."""
    target = np.asarray(X_expected, float)[:2, 3]
    if X_est is not None:
        return bool(np.linalg.norm(np.asarray(X_est, float)[:2, 3] - target) <= tol_m)
    for h in hypotheses:
        if np.linalg.norm(np.asarray(h.centroid_W, float)[:2] - target) <= tol_m and (
                height is None or abs(h.height - height) <= height_tol * height):
            return True
    return False


def pddl_goal(goal: str) -> str:
    """A goal as the planner takes it: a PDDL goal as is; the older forms ``all-in:bin``
    (the default goal: every known object in the bin within capacity, the rest in the tray →
    ``""``) and ``on:OBJECT:LOCATION`` (→ ``(in OBJECT LOCATION)``)."""
    g = str(goal or "").strip()
    if not g or g.startswith("("):
        return g
    parts = g.split(":")
    if parts == ["all-in", "bin"]:
        return ""
    if len(parts) == 3 and parts[0] == "on":
        return f"(in {parts[1]} {parts[2]})"
    if len(parts) == 2 and parts[0] == "all-in":
        return ""
    from oac_drake.errors import InputError

    raise InputError(f"goal {goal!r}: expected a PDDL goal such as '(and (in box bin))', "
                     f"'all-in:bin' or 'on:OBJECT:LOCATION'")


def known_points_W(rec, X_WO, hypotheses) -> np.ndarray:
    """What the robot knows is on the table while it picks the object of record ``rec``: its
    model placed at its estimated ``X_WO``, and every hypothesis's perceived points (W)."""
    parts = [np.zeros((0, 3))]
    if len(rec.model_O):
        parts.append(rec.model_O.transformed(np.asarray(X_WO, float), "W").X)
    parts += [np.asarray(h.points, float).reshape(-1, 3) for h in hypotheses
              if h.points is not None]
    return np.concatenate(parts)


def failure_of(step):
    """The :class:`~oac_drake.cognition.task_state.Failure` of a put-down step whose effect
    was not seen (that placement, or that stacking, excluded from then on)."""
    from oac_drake.cognition.task_state import Failure

    if step.action == "stack":
        return Failure("stack", step.object_id, on_object=step.on_object, note="not seen")
    return Failure("placement", step.object_id, destination=step.destination, spot=step.spot,
                   note="not seen there")


__all__ = ["pddl_goal", "known_points_W", "failure_of", "belief_from_scene", "grasp_order", "put_down_poses", "effect_seen"]
