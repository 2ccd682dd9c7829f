"""Benchmark: planning that decides — the task families, the planner against a fixed-order loop.

Task families (:mod:`oac_drake.oac.task_families`): ``capacity`` (clear into a bin of capacity
k, the rest to the tray), ``stack`` (a tower by size), ``blocked`` (a block whose every grasp
collides with neighbours), ``failure`` (an object knocked over mid-plan, a grasp that slips).
Two arms on the same scenes and the same beliefs: the **planner** (PDDL from the robot's belief,
pyperplan, monitoring after every action and re-planning after a failure) and the
**fixed-order loop** (the same grasps, the objects in the order of the list, no re-planning).

``--symbolic`` (required): the planning-level evaluation — both arms execute in the
symbolic/geometric simulation of :mod:`oac_drake.oac.task_sim` (no robot, no Drake), so it
shows whether the domain's choices make a difference, not whether the arm manages the motions.
The robot mode — the same scenes (those the robot can tell apart) through the OAC diagram, the
arm doing the motions — is ``oac-drake bench tasks_robot``
(:mod:`oac_drake.benchmarks.tasks_robot`).

Figures per family and overall: goal reached (ground truth) by the planner and by the loop;
plans validated by the second tool (unified-planning's validator; every plan of the planner
arm, the loop's too — an invalid loop plan is one the validator predicts to fail); Fast
Downward agreeing with pyperplan on whether the first problem has a plan (when
``up-fast-downward`` is installed); re-plans and the goal reached after a failure (scenes in
which something failed or was knocked over). Goals of the issue: goal reached >= 90 %;
blocked and capacity: loop <= 50 %, planner >= 90 %; every plan validated; goal reached after a
failure >= 80 %.

Seeds: scene k of family f is drawn from ``task_seed(seed, 1000 f + k)``. Development used
the scenes ``task_scene(family, k)`` with k = 0…7 (docs/benchmarks.md); the published table is
``--seed 4000``, run once after the last change (seed 1000 was looked at before that change,
so it is retired; docs/planning.md).

    oac-drake bench tasks --symbolic [--scenes N] [--families capacity,stack,...] [--quick]
                                     [--seed S] [--workers N] [--json OUT] [--publish]
"""

from __future__ import annotations

import argparse
import sys

from oac_drake.benchmarks._stats import rate

GOALS = dict(goal_reached=0.9, loop_blocked_capacity_max=0.5, planner_blocked_capacity=0.9,
             validated=1.0, after_failure=0.8)


def scene_seed(seed: int, family_index: int, k: int) -> int:
    from oac_drake.sweep import task_seed

    return int(task_seed(int(seed), 1000 * int(family_index) + int(k)).generate_state(1)[0]
               % (2 ** 31))


def symbolic_scene(task: dict) -> dict:
    """One scene of the sweep: both arms in the symbolic simulation → its figures."""
    from oac_drake.oac.task_families import task_scene
    from oac_drake.oac.task_sim import evaluate_scene

    scene = task_scene(task["family"], task["scene_seed"])
    row = evaluate_scene(scene, task["scene_seed"], second=task["second"])
    row["k"] = task["k"]
    return row


def summarise(rows: list[dict]) -> dict:
    """Per family and overall figures of the scene rows."""
    out = {}
    from oac_drake.oac.task_families import FAMILIES

    fams = sorted({r["family"] for r in rows}, key=FAMILIES.index)
    for f in fams + ["all"]:
        rs = [r for r in rows if f == "all" or r["family"] == f]
        plans = [p for r in rs for p in r["planner"]["plans"]]
        loop_plans = [p for r in rs for p in r["fixed_order"]["plans"]]
        failed = [r for r in rs if r["planner"]["failures"] or r["planner"]["knocked"]]
        agree = [r["second_planner_agrees"] for r in rs if r["second_planner_agrees"] is not None]
        out[f] = dict(
            scenes=len(rs), planner_goal_reached=rate(r["planner"]["reached"] for r in rs),
            loop_goal_reached=rate(r["fixed_order"]["reached"] for r in rs),
            plans=len(plans), plans_validated=rate(p["validated"] for p in plans if p["solved"]),
            plans_unsolved=sum(1 for p in plans if not p["solved"]),
            loop_plans_validated=rate(p["validated"] for p in loop_plans),
            replans=int(sum(r["planner"]["replans"] for r in rs)),
            scenes_with_failure=len(failed),
            goal_reached_after_failure=rate(r["planner"]["reached"] for r in failed),
            loop_goal_reached_after_failure=rate(r["fixed_order"]["reached"] for r in failed
                                                  if r["fixed_order"]["knocked"]),
            second_planner_agrees=rate(agree) if agree else None,
            second_planner_checked=len(agree))
    return out


