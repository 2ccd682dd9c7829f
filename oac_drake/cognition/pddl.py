"""The planner hand-off (the LDEC link of the PACO-PLUS system): what the robot knows as a PDDL
domain and problem, solved by a classical planner; and the memory as JSON OAC records.

Paper E hands the born objects to the planning side ("information that is relevant for the
planning side", LDEC, Geib et al.). Here the problem is generated from the robot's belief
(:class:`~oac_drake.cognition.task_state.TaskState`: estimated poses, learned boxes and grasps,
destinations), never from the scenario's ground truth, so the planner has real choices.

The domain (:data:`TASK_DOMAIN`) is typed STRIPS (``:strips :typing``: both planners used,
pyperplan and Fast Downward, and unified-planning's validator read it; pyperplan supports
neither negative preconditions nor conditional effects, so the domain uses neither)::

    types  support (obj, slot), grasp, dest
    (on ?o - obj ?s - support)   o stands on the slot or object s
    (clear ?s - support)         nothing stands on s (a free spot, an object with nothing on it)
    (filled ?s - slot)           something stands on the slot (clear's positive twin, for goals)
    (in ?o ?d) (stored ?o)       o stands at a spot of destination d (of a storage destination)
    (holding ?o) (hand-empty)
    static: (slot-of ?s ?d) (storage ?d) (parking ?d) (fits ?o ?s) (can-stack ?o ?b)
            (grasp-of ?g ?o) (free-grasp ?g) (blocked-by ?g ?a) (blocked-by-two ?g ?a ?b)
    (moved ?o)                   o has left where it stood, so it blocks no grasp any more

    pick ?o ?s ?d ?g           take o from slot s of d with the free grasp g
    pick-past ?o ?s ?d ?g ?a   … with grasp g that collided with a, after a was moved
    pick-past-two … ?a ?b      … with grasp g that collided with a and b, after both moved
    unstack ?o ?b ?g           take o off the object b with the free grasp g
    place ?o ?s ?d             put the held o at the free spot s of the storage d (if it fits)
    put-down ?o ?s ?d          put the held o at the free spot s of a parking place (table)
    stack ?o ?b                put the held o on the clear object b (if it can stand on it)

Objects stand initially on their own slot ``here-<id>`` (of ``workspace``, or of the
destination whose region they are in), on a destination's spot slot ``<dest>-s<k>``, or on
another object (:func:`oac_drake.cognition.task_state.locate`). Per object, the problem keeps
the best-ranked learned grasp of each distinct set of neighbours it collides with (a lower-ranked
grasp with the same blockers never opens a choice the better one does not), so a plan uses the
best grasp the situation allows. Grasps that approach from below, enter the table, are out of
reach, hit an unknown obstacle or collide with three or more neighbours are left out, and so
is everything in the belief's ``excluded`` failures; :attr:`TaskProblem.notes` says why.

Goals (:func:`parse_goal`): a PDDL goal ``(and (in box bin) (on block box))`` over ``in``
(object, destination), ``on`` (object, object), ``stored``, ``clear`` (object) and ``filled``
(slot); unknown objects, destinations, predicates or wrong argument kinds are an
:class:`~oac_drake.errors.InputError` naming them. The default goal (:func:`default_goal`) is
"every known object in the bin, within capacity, the rest to the tray": every object that fits
a free storage spot is ``stored`` and as many bin spots as the objects fitting them can take are
``filled`` — which objects go to the bin is the planner's choice.

Solving (:func:`pyperplan_plan`): pyperplan's A* search with the FF heuristic (pure Python,
PyPI). pyperplan's sets of fact strings iterate in Python's per-process hash
order, so the same problem could give another plan in another process; the grounded task's
facts are therefore given a hash that does not change between processes and its operators a
sorted order (:func:`_deterministic_task`): the same problem gives the same plan everywhere.
The recognise sequencer (:mod:`oac_drake.systems.recognise_sequencer`) executes the steps,
checks each one's effect by looking, and re-plans after a failure.
"""

