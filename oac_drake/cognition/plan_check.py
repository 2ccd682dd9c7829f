"""Independent checks of the planner's output: a second tool reads the same PDDL texts.

* :func:`validate_plan` — unified-planning's sequential plan validator (its own PDDL reader
  and state simulation, nothing shared with pyperplan): is every action applicable in turn, and
  does the last state satisfy the goal?
* :func:`second_planner` — Fast Downward (through ``up-fast-downward``, a separate C++
  planner with its own translator and search) on the same texts: does it also find a plan (or
  also find none)? Optional: None when the package is not installed.

Both read the texts from memory (no files of ours; the engines' own temporary files are
removed by them) and leave unified-planning's global environment as they found it.
"""

from __future__ import annotations


def _reader():
    from unified_planning.io import PDDLReader

    return PDDLReader()


def validate_plan(domain_text: str, problem_text: str, actions) -> tuple[bool, str]:
    """(valid, message) for the plan ``actions`` (PDDL action texts, e.g. ``(pick a s d g)``)
    of the problem; the message names the first inapplicable action or says the goal does not
    hold. An empty plan is valid when the goal holds in the initial state."""
    try:
        from unified_planning.engines.plan_validator import SequentialPlanValidator
    except ImportError:                                        # pragma: no cover
        return False, "not validated: unified-planning is not installed"
    reader = _reader()
    problem = reader.parse_problem_string(domain_text, problem_text)
    text = "\n".join(str(a).strip() for a in actions)
    try:
        plan = reader.parse_plan_string(problem, text)
    except Exception as e:  # noqa: BLE001 — an unreadable plan is an invalid one
        return False, f"unified-planning cannot read the plan: {e}"
    with SequentialPlanValidator() as v:
        r = v.validate(problem, plan)
    ok = r.status.name == "VALID"
    if ok:
        return True, f"valid ({len(plan.actions)} actions; unified-planning " \
                     f"sequential_plan_validator)"
    why = r.reason.name.lower() if r.reason is not None else "invalid"
    act = f" at {r.inapplicable_action}" if r.inapplicable_action is not None else ""
    return False, f"invalid: {why}{act} (unified-planning sequential_plan_validator)"


def second_planner(domain_text: str, problem_text: str) -> tuple[bool | None, str, list]:
    """(found a plan, message, its actions as text) by Fast Downward on the same texts; found
    is None when ``up-fast-downward`` is not installed."""
    try:
        from up_fast_downward import FastDownwardPDDLPlanner
    except ImportError:
        return None, "Fast Downward (up-fast-downward) is not installed", []
    problem = _reader().parse_problem_string(domain_text, problem_text)
    with FastDownwardPDDLPlanner() as planner:
        res = planner.solve(problem)
    name = res.status.name
    if res.plan is None:
        return False, f"Fast Downward: {name.lower()}", []
    acts = [f"({a.action.name} {' '.join(str(p) for p in a.actual_parameters)})"
            for a in res.plan.actions]
    return True, f"Fast Downward: {name.lower()} ({len(acts)} actions)", acts
