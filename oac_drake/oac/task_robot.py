"""The robot mode of the task families: the same scenes, executed by the arm through the OAC
diagram (issue 22; the planning-level twin is :mod:`oac_drake.oac.task_sim`).

Two steps, both simulations of the OAC diagram (:func:`~oac_drake.oac.episode.run_episode`):

1. :func:`learn_models` — **learning**: each built-in model of the families is put alone on the
   table and explored (``task="explore"``, one birth), the object memory extended after each
   birth. When an object is not born (it rolled away, every grasp failed), the experimenter
   puts it back, turned, and the robot explores again (``tries`` episodes at most). What the
   robot then knows of an object is only what it learned there (its model, views, boxes and
   grasps); a model whose births all failed is unknown to it.
2. :func:`run_task` — **one task**: the scene of :func:`~oac_drake.oac.task_families.task_scene`
   built as a station, the robot starting from that memory (``task="recognise"``: observe,
   recognise, localise, plan, execute with perception checks, re-plan after failures;
   :mod:`oac_drake.systems.recognise_sequencer`), once per arm — the **planner** (PDDL →
   pyperplan, re-planning) and the **fixed-order loop** (the same grasps, the objects in the
   order of the list, no re-planning) — each from the same saved memory, so the two arms are
   paired on the same scene and the same knowledge.

**Goals.** The scene's goal names its objects (``box_1``); the user who watched the births
knows which memory each object is, so the goal is given to the robot in its ids (``object_2``)
— the learning phase's evaluation identities (id → model) are used for that translation, as
the user's knowledge, and for nothing the robot decides. The default goal (``""``: every known
object in the bin within capacity, the rest in the tray) needs no translation.

**Scoring** (ground truth, evaluation only; the same rule for both arms):
:func:`~oac_drake.oac.task_families.goal_holds` on the true object poses at the end of the
episode, with ``spot_fit=True``: the station has no physical bin or tray (the destinations are
areas of the table top), so an object put in the tray area counts as stored only if its true
footprint fits a compartment — the rule the symbolic simulation has in its physics (an object
that does not fit rests tilted on the rim).

**Limits, and which scenes run.** The recogniser holds one hypothesis per known object
(:func:`~oac_drake.cognition.recognition.localised_hypotheses`), so a scene with two objects of
the same model (two blocks) cannot be told apart by the robot: such scenes are skipped
(:func:`robot_scene_ok`) and every family whose scenes always repeat a model (``blocked``,
``blocked_all``: a block in a ring of blocks and books) is not run. ``failure`` needs the
experiment to knock an object over mid-plan, which no system of the diagram does yet: not run.
So the robot mode covers ``capacity`` (its scenes with distinct models) and ``stack``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from oac_drake.errors import InputError

#: the families the robot mode runs (module docstring: why not the others)
ROBOT_FAMILIES = ("capacity", "stack")
#: where the learning phase puts each model (the default scenario's block spot), and the turn
#: about the vertical of each further try
LEARN_POSE = ([0.0, -0.05, 0.0], [0.0, 0.0, 20.0])
LEARN_TURN_DEG = 55.0


@dataclass
class TaskMemory:
    """What :func:`learn_models` learned: the memory directory (``save_knowledge``), the
    evaluation identities (id → model; ground truth, only for the goal translation and the
    scoring), per model whether it was born, the attempts and the wall seconds."""

    directory: str
    identities: dict = field(default_factory=dict)
    reference_poses: dict = field(default_factory=dict)
    born: dict = field(default_factory=dict)
    attempts: dict = field(default_factory=dict)
    wall_seconds: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return dict(directory=self.directory, identities=dict(self.identities),
                    born=dict(self.born), attempts=dict(self.attempts),
                    wall_seconds={k: round(v, 2) for k, v in self.wall_seconds.items()})


def _single(model: str, seed: int, turn: int = 0):
    from oac_drake.scenario import ObjectEntry, Scenario, validate

    pos, rpy = LEARN_POSE
    rpy = [rpy[0], rpy[1], rpy[2] + LEARN_TURN_DEG * int(turn)]
    return validate(Scenario(objects=[ObjectEntry(name=model, model=model, position=list(pos),
                                                  rpy_deg=rpy)],
                             seed=int(seed), source=f"<task_robot learning: {model}>"))


def learn_models(models, directory, *, seed: int = 0, t_max: float = 240.0, tries: int = 3,
                 progress=None) -> TaskMemory:
    """Birth each of ``models`` alone on the table (an explore episode each, the memory
    extended after each birth; up to ``tries`` episodes per model, the object put back turned
    by :data:`LEARN_TURN_DEG` each time) and save the memory to ``directory`` (with the
    evaluation identities beside it, :func:`~oac_drake.oac.lifecycle.save_identities`)."""
    from oac_drake.cognition.knowledge import save_knowledge
    from oac_drake.oac.episode import run_episode
    from oac_drake.oac.lifecycle import PhaseRun, _identities, explore_config, save_identities

    models = [str(m) for m in models]
    if not models or int(tries) < 1:
        raise InputError("learn_models: expected at least one model and tries >= 1")
    say = progress or (lambda m: None)
    mem = TaskMemory(str(directory))
    kb = None
    for k, model in enumerate(models):
        mem.born[model], mem.attempts[model], mem.wall_seconds[model] = False, 0, 0.0
        for turn in range(int(tries)):
            sc = _single(model, seed + 100 * turn + k, turn)
            say(f"learning {model} ({k + 1}/{len(models)}, try {turn + 1})")
            t0 = time.perf_counter()
            run = run_episode(sc, explore_config(1), t_max=t_max, knowledge=kb)
            wall = time.perf_counter() - t0
            mem.wall_seconds[model] += wall
            mem.attempts[model] += len(run.result.attempts)
            kb = run.oac.knowledge(run.context)
            ids, X_ref = _identities(PhaseRun("explore", run, sc, wall), kb)
            new = {i: n for i, n in ids.items() if i not in mem.identities}
            mem.identities.update(new)
            mem.reference_poses.update({i: X_ref[i] for i in new})
            if new:
                mem.born[model] = True
                break
    if kb is None or len(kb) == 0:
        raise InputError(f"learn_models: none of {', '.join(models)} was born")
    save_knowledge(kb, directory, command="oac-drake bench tasks_robot (learning)")
    save_identities(directory, mem.identities, mem.reference_poses)
    return mem


def robot_scene_ok(scene) -> bool:
    """Can the robot tell the scene's objects apart? (every model once: module docstring)"""
    models = [o.model for o in scene.scenario.objects]
    return len(set(models)) == len(models)