from __future__ import annotations

import logging
import re
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.errors import InputError

TASK_DOMAIN = """(define (domain oac-tasks)
  (:requirements :strips :typing)
  (:types support grasp dest - object
          obj slot - support)
  (:predicates (on ?o - obj ?s - support) (clear ?s - support) (filled ?s - slot)
               (holding ?o - obj) (hand-empty) (in ?o - obj ?d - dest) (stored ?o - obj)
               (slot-of ?s - slot ?d - dest) (storage ?d - dest) (parking ?d - dest)
               (fits ?o - obj ?s - slot) (can-stack ?o - obj ?b - obj)
               (grasp-of ?g - grasp ?o - obj) (free-grasp ?g - grasp)
               (blocked-by ?g - grasp ?a - obj) (blocked-by-two ?g - grasp ?a - obj ?b - obj)
               (moved ?o - obj))
  (:action pick
    :parameters (?o - obj ?s - slot ?d - dest ?g - grasp)
    :precondition (and (on ?o ?s) (slot-of ?s ?d) (clear ?o) (hand-empty) (grasp-of ?g ?o)
                       (free-grasp ?g))
    :effect (and (holding ?o) (moved ?o) (clear ?s) (not (filled ?s)) (not (on ?o ?s))
                 (not (in ?o ?d)) (not (stored ?o)) (not (hand-empty))))
  (:action pick-past
    :parameters (?o - obj ?s - slot ?d - dest ?g - grasp ?a - obj)
    :precondition (and (on ?o ?s) (slot-of ?s ?d) (clear ?o) (hand-empty) (grasp-of ?g ?o)
                       (blocked-by ?g ?a) (moved ?a))
    :effect (and (holding ?o) (moved ?o) (clear ?s) (not (filled ?s)) (not (on ?o ?s))
                 (not (in ?o ?d)) (not (stored ?o)) (not (hand-empty))))
  (:action pick-past-two
    :parameters (?o - obj ?s - slot ?d - dest ?g - grasp ?a - obj ?b - obj)
    :precondition (and (on ?o ?s) (slot-of ?s ?d) (clear ?o) (hand-empty) (grasp-of ?g ?o)
                       (blocked-by-two ?g ?a ?b) (moved ?a) (moved ?b))
    :effect (and (holding ?o) (moved ?o) (clear ?s) (not (filled ?s)) (not (on ?o ?s))
                 (not (in ?o ?d)) (not (stored ?o)) (not (hand-empty))))
  (:action unstack
    :parameters (?o - obj ?b - obj ?g - grasp)
    :precondition (and (on ?o ?b) (clear ?o) (hand-empty) (grasp-of ?g ?o) (free-grasp ?g))
    :effect (and (holding ?o) (moved ?o) (clear ?b) (not (on ?o ?b)) (not (hand-empty))))
  (:action place
    :parameters (?o - obj ?s - slot ?d - dest)
    :precondition (and (holding ?o) (clear ?s) (slot-of ?s ?d) (storage ?d) (fits ?o ?s))
    :effect (and (on ?o ?s) (in ?o ?d) (stored ?o) (filled ?s) (hand-empty) (not (clear ?s))
                 (not (holding ?o))))
  (:action put-down
    :parameters (?o - obj ?s - slot ?d - dest)
    :precondition (and (holding ?o) (clear ?s) (slot-of ?s ?d) (parking ?d) (fits ?o ?s))
    :effect (and (on ?o ?s) (in ?o ?d) (filled ?s) (hand-empty) (not (clear ?s))
                 (not (holding ?o))))
  (:action stack
    :parameters (?o - obj ?b - obj)
    :precondition (and (holding ?o) (clear ?b) (can-stack ?o ?b))
    :effect (and (on ?o ?b) (hand-empty) (not (clear ?b)) (not (holding ?o)))))
"""

#: the goal predicates and the kinds of their arguments
GOAL_PREDICATES = {"in": ("obj", "dest"), "on": ("obj", "obj"), "stored": ("obj",),
                   "clear": ("obj",), "filled": ("slot",)}
