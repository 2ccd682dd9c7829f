"""Benchmark: the OAC life cycle (explore → remember → recognise → localise → re-grasp → plan)
with look-alikes, the re-grasp against the reflex by one rule, and the grasp densities' learning.

The explore phase runs once on ``--scenario`` (default ``lookalikes``: block and block_blue, of
one size and another colour, beside the can and the box). Then each episode is a new scene drawn
by the experiment from (``--seed``, k): the table's objects at random free spots and yaws, the
``recognise:`` distractors (the duck, never seen), and ``--lookalikes`` look-alikes per built-in
object (:func:`oac_drake.oac.lifecycle.lookalike_scene`: a known object's size, another
appearance). In it the robot recognises (the fused rule; the shape-only and appearance-only
rules answer on the same evidence: the ablation), localises, plans "every known object in the
bin" and executes; the grasp reflex from scratch (the baseline) then tries each localised known
object in the same scene.

**Chains.** Episodes run in ``--chains`` chains of ``--episodes`` scenes; within a chain the
memory carries over, so each object's grasp density (Detry et al. 2011) learns from every try
of the chain; the chains start from the same explored memory and run in parallel
(``--workers``). The learning curve (PNG) is the re-grasp's first-attempt success against the
number of earlier picks of that object in its chain.

**One scoring rule for both arms** (:func:`oac_drake.oac.lifecycle.attempt_lifted`, ground
truth, evaluation only): a pick's first attempt counts when the robot judged it held and the
intended true object rose ≥ 5 cm during it. The pairs are (scene, object) where both arms
tried; the re-grasp and the reflex are compared by McNemar's exact test on the discordant
pairs (two-sided). ``--grasp-choice record`` runs the re-grasp from the stored grasps' record
instead of the density (the density's ablation).

Figures: objects born; recognition accuracy per rule and the unknown objects' false-accept
rate; pose errors (median, share within 5 mm / 5°, outliers > 10 mm / > 10°); re-grasp and
reflex first-attempt success, the pairs and the p-value; plan goal reached.

    oac-drake bench lifecycle [--chains C] [--episodes N] [--seed S] [--workers W] [--publish]

Seeds: development used seeds 0–99 (and the scenario's recognise seed 100); ``--seed 2000`` was
published before this benchmark changed and was looked at, so it is retired; the evaluation
seed of this version is 3000 (the default), run once after development (docs/lifecycle.md).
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


def lifecycle_chain(task: dict) -> list[dict]:
    """One chain of the sweep: ``task["ks"]`` scenes one after another, starting from the
    explored memory in ``task["memory"]`` and carrying what each scene's tries taught into the
    next; scored against the explore phase's identities (ground truth) → each scene's
    ``lifecycle.json`` figures."""
    from oac_drake.cognition.knowledge import load_knowledge
    from oac_drake.oac.lifecycle import run_lifecycle
    from oac_drake.scenario import load_scenario

    sc = load_scenario(task["scenario"])
    kb = load_knowledge(task["memory"])
    rows = []
    for k in task["ks"]:
        seed = episode_seed(task["seed"], k)
        res = run_lifecycle(sc, knowledge=kb, recognise_seed=seed,
                            identities=task["identities"],
                            reference_poses=task["reference_poses"],
                            lookalikes=task["lookalikes"],
                            recognise_changes=task["changes"])
        kb = res.knowledge
        m = dict(res.metrics, false_successes=task["false_successes"], episode=k,
                 scene_seed=seed, chain=task["chain"])
        rows.append(m)
    return rows


def paired_comparison(rows: list[dict]) -> dict:
    """The (scene, object) pairs where both the re-grasp and the reflex tried, each scored by
    :func:`~oac_drake.oac.lifecycle.attempt_lifted`, and McNemar's exact two-sided test
    (binomial on the discordant pairs)."""
    from oac_drake.benchmarks._stats import mcnemar_exact

    pairs = []
    for m in rows:
        re_ = {}
        for a in m.get("regrasp_attempts", []):
            re_.setdefault(a["object_id"], a["first_attempt_lifted"])   # its first pick
        for b in m.get("reflex_baseline", []):
            if b["object_id"] in re_:
                pairs.append((m["episode"], b["object_id"], bool(re_[b["object_id"]]),
                              bool(b["first_attempt_lifted"])))
    t = mcnemar_exact((r for *_, r, _ in pairs), (f for *_, f in pairs))
    n10, n01, p = t["first_only"], t["second_only"], t["p"]
    return dict(pairs=len(pairs),
                regrasp=float(np.mean([r for *_, r, _ in pairs])) if pairs else None,
                reflex=float(np.mean([f for *_, f in pairs])) if pairs else None,
                regrasp_only=n10, reflex_only=n01, mcnemar_p=p,
                rows=[dict(episode=e, object_id=o, regrasp=r, reflex=f)
                      for e, o, r, f in pairs])


def learning_curves(rows: list[dict]) -> dict:
    """{"object id / chain c": [first-attempt lifted of its 1st, 2nd, ... pick]} in scene
    order; episode 0 (before any chain) heads every chain's curve."""
    first = [m for m in rows if m.get("chain") is None]
    chains = sorted({m["chain"] for m in rows if m.get("chain") is not None})
    out = {}
    for c in chains or [None]:
        seq = first + sorted([m for m in rows if m.get("chain") == c and c is not None],
                             key=lambda m: m["episode"])
        for m in seq:
            for a in m.get("regrasp_attempts", []):
                out.setdefault(f"{a['object_id']} / chain {c}", []).append(
                    bool(a["first_attempt_lifted"]))
    return out


