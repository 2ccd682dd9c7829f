"""Task planning from the robot's belief: requests, plans, re-planning and the fixed-order baseline.

A :class:`PlanningRequest` (serial, belief, goal, what failed, why) goes in, a :class:`Plan`
(the serial echoed, executable :class:`~oac_drake.cognition.pddl.TaskStep` s, the PDDL texts,
the independent validation and a human-readable reason) comes out of :func:`plan_request`;
the ``TaskPlanner`` system (``oac_drake/systems/task_planner.py``) wraps exactly this.

Two modes (``PlanningRequest.mode``), run on the same beliefs so both arms of the task
benchmark see the same scenes:

* ``"planner"`` — the problem of :func:`oac_drake.cognition.pddl.task_problem` solved by
  pyperplan: destinations, capacities, stacking and blocking are choices the search makes;
* ``"fixed-order"`` — the baseline loop of the old hand-off: the objects the goal names, in the
  order of the list, each picked with its best reachable learned grasp (the same grasps) and put
  where the goal says — the bin's next free spot for the default goal until it is full, then
  the tray's; the next free spot of the goal's destination; on the goal's object. It knows
  nothing of blocking, fitting or stacking order. (Executed, its picks fall back to the
  object's next grasps, as the pick OAC does; it is not re-planned.)

:func:`replan` is the call after a failure: the new belief (re-estimated from the cameras),
the failure excluded from then on (that grasp, that placement), and the reason recorded.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from oac_drake.cognition import pddl
from oac_drake.cognition.task_state import Failure, TaskState, grasp_check, locate, spot_occupant
from oac_drake.errors import InputError

MODES = ("planner", "fixed-order")


@dataclass(frozen=True)
class PlanningRequest:
    """Ask for a plan: ``serial`` (>= 1, new per request; the plan echoes it), the belief
    ``state``, the PDDL ``goal`` ("" → the default goal), failures to exclude (added to the
    state's own), why it is asked (``reason``), the ``mode`` and whether to ``validate``."""

    serial: int
    state: TaskState
    goal: str = ""
    excluded: tuple = ()
    reason: str = "initial plan"
    mode: str = "planner"
    validate: bool = True

    def __deepcopy__(self, memo):
        return self

    def __post_init__(self):
        if self.mode not in MODES:
            raise InputError(f"PlanningRequest.mode: expected one of {MODES}, got "
                             f"{self.mode!r}")
        if any(not isinstance(f, Failure) for f in self.excluded):
            raise InputError("PlanningRequest.excluded: expected Failure records")


@dataclass(frozen=True)
class Plan:
    """The answer to request ``serial``: ``steps`` (TaskStep, executable in order), the
    ``domain_pddl`` / ``problem_pddl`` texts, the PDDL ``goal`` it plans for, whether a plan was
    ``solved`` (an empty one when the goal already holds), the second tool's verdict
    (``validated``, ``validation``), ``reason`` (why it was asked and what it decides), the
    ``planner`` used, the problem's ``notes`` (what was left out and why), and ``actions`` (the
    plan as PDDL action texts)."""

    serial: int
    steps: tuple = ()
    domain_pddl: str = ""
    problem_pddl: str = ""
    goal: str = ""
    solved: bool = False
    validated: bool = False
    validation: str = ""
    reason: str = ""
    planner: str = ""
    notes: tuple = ()
    actions: tuple = ()

    def __deepcopy__(self, memo):
        return self

    def as_text(self) -> str:
        """The plan as ``plan.txt`` lines: the request, the decision, the steps."""
        lines = [f"plan {self.serial} ({self.planner}): {self.reason}",
                 f"  goal: {self.goal}",
                 f"  {'solved' if self.solved else 'NO PLAN'}, {len(self.steps)} steps; "
                 f"validation: {self.validation}"]
        lines += [f"  note: {n}" for n in self.notes]
        lines += [f"  {k + 1}. {s}    {s.pddl}" for k, s in enumerate(self.steps)]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return dict(serial=self.serial, planner=self.planner, goal=self.goal,
                    solved=self.solved, validated=self.validated, validation=self.validation,
                    reason=self.reason, notes=list(self.notes), actions=list(self.actions),
                    steps=[s.as_dict() for s in self.steps])


def no_plan(serial: int = 0, reason: str = "no request yet") -> Plan:
    return Plan(serial, reason=reason, planner="none")


def plan_request(req: PlanningRequest) -> Plan:
    """The :class:`Plan` of ``req`` (module docstring); a goal that cannot be parsed or a
    belief that cannot be turned into a problem gives an unsolved plan saying why."""
    from oac_drake.cognition.plan_check import validate_plan

    state = req.state.excluding(*req.excluded)
    planner = "pyperplan (A*, h_FF)" if req.mode == "planner" else \
        "fixed-order loop (baseline)"
    try:
        problem = pddl.task_problem(state, req.goal)
    except InputError as e:
        return Plan(req.serial, domain_pddl=pddl.TASK_DOMAIN, goal=req.goal,
                    reason=f"{req.reason}: goal not plannable: {e}", planner=planner,
                    validation="not validated (no problem)")
    if req.mode == "planner":
        actions = pddl.pyperplan_plan(pddl.TASK_DOMAIN, problem.text)
    else:
        actions = [s.pddl for s in fixed_order_steps(state, req.goal, problem)]
    if actions is None:
        return Plan(req.serial, (), pddl.TASK_DOMAIN, problem.text, problem.goal, False, False,
                    "not validated (no plan)", f"{req.reason}: no plan — "
                    f"{diagnose(state, problem)}", planner, problem.notes)
    steps = pddl.steps_from_actions(actions, problem, state)
    if req.validate:
        ok, msg = validate_plan(pddl.TASK_DOMAIN, problem.text, actions)
    else:
        ok, msg = False, "not validated (not asked)"
    return Plan(req.serial, steps, pddl.TASK_DOMAIN, problem.text, problem.goal, True, ok, msg,
                f"{req.reason}: {explain(steps, state)}", planner, problem.notes,
                tuple(actions))


def replan(state: TaskState, goal: str, failure: Failure | None, excluded: tuple = (),
           serial: int = 1, mode: str = "planner", why: str = "") -> tuple[Plan, str]:
    """Plan again from the new belief ``state``, excluding ``failure`` (what just failed: that
    grasp, that placement) and the earlier ``excluded``; ``why`` adds what was seen (e.g. "an
    object moved"). Returns (plan, the reason in words)."""
    ex = tuple(excluded) + ((failure,) if failure is not None else ())
    reason = "re-planned after " + (f"{failure.kind} failed: {failure}" if failure is not None
                                    else "") + ("; " if failure is not None and why else "") \
        + why
    if failure is None and not why:
        reason = "re-planned"
    plan = plan_request(PlanningRequest(int(serial), state, goal, ex, reason, mode))
    return plan, reason


# ------------------------------------------------------------------------------ the baseline
def fixed_order_steps(state: TaskState, goal: str = "", problem=None) -> tuple:
    """The fixed-order loop's steps (module docstring), as TaskSteps with PDDL action texts of
    the same domain (so the validator can say where the loop goes wrong)."""
    problem = problem or pddl.task_problem(state, goal)
    sym = {v: k for k, v in problem.objects.items()}
    locs = locate(state)
    free = {d.name: [k for k in range(d.capacity) if spot_occupant(state, d, k, locs) is None]
            for d in state.destinations}
    atoms = pddl.parse_goal(goal, state) if goal and goal.strip() else \
        [("stored", o.id) for o in state.objects]
    wanted = {}
    for a in atoms:
        if a[0] in ("in", "on", "stored"):
            wanted.setdefault(a[1], a)
    where = {oid: (f"here-{sym[oid]}" if loc.spot < 0 else
                   f"{pddl._symbol(loc.destination)}-s{loc.spot}", loc)
             for oid, loc in locs.items()}
    actions = []
    for o in state.objects:
        a = wanted.get(o.id)
        if a is None:
            continue
        g = next((g for g in o.grasps if not any(
            f.kind == "grasp" and f.object_id == o.id and f.grasp_index == g.index
            for f in state.excluded) and grasp_check(state, o, g, others=()).reachable), None)
        if g is None:
            continue
        slot, loc = where[o.id]
        gs = f"{sym[o.id]}-g{g.index}"
        if loc.on_object:
            actions.append(f"(unstack {sym[o.id]} {sym[loc.on_object]} {gs})")
        else:
            d = pddl._symbol(loc.destination) if loc.destination else pddl.WORKSPACE
            actions.append(f"(pick {sym[o.id]} {slot} {d} {gs})")
        if a[0] == "on":
            actions.append(f"(stack {sym[o.id]} {sym[a[2]]})")
            continue
        dests = [a[2]] if a[0] == "in" else [d.name for d in state.destinations if d.storage]
        dn = next((d for d in dests if free.get(d)), None)
        if dn is None:
            continue
        k = free[dn].pop(0)
        verb = "place" if state.destination(dn).storage else "put-down"
        actions.append(f"({verb} {sym[o.id]} {pddl._symbol(dn)}-s{k} {pddl._symbol(dn)})")
    return pddl.steps_from_actions(actions, _with_all_grasps(problem, state), state)


def _with_all_grasps(problem, state):
    """The problem's symbol maps with every learned grasp (the loop may use one the problem
    left out)."""
    grasps = dict(problem.grasps)
    for o in state.objects:
        for g in o.grasps:
            grasps.setdefault(f"{pddl._symbol(o.id)}-g{g.index}", (o.id, g.index, ()))
    return replace(problem, grasps=grasps)


# ------------------------------------------------------------------------------ words
def explain(steps, state: TaskState) -> str:
    """What the plan decides, in words: who is moved out of whose way, where each object goes,
    what stands on what."""
    if not steps:
        return "the goal already holds: nothing to do"
    parts = []
    for s in steps:
        if s.action == "pick" and s.blockers:
            parts.append(f"{s.object_id}'s grasp {s.grasp_index} needs "
                         f"{' and '.join(s.blockers)} moved first")
    to = {}
    for s in steps:
        if s.action == "place":
            to.setdefault(s.destination, []).append(s.object_id)
        elif s.action == "stack":
            parts.append(f"{s.object_id} on {s.on_object}")
    for d, objs in to.items():
        cap = state.destination(d).capacity
        parts.append(f"{d} (capacity {cap}): {', '.join(objs)}")
    n = sum(1 for s in steps if s.action == "pick")
    return f"{len(steps)} steps, {n} picks; " + "; ".join(parts)


def diagnose(state: TaskState, problem) -> str:
    """Why no plan was found, as far as the static facts show it."""
    init, why = problem.init, []
    name = problem.objects.get
    for a in problem.goal_atoms:
        if tuple(a) in init:
            continue
        o = a[1]
        if a[0] in ("in", "on", "stored") and not any(f[0] == "grasp-of" and f[2] == o
                                                      for f in init):
            why.append(f"{name(o, o)} has no usable grasp")
        if a[0] == "in" and not any(f[0] == "fits" and f[1] == o and f[2].startswith(a[2] + "-s")
                                    for f in init):
            why.append(f"{name(o, o)} fits no spot of {a[2]}")
        if a[0] == "on" and ("can-stack", a[1], a[2]) not in init:
            why.append(f"{name(a[1], a[1])} cannot stand on {name(a[2], a[2])} (its bottom face "
                       f"is larger than the other's top face, or one of them is not flat)")
    why += [n for n in problem.notes if "no usable grasp" in n and not any(n.split(":")[0] in w
                                                                           for w in why)]
    return "; ".join(dict.fromkeys(why)) or "the planner found none (objects block each other, " \
                                            "or destinations are full)"