WORKSPACE = "workspace"
_NAME = re.compile(r"[a-z][a-z0-9-]*")


def _symbol(s: str) -> str:
    t = str(s).lower().replace("_", "-")
    if not _NAME.fullmatch(t):
        raise InputError(f"PDDL: {s!r} is not a valid name (a letter, then letters, digits, "
                         f"'_' or '-')")
    return t


@dataclass(frozen=True)
class TaskStep:
    """One step of a plan, as the robot executes it.

    * ``pick`` — grasp ``object_id`` with its learned grasp ``grasp_index`` (an index into the
      object record's ``grasps``; ``X_WG`` is that grasp at the believed pose) and lift it from
      where it stands: spot ``spot`` of ``destination`` (``"workspace"``, spot -1: where it was
      found) or the object ``on_object``.
    * ``place`` — put the held ``object_id`` down at spot ``spot`` of ``destination`` (bin,
      tray, table), centred on ``target_W`` (the spot, z = 0), turned about the vertical so its
      long side lies along the spot's (:func:`~oac_drake.cognition.task_state.place_pose`):
      the object then stands at ``X_WO_target`` (believed);
    * ``stack`` — put the held ``object_id`` on the object ``on_object``: its bottom face's
      centre at ``target_W``, the centre of that object's believed top face (no turn); it then
      stands at ``X_WO_target``.

    Poses follow the objects as the plan moves them (a pick after a put-down uses the pose the
    put-down gave).

    ``pddl`` is the planner's action; ``blockers`` (pick) the neighbours its grasp would have hit
    had they not been moved first."""

    action: str
    object_id: str
    grasp_index: int = -1
    destination: str = ""
    spot: int = -1
    on_object: str = ""
    X_WG: np.ndarray | None = None
    target_W: np.ndarray | None = None
    X_WO_target: np.ndarray | None = None
    pddl: str = ""
    blockers: tuple = ()

    def __deepcopy__(self, memo):
        return self

    def __str__(self) -> str:
        if self.action == "pick":
            src = f"from {self.on_object}" if self.on_object else (
                f"from {self.destination} spot {self.spot}" if self.spot >= 0 else
                f"from {self.destination or WORKSPACE}")
            past = f", after moving {', '.join(self.blockers)}" if self.blockers else ""
            return f"pick {self.object_id} with grasp {self.grasp_index} {src}{past}"
        if self.action == "place":
            return f"place {self.object_id} at {self.destination} spot {self.spot}"
        return f"stack {self.object_id} on {self.on_object}"

    def as_dict(self) -> dict:
        return dict(action=self.action, object=self.object_id, grasp=self.grasp_index,
                    destination=self.destination, spot=self.spot, on_object=self.on_object,
                    pddl=self.pddl, blockers=list(self.blockers),
                    X_WG=None if self.X_WG is None else np.asarray(self.X_WG).tolist(),
                    target_W=None if self.target_W is None else np.asarray(
                        self.target_W).tolist(),
                    X_WO_target=None if self.X_WO_target is None else np.asarray(
                        self.X_WO_target).tolist())


@dataclass(frozen=True)
class TaskProblem:
    """A generated problem: its PDDL text and goal, and the maps back from its symbols —
    ``objects`` (symbol → object id), ``grasps`` (symbol → (object id, grasp index, blockers)),
    ``slots`` (symbol → (destination or "workspace", spot or -1)); ``init`` and ``goal_atoms``
    as tuples; ``notes``: what was left out and why."""

    text: str
    goal: str
    objects: dict
    grasps: dict
    slots: dict
    init: frozenset
    goal_atoms: tuple
    notes: tuple

    def __deepcopy__(self, memo):
        return self


