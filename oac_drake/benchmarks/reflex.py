"""Benchmark: success rate of the grasp reflex (paper E §3.3: ~90 % on a simple scene, ~25 % on
a complex one; a success = one of (up to) six EGAs succeeded, footnote c).

Each episode builds the OAC diagram with the objects at random poses and simulates it (one
``AdvanceTo``) until the task sequencer, with ``until="grasped"``, has observed, reduced the EGAs
and tried up to six of them (re-observing when a failure changed the scene), judging each by
the jaw width and by holding the object through the lift. No accumulation.

Scenes: ``simple`` = paper E's simple plane, ``scenarios/simple_plane.yaml`` (one board on a
stem whose edges can be pinched) with the board's position jittered (±4 cm) and its yaw
randomised per episode; ``single`` (extra, not in the paper) = one everyday object alone on the
table (cycling over --objects) at a random position and yaw; ``clutter`` =
``scenarios/complex_clutter.yaml`` with every object's position jittered (±2 cm) and yaw
randomised; or any scenario file (jittered like the clutter).

Two success rates: **judged** = the robot's own verdict from the jaw width (the paper's rule);
**truly lifted** = ground truth, the object in the hand rose >= 5 cm. The paper's figures were
counted on a real robot, so the quantity beside them is the truly-lifted rate; the scenes are
ours, not the paper's ("paper (other data)").

Seeds: episode k of a run with ``--seed S`` draws its scene from
``np.random.SeedSequence([S, k])`` (:func:`oac_drake.sweep.task_rng`), so it is the same episode
whatever ``--workers`` is. The default S = 1000 was never used to tune anything; the EGA
ranking, the board's colour and the hold rule were chosen on runs with S = 0 (docs/birth.md,
docs/benchmarks.md).

    oac-drake bench reflex [--quick] [--episodes N] [--scenes simple,clutter,single]
                           [--seed S] [--workers N | --address ADDR] [--json OUT] [--publish]
"""

from __future__ import annotations

import argparse
import sys
import time
import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments, jittered_scenario, paper_label

# the objects cycled through in the single-object scene (the built-ins graspable at their default
# pose by some EGA type, docs/station.md "Built-in objects"; ball and book are not)
SIMPLE_OBJECTS = ("block", "box", "bottle", "duck", "cone", "can", "mug", "bowl")
PAPER = {"simple": 0.90, "clutter": 0.25}
JITTER = {"simple": 0.04}
#: per-episode keys that are timings (they differ between runs; everything else must not)
TIMING_KEYS = ("seconds",)


def scene_text(scene: str, k: int, rng: np.random.Generator, objects) -> str:
    """The scenario YAML of episode ``k`` of ``scene``, drawn from ``rng`` (its own stream)."""
    scenario_seed = int(rng.integers(0, 2 ** 31 - 1))
    if scene == "single":
        name = objects[k % len(objects)]
        x, y = rng.uniform([-0.08, -0.06], [0.08, 0.10])
        return (f"seed: {scenario_seed}\nobjects:\n  - {{name: {name}, model: {name}, position: "
                f"[{x:.4f}, {y:.4f}, 0.0], rpy_deg: [0, 0, {rng.uniform(0, 360):.1f}]}}\n")
    files = {"clutter": "complex_clutter", "simple": "simple_plane"}
    return jittered_scenario(files.get(scene, scene), rng, JITTER.get(scene, 0.02),
                             random_yaw=True, first_seed=scenario_seed)


def _approach_z(params) -> float:
    """Vertical component of the approach (+z of G) of an attempt's 7 parameters (-1: down)."""
    from oac_drake.grasping.ega import rotation_from_rpy

    return round(float(rotation_from_rpy(np.asarray(params[3:6], float))[2, 2]), 3)


def run_episode(text: str, max_attempts: int, verify_frames: int = 6):
    """One reflex episode through the OAC diagram (``until="grasped"``; with ``verify_frames``
    the lifted object is turned that many 5° frames and the grasp counts only if predictions
    move with the hand — else a false success, and the next EGA); returns (result, grasped
    object, truly lifted) — the last two from ground truth, for the evaluation only."""
    from oac_drake.oac.episode import lifted_object, run_episode as run_oac
    from oac_drake.scenario import scenario_from_string
    from oac_drake.oac.config import OacConfig

    sc = scenario_from_string(text, "<reflex benchmark>")
    cfg = OacConfig().with_(explore__until="grasped", explore__max_attempts=max_attempts,
                            explore__verify_frames=verify_frames)
    run = run_oac(sc, cfg, t_max=180.0, evaluate=False)
    res = run.result
    obj, lifted = None, False
    if res.mode == "grasped":
        log = run.oac.logger()
        z0 = {n: p[2] for n, p in log.positions_at(0.0).items()}
        obj, lifted = lifted_object(run.oac, run.context, z0)
    return res, obj, lifted


def reflex_episode(task: dict) -> dict:
    """The task of the sweep: one episode (``task``: scene, episode, scene_yaml, max_attempts,
    verify_frames) → its JSON row. Timings are under :data:`TIMING_KEYS`."""
    text = task["scene_yaml"]
    t0 = time.perf_counter()
    res, obj, lifted = run_episode(text, task["max_attempts"], task.get("verify_frames", 6))
    return dict(
        scene=task["scene"], episode=task["episode"],
        success=res.mode == "grasped", grasped=obj, truly_lifted=bool(lifted),
        attempts=len(res.attempts), successes=sum(a.success for a in res.attempts),
        false_successes=sum(a.false_success for a in res.attempts),
        ega_types=[a.ega_type for a in res.attempts],
        reasons=[a.reason[:80] for a in res.attempts], outcome=res.outcome,
        params=[[round(float(v), 6) for v in a.params] for a in res.attempts],
        approach_z=[_approach_z(a.params) for a in res.attempts],
        observations=len(res.observations),
        first_object=(text.split("model: ")[1].split(",")[0] if task["scene"] == "single"
                      else None),
        scene_yaml=text,
        reduction_table=res.observations[0].table.as_dicts() if res.observations else [],
        sim_seconds=round(res.sim_seconds, 2),
        seconds=round(time.perf_counter() - t0, 2))


