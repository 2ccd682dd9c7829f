"""The planner hand-off (the LDEC link of the PACO-PLUS system): the object memory as a PDDL
domain and problem, solved by a classical planner, and as JSON OAC records.

The domain is plain STRIPS with ``:typing`` (any classical planner reads it)::

    types: obj, location, grasp
    (on ?o - obj ?l - location)  (holding ?o - obj)  (hand-empty)  (has-grasp ?o - obj ?g - grasp)
    pick  ?o ?l ?g : (on ?o ?l) (hand-empty) (has-grasp ?o ?g) → (holding ?o), ¬(on ?o ?l), ¬(hand-empty)
    place ?o ?l    : (holding ?o) → (on ?o ?l) (hand-empty), ¬(holding ?o)

Each object of the memory that the robot recognised in the scene is an ``obj`` ``on`` its
``location`` (``table``); its known grasps (OAC grasp records, best first) are ``grasp`` constants
``<object>-g<k>``, and the best one is its ``has-grasp`` fact (the planner picks the object with
the grasp that worked best; when it fails in execution, the pick OAC falls back to the others in
rank order: the stored reflex grasp, then the box grasps). Goals: ``all-in:bin`` (every recognised known object on ``bin``) or
``on:object_2:left`` (one object on one location).

The planner is **pyperplan** (PyPI, pure Python, reads STRIPS + typing PDDL, A* / greedy search
with FF heuristics): small and dependency-free; the unified-planning framework would add a
modelling layer we do not need here. pyperplan's tie-breaking follows Python's per-process
string hashing, so the same problem can come back with its objects in another order in another
process; :func:`solve` therefore returns the plan in a canonical order (:func:`canonical_order`),
which makes a plan, and the episode executing it, reproducible.
"""

from __future__ import annotations

import logging
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

from oac_drake.errors import InputError

DOMAIN = """(define (domain oac-pick-place)
  (:requirements :strips :typing)
  (:types obj location grasp)
  (:predicates (on ?o - obj ?l - location) (holding ?o - obj) (hand-empty)
               (has-grasp ?o - obj ?g - grasp))
  (:action pick
    :parameters (?o - obj ?l - location ?g - grasp)
    :precondition (and (on ?o ?l) (hand-empty) (has-grasp ?o ?g))
    :effect (and (holding ?o) (not (on ?o ?l)) (not (hand-empty))))
  (:action place
    :parameters (?o - obj ?l - location)
    :precondition (and (holding ?o))
    :effect (and (on ?o ?l) (hand-empty) (not (holding ?o)))))
"""

LOCATIONS = ("table", "bin", "left", "right")


@dataclass(frozen=True)
class PlanStep:
    action: str              # "pick" or "place"
    object_id: str
    location: str
    grasp_index: int = -1    # pick: index into the object's ranked grasps

    def __str__(self) -> str:
        if self.action == "pick":
            return f"(pick {self.object_id} {self.location} {self.object_id}-g{self.grasp_index})"
        return f"(place {self.object_id} {self.location})"

    def __deepcopy__(self, memo):
        return self


def _sym(s: str) -> str:
    s = str(s).lower().replace("_", "-")
    if not re.fullmatch(r"[a-z][a-z0-9-]*", s):
        raise InputError(f"PDDL: {s!r} is not a valid name (letters, digits, '-')")
    return s


def goal_facts(goal: str, objects) -> list[tuple[str, str]]:
    """(object, location) pairs of a goal string: ``all-in:LOC`` or ``on:OBJECT:LOC``."""
    parts = str(goal).split(":")
    if len(parts) == 2 and parts[0] == "all-in":
        loc = parts[1]
        pairs = [(o, loc) for o in objects]
    elif len(parts) == 3 and parts[0] == "on":
        if parts[1] not in objects:
            raise InputError(f"goal {goal!r}: {parts[1]!r} is not a recognised known object "
                             f"({', '.join(objects) or 'none'})")
        pairs = [(parts[1], parts[2])]
    else:
        raise InputError(f"goal {goal!r}: expected 'all-in:LOCATION' or 'on:OBJECT:LOCATION'")
    for _, loc in pairs:
        if loc not in LOCATIONS:
            raise InputError(f"goal {goal!r}: unknown location {loc!r}; expected one of "
                             f"{', '.join(LOCATIONS)}")
    return pairs


