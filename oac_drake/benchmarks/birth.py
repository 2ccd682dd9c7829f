"""Benchmark: the birth of objects (paper E §4): for each built-in object, alone on the table at a
fixed pose, run a whole episode (observe → EGAs → grasp → rotate 5°/frame → accumulate) and
measure the model against the simulator's true surface:

* fraction of model primitives within 5 mm of the true surface (goal ≥ 95 %),
* surface coverage: fraction of the true surface (area samples; the part hidden by the gripper
  excluded) within 1 cm of a model primitive (goal ≥ 70 %),
* foreign primitives (> 1 cm from the object: gripper or background left; goal ≤ 2 %),
* α, β, γ measured over the rotation sequence (paper: 0.46, 0.83, 0.41), pooled over objects,
* wall time of one whole episode (goal ≤ 120 s on 2 cores) and the simulated-seconds /
  wall-seconds ratio of the simulation.

Each episode is the OAC diagram simulated with one ``AdvanceTo`` to a terminal mode.

    oac-drake bench birth [--quick] [--objects block,box,...] [--frames 36] [--json OUT]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from oac_drake.jsonio import write_json

ALL = ("block", "box", "bottle", "duck", "cone", "can", "mug", "ball", "bowl", "book", "plate")
PAPER = dict(alpha=0.46, beta=0.83, gamma=0.41)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench birth", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default=",".join(ALL))
    ap.add_argument("--frames", type=int, default=36)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="block and box, 12 frames")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    objects = ["block", "box"] if args.quick else [o for o in args.objects.split(",") if o]
    frames = 12 if args.quick else args.frames
    from tqdm import tqdm

    from oac_drake.oac.episode import birth_summary, run_episode
    from oac_drake.scenario import scenario_from_string
    from oac_drake.systems.supervisor import SupervisorConfig

    rng = np.random.default_rng(args.seed)
    rows = []
    for name in tqdm(objects, desc="birth"):
        yaw = float(rng.uniform(0, 90))
        text = (f"seed: {args.seed}\nobjects:\n  - {{name: {name}, model: {name}, "
                f"position: [0.0, 0.0, 0.0], rpy_deg: [0, 0, {yaw:.1f}]}}\n")
        t0 = time.perf_counter()
        run = run_episode(scenario_from_string(text, f"<birth benchmark {name}>"),
                          SupervisorConfig(frames=frames))
        res, ev = run.result, run.evaluation
        wall = time.perf_counter() - t0
        s = birth_summary(res, ev)
        counts = ev.get("rate_counts") or {}
        rows.append(dict(object=name, born=s["born"], outcome=s["outcome"],
                         attempts=s["num_attempts"], ega_type=s["successful_ega_type"],
                         frames=s["frames_used"], model=s["model_num_primitives"],
                         within_5mm=s["model_within_5mm_fraction"], coverage=s["coverage"],
                         foreign=ev.get("foreign_fraction"), alpha=s["alpha"], beta=s["beta"],
                         gamma=s["gamma"], paper_rule_within_5mm=ev.get(
                             "paper_rule_within_5mm_fraction"),
                         paper_rule_coverage=ev.get("paper_rule_coverage"),
                         rate_counts=counts, wall_seconds=round(wall, 1),
                         sim_seconds=s["sim_seconds"], realtime_factor=s["realtime_factor"],
                         attempt_reasons=[f"EGA{a['ega_type']}: {a['reason'][:70]}"
                                          for a in s["attempts"]],
                         timings=s["timings"]))

    def fmt(v, p=2):
        return "-" if v is None else (f"{v:.{p}f}" if isinstance(v, float) else str(v))

    print(f"{'object':8s} {'born':>5s} {'EGA':>3s} {'att':>3s} {'model':>5s} {'<5mm':>5s} "
          f"{'cover':>5s} {'foreign':>7s} {'alpha':>5s} {'beta':>5s} {'gamma':>5s} {'wall s':>6s}")
    for r in rows:
        print(f"{r['object']:8s} {str(r['born']):>5s} {fmt(r['ega_type']):>3s} {r['attempts']:3d} "
              f"{r['model']:5d} {fmt(r['within_5mm']):>5s} {fmt(r['coverage']):>5s} "
              f"{fmt(r['foreign'], 3):>7s} {fmt(r['alpha']):>5s} {fmt(r['beta']):>5s} "
              f"{fmt(r['gamma']):>5s} {r['wall_seconds']:6.1f}")
    born = [r for r in rows if r["born"]]
    # pooled α, β, γ over all born objects (counts weighted)
    pooled = {}
    if born:
        ent = sum(r["rate_counts"].get("entered", 0) for r in born)
        nc = sum(r["rate_counts"].get("tests_correct", 0) for r in born)
        ne = sum(r["rate_counts"].get("tests_erroneous", 0) for r in born)
        pooled = dict(
            alpha=sum((r["alpha"] or 0) * r["rate_counts"].get("entered", 0) for r in born) / ent
            if ent else None,
            beta=sum((r["beta"] or 0) * r["rate_counts"].get("tests_correct", 0) for r in born)
            / nc if nc else None,
            gamma=sum((r["gamma"] or 0) * r["rate_counts"].get("tests_erroneous", 0)
                      for r in born) / ne if ne else None)
    summ = dict(
        objects=len(rows), born=len(born),
        mean_within_5mm=float(np.mean([r["within_5mm"] for r in born if r["within_5mm"] is not None]))
        if born else None,
        mean_coverage=float(np.mean([r["coverage"] for r in born if r["coverage"] is not None]))
        if born else None,
        mean_foreign=float(np.mean([r["foreign"] for r in born if r["foreign"] is not None]))
        if born else None,
        max_wall_seconds=max(r["wall_seconds"] for r in rows) if rows else None,
        pooled_rates=pooled, paper_rates=PAPER,
        goals=dict(within_5mm=0.95, coverage=0.70, foreign=0.02, wall_seconds=120.0))
    print(f"born {summ['born']}/{summ['objects']}; mean within 5 mm "
          f"{fmt(summ['mean_within_5mm'])} (goal 0.95); mean coverage {fmt(summ['mean_coverage'])}"
          f" (goal 0.70); mean foreign {fmt(summ['mean_foreign'], 3)} (goal 0.02); "
          f"max episode wall {fmt(summ['max_wall_seconds'], 1)} s (goal 120)")
    if pooled:
        print("pooled alpha/beta/gamma: " + ", ".join(
            f"{k} {fmt(pooled[k])} (paper {PAPER[k]:.2f})" for k in ("alpha", "beta", "gamma")))
    if args.json:
        write_json(args.json, dict(summary=summ, rows=rows))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
