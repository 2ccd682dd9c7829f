"""Benchmark: the OAC life cycle (issue: explore → remember → recognise → localise → re-grasp →
plan) on the default scenario.

The explore phase runs once on the default table (it is the same table every time); then each
episode k is a new scene drawn by the experiment from (``--seed``, k) — the table's objects
re-placed at random free spots and yaws plus the two distractors of ``recognise:`` — in which the
robot recognises, localises, plans "every known object in the bin" and executes, and the grasp
reflex from scratch (the baseline) tries the same scene. Ground truth is used only to score.

Figures (goals of the issue): objects born of the graspable ones; recognition accuracy over all
hypotheses and missed known objects (≥ 0.9); median pose error of the localised known objects
(≤ 5 mm, ≤ 5°, rotation modulo the object's symmetry); re-grasp first-attempt success (≥ 0.8
and ≥ 2× the reflex's); plan goal reached (≥ 90 % of episodes); the whole default cycle's wall
time (explore + one new scene + baseline, ≤ 180 s on 2 cores).

    oac-drake bench lifecycle [--episodes N] [--seed S] [--workers N] [--json OUT] [--publish]

The default ``--seed 2000`` was never used while the life cycle was developed (that used the
scenario's own recognise seed 100 and seeds 7, 11, 21, 31, 41 and 51).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def episode_seed(seed: int, k: int) -> int:
    """The experiment's scene seed of episode ``k`` (reproducible from (seed, k))."""
    from oac_drake.sweep import task_seed

    return int(task_seed(seed, k).generate_state(1)[0] % (2 ** 31))


def lifecycle_scene(task: dict) -> dict:
    """The task of the sweep: the recognise phase (and its baseline) in scene ``task["k"]``
    with the explored memory saved in ``task["memory"]``, scored against the explore phase's
    identities (ground truth) → the scene's ``lifecycle.json`` figures."""
    from oac_drake.cognition.knowledge import load_knowledge
    from oac_drake.oac.lifecycle import evaluate_lifecycle, run_lifecycle
    from oac_drake.scenario import load_scenario

    sc = load_scenario(task["scenario"])
    res = run_lifecycle(sc, knowledge=load_knowledge(task["memory"]),
                        recognise_seed=task["scene_seed"], identities=task["identities"],
                        reference_poses=task["reference_poses"])
    m = evaluate_lifecycle(res, len(sc.objects))
    m["false_successes"] = task["false_successes"]
    m["episode"], m["scene_seed"] = task["k"], task["scene_seed"]
    return m


