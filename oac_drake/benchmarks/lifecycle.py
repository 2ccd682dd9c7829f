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

    oac-drake bench lifecycle [--episodes N] [--seed S] [--json OUT]

The default ``--seed 2000`` was never used while the life cycle was developed (that used the
scenario's own recognise seed 100 and seeds 7 and 11).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from oac_drake.jsonio import write_json


def episode_seed(seed: int, k: int) -> int:
    """The experiment's scene seed of episode ``k`` (reproducible from (seed, k))."""
    return int(np.random.SeedSequence([int(seed), int(k)]).generate_state(1)[0] % (2 ** 31))


def main(argv: list[str]) -> int:
    from oac_drake.commands._common import EXIT_OK, EXIT_NOT_ACHIEVED

    ap = argparse.ArgumentParser(prog="oac-drake bench lifecycle", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--episodes", type=int, default=5, help="new scenes (default 5)")
    ap.add_argument("--seed", type=int, default=2000, help="evaluation seed (default 2000)")
    ap.add_argument("--max-objects", type=int, default=6)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    from tqdm import tqdm

    from oac_drake.oac.lifecycle import LifecycleResult, evaluate_lifecycle, run_lifecycle
    from oac_drake.scenario import load_scenario

    sc = load_scenario(args.scenario)
    t0 = time.perf_counter()
    first = run_lifecycle(sc, recognise_seed=episode_seed(args.seed, 0),
                          max_objects=args.max_objects)
    cycle_wall = time.perf_counter() - t0
    kb0 = first.phases["explore"].run.oac.knowledge(first.phases["explore"].run.context)
    episodes = [first]
    for k in tqdm(range(1, args.episodes), desc="lifecycle scenes"):
        r = run_lifecycle(sc, knowledge=kb0, recognise_seed=episode_seed(args.seed, k))
        # score against the identities learned in the (shared) explore phase
        r2 = LifecycleResult(phases={**r.phases, "explore": first.phases["explore"]},
                             knowledge=r.knowledge, identities=first.identities,
                             reference_poses=first.reference_poses, plan=r.plan)
        r2.metrics = evaluate_lifecycle(r2, len(sc.objects))
        episodes.append(r2)
    rows = []
    for k, e in enumerate(episodes):
        m = dict(e.metrics)
        m["episode"], m["scene_seed"] = k, episode_seed(args.seed, k)
        rows.append(m)
    rec = [x["correct"] for m in rows for x in m["recognitions"]]
    te = [p["translation_error_m"] for m in rows for p in m["poses"]]
    re_ = [p["rotation_error_deg"] for m in rows for p in m["poses"]]
    picks = [a for m in rows for a in m.get("regrasp_attempts", [])]
    regrasp = float(np.mean([a["picked"] and a["attempts"] == 1 for a in picks])) if picks \
        else None
    reflex = [m["reflex_first_attempt_success"] for m in rows
              if m["reflex_first_attempt_success"] is not None]
    reflex = float(np.mean(reflex)) if reflex else None
    plan_ok = [bool(m["plan_success"]) for m in rows]
    summ = dict(
        episodes=len(rows), seed=args.seed, objects_on_table=len(sc.objects),
        objects_born=rows[0]["objects_born"], born=rows[0]["born"],
        false_successes=rows[0]["false_successes"],
        recognition_accuracy=float(np.mean(rec)) if rec else None,
        pose_translation_error_m=float(np.median(te)) if te else None,
        pose_rotation_error_deg=float(np.median(re_)) if re_ else None,
        regrasp_first_attempt_success=regrasp, reflex_first_attempt_success=reflex,
        plan_success_rate=float(np.mean(plan_ok)) if plan_ok else None,
        cycle_wall_seconds=round(cycle_wall, 1),
        goals=dict(recognition_accuracy=0.9, pose_translation_error_m=0.005,
                   pose_rotation_error_deg=5.0, regrasp_first_attempt_success=0.8,
                   plan_success_rate=0.9, cycle_wall_seconds=180.0))

    def f(v, p=2):
        return "-" if v is None else f"{v:.{p}f}"

    print(f"life cycle on {sc.source}, {len(rows)} new scenes from seed {args.seed}")
    print(f"  objects born           {summ['objects_born']}/{summ['objects_on_table']} "
          f"({', '.join(summ['born'])}); false successes {summ['false_successes']}")
    print(f"  recognition accuracy   {f(summ['recognition_accuracy'])}   (goal >= 0.90; "
          f"{len(rec)} hypotheses/known objects)")
    print(f"  pose error (median)    {f(None if not te else summ['pose_translation_error_m'] * 1000, 1)} mm, "
          f"{f(summ['pose_rotation_error_deg'], 1)}°   (goal <= 5 mm, <= 5°; {len(te)} poses)")
    print(f"  first-attempt success  re-grasp {f(regrasp)} vs reflex {f(reflex)}   "
          f"(goal >= 0.80 and >= 2x the reflex)")
    print(f"  plan goal reached      {f(summ['plan_success_rate'])}   (goal >= 0.90)")
    print(f"  whole default cycle    {summ['cycle_wall_seconds']:.0f} s wall   (goal <= 180 s)")
    print("  (paper E/A/B/D report no figures of the whole cycle: no paper column)")
    if args.json:
        write_json(args.json, dict(summary=summ, episodes=rows))
    return EXIT_OK if rows else EXIT_NOT_ACHIEVED


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