def summarise(rows: list[dict], cycle_wall: float, args) -> dict:
    from oac_drake.oac.lifecycle import recognition_rule_summary

    recs = [x for m in rows for x in m["recognitions"]]
    rules = recognition_rule_summary(recs)
    poses = [p for m in rows for p in m["poses"]]
    te = np.array([p["translation_error_m"] for p in poses], float)
    re_ = np.array([p["rotation_error_deg"] for p in poses], float)
    picks = [a for m in rows for a in m.get("regrasp_attempts", [])]
    base = [b for m in rows for b in m.get("reflex_baseline", [])]
    plan_ok = [bool(m["plan_success"]) for m in rows]
    return dict(
        episodes=len(rows), seed=args.seed, chains=args.chains, lookalikes=args.lookalikes,
        grasp_choice=args.grasp_choice, scenario=args.scenario,
        objects_born=rows[0]["objects_born"], born=rows[0]["born"],
        false_successes=rows[0]["false_successes"],
        recognition_decisions=len(recs), **rules,
        poses=len(poses),
        # estimates in a wrong (look-alike's) hypothesis: recognition errors, not poses
        poses_in_wrong_hypothesis=sum(m.get("poses_in_wrong_hypothesis", 0) for m in rows),
        pose_translation_error_m=float(np.median(te)) if len(te) else None,
        pose_rotation_error_deg=float(np.median(re_)) if len(re_) else None,
        pose_within_5mm_5deg=float(np.mean((te <= 0.005) & (re_ <= 5.0))) if len(te) else None,
        pose_outliers_10mm_10deg=float(np.mean((te > 0.010) | (re_ > 10.0))) if len(te)
        else None,
        regrasp_first_attempt_lifted=float(np.mean([a["first_attempt_lifted"] for a in picks]))
        if picks else None, regrasp_picks=len(picks),
        reflex_first_attempt_lifted=float(np.mean([b["first_attempt_lifted"] for b in base]))
        if base else None, reflex_picks=len(base),
        paired=paired_comparison(rows),
        plan_success_rate=float(np.mean(plan_ok)) if plan_ok else None,
        cycle_wall_seconds=round(cycle_wall, 1),
        goals=dict(recognition_accuracy_fused=0.95, recognition_accuracy_shape="<= 0.6",
                   unknown_false_accept_fused=0.05, pose_within_5mm_5deg=0.9,
                   regrasp_first_attempt_lifted=0.9, mcnemar_p=0.05, plan_success_rate=0.9))