def main(argv: list[str]) -> int:
    import tempfile

    from oac_drake.benchmarks._common import Run, add_bench_arguments
    from oac_drake.commands._common import EXIT_NOT_ACHIEVED, EXIT_OK

    ap = argparse.ArgumentParser(prog="oac-drake bench lifecycle", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--episodes", type=int, default=5, help="new scenes")
    ap.add_argument("--max-objects", type=int, default=6)
    add_bench_arguments(ap, seed_default=2000, quick=False)
    args = ap.parse_args(argv)
    run = Run("lifecycle", argv, args)
    from oac_drake.cognition.knowledge import save_knowledge
    from oac_drake.oac.lifecycle import run_lifecycle
    from oac_drake.scenario import load_scenario
    from oac_drake.sweep import run_tasks, sweep_options

    sc = load_scenario(args.scenario)
    t0 = time.perf_counter()
    first = run_lifecycle(sc, recognise_seed=episode_seed(args.seed, 0),
                          max_objects=args.max_objects)
    cycle_wall = time.perf_counter() - t0
    rows = [dict(first.metrics, episode=0, scene_seed=episode_seed(args.seed, 0))]
    with tempfile.TemporaryDirectory(prefix="oac_lifecycle_") as d:
        ex = first.phases["explore"].run
        save_knowledge(ex.oac.knowledge(ex.context), d)
        tasks = [dict(scenario=str(sc.source), memory=d, k=k, scene_seed=episode_seed(args.seed, k),
                      identities=first.identities, false_successes=first.metrics[
                          "false_successes"], reference_poses={
                          o: v.tolist() for o, v in first.reference_poses.items()})
                 for k in range(1, args.episodes)]
        rows += run_tasks(lifecycle_scene, tasks, desc="lifecycle scenes", **sweep_options(args))
        run.record_sweep("scenes")
    rec = [x["correct"] for m in rows for x in m["recognitions"]]
    te = [p["translation_error_m"] for m in rows for p in m["poses"]]
    re_ = [p["rotation_error_deg"] for m in rows for p in m["poses"]]
    picks = [a for m in rows for a in m.get("regrasp_attempts", [])]
    regrasp = float(np.mean([a["picked"] and a["attempts"] == 1 for a in picks])) if picks \
        else None
    base = [b["first_attempt_success"] for m in rows for b in m.get("reflex_baseline", [])]
    reflex = float(np.mean(base)) if base else None
    plan_ok = [bool(m["plan_success"]) for m in rows]
    summ = dict(
        episodes=len(rows), seed=args.seed, objects_on_table=len(sc.objects),
        objects_born=rows[0]["objects_born"], born=rows[0]["born"],
        false_successes=rows[0]["false_successes"],
        recognition_accuracy=float(np.mean(rec)) if rec else None,
        recognition_decisions=len(rec),
        pose_translation_error_m=float(np.median(te)) if te else None,
        pose_rotation_error_deg=float(np.median(re_)) if re_ else None, poses=len(te),
        regrasp_first_attempt_success=regrasp, regrasp_picks=len(picks),
        reflex_first_attempt_success=reflex, reflex_picks=len(base),
        plan_success_rate=float(np.mean(plan_ok)) if plan_ok else None,
        cycle_wall_seconds=round(cycle_wall, 1),
        goals=dict(recognition_accuracy=0.9, pose_translation_error_m=0.005,
                   pose_rotation_error_deg=5.0, regrasp_first_attempt_success=0.8,
                   plan_success_rate=0.9, cycle_wall_seconds=180.0))

    def f(v, p=2):
        return "-" if v is None else f"{v:.{p}f}"

    if not args.quiet:
        print(f"life cycle on {sc.source}, {len(rows)} new scenes from seed {args.seed}")
        print(f"  objects born           {summ['objects_born']}/{summ['objects_on_table']} "
              f"({', '.join(summ['born'])}); false successes {summ['false_successes']}")
        print(f"  recognition accuracy   {f(summ['recognition_accuracy'])}   (goal >= 0.90; "
              f"{len(rec)} hypotheses and known objects)")
        print(f"  pose error (median)    "
              f"{f(None if not te else summ['pose_translation_error_m'] * 1000, 1)} mm, "
              f"{f(summ['pose_rotation_error_deg'], 1)} deg   (goal <= 5 mm, <= 5 deg; "
              f"{len(te)} poses, modulo the objects' symmetry)")
        print(f"  first-attempt success  re-grasp {f(regrasp)} ({len(picks)} picks) vs reflex "
              f"{f(reflex)} ({len(base)})   (goal >= 0.80 and >= 2x the reflex)")
        print(f"  plan goal reached      {f(summ['plan_success_rate'])}   (goal >= 0.90)")
        print(f"  whole default cycle    {summ['cycle_wall_seconds']:.0f} s wall   "
              f"(goal <= 180 s)")
        print("  (the papers report no figures of the whole cycle: no paper column)")
    run.finish(dict(summary=summ, episodes=rows),
               seeds=[[args.seed, k] for k in range(len(rows))])
    return EXIT_OK if rows else EXIT_NOT_ACHIEVED


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published life-cycle result (figures beside the issue's goals)."""
    s = result["summary"]

    def f(v, p=2):
        return "–" if v is None else f"{v:.{p}f}"

    rows = [("objects born (default table)", f"{s['objects_born']}/{s['objects_on_table']} "
             f"({', '.join(s['born'])})", "every graspable one"),
            ("false successes (explore)", str(s["false_successes"]), "–"),
            ("recognition accuracy", f"{f(s['recognition_accuracy'])} "
             f"({s['recognition_decisions']} decisions)", "≥ 0.90"),
            ("pose error, median (translation)", f"{f(None if s['pose_translation_error_m'] is None else s['pose_translation_error_m'] * 1000, 1)} mm "
             f"({s['poses']} poses)", "≤ 5 mm"),
            ("pose error, median (rotation)", f"{f(s['pose_rotation_error_deg'], 1)}°", "≤ 5°"),
            ("re-grasp first-attempt success", f"{f(s['regrasp_first_attempt_success'])} "
             f"({s['regrasp_picks']} picks)", "≥ 0.80 and ≥ 2× the reflex"),
            ("reflex first-attempt success (baseline)", f"{f(s['reflex_first_attempt_success'])}"
             f" ({s['reflex_picks']} picks)", "–"),
            ("plan goal reached", f"{f(s['plan_success_rate'])} ({s['episodes']} scenes)",
             "≥ 0.90"),
            ("whole default cycle, wall", f"{s['cycle_wall_seconds']:.0f} s", "≤ 180 s")]
    return "\n".join(["| figure | measured | goal |", "|---|---|---|"]
                     + [f"| {a} | {b} | {c} |" for a, b, c in rows])