def episode_identity(row: dict) -> dict:
    """A row without its timings: equal for the same (seed, episode) on any worker count."""
    return {k: v for k, v in row.items() if k not in TIMING_KEYS}


def summarise(rows: list[dict]) -> dict:
    """Per-scene rates from the episode rows."""
    results = {}
    for scene in dict.fromkeys(r["scene"] for r in rows):
        eps = [r for r in rows if r["scene"] == scene]
        n_att = sum(e["attempts"] for e in eps)
        results[scene] = dict(
            episodes=len(eps), success_rate=float(np.mean([e["success"] for e in eps])),
            truly_lifted_rate=float(np.mean([e["truly_lifted"] for e in eps])),
            judged_but_not_lifted=int(sum(e["success"] and not e["truly_lifted"] for e in eps)),
            # of the episodes the robot judged a success, the share in which nothing was lifted
            false_success_rate=(float(np.mean([not e["truly_lifted"] for e in eps
                                               if e["success"]]))
                                if any(e["success"] for e in eps) else None),
            caught_false_successes=int(sum(e.get("false_successes", 0) for e in eps)),
            per_attempt_success=(sum(e["successes"] for e in eps) / n_att) if n_att else None,
            mean_attempts=float(np.mean([e["attempts"] for e in eps])),
            mean_seconds=float(np.mean([e["seconds"] for e in eps])),
            paper=PAPER.get(scene), runs=eps)
    return results


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench reflex", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20, help="episodes per scene")
    ap.add_argument("--scenes", default="simple,clutter")
    ap.add_argument("--objects", default=",".join(SIMPLE_OBJECTS),
                    help="objects cycled through in the single-object scene")
    ap.add_argument("--max-attempts", type=int, default=6)
    ap.add_argument("--verify-frames", type=int, default=6,
                    help="after a lift, turn the object this many 5-degree frames and count the "
                         "grasp only if primitives move with the hand (0: the jaw width alone, "
                         "paper E's rule)")
    ap.add_argument("--quick", action="store_true", help="4 episodes per scene")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    run = Run("reflex", argv, args)
    n = 4 if args.quick else args.episodes
    objects = [o for o in args.objects.split(",") if o]
    scenes = [s for s in args.scenes.split(",") if s]
    from oac_drake.sweep import run_tasks, sweep_options, task_rng

    tasks = []
    for scene in scenes:
        for k in range(n):
            tasks.append(dict(scene=scene, episode=k, max_attempts=args.max_attempts,
                              verify_frames=args.verify_frames,
                              scene_yaml=scene_text(scene, k, task_rng(args.seed, k), objects)))
    rows = run_tasks(reflex_episode, tasks, desc="reflex episodes", **sweep_options(args))
    run.record_sweep("episodes")
    results = summarise(rows)
    col = paper_label(False)
    print(f"{'scene':10s} {'episodes':>8s} {'judged':>7s} {'truly lifted':>12s} {col:>18s} "
          f"{'per-attempt':>11s} {'false succ.':>11s} {'s/episode':>9s}")
    for s, r in results.items():
        pa = "-" if r["per_attempt_success"] is None else f"{r['per_attempt_success']:.2f}"
        pp = "-" if r["paper"] is None else f"{r['paper']:.2f}"
        fs = "-" if r["false_success_rate"] is None else f"{r['false_success_rate']:.2f}"
        print(f"{s:10s} {r['episodes']:8d} {r['success_rate']:7.2f} "
              f"{r['truly_lifted_rate']:12.2f} {pp:>18s} {pa:>11s} {fs:>11s} "
              f"{r['mean_seconds']:9.1f}")
    print("judged = the robot's verdict (jaw width, then verified: the object moves with the "
          "hand); truly lifted = ground truth (rose >= 5 cm), the quantity comparable with the "
          "paper's real-robot rates; our scenes are not the paper's; false succ. = judged "
          "episodes in which nothing was lifted")
    if "single" in results:
        per = {}
        for e in results["single"]["runs"]:
            per.setdefault(e["first_object"], []).append(e["truly_lifted"])
        print("single-object scene, truly lifted per object: " + ", ".join(
            f"{k} {np.mean(v):.2f} ({len(v)})" for k, v in per.items()))
    run.finish({"scenes": results, "episodes_per_scene": n, "max_attempts": args.max_attempts,
                "verify_frames": args.verify_frames,
                "paper": PAPER, "seed_rule": "episode k: np.random.SeedSequence([seed, k])"},
               seeds=[[args.seed, k] for k in range(n)])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published reflex result (docs/birth.md, docs/benchmarks.md)."""
    lines = ["| scene | episodes | judged success | truly lifted | paper (other data) | "
             "per attempt | judged but not lifted |", "|---|---|---|---|---|---|---|"]
    for s, r in result["scenes"].items():
        pa = "–" if r["per_attempt_success"] is None else f"{r['per_attempt_success']:.2f}"
        pp = "–" if r.get("paper") is None else f"≈ {r['paper']:.2f}"
        lines.append(f"| {s} | {r['episodes']} | {r['success_rate']:.2f} | "
                     f"**{r['truly_lifted_rate']:.2f}** | {pp} | {pa} | "
                     f"{r['judged_but_not_lifted']} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