def main(argv: list[str]) -> int:
    import tempfile
    from pathlib import Path

    from oac_drake.benchmarks._common import Run, add_bench_arguments
    from oac_drake.commands._common import EXIT_NOT_ACHIEVED, EXIT_OK, plain_help

    ap = argparse.ArgumentParser(prog="oac-drake bench lifecycle", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="lookalikes")
    ap.add_argument("--chains", type=int, default=2, help="chains of scenes (memory carried "
                    "within a chain; the chains run in parallel)")
    ap.add_argument("--episodes", type=int, default=5, help="new scenes per chain")
    ap.add_argument("--lookalikes", type=int, default=1, help="look-alikes per built-in object")
    ap.add_argument("--grasp-choice", default="density", choices=("density", "record"),
                    help="how a re-grasp chooses its grasps (record: the density's ablation)")
    ap.add_argument("--max-objects", type=int, default=6)
    ap.add_argument("--png", default=None, metavar="FILE",
                    help="the learning curve (default: OUT/lifecycle_learning_curve.png)")
    add_bench_arguments(ap, seed_default=3000, quick=False)
    args = plain_help(ap).parse_args(argv)
    if args.chains < 1 or args.episodes < 0:
        from oac_drake.errors import InputError

        raise InputError(f"--chains must be >= 1 and --episodes >= 0, got {args.chains}, "
                         f"{args.episodes}")
    run = Run("lifecycle", argv, args)
    from oac_drake.cognition.grasp_density import learning_curve_figure
    from oac_drake.cognition.knowledge import save_knowledge
    from oac_drake.oac.lifecycle import run_lifecycle
    from oac_drake.scenario import load_scenario
    from oac_drake.sweep import run_tasks, sweep_options

    sc = load_scenario(args.scenario)
    changes = dict(recognise__grasp_choice=args.grasp_choice)
    t0 = time.perf_counter()
    say = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True)
                                   if msg.startswith("life cycle") else None)
    first = run_lifecycle(sc, recognise_seed=episode_seed(args.seed, 0),
                          max_objects=args.max_objects, lookalikes=args.lookalikes,
                          recognise_changes=changes, progress=say)
    cycle_wall = time.perf_counter() - t0
    rows = [dict(first.metrics, episode=0, scene_seed=episode_seed(args.seed, 0), chain=None)]
    with tempfile.TemporaryDirectory(prefix="oac_lifecycle_") as d:
        save_knowledge(first.knowledge, d)
        tasks = [dict(scenario=str(sc.source), memory=d, seed=args.seed, chain=c,
                      ks=[1 + c * args.episodes + i for i in range(args.episodes)],
                      identities=first.identities, lookalikes=args.lookalikes,
                      changes=changes, false_successes=first.metrics["false_successes"],
                      reference_poses={o: v.tolist() for o, v in first.reference_poses.items()})
                 for c in range(args.chains)] if args.episodes else []
        for chain in run_tasks(lifecycle_chain, tasks, desc="lifecycle chains",
                               **sweep_options(args)):
            rows += chain
        run.record_sweep("chains")
    summ = summarise(rows, cycle_wall, args)
    curves = learning_curves(rows)
    png = Path(args.png) if args.png else Path(args.out) / "lifecycle_learning_curve.png"
    if curves:
        png.parent.mkdir(parents=True, exist_ok=True)
        learning_curve_figure(curves, title="re-grasp first-attempt success against earlier "
                              "picks of the object (grasp densities)").savefig(png, dpi=90)
        summ["learning_curve_png"] = str(png)
    if not args.quiet:
        print_summary(summ, sc.source)
    run.finish(dict(summary=summ, learning_curves=curves, episodes=rows),
               seeds=[[args.seed, m["episode"]] for m in rows])
    return EXIT_OK if rows else EXIT_NOT_ACHIEVED


def _f(v, p=2):
    return "-" if v is None else f"{v:.{p}f}"