def main(argv: list[str]) -> int:
    from oac_drake.benchmarks._common import Run, add_bench_arguments
    from oac_drake.commands._common import EXIT_NOT_ACHIEVED, EXIT_OK, EXIT_USAGE
    from oac_drake.oac.task_families import FAMILIES
    from oac_drake.sweep import run_tasks, sweep_options

    ap = argparse.ArgumentParser(prog="oac-drake bench tasks", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--symbolic", action="store_true",
                    help="planning-level evaluation in the symbolic/geometric simulation "
                         "(no robot)")
    ap.add_argument("--scenes", type=int, default=15, help="scenes per family")
    ap.add_argument("--families", default=",".join(FAMILIES),
                    help="comma-separated families: " + ", ".join(FAMILIES))
    ap.add_argument("--no-second-planner", action="store_true",
                    help="do not run Fast Downward on the first problem of each scene")
    add_bench_arguments(ap, seed_default=4000)
    args = ap.parse_args(argv)
    if not args.symbolic:
        print("oac-drake bench tasks: this is the planning-level evaluation; run it with "
              "--symbolic (the robot mode is 'oac-drake bench tasks_robot')", file=sys.stderr)
        return EXIT_USAGE
    fams = [f.strip() for f in args.families.split(",") if f.strip()]
    bad = [f for f in fams if f not in FAMILIES]
    if bad or args.scenes < 1:
        print(f"oac-drake bench tasks: unknown families {bad}; expected some of "
              f"{', '.join(FAMILIES)}" if bad else "--scenes: expected >= 1", file=sys.stderr)
        return EXIT_USAGE
    n = 3 if args.quick else args.scenes
    run = Run("tasks", argv, args)
    tasks = [dict(family=f, k=k, scene_seed=scene_seed(args.seed, FAMILIES.index(f), k),
                  second=not args.no_second_planner) for f in fams for k in range(n)]
    rows = run_tasks(symbolic_scene, tasks, desc="task scenes", **sweep_options(args))
    run.record_sweep("scenes")
    summ = summarise(rows)

    def f(v):
        return "  -  " if v is None else f"{v:5.2f}"

    if not args.quiet:
        print(f"bench tasks --symbolic: {len(rows)} scenes ({n} per family) from seed "
              f"{args.seed}; goal reached (ground truth) planner vs fixed-order loop")
        print(f"  {'family':9s} {'scenes':>6s} {'planner':>7s} {'loop':>5s} {'valid':>5s} "
              f"{'replans':>7s} {'after failure':>13s} {'FD agrees':>9s}")
        for fam, s in summ.items():
            print(f"  {fam:9s} {s['scenes']:6d} {f(s['planner_goal_reached']):>7s} "
                  f"{f(s['loop_goal_reached']):>5s} {f(s['plans_validated']):>5s} "
                  f"{s['replans']:7d} {f(s['goal_reached_after_failure']):>13s} "
                  f"{f(s['second_planner_agrees']):>9s}")
        print("  goals: planner >= 0.90; blocked and capacity: loop <= 0.50 and planner >= 0.90;"
              " every plan validated; after a failure >= 0.80")
        print("  (valid: the planner's plans the unified-planning validator accepts; FD agrees: "
              "Fast Downward finds a plan exactly when pyperplan does. The papers report no such "
              "figures: no paper column)")
    run.finish(dict(summary=summ, goals=GOALS, mode="symbolic", scenes_per_family=n,
                    families=fams, scenes=rows),
               seeds=[[args.seed, 1000 * FAMILIES.index(t["family"]) + t["k"]] for t in tasks])
    return EXIT_OK if rows else EXIT_NOT_ACHIEVED



def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published ``bench tasks`` result (per family, beside the goals)."""
    s = result["summary"]

    def f(v):
        return "–" if v is None else f"{v:.2f}"

    rows = ["| family | scenes | planner: goal reached | loop: goal reached | plans validated "
            "| re-plans | goal reached after a failure | Fast Downward agrees |",
            "|---|---|---|---|---|---|---|---|"]
    for fam, x in s.items():
        rows.append(f"| {fam} | {x['scenes']} | {f(x['planner_goal_reached'])} | "
                    f"{f(x['loop_goal_reached'])} | {f(x['plans_validated'])} | {x['replans']} | "
                    f"{f(x['goal_reached_after_failure'])} | {f(x['second_planner_agrees'])} |")
    rows.append("| goal (issue) | | ≥ 0.90 | ≤ 0.50 (blocked, capacity) | 1.00 | | ≥ 0.80 | |")
    return "\n".join(rows)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