# ------------------------------------------------------------------------------ goals
def _sexpr(text: str):
    tokens = re.findall(r"\(|\)|[^\s()]+", str(text))
    if not tokens:
        raise InputError("goal: empty; expected a PDDL goal such as '(and (in box bin))'")
    pos = 0

    def read():
        nonlocal pos
        if pos >= len(tokens):
            raise InputError(f"goal {text!r}: unbalanced parentheses (a ')' is missing)")
        t = tokens[pos]
        pos += 1
        if t == "(":
            out = []
            while pos < len(tokens) and tokens[pos] != ")":
                out.append(read())
            if pos >= len(tokens):
                raise InputError(f"goal {text!r}: unbalanced parentheses (a ')' is missing)")
            pos += 1
            return out
        if t == ")":
            raise InputError(f"goal {text!r}: unbalanced parentheses (an extra ')')")
        return t

    e = read()
    if pos != len(tokens):
        raise InputError(f"goal {text!r}: text after the goal's closing parenthesis")
    return e


def check_goal_syntax(text: str) -> None:
    """Check a PDDL goal's form without a scene: balanced parentheses, a conjunction of atoms
    of the goal predicates with their argument counts (InputError naming what is wrong). The
    names are checked against a belief by :func:`parse_goal`."""
    e = _sexpr(text)
    atoms = e[1:] if isinstance(e, list) and e and str(e[0]).lower() == "and" else [e]
    for a in atoms:
        if not isinstance(a, list) or not a or isinstance(a[0], list):
            raise InputError(f"goal {text!r}: expected atoms like '(in box bin)', got {a!r}")
        pred = a[0].lower()
        if pred not in GOAL_PREDICATES:
            raise InputError(f"goal {text!r}: unknown or unsupported predicate {a[0]!r}; "
                             f"expected a conjunction of {', '.join(GOAL_PREDICATES)}")
        if len(a) - 1 != len(GOAL_PREDICATES[pred]) or any(isinstance(x, list) for x in a[1:]):
            raise InputError(f"goal {text!r}: ({pred} …) takes {len(GOAL_PREDICATES[pred])} "
                             f"name(s) ({', '.join(GOAL_PREDICATES[pred])})")


def parse_goal(text: str, state, slots=None) -> tuple:
    """The atoms of a PDDL goal over ``state``'s objects and destinations, as tuples
    (predicate, id or name, …) with the object ids as the state spells them. Object names may
    be written with '_' or '-' and in any case. InputError names the unknown object,
    destination, slot or predicate, the wrong argument count or kind, or a negation."""
    e = _sexpr(text)
    atoms = e[1:] if isinstance(e, list) and e and str(e[0]).lower() == "and" else [e]
    by_sym = {_symbol(o.id): o.id for o in state.objects}
    dests = {_symbol(d.name): d.name for d in state.destinations}
    slot_names = set(slots or ())
    out = []
    for a in atoms:
        if not isinstance(a, list) or not a or isinstance(a[0], list):
            raise InputError(f"goal {text!r}: expected atoms like '(in box bin)', got {a!r}")
        pred = a[0].lower()
        if pred in ("not", "or", "forall", "exists", "imply", "when"):
            raise InputError(f"goal {text!r}: '{pred}' is not allowed (positive STRIPS goals "
                             f"only: a conjunction of {', '.join(GOAL_PREDICATES)})")
        if pred not in GOAL_PREDICATES:
            raise InputError(f"goal {text!r}: unknown predicate {a[0]!r}; expected one of "
                             f"{', '.join(GOAL_PREDICATES)}")
        kinds = GOAL_PREDICATES[pred]
        if len(a) - 1 != len(kinds):
            raise InputError(f"goal {text!r}: ({pred} …) takes {len(kinds)} argument(s) "
                             f"({', '.join(kinds)}), got {len(a) - 1}")
        args = []
        for kind, x in zip(kinds, a[1:]):
            if isinstance(x, list):
                raise InputError(f"goal {text!r}: ({pred} …): expected a name, got a list")
            s = x.lower().replace("_", "-")
            if kind == "obj":
                if s not in by_sym:
                    what = "a destination" if s in dests else "not a known object"
                    raise InputError(f"goal {text!r}: {x!r} is {what}; known objects: "
                                     f"{', '.join(state.ids) or 'none'}")
                args.append(by_sym[s])
            elif kind == "dest":
                if s == WORKSPACE:
                    raise InputError(f"goal {text!r}: 'workspace' is where objects start, not "
                                     f"a destination; expected one of {', '.join(dests)}")
                if s not in dests:
                    what = "an object, not a destination" if s in by_sym else \
                        "not a destination"
                    raise InputError(f"goal {text!r}: {x!r} is {what}; destinations: "
                                     f"{', '.join(dests.values()) or 'none'}")
                args.append(dests[s])
            else:
                if s not in slot_names:
                    raise InputError(f"goal {text!r}: {x!r} is not a slot; slots: "
                                     f"{', '.join(sorted(slot_names)) or 'none'}")
                args.append(s)
        out.append((pred, *args))
    return tuple(dict.fromkeys(out))