def print_summary(s: dict, source) -> None:
    pr = s["paired"]
    print(f"life cycle on {source}: {s['episodes']} new scenes from seed {s['seed']} "
          f"({s['chains']} chains, {s['lookalikes']} look-alike(s) per object, re-grasp from "
          f"the {s['grasp_choice']})", file=sys.stderr)
    print(f"  objects born           {s['objects_born']} ({', '.join(s['born'])}); false "
          f"successes {s['false_successes']}")
    print(f"  recognition accuracy   fused {_f(s['recognition_accuracy_fused'])}  appearance "
          f"{_f(s['recognition_accuracy_appearance'])}  shape {_f(s['recognition_accuracy_shape'])}"
          f"   ({s['recognition_decisions']} decisions; goal fused >= 0.95 where shape <= 0.6)")
    print(f"  unknown false accepts  fused {_f(s['unknown_false_accept_fused'])}  shape "
          f"{_f(s['unknown_false_accept_shape'])}   ({s['unknown_hypotheses']} hypotheses of "
          f"unlearned objects; goal <= 0.05)")
    print(f"  pose                   median {_f(None if s['pose_translation_error_m'] is None else s['pose_translation_error_m'] * 1000, 1)} mm, "
          f"{_f(s['pose_rotation_error_deg'], 1)} deg; within 5 mm/5 deg "
          f"{_f(s['pose_within_5mm_5deg'])}; outliers > 10 mm/10 deg "
          f"{_f(s['pose_outliers_10mm_10deg'])}   ({s['poses']} poses, "
          f"{s['poses_in_wrong_hypothesis']} more in a wrong hypothesis; goal >= 0.90 within)")
    print(f"  first attempt lifted   re-grasp {_f(s['regrasp_first_attempt_lifted'])} "
          f"({s['regrasp_picks']} picks), reflex {_f(s['reflex_first_attempt_lifted'])} "
          f"({s['reflex_picks']})")
    print(f"  paired (same scenes)   {pr['pairs']} pairs: re-grasp {_f(pr['regrasp'])} vs reflex "
          f"{_f(pr['reflex'])}; only re-grasp {pr['regrasp_only']}, only reflex "
          f"{pr['reflex_only']}; McNemar exact p = {pr['mcnemar_p']:.3g}   (goal >= 0.9, "
          f"p < 0.05, >= 30 pairs)")
    print(f"  plan goal reached      {_f(s['plan_success_rate'])}   (goal >= 0.90)")
    print(f"  first scene, wall      {s['cycle_wall_seconds']:.0f} s (explore + recognise + "
          f"baseline)")
    print("  (the papers report no figures of the whole cycle: no paper column)")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published life-cycle result (figures beside the issue's goals)."""
    s = result["summary"]
    pr = s["paired"]
    f = _f
    mm = None if s["pose_translation_error_m"] is None else s["pose_translation_error_m"] * 1000
    rows = [("objects born (explored table)", f"{s['objects_born']} ({', '.join(s['born'])})",
             "every graspable one"),
            ("false successes (explore)", str(s["false_successes"]), "–"),
            ("recognition accuracy, fused", f"{f(s['recognition_accuracy_fused'])} "
             f"({s['recognition_decisions']} decisions)", "≥ 0.95"),
            ("recognition accuracy, appearance alone",
             f(s["recognition_accuracy_appearance"]), "–"),
            ("recognition accuracy, shape alone", f(s["recognition_accuracy_shape"]), "≤ 0.6"),
            ("unknown objects accepted (fused)", f"{f(s['unknown_false_accept_fused'])} "
             f"({s['unknown_hypotheses']} hypotheses)", "≤ 0.05"),
            ("pose within 5 mm / 5°", f"{f(s['pose_within_5mm_5deg'])} ({s['poses']} poses; "
             f"{s.get('poses_in_wrong_hypothesis', 0)} more localised in a wrong hypothesis)",
             "≥ 0.90"),
            ("pose outliers > 10 mm / > 10°", f(s["pose_outliers_10mm_10deg"]), "–"),
            ("pose error, median", f"{f(mm, 1)} mm, {f(s['pose_rotation_error_deg'], 1)}°",
             "–"),
            ("re-grasp first attempt lifted", f"{f(s['regrasp_first_attempt_lifted'])} "
             f"({s['regrasp_picks']} picks, {s['grasp_choice']})", "≥ 0.90"),
            ("reflex first attempt lifted (baseline)",
             f"{f(s['reflex_first_attempt_lifted'])} ({s['reflex_picks']} picks)", "–"),
            ("paired: re-grasp vs reflex", f"{f(pr['regrasp'])} vs {f(pr['reflex'])} on "
             f"{pr['pairs']} pairs; McNemar p = {pr['mcnemar_p']:.3g}", "p < 0.05, ≥ 30 pairs"),
            ("plan goal reached", f"{f(s['plan_success_rate'])} ({s['episodes']} scenes)",
             "≥ 0.90")]
    return "\n".join(["| figure | measured | goal |", "|---|---|---|"]
                     + [f"| {a} | {b} | {c} |" for a, b, c in rows])
