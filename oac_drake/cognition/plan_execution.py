"""Executing a plan, as pure functions (no Drake): the belief from what the robot saw, the
grasps and put-down poses of a step, and the check of an action's effect against a new look.

The recognise sequencer (:mod:`oac_drake.systems.recognise_sequencer`) executes the planner's
steps (:class:`~oac_drake.cognition.pddl.TaskStep`) with the OACs and, after each, looks: the
effect is checked against the new observation (:func:`effect_seen`), and on a failure the
belief is re-estimated from the cameras (:func:`belief_from_scene`) and the planner called
again, excluding what failed (:class:`~oac_drake.cognition.task_state.Failure`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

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


#: how a pick chooses its grasps (:func:`pick_candidates`)
GRASP_CHOICES = ("density", "record")


def check_recognise_config(cfg) -> None:
    """Refuse a recognise task's settings (``RecogniseConfig``) that cannot work, naming the
    field and what was expected (:class:`~oac_drake.errors.InputError`), before any
    simulation: ``grasp_choice`` one of :data:`GRASP_CHOICES`, ``planner`` one of
    ``task_planning.MODES``, counts and distances positive where zero makes no sense."""
    from oac_drake.cognition.task_planning import MODES
    from oac_drake.errors import InputError

    where = "recognise"
    if cfg.grasp_choice not in GRASP_CHOICES:
        raise InputError(f"{where}.grasp_choice: expected one of {', '.join(GRASP_CHOICES)}, "
                         f"got {cfg.grasp_choice!r}")
    if cfg.planner not in MODES:
        raise InputError(f"{where}.planner: expected one of {', '.join(MODES)}, got "
                         f"{cfg.planner!r}")
    for name in ("max_attempts", "density_samples"):
        v = getattr(cfg, name)
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
            raise InputError(f"{where}.{name}: expected an integer >= 1, got {v!r}")
    if cfg.bin_capacity is not None and (not isinstance(cfg.bin_capacity, (int, np.integer))
                                         or cfg.bin_capacity < 1):
        raise InputError(f"{where}.bin_capacity: expected an integer >= 1 or null, got "
                         f"{cfg.bin_capacity!r}")
    for name in ("max_replans", "relocalise_radius", "effect_tolerance"):
        v = getattr(cfg, name)
        if not isinstance(v, (int, float, np.number)) or not np.isfinite(v) or v < 0:
            raise InputError(f"{where}.{name}: expected a finite number >= 0, got {v!r}")
    if not (isinstance(cfg.period, (int, float)) and cfg.period > 0):
        raise InputError(f"{where}.period: expected a number > 0 (s), got {cfg.period!r}")


@dataclass(frozen=True)
class PickCandidates:
    """The grasps a pick tries, best first: ``X_WG`` (N, 4, 4) in W, ``X_OG`` (N, 4, 4) the same
    in the object's frame (after the symmetric turn of :meth:`ObjectRecord.transfer_grasp`),
    ``ids`` (N,) the candidate ids the executor reports (the memory grasp index for
    ``"record"``, ``DENSITY_ID0 + id_offset + k`` for the k-th density draw), ``log_q`` (N,)
    the proposal's log density at each draw (nan: not drawn from the density), ``ega_types``,
    ``openings``,
    ``scores`` (the record's rank or the density's P̂)."""

    X_WG: np.ndarray
    X_OG: np.ndarray
    ids: np.ndarray
    log_q: np.ndarray
    ega_types: np.ndarray
    openings: np.ndarray
    scores: np.ndarray

    def __len__(self) -> int:
        return int(len(self.ids))

    def __deepcopy__(self, memo):
        return self

    def index_of(self, candidate_id: int) -> int | None:
        hit = np.flatnonzero(self.ids == int(candidate_id))
        return int(hit[0]) if hit.size else None

    def feedback(self, object_id: str, candidate_id: int, success: bool) -> tuple:
        """The object memory's feedback entry of one try: (object id, memory grasp index or
        -1, success, X_OG, log q or None, EGA type, opening)."""
        j = self.index_of(candidate_id)
        if j is None:
            return (object_id, int(candidate_id), bool(success))
        lq = float(self.log_q[j])
        return (object_id, int(candidate_id) if candidate_id < DENSITY_ID0 else -1,
                bool(success), self.X_OG[j], lq if np.isfinite(lq) else None,
                int(self.ega_types[j]), float(self.openings[j]))


#: density draws are reported as candidate ids from here (memory grasp indices stay below)
DENSITY_ID0 = 100000


def pick_candidates(rec, X_WO: np.ndarray, planned: int, excluded=(), *,
                    choice: str = "density", n_samples: int = 64, seed=0,
                    base_xy=(0.0, 0.0), symmetry=None, id_offset: int = 0) -> PickCandidates:
    """The grasps a pick of object ``rec`` at ``X_WO`` tries, best first.

    ``choice="density"`` (Detry et al. 2011, :mod:`oac_drake.cognition.grasp_density`):
    ``n_samples`` draws of the object's grasp density (seeded by ``seed``), ranked by its
    success estimate P̂ — the density moves with every try the object memory adds, so what
    failed becomes less likely and what worked more. ``choice="record"`` (the ablation): the
    stored grasps in :func:`grasp_order` (the planned one first, then by their success
    record), those in ``excluded`` (memory indices) left out. Either way each grasp is put at
    X_WO by :meth:`ObjectRecord.transfer_grasp`; reachability is the proposer's filters'
    job. ``id_offset`` keeps the density draws' ids of successive picks apart."""
    from oac_drake.errors import InputError

    if choice not in GRASP_CHOICES:
        raise InputError(f"grasp_choice: expected one of {', '.join(GRASP_CHOICES)}, got "
                         f"{choice!r}")
    X_WO = np.asarray(X_WO, float)
    if choice == "record":
        idx = [i for i in grasp_order(rec, planned) if i not in set(excluded)]
        X_OG = [np.asarray(rec.grasps[i].X_OG, float) for i in idx]
        ega = [rec.grasps[i].ega_type for i in idx]
        opening = [rec.grasps[i].opening for i in idx]
        ids = list(idx)
        log_q = [np.nan] * len(idx)
        scores = [1.0 / (1 + k) for k in range(len(idx))]
    else:
        if not rec.grasps and rec.grasp_density is None:
            X_OG, ega, opening, ids, log_q, scores = [], [], [], [], [], []
        else:
            from oac_drake.cognition.grasp_density import grasp_matrices

            d = rec.density()
            rng = np.random.default_rng(seed)
            P, Q, ega, opening, log_q = d.sample(int(n_samples), rng)
            score = d.success_probability(P, Q)
            order = np.argsort(-score, kind="stable")
            X_OG = list(grasp_matrices(P[order], Q[order]))
            ega, opening, log_q = ega[order], opening[order], log_q[order]
            scores = score[order]
            ids = [DENSITY_ID0 + int(id_offset) + k for k in range(len(order))]
    X_WG, X_OG_t = [], []
    for Xo, et, op in zip(X_OG, ega, opening):
        g = _GraspLike(Xo, int(et), float(op))
        Xw = rec.transfer_grasp(g, X_WO, base_xy=base_xy, symmetry=symmetry)
        X_WG.append(Xw)
        X_OG_t.append(np.linalg.inv(X_WO) @ Xw)
    n = len(X_WG)
    return PickCandidates(np.asarray(X_WG, float).reshape(n, 4, 4),
                          np.asarray(X_OG_t, float).reshape(n, 4, 4), np.asarray(ids, int),
                          np.asarray(log_q, float).reshape(n),
                          np.asarray([e if e in (1, 2, 3, 4) else 4 for e in ega], int),
                          np.asarray(opening, float).reshape(n), np.asarray(scores, float))


@dataclass(frozen=True)
class _GraspLike:
    X_OG: np.ndarray
    ega_type: int
    opening: float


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


__all__ = ["pddl_goal", "known_points_W", "failure_of", "belief_from_scene", "grasp_order",
           "put_down_poses", "effect_seen", "pick_candidates", "PickCandidates", "GRASP_CHOICES",
           "DENSITY_ID0"]