def _matching(objects: list, slots: list, ok, match: dict | None = None) -> dict:
    """A maximum matching object → slot (``ok(o, s)``) grown from ``match`` by augmenting paths
    (Kuhn), slots tried in the order given; a slot once matched stays matched."""
    match = dict(match or {})

    def augment(o, seen):
        for s in slots:
            if ok(o, s) and s not in seen:
                seen.add(s)
                if s not in match or augment(match[s], seen):
                    match[s] = o
                    return True
        return False

    for o in objects:
        if o not in match.values():
            augment(o, set())
    return match


# ------------------------------------------------------------------------------ problems
def task_problem(state, goal: str = "", name: str = "oac-task") -> TaskProblem:
    """The PDDL problem of ``state`` for ``goal`` ("" → :func:`default_goal`)."""
    from oac_drake.cognition.task_state import (can_stand_on, fits_spot, grasp_check, locate,
                                                spot_occupant)

    osym = {}
    for o in state.objects:
        s = _symbol(o.id)
        if s in osym.values():
            raise InputError(f"task state: object ids {o.id!r} and another map to the same "
                             f"PDDL name {s!r}")
        osym[o.id] = s
    dsym = {d.name: _symbol(d.name) for d in state.destinations}
    clash = (set(osym.values()) & (set(dsym.values()) | {WORKSPACE})) | \
        {s for s in osym.values() if s.startswith("here-")}
    if clash:
        raise InputError(f"task state: object name(s) {sorted(clash)} clash with destination "
                         f"or slot names")
    if WORKSPACE in dsym.values():
        raise InputError("task state: 'workspace' is reserved (where objects start)")
    locs = locate(state)
    init, notes = ({("holding", osym[state.holding])} if state.holding else {("hand-empty",)}), []
    slots = {}                                 # symbol → (dest, spot)
    for d in state.destinations:
        init.add(("storage" if d.storage else "parking", dsym[d.name]))
        for k in range(d.capacity):
            s = f"{dsym[d.name]}-s{k}"
            slots[s] = (d.name, k)
            init.add(("slot-of", s, dsym[d.name]))
            occ = spot_occupant(state, d, k, locs)
            if occ is None:
                init.add(("clear", s))
            else:
                init.add(("filled", s))
    supported = {loc.on_object for loc in locs.values() if loc.on_object}
    for o in state.objects:
        so, loc = osym[o.id], locs.get(o.id)
        if o.id not in supported:
            init.add(("clear", so))
        if loc is None:                        # in the hand
            continue
        if loc.on_object:
            init.add(("on", so, osym[loc.on_object]))
            continue
        d = loc.destination or WORKSPACE
        ds = dsym.get(d, WORKSPACE)
        if loc.spot >= 0:
            s = f"{ds}-s{loc.spot}"
        else:
            s = f"here-{so}"
            slots[s] = (d, -1)
            init.add(("slot-of", s, ds))
        init.add(("on", so, s))
        init.add(("in", so, ds))
        if d != WORKSPACE and state.destination(d).storage:
            init.add(("stored", so))
    # what fits where, what can stand on what, minus the excluded failures
    ex = state.excluded
    for o in state.objects:
        for d in state.destinations:
            if not fits_spot(o, d):
                continue
            for k in range(d.capacity):
                if any(f.kind == "placement" and f.object_id == o.id and f.destination == d.name
                       and f.spot in (-1, k) for f in ex):
                    continue
                init.add(("fits", osym[o.id], f"{dsym[d.name]}-s{k}"))
        for b in state.objects:
            if b.id != o.id and can_stand_on(o, b, state.params) and not any(
                    f.kind == "stack" and f.object_id == o.id and f.on_object == b.id
                    for f in ex):
                init.add(("can-stack", osym[o.id], osym[b.id]))
    # grasps: the best-ranked one per set of blockers
    grasps = {}
    for o in state.objects:
        seen, why = set(), []
        for g in o.grasps:
            if any(f.kind == "grasp" and f.object_id == o.id and f.grasp_index == g.index
                   for f in ex):
                continue
            c = grasp_check(state, o, g)
            if not c.reachable or c.obstacle or len(c.blockers) > 2:
                why.append(f"g{g.index}: {c.why if len(c.blockers) <= 2 or not c.reachable else 'collides with ' + ', '.join(c.blockers)}")
                continue
            if c.blockers in seen:
                continue
            seen.add(c.blockers)
            gs = f"{osym[o.id]}-g{g.index}"
            grasps[gs] = (o.id, g.index, c.blockers)
            init.add(("grasp-of", gs, osym[o.id]))
            if not c.blockers:
                init.add(("free-grasp", gs))
            elif len(c.blockers) == 1:
                init.add(("blocked-by", gs, osym[c.blockers[0]]))
            else:
                init.add(("blocked-by-two", gs, *(osym[b] for b in c.blockers)))
        if not seen:
            notes.append(f"{o.id}: no usable grasp" + (f" ({'; '.join(why)})" if why else ""))
    goal_text = goal.strip() if goal and goal.strip() else default_goal(state, init, osym,
                                                                        slots, notes)
    atoms = parse_goal(goal_text, state, slots)
    goal_atoms = tuple((a[0], *(osym.get(x, dsym.get(x, x)) for x in a[1:])) for a in atoms)
    init_f = frozenset(init)
    lines = [f"(define (problem {name})", "  (:domain oac-tasks)", "  (:objects"]
    for names, typ in ((sorted(osym.values()), "obj"), (sorted(slots), "slot"),
                       (sorted(grasps), "grasp"), (sorted(set(dsym.values()) | {WORKSPACE}),
                                                   "dest")):
        if names:
            lines.append(f"    {' '.join(names)} - {typ}")
    lines.append("  )")
    lines.append("  (:init")
    for f in sorted(init_f):
        lines.append(f"    ({' '.join(f)})")
    lines.append("  )")
    lines.append(f"  (:goal (and {' '.join('(' + ' '.join(a) + ')' for a in goal_atoms)}))")
    lines.append(")")
    return TaskProblem("\n".join(lines) + "\n", _goal_text(goal_atoms),
                       {v: k for k, v in osym.items()}, grasps, slots, init_f, goal_atoms,
                       tuple(notes))


