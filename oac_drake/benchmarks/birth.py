"""Benchmark: the birth of objects (paper E §4): for each built-in object, alone on the table,
run a whole episode (observe → EGAs → grasp → rotate 5°/frame → accumulate) and measure the
model against the simulator's true surface:

* fraction of model primitives within 5 mm of the true surface (goal ≥ 95 %),
* surface coverage: fraction of the true surface (area samples; the part hidden by the gripper
  excluded) within 1 cm of a model primitive (goal ≥ 70 %),
* foreign primitives (> 1 cm from the object: gripper or background left; goal ≤ 2 %),
* α, β, γ measured over the rotation sequence, pooled over objects (the paper's 0.46, 0.83,
  0.41 were measured on its real objects: "paper (other data)"),
* wall time of one whole episode (goal ≤ 120 s on 2 cores) and the simulated-seconds /
  wall-seconds ratio of the simulation.

Each episode is the OAC diagram simulated with one ``AdvanceTo`` to a terminal mode. Object
``ALL[i]`` is placed near the table centre (±2 cm) with a yaw in [0°, 90°) drawn from
``np.random.SeedSequence([seed, i])``, the same for any ``--workers`` and any ``--objects``
subset. The development runs (that chose the 36 frames, the match angle, the model rule) had
the objects exactly at the centre with yaws from ``default_rng(0)``; the default seed 1000 was
never tuned on.

    oac-drake bench birth [--quick] [--objects block,box,...] [--frames 36] [--seed S]
                          [--workers N | --address ADDR] [--json OUT] [--publish]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments

ALL = ("block", "box", "bottle", "duck", "cone", "can", "mug", "ball", "bowl", "book", "plate")
PAPER = dict(alpha=0.46, beta=0.83, gamma=0.41)
GOALS = dict(within_5mm=0.95, coverage=0.70, foreign=0.02, wall_seconds=120.0)
TIMING_KEYS = ("wall_seconds", "realtime_factor", "timings")
JITTER = 0.02


def scene_text(name: str, index: int, seed: int) -> str:
    """The scenario of object ``name`` (``index`` in :data:`ALL`) for base seed ``seed``."""
    from oac_drake.sweep import task_rng

    rng = task_rng(seed, index)
    yaw = float(rng.uniform(0, 90))
    x, y = rng.uniform(-JITTER, JITTER, 2)
    return (f"seed: {int(rng.integers(0, 2 ** 31 - 1))}\nobjects:\n  - {{name: {name}, model: "
            f"{name}, position: [{x:.4f}, {y:.4f}, 0.0], rpy_deg: [0, 0, {yaw:.1f}]}}\n")


def birth_episode(task: dict) -> dict:
    """The task of the sweep: one birth episode (``task``: object, scene_yaml, frames) → row."""
    from oac_drake.oac.episode import birth_summary, run_episode
    from oac_drake.scenario import scenario_from_string
    from oac_drake.oac.config import OacConfig

    name = task["object"]
    t0 = time.perf_counter()
    run = run_episode(scenario_from_string(task["scene_yaml"], f"<birth benchmark {name}>"),
                      OacConfig().with_(explore__frames=task["frames"]))
    res, ev = run.result, run.evaluation
    wall = time.perf_counter() - t0
    s = birth_summary(res, ev)
    counts = ev.get("rate_counts") or {}
    return dict(object=name, scene_yaml=task["scene_yaml"], born=s["born"], outcome=s["outcome"],
                attempts=s["num_attempts"], ega_type=s["successful_ega_type"],
                frames=s["frames_used"], model=s["model_num_primitives"],
                within_5mm=s["model_within_5mm_fraction"], coverage=s["coverage"],
                foreign=ev.get("foreign_fraction"), alpha=s["alpha"], beta=s["beta"],
                gamma=s["gamma"], paper_rule_within_5mm=ev.get("paper_rule_within_5mm_fraction"),
                paper_rule_coverage=ev.get("paper_rule_coverage"),
                rate_counts=counts, wall_seconds=round(wall, 1),
                sim_seconds=s["sim_seconds"], realtime_factor=s["realtime_factor"],
                attempt_reasons=[f"EGA{a['ega_type']}: {a['reason'][:70]}"
                                 for a in s["attempts"]],
                timings=s["timings"])


def pooled_rates(rows: list[dict]) -> dict:
    """α, β, γ over all born objects, each weighted by the counts it was measured on."""
    born = [r for r in rows if r["born"]]
    out = {}
    for key, count in (("alpha", "entered"), ("beta", "tests_correct"),
                       ("gamma", "tests_erroneous")):
        n = sum(r["rate_counts"].get(count, 0) for r in born if r[key] is not None)
        out[key] = (sum(r[key] * r["rate_counts"].get(count, 0) for r in born
                        if r[key] is not None) / n) if n else None
    return out


def summarise(rows: list[dict]) -> dict:
    born = [r for r in rows if r["born"]]

    def mean(key):
        v = [r[key] for r in born if r[key] is not None]
        return float(np.mean(v)) if v else None

    return dict(objects=len(rows), born=len(born), mean_within_5mm=mean("within_5mm"),
                mean_coverage=mean("coverage"), mean_foreign=mean("foreign"),
                max_wall_seconds=max(r["wall_seconds"] for r in rows) if rows else None,
                pooled_rates=pooled_rates(rows), paper_rates=PAPER, goals=GOALS)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench birth", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default=",".join(ALL))
    ap.add_argument("--frames", type=int, default=36)
    ap.add_argument("--quick", action="store_true", help="block and box, 12 frames")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    run = Run("birth", argv, args)
    objects = ["block", "box"] if args.quick else [o for o in args.objects.split(",") if o]
    frames = 12 if args.quick else args.frames
    from oac_drake.sweep import run_tasks, sweep_options

    index = {n: (ALL.index(n) if n in ALL else len(ALL) + k) for k, n in enumerate(objects)}
    tasks = [dict(object=n, frames=frames, scene_yaml=scene_text(n, index[n], args.seed))
             for n in objects]
    rows = run_tasks(birth_episode, tasks, desc="birth episodes", **sweep_options(args))
    run.record_sweep("episodes")

    def fmt(v, p=2):
        if v is None or (isinstance(v, float) and not np.isfinite(v)):
            return "-"      # not measured (e.g. no model): printed as the JSON's null
        return f"{v:.{p}f}" if isinstance(v, float) else str(v)

    print(f"{'object':8s} {'born':>5s} {'EGA':>3s} {'att':>3s} {'model':>5s} {'<5mm':>5s} "
          f"{'cover':>5s} {'foreign':>7s} {'alpha':>5s} {'beta':>5s} {'gamma':>5s} {'wall s':>6s}")
    for r in rows:
        print(f"{r['object']:8s} {str(r['born']):>5s} {fmt(r['ega_type']):>3s} {r['attempts']:3d} "
              f"{r['model']:5d} {fmt(r['within_5mm']):>5s} {fmt(r['coverage']):>5s} "
              f"{fmt(r['foreign'], 3):>7s} {fmt(r['alpha']):>5s} {fmt(r['beta']):>5s} "
              f"{fmt(r['gamma']):>5s} {r['wall_seconds']:6.1f}")
    summ = summarise(rows)
    print(f"born {summ['born']}/{summ['objects']}; mean within 5 mm "
          f"{fmt(summ['mean_within_5mm'])} (goal 0.95); mean coverage {fmt(summ['mean_coverage'])}"
          f" (goal 0.70); mean foreign {fmt(summ['mean_foreign'], 3)} (goal 0.02); "
          f"max episode wall {fmt(summ['max_wall_seconds'], 1)} s (goal 120)")
    if summ["born"]:
        pooled = summ["pooled_rates"]
        print("pooled alpha/beta/gamma: " + ", ".join(
            f"{k} {fmt(pooled[k])} (paper, other data: {PAPER[k]:.2f})"
            for k in ("alpha", "beta", "gamma")))
    run.finish(dict(summary=summ, rows=rows, frames=frames,
                    seed_rule="object ALL[i]: np.random.SeedSequence([seed, i])"),
               seeds=[[args.seed, index[n]] for n in objects])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """Docs tables of a published birth result: ``None`` per-object rows, ``"rates"`` the
    pooled α, β, γ beside the paper's."""
    def f(v, p=2):
        return "–" if v is None else f"{v:.{p}f}"

    s = result["summary"]
    if part == "rates":
        pr = s["pooled_rates"]
        lines = ["| rate | ours (pooled over born objects) | paper (other data) |",
                 "|---|---|---|"]
        for k, label in (("alpha", "α = p(Π)"), ("beta", "β"), ("gamma", "γ")):
            lines.append(f"| {label} | {f(pr.get(k))} | {PAPER[k]:.2f} |")
        return "\n".join(lines)
    lines = ["| object | born | EGA | attempts | frames | model primitives | within 5 mm | "
             "coverage | foreign | α | β | γ | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        born = r["born"]
        lines.append(f"| {r['object']} | {'yes' if born else 'no'} | "
                     f"{r['ega_type'] if r['ega_type'] is not None else '–'} | {r['attempts']} | "
                     f"{r['frames'] if born else '–'} | {r['model']} | "
                     f"{f(r['within_5mm'] if born else None)} | "
                     f"{f(r['coverage'] if born else None)} | "
                     f"{f(r['foreign'] if born else None, 3)} | {f(r['alpha'] if born else None)} "
                     f"| {f(r['beta'] if born else None)} | {f(r['gamma'] if born else None)} "
                     f"| {r['wall_seconds']:.0f} |")
    lines.append(f"| **mean over born** | {s['born']}/{s['objects']} | | | | | "
                 f"{f(s['mean_within_5mm'])} | {f(s['mean_coverage'])} | "
                 f"{f(s['mean_foreign'], 3)} | | | | max {f(s['max_wall_seconds'], 0)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