def problem_pddl(objects: dict, goal: str, name: str = "oac-scene") -> str:
    """The problem: ``objects`` maps object id → number of known grasps (ranked, g0 best); all
    on the table."""
    ids = list(objects)
    facts = goal_facts(goal, ids)
    grasps = [f"{_sym(o)}-g{k}" for o in ids for k in range(int(objects[o]))]
    init = ["(hand-empty)"] + [f"(on {_sym(o)} table)" for o in ids] + [
        f"(has-grasp {_sym(o)} {_sym(o)}-g0)" for o in ids if int(objects[o]) > 0]
    goal_txt = " ".join(f"(on {_sym(o)} {_sym(loc)})" for o, loc in facts)
    return (f"(define (problem {name})\n  (:domain oac-pick-place)\n"
            f"  (:objects {' '.join(_sym(o) for o in ids)} - obj\n"
            f"            {' '.join(LOCATIONS)} - location\n"
            + (f"            {' '.join(grasps)} - grasp)\n" if grasps else "  )\n")
            + f"  (:init {' '.join(init)})\n  (:goal (and {goal_txt})))\n")


def solve(domain_text: str, problem_text: str) -> list[PlanStep]:
    """Plan with pyperplan (greedy best-first search, FF heuristic); [] if no plan exists."""
    from pyperplan.heuristics.relaxation import hFFHeuristic
    from pyperplan.planner import search_plan
    from pyperplan.search import greedy_best_first_search

    # pyperplan logs through the root logger's module functions, which install a stderr
    # handler on a handler-less root (logging.basicConfig): every library's INFO records (e.g.
    # Dask's) would then be printed. A NullHandler held on the root during the call prevents it.
    root = logging.getLogger()
    guard = logging.NullHandler() if not root.handlers else None
    if guard is not None:
        root.addHandler(guard)
    try:
        with tempfile.TemporaryDirectory() as d:
            dom, prob = Path(d) / "domain.pddl", Path(d) / "problem.pddl"
            dom.write_text(domain_text)
            prob.write_text(problem_text)
            sol = search_plan(str(dom), str(prob), greedy_best_first_search, hFFHeuristic)
    finally:
        if guard is not None:
            root.removeHandler(guard)
    if sol is None:
        return []
    return canonical_order([parse_step(op.name) for op in sol])


def canonical_order(steps: list[PlanStep]) -> list[PlanStep]:
    """The plan with its independent pick-and-place blocks sorted by object id.

    In this domain a block ``(pick o …) (place o …)`` starts and ends with the hand empty and
    changes only facts of ``o``, so such blocks commute: any order of them reaches the same
    state. A plan that is not a sequence of such blocks (each object once) is returned as is."""
    if len(steps) % 2:
        return list(steps)
    blocks = [tuple(steps[k:k + 2]) for k in range(0, len(steps), 2)]
    if not all(a.action == "pick" and b.action == "place" and a.object_id == b.object_id
               for a, b in blocks) or len({a.object_id for a, _ in blocks}) != len(blocks):
        return list(steps)
    return [x for blk in sorted(blocks, key=lambda b: b[0].object_id) for x in blk]


def parse_step(text: str) -> PlanStep:
    """``(pick object-1 table object-1-g0)`` / ``(place object-1 bin)`` → :class:`PlanStep`."""
    tok = text.strip("() ").split()
    oid = tok[1].replace("-", "_")
    if tok[0] == "pick":
        return PlanStep("pick", oid, tok[2], int(tok[3].rsplit("-g", 1)[1]))
    if tok[0] == "place":
        return PlanStep("place", oid, tok[2])
    raise InputError(f"plan step {text!r}: unknown action {tok[0]!r}")


def oac_records(kb, recognised: dict) -> list[dict]:
    """The memory as JSON OAC records: per object, its grasp OACs (trigger, action, predicted
    and observed outcome with tries/successes) and where it was recognised."""
    out = []
    for rec in kb.objects:
        for k, g in enumerate(rec.ranked_grasps()):
            out.append(dict(name="grasp", object=rec.id, grasp=f"{rec.id}-g{k}",
                            trigger=f"{rec.id} recognised" if rec.id in recognised
                            else f"{rec.id} known", action=f"grasp X_OG ({g.source}, EGA"
                            f"{g.ega_type})", predicted="holding (jaw width between the limits)",
                            tries=g.tries, successes=g.successes,
                            X_OG=g.as_dict()["X_OG"]))
    return out