def _goal_text(atoms) -> str:
    return "(and " + " ".join("(" + " ".join(a) + ")" for a in atoms) + ")"


def default_goal(state, init=None, osym=None, slots=None, notes=None) -> str:
    """"Every known object in the bin, within capacity; the rest to the tray" (module
    docstring): a maximum matching of the objects to the storage spots they fit (free, or the
    one they stand on), the bin's spots first, so the bin takes as many as it can; the matched
    objects are ``stored``, the matched bin spots ``filled``. An object with no usable grasp
    stays where it is (``stored`` only if it already is); one left out is said in ``notes``."""
    if init is None:
        p = task_problem(state, "(and)")
        init, osym, slots = p.init, {v: k for k, v in p.objects.items()}, p.slots
    storage = [d for d in state.destinations if d.storage]
    bins = [d for d in storage if d.name == "bin"] or storage[:1]
    occupant = {f[2]: f[1] for f in init if f[0] == "on" and f[2] in slots}
    graspable = {f[2] for f in init if f[0] == "grasp-of"}

    def spots(ds):
        return [f"{_symbol(d.name)}-s{k}" for d in ds for k in range(d.capacity)]

    def ok(o, s):
        so = osym[o]
        if occupant.get(s) == so:
            return True
        return so in graspable and ("clear", s) in init and ("fits", so, s) in init

    ids = [o.id for o in state.objects]
    match = _matching(ids, spots(bins), ok)
    match = _matching(ids, spots(bins) + spots([d for d in storage if d not in bins]), ok, match)
    stored = [o for o in ids if o in match.values()]
    if notes is not None:
        for o in ids:
            if o not in stored:
                notes.append(f"{o}: left out of the default goal (no usable grasp, or no free "
                             f"storage spot it fits)")
    atoms = [f"(stored {osym[o]})" for o in stored] + [
        f"(filled {s})" for s in spots(bins) if s in match]
    return "(and " + " ".join(atoms) + ")"