def scene_identities(scene, identities: dict) -> dict:
    """The learning's identities (memory id → model) as the scene's object names (memory id →
    the scene's object of that model; ids of models not in the scene are left out) — what the
    user knows of the scene, and the key of the ground-truth scoring."""
    by_model = {o.model: o.name for o in scene.scenario.objects}
    return {i: by_model[m] for i, m in identities.items() if m in by_model}


def robot_goal(scene, identities: dict) -> str:
    """The scene's goal in the robot's ids (module docstring): every object name of the goal
    replaced by the memory id learned from its model (``identities``: id → model). InputError
    naming the object when its model was not learned (the user cannot ask for it)."""
    import re

    if not scene.goal:
        return "all-in:bin"
    model_of = {o.name: o.model for o in scene.scenario.objects}
    id_of = {}
    for i, name in sorted(scene_identities(scene, identities).items()):
        id_of.setdefault(name, i)

    def sub(mt):
        name = mt.group(0)
        if name not in model_of:
            return name
        if name not in id_of:
            raise InputError(f"goal {scene.goal!r}: {name} is a {model_of[name]}, which the "
                             f"robot did not learn")
        return id_of[name]

    return re.sub(r"[A-Za-z][A-Za-z0-9_\-]*", sub, scene.goal)


def run_task(scene, memory: TaskMemory, planner: str = "planner", *,
             t_max: float = 600.0) -> dict:
    """One arm (``planner``: ``"planner"`` or ``"fixed-order"``) on ``scene``, from the saved
    memory: its figures (goal reached per ground truth and why not, picks, planner calls,
    re-plans, plans validated, effect checks, sim and wall seconds)."""
    from oac_drake.cognition.knowledge import load_knowledge
    from oac_drake.oac.lifecycle import run_lifecycle
    from oac_drake.oac.task_families import TrueWorld, goal_holds
    from oac_drake.scenario import RecognisePart

    if planner not in ("planner", "fixed-order"):
        raise InputError(f"run_task: planner: expected 'planner' or 'fixed-order', got "
                         f"{planner!r}")
    row = dict(arm=planner, reached=False, why="", picks=0, picks_ok=0, planner_calls=0,
               replans=0, plans_validated=None, plans_unsolved=0, effect_checks=0,
               effect_checks_failed=0,
               sim_seconds=0.0, wall_seconds=0.0, plan=[], error=None)
    try:
        goal = robot_goal(scene, memory.identities)
    except InputError as e:
        row.update(why=str(e), error="goal names an object the robot did not learn")
        return row
    row["robot_goal"] = goal
    kb = load_knowledge(memory.directory)
    sc = replace(scene.scenario, recognise=RecognisePart(goal=goal))
    t0 = time.perf_counter()
    ids = scene_identities(scene, memory.identities)
    try:
        res = run_lifecycle(sc, knowledge=kb, identities=ids,
                            reference_poses={i: memory.reference_poses[i] for i in ids
                                             if i in memory.reference_poses}, baseline=False,
                            scene_as_given=True, t_max_recognise=t_max,
                            recognise_changes=dict(
                                recognise__planner=planner,
                                recognise__bin_capacity=int(scene.bin_capacity)))
    except Exception as e:  # noqa: BLE001 - one broken run is a row, the sweep goes on
        import traceback

        # e.g. PhysicsDiverged: the arm did not reach the goal, and the row says why
        row.update(why=f"the run ended with {type(e).__name__}: {e}",
                   error=f"{type(e).__name__}: {e}", traceback=traceback.format_exc()[-2000:],
                   wall_seconds=time.perf_counter() - t0)
        return row
    row["wall_seconds"] = time.perf_counter() - t0
    ph = res.phases["recognise"]
    oac, ctx = ph.run.oac, ph.run.context
    end = oac.ground_truth().poses(ctx)
    world = TrueWorld({o.name: o.model for o in scene.scenario.objects},
                      {n: np.asarray(end[n], float) for n in scene.names},
                      scene.destinations())
    ok, why = goal_holds(scene, world, spot_fit=True)
    m = res.metrics
    s = oac.episode(ctx)
    solved = [p for p in res.plans if p.get("solved")]
    row.update(reached=bool(ok), why=why, mode=str(oac.mode(ctx)),
               picks=len(s.step_results), picks_ok=int(sum(bool(x[1]) for x in s.step_results)),
               planner_calls=len(res.plans), replans=max(0, len(res.plans) - 1),
               replan_reasons=[p.get("reason", "") for p in res.plans[1:]],
               # of the plans the planner found (an unsolved problem has no plan to validate)
               plans_validated=(all(p.get("validated") for p in solved) if solved else None),
               plans_unsolved=len(res.plans) - len(solved), effect_checks=m["effect_checks"],
               effect_checks_failed=m["effect_checks_failed"],
               sim_seconds=float(ph.run.result.sim_seconds), plan=list(res.plan),
               recognition_accuracy=m.get("recognition_accuracy"),
               recognitions=[dict(true_object=x.get("true_object"), said=x.get("said"),
                                  correct=x.get("correct")) for x in m.get("recognitions", ())],
               poses=[dict(object_id=x["object_id"], true_object=x.get("true_object"),
                           translation_error_m=x.get("translation_error_m"),
                           rotation_error_deg=x.get("rotation_error_deg"))
                      for x in m.get("poses", ()) if "translation_error_m" in x],
               plan_notes=[list(p.get("notes", ())) for p in res.plans],
               plan_reasons=[p.get("reason", "") for p in res.plans],
               grasp_attempts=len(ph.run.result.attempts))
    return row


