"""Benchmark: the task families executed by the robot — the planner against a fixed-order loop,
the arm doing the motions (issue 22; ``bench tasks --symbolic`` is the planning-level twin).

    oac-drake bench tasks_robot [--scenes N] [--families capacity,stack] [--t-max S]
                                [--seed S] [--workers N] [--json OUT] [--publish]

First the robot **learns** every built-in model the scenes use, each alone on the table (one
birth each, :func:`oac_drake.oac.task_robot.learn_models`); the memory is saved once and every
scene and both arms start from it. Then per scene, both arms through the OAC diagram
(:mod:`oac_drake.oac.task_robot`): the **planner** (observe, recognise, localise, PDDL →
pyperplan, execute with perception checks, re-plan after failures) and the **fixed-order loop**
(the same grasps, the objects in the order of the list, no re-planning). Scored by one rule for
both: the scene's goal on the true object poses at the end (ground truth, evaluation only;
:func:`oac_drake.oac.task_families.goal_holds`, as in the symbolic mode), paired per scene,
McNemar's exact test on the discordant scenes.

Families: ``capacity`` and ``stack`` — the ones whose scenes the robot can tell apart (every
model once: the recogniser holds one hypothesis per known object) and that need no experiment
acting mid-plan; the module docstring of :mod:`oac_drake.oac.task_robot` says why the others
are not run. Scene k of family f is the k-th scene the robot can run among
``task_scene(f, task_seed(seed, 1000 f + j))``, j = 0, 1, … (the symbolic mode's seeds, so
the robot's scenes are a subset of the symbolic ones at the same ``--seed``).

Figures per family and overall: goal reached (planner, loop), the discordant pairs and p,
picks tried / succeeded, re-plans, plans validated (of the plans the planner found; a problem
without a plan — a goal naming an object the robot did not recognise — counts as unsolved),
effect checks failed, objects the learning did not give birth to; wall and simulated seconds
per arm. The papers report no such figures (no paper column).

Seeds: 4300 was the first evaluation run; its "plans validated" counted unsolved problems as
invalid plans (0.00 for the stack family, where no problem had a plan), and the figure was
changed after that look, so it is retired and the table is seed 4400 (docs/planning.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from oac_drake.benchmarks._stats import mcnemar_exact, rate

GOALS = dict(planner_goal_reached=0.9, mcnemar_p=0.05)


def robot_scene_task(task: dict) -> dict:
    """One scene of the sweep: both arms through the OAC diagram → its row."""
    from oac_drake.oac.task_families import task_scene
    from oac_drake.oac.task_robot import evaluate_robot_scene, memory_from_directory

    scene = task_scene(task["family"], task["scene_seed"])
    row = evaluate_robot_scene(scene, memory_from_directory(task["memory"]),
                               t_max=task["t_max"])
    row["k"], row["draw"] = task["k"], task["draw"]
    return row


def paired(rows: list[dict]) -> dict:
    """Planner vs loop on the same scenes: both, planner only, loop only, neither; McNemar's
    exact two-sided p (binomial test on the discordant pairs)."""
    t = mcnemar_exact((r["planner"]["reached"] for r in rows),
                      (r["fixed_order"]["reached"] for r in rows))
    return dict(pairs=t["pairs"], both=t["both"], planner_only=t["first_only"],
                loop_only=t["second_only"], neither=t["neither"], mcnemar_p=t["p"])


def summarise(rows: list[dict]) -> dict:
    from oac_drake.oac.task_robot import ROBOT_FAMILIES

    out = {}
    fams = sorted({r["family"] for r in rows}, key=ROBOT_FAMILIES.index)
    for f in fams + ["all"]:
        rs = [r for r in rows if f == "all" or r["family"] == f]
        arms = {}
        for arm in ("planner", "fixed_order"):
            xs = [r[arm] for r in rs]
            picks = sum(x["picks"] for x in xs)
            arms[arm] = dict(
                goal_reached=rate(x["reached"] for x in xs),
                picks=int(picks), picks_ok=int(sum(x["picks_ok"] for x in xs)),
                pick_success=(sum(x["picks_ok"] for x in xs) / picks) if picks else None,
                replans=int(sum(x["replans"] for x in xs)),
                plans_validated=rate(x["plans_validated"] for x in xs
                                      if x["plans_validated"] is not None),
                plans_unsolved=int(sum(x.get("plans_unsolved", 0) for x in xs)),
                effect_checks_failed=int(sum(x["effect_checks_failed"] for x in xs)),
                errors=sum(1 for x in xs if x.get("error")),
                wall_seconds_mean=float(np.mean([x["wall_seconds"] for x in xs])) if xs else None,
                sim_seconds_mean=float(np.mean([x["sim_seconds"] for x in xs])) if xs else None)
        out[f] = dict(scenes=len(rs), **{f"{a}_{k}": v for a, d in arms.items()
                                         for k, v in d.items()}, **paired(rs))
    return out


def main(argv: list[str]) -> int:
    from oac_drake.benchmarks._common import Run, add_bench_arguments
    from oac_drake.benchmarks.tasks import scene_seed
    from oac_drake.commands._common import EXIT_NOT_ACHIEVED, EXIT_OK, EXIT_USAGE
    from oac_drake.oac.task_families import FAMILIES
    from oac_drake.oac.task_robot import ROBOT_FAMILIES, learn_models, models_of, robot_scenes
    from oac_drake.sweep import run_tasks, sweep_options

    ap = argparse.ArgumentParser(prog="oac-drake bench tasks_robot", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=8, help="scenes per family")
    ap.add_argument("--families", default=",".join(ROBOT_FAMILIES),
                    help="comma-separated families: " + ", ".join(ROBOT_FAMILIES))
    ap.add_argument("--t-max", type=float, default=600.0,
                    help="simulated seconds per arm and scene at most")
    add_bench_arguments(ap, seed_default=4400)
    args = ap.parse_args(argv)
    fams = [f.strip() for f in args.families.split(",") if f.strip()]
    bad = [f for f in fams if f not in ROBOT_FAMILIES]
    if bad or args.scenes < 1 or not args.t_max > 0:
        print(f"oac-drake bench tasks_robot: unknown families {bad}; expected some of "
              f"{', '.join(ROBOT_FAMILIES)}" if bad else
              "--scenes: expected >= 1 and --t-max > 0", file=sys.stderr)
        return EXIT_USAGE
    n = 2 if args.quick else args.scenes
    run = Run("tasks_robot", argv, args)
    drawn = {f: robot_scenes(f, lambda j, f=f: scene_seed(args.seed, FAMILIES.index(f), j), n)
             for f in fams}
    scenes = [s for f in fams for _, s in drawn[f]]
    models = models_of(scenes)
    mem_dir = Path(args.out) / "tasks_robot_memory"
    if not args.quiet:
        print(f"bench tasks_robot: learning {', '.join(models)} (one birth each)")
    mem = learn_models(models, mem_dir, seed=args.seed,
                       progress=None if args.quiet else print)
    tasks = [dict(family=f, k=i, draw=j, scene_seed=scene_seed(args.seed, FAMILIES.index(f), j),
                  memory=str(mem_dir.resolve()), t_max=float(args.t_max))
             for f in fams for i, (j, _) in enumerate(drawn[f])]
    rows = run_tasks(robot_scene_task, tasks, desc="task scenes (robot)",
                     **sweep_options(args))
    run.record_sweep("scenes")
    summ = summarise(rows)

    def f(v):
        return "  -  " if v is None else f"{v:5.2f}"

    if not args.quiet:
        print(f"bench tasks_robot: {len(rows)} scenes from seed {args.seed}; learned "
              f"{sum(mem.born.values())}/{len(models)} models "
              f"({', '.join(m for m, b in mem.born.items() if not b) or 'all born'} not born)")
        print(f"  {'family':9s} {'scenes':>6s} {'planner':>7s} {'loop':>5s} {'p':>6s} "
              f"{'picks ok':>9s} {'replans':>7s} {'valid':>5s}")
        for fam, s in summ.items():
            print(f"  {fam:9s} {s['scenes']:6d} {f(s['planner_goal_reached']):>7s} "
                  f"{f(s['fixed_order_goal_reached']):>5s} {s['mcnemar_p']:6.3f} "
                  f"{s['planner_picks_ok']:4d}/{s['planner_picks']:<4d} "
                  f"{s['planner_replans']:7d} {f(s['planner_plans_validated']):>5s}")
        print("  (goal reached: ground truth at the end of the episode, the same rule for both "
              "arms; p: McNemar's exact test, planner vs loop on the same scenes)")
        for r in rows:
            for arm in ("planner", "fixed_order"):
                if r[arm].get("error"):
                    print(f"  error: {r['family']} scene {r['k']} ({arm}), counted as not "
                          f"reached: {r[arm]['error']}")
    run.finish(dict(summary=summ, goals=GOALS, mode="robot", scenes_per_family=n,
                    families=fams, learning=mem.as_dict(), scenes=rows),
               seeds=[[args.seed, 1000 * FAMILIES.index(t["family"]) + t["draw"]]
                      for t in tasks])
    return EXIT_OK if rows else EXIT_NOT_ACHIEVED


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published ``bench tasks_robot`` result."""
    s = result["summary"]

    def f(v):
        return "–" if v is None else f"{v:.2f}"

    rows = ["| family | scenes | planner: goal reached | loop: goal reached | planner only / "
            "loop only | McNemar p | planner picks ok | re-plans | plans validated (of the "
            "solved) | unsolved problems | effect checks failed | runs ended by an error "
            "(planner / loop) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for fam, x in s.items():
        rows.append(f"| {fam} | {x['scenes']} | {f(x['planner_goal_reached'])} | "
                    f"{f(x['fixed_order_goal_reached'])} | {x['planner_only']} / "
                    f"{x['loop_only']} | {x['mcnemar_p']:.3g} | {x['planner_picks_ok']}/"
                    f"{x['planner_picks']} | {x['planner_replans']} | "
                    f"{f(x['planner_plans_validated'])} | {x['planner_plans_unsolved']} | "
                    f"{x['planner_effect_checks_failed']} | {x['planner_errors']} / "
                    f"{x['fixed_order_errors']} |")
    rows.append("| goal (issue) | | ≥ 0.90 | | | < 0.05 | | | 1.00 | | | |")
    return "\n".join(rows)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