# ------------------------------------------------------------------------------ solving
class _Fact(str):
    """A fact name whose hash is the same in every process (CRC-32 of its text)."""

    __slots__ = ()

    def __hash__(self):
        return zlib.crc32(self.encode("utf-8"))


def _deterministic_task(task):
    """The grounded pyperplan task with process-independent fact hashes and operators sorted
    by name (module docstring)."""
    from pyperplan.task import Operator, Task

    F = {f: _Fact(f) for f in sorted(task.facts)}

    def fs(x):
        return [F.get(f) or _Fact(f) for f in sorted(x)]

    ops = sorted((Operator(op.name, fs(op.preconditions), fs(op.add_effects),
                           fs(op.del_effects)) for op in task.operators), key=lambda o: o.name)
    return Task(task.name, frozenset(fs(task.facts)), frozenset(fs(task.initial_state)),
                frozenset(fs(task.goals)), ops)


class _QuietRoot:
    """pyperplan logs through the root logger's module functions, which install a stderr
    handler on a handler-less root (``logging.basicConfig``): every library's INFO records
    would then be printed. A NullHandler held on the root during the call prevents it; nothing
    of the logging configuration is changed after the call."""

    def __enter__(self):
        root = logging.getLogger()
        self.guard = logging.NullHandler() if not root.handlers else None
        if self.guard is not None:
            root.addHandler(self.guard)

    def __exit__(self, *exc):
        if self.guard is not None:
            logging.getLogger().removeHandler(self.guard)


def pyperplan_plan(domain_text: str, problem_text: str) -> list[str] | None:
    """Solve with pyperplan (A* search with the FF heuristic: not admissible, so not always a
    shortest plan, but on the task families it found shorter plans than greedy best-first
    search in the same time) on the texts (no files); the plan's actions as PDDL text, None
    when no plan exists."""
    from pyperplan.grounding import ground
    from pyperplan.heuristics.relaxation import hFFHeuristic
    from pyperplan.pddl.parser import Parser
    from pyperplan.search import astar_search

    with _QuietRoot():
        parser = Parser(None)
        parser.domInput = domain_text
        dom = parser.parse_domain(read_from_file=False)
        parser.probInput = problem_text
        prob = parser.parse_problem(dom, read_from_file=False)
        task = _deterministic_task(ground(prob))
        sol = astar_search(task, hFFHeuristic(task))
    return None if sol is None else shorten_plan(task, [op.name for op in sol])


_PUTS = ("(place ", "(put-down ", "(stack ")
_PICKS = ("(pick ", "(pick-past ", "(pick-past-two ", "(unstack ")