def evaluate_robot_scene(scene, memory: TaskMemory, *, t_max: float = 600.0) -> dict:
    """Both arms on ``scene`` (paired: the same scene, the same memory)."""
    return dict(family=scene.family, seed=scene.seed, description=scene.description,
                objects={o.name: o.model for o in scene.scenario.objects},
                goal=scene.goal, bin_capacity=int(scene.bin_capacity),
                planner=run_task(scene, memory, "planner", t_max=t_max),
                fixed_order=run_task(scene, memory, "fixed-order", t_max=t_max))


def robot_scenes(family: str, seed_of, n: int, max_draws: int = 200) -> list:
    """The first ``n`` scenes of ``family`` the robot can run (:func:`robot_scene_ok`), drawn
    with ``seed_of(k)`` for k = 0, 1, …: [(k, scene)]."""
    from oac_drake.oac.task_families import task_scene

    if family not in ROBOT_FAMILIES:
        raise InputError(f"robot mode: family {family!r} is not run by the robot (expected one "
                         f"of {', '.join(ROBOT_FAMILIES)}; oac_drake.oac.task_robot explains why)")
    out = []
    for k in range(max_draws):
        sc = task_scene(family, seed_of(k))
        if robot_scene_ok(sc):
            out.append((k, sc))
            if len(out) == n:
                break
    return out


def models_of(scenes) -> list[str]:
    """The built-in models the scenes use, in a fixed order."""
    return sorted({o.model for s in scenes for o in s.scenario.objects})


def memory_from_directory(directory) -> TaskMemory:
    """A :class:`TaskMemory` read back from a directory :func:`learn_models` wrote."""
    from oac_drake.oac.lifecycle import load_identities

    ids, X = load_identities(directory)
    return TaskMemory(str(Path(directory)), ids, X)