def shorten_plan(task, names: list[str]) -> list[str]:
    """Remove detours from a plan, keeping it valid for the grounded ``task``: an object put
    down somewhere and later moved on is put at its later place at once (its intermediate
    pick and put dropped), and a pick with its put that the goal does not need is dropped —
    each change kept only if the shorter plan still applies step by step and reaches the goal
    (the FF heuristic is not admissible, so A* may return such detours)."""
    ops = {op.name: op for op in task.operators}

    def valid(seq):
        st = task.initial_state
        for n in seq:
            op = ops.get(n)
            if op is None or not op.applicable(st):
                return False
            st = op.apply(st)
        return task.goal_reached(st)

    def obj(n):
        return n.strip("()").split()[1]

    seq = list(names)
    changed = True
    while changed:
        changed = False
        for i, a in enumerate(seq):
            if not a.startswith(_PUTS):
                continue
            o = obj(a)
            later = [j for j in range(i + 1, len(seq)) if obj(seq[j]) == o]
            if len(later) >= 2 and seq[later[0]].startswith(_PICKS) and \
                    seq[later[1]].startswith(_PUTS):
                j, k = later[0], later[1]
                cand = seq[:i] + [seq[k]] + [x for m, x in enumerate(seq[i + 1:], i + 1)
                                             if m not in (j, k)]
                if valid(cand):
                    seq, changed = cand, True
                    break
            if i > 0 and seq[i - 1].startswith(_PICKS) and obj(seq[i - 1]) == o:
                cand = seq[:i - 1] + seq[i + 1:]
                if valid(cand):
                    seq, changed = cand, True
                    break
    return seq


def steps_from_actions(actions, problem: TaskProblem, state) -> tuple:
    """The plan's PDDL actions as :class:`TaskStep` s, with the grasp poses and targets at the
    believed poses, following the objects as the plan moves them."""
    from oac_drake.cognition.task_state import bottom_face, place_pose, top_face

    p = state.params
    X_now = {o.id: np.array(o.X_WO, float) for o in state.objects}
    out = []
    for text in actions:
        tok = str(text).strip("() \n").split()
        if not tok:
            continue
        act, args = tok[0].lower(), tok[1:]
        try:
            oid = problem.objects[args[0]]
        except (IndexError, KeyError):
            raise InputError(f"plan step {text!r}: unknown object") from None
        o = state.get(oid)
        if act in ("pick", "pick-past", "pick-past-two", "unstack"):
            gsym = args[2] if act == "unstack" else args[3]
            if gsym not in problem.grasps:
                raise InputError(f"plan step {text!r}: unknown grasp {gsym!r}")
            _, gi, blockers = problem.grasps[gsym]
            g = next(x for x in o.grasps if x.index == gi)
            X_WG = X_now[oid] @ g.X_OG
            if act == "unstack":
                out.append(TaskStep("pick", oid, gi, on_object=problem.objects[args[1]],
                                    X_WG=X_WG, pddl=f"({' '.join(tok)})"))
            else:
                d, k = problem.slots[args[1]]
                past = tuple(blockers) if act.startswith("pick-past") else ()
                out.append(TaskStep("pick", oid, gi, destination=d, spot=k, X_WG=X_WG,
                                    pddl=f"({' '.join(tok)})", blockers=past))
        elif act in ("place", "put-down"):
            d, k = problem.slots[args[1]]
            dest = state.destination(d)
            X_now[oid] = place_pose(o.moved_to(X_now[oid]), dest.spots[k], dest.spot_size)
            out.append(TaskStep("place", oid, destination=d, spot=k,
                                target_W=np.r_[np.asarray(dest.spots[k], float), 0.0],
                                X_WO_target=X_now[oid].copy(), pddl=f"({' '.join(tok)})"))
        elif act == "stack":
            b = problem.objects[args[1]]
            top = top_face(state.get(b).moved_to(X_now[b]), p).center
            base = bottom_face(o.moved_to(X_now[oid]), p).center
            X_now[oid] = X_now[oid].copy()
            X_now[oid][:3, 3] += top - base
            out.append(TaskStep("stack", oid, on_object=b, target_W=top.copy(),
                                X_WO_target=X_now[oid].copy(), pddl=f"({' '.join(tok)})"))
        else:
            raise InputError(f"plan step {text!r}: unknown action {act!r}")
    return tuple(out)


# ============================================================================ OAC records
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
