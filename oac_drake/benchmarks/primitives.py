"""Benchmark: early cognitive vision front end (paper E §2) on jittered default and complex
scenes.

For each scene: 2D/3D primitive counts, time per 640×480 stereo pair (wall clock and process
CPU time, median of the repeats), and accuracy against the simulator's ground truth in two ways:

* **nearest surface** (as before): distance of each 3D primitive to the nearest scene surface,
  and the fraction within 5 mm — a primitive in the middle of a face scores 0 mm;
* **true feature edges**: distance to the nearest crease (faces meeting at > 30°) or silhouette
  (occluding contour seen by the left camera) of the meshes, the fraction of primitives within
  5 mm of one, the orientation error against that edge, and the recall of the visible true
  edges (:func:`oac_drake.perception.evaluation.evaluate_feature_edges`). This is what the
  paper says primitives are: descriptors of edges.

Scenes: ``default`` and ``complex_clutter`` with every object moved by up to ±2 cm and turned
by up to ±20° (scene i of the run from ``SeedSequence([seed, i])``), ``--scenes`` of each. The
front end's parameters were chosen on the two scenes as written (development); the default
seed 1000 gives scenes no tuning saw. Each scene is one task of the sweep; timings are measured
inside the task, so with ``--workers 2`` two extractions share the 2 cores.

Paper E gives no numbers for its front end, only qualitative claims (sparse, non-overlapping
primitives on contours, Fig. 1); the goals here are the issue's: ≥ 10 pairs/s on 2 cores,
median 3D error ≤ 3 mm at 0.6–1.0 m, ≥ 90 % within 5 mm.

    oac-drake bench primitives [--quick] [--scenes N] [--seed S] [--workers N] [--json OUT]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments, jittered_scenario

SCENARIOS = ["default", "complex_clutter"]
GOALS = {"frames_per_second": 10.0, "median_position_error_m": 0.003,
         "fraction_within_5mm": 0.90}
KEYS = ("num_primitives_2d_left", "num_primitives_3d", "frames_per_second",
        "cpu_seconds_per_frame", "median_position_error_m", "p90_position_error_m",
        "fraction_within_5mm", "median_orientation_error_deg", "fraction_on_feature_edges",
        "fraction_within_5mm_of_true_edge", "median_true_edge_distance_m",
        "median_true_edge_orientation_error_deg", "fraction_of_edge_primitives_on_silhouettes",
        "visible_true_edge_recall", "median_position_error_m_depth_0p6_to_1p0m",
        "fraction_within_5mm_depth_0p6_to_1p0m", "pixels_per_primitive_2d",
        "min_spacing_px_2d", "median_spacing_px_2d", "patch_size_px")
TIMING_KEYS = ("frames_per_second", "cpu_seconds_per_frame", "seconds_per_frame",
               "seconds_build_station_and_render")


def primitives_task(task: dict) -> dict:
    """Task of the sweep: the front end on one scene (``task``: scenario, index, scene_yaml,
    repeat, parallel) → its report (:func:`oac_drake.commands.primitives.run_primitives`)."""
    from oac_drake.commands.primitives import run_primitives

    with tempfile.TemporaryDirectory(prefix="oac_bench_primitives_") as d:
        path = Path(d) / f"{task['scenario']}_{task['index']}.yaml"
        path.write_text(task["scene_yaml"])
        r = run_primitives(str(path), None, repeat=task["repeat"], html=False,
                           parallel=task["parallel"])
    r["scenario"] = task["scenario"]
    r["index"] = task["index"]
    r["scene_yaml"] = task["scene_yaml"]
    return r


def summarise(rows: list[dict]) -> dict:
    out = {}
    for sc in dict.fromkeys(r["scenario"] for r in rows):
        rs = [r for r in rows if r["scenario"] == sc]
        agg = {}
        for k in KEYS:
            v = [r[k] for r in rs if r.get(k) is not None]
            agg[k] = float(np.mean(v)) if v else None
        agg["scenes"] = len(rs)
        out[sc] = agg
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench primitives", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one default scene, 3 repeats")
    ap.add_argument("--scenes", type=int, default=3, help="jittered scenes per scenario")
    ap.add_argument("--repeat", type=int, default=None, help="timed extractions per scene")
    ap.add_argument("--parallel", action="store_true",
                    help="left and right images in two threads (faster on idle cores)")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    run = Run("primitives", argv, args)
    from oac_drake.sweep import run_tasks, sweep_options, task_rng

    scen = SCENARIOS[:1] if args.quick else SCENARIOS
    n = 1 if args.quick else args.scenes
    repeat = args.repeat or (3 if args.quick else 10)
    tasks, k = [], 0
    for sc in scen:
        for _ in range(n):
            text = jittered_scenario(sc, task_rng(args.seed, k), 0.02, random_yaw=False,
                                     yaw_jitter_deg=20.0)
            tasks.append(dict(scenario=sc, index=k, scene_yaml=text, repeat=repeat,
                              parallel=args.parallel))
            k += 1
    rows = run_tasks(primitives_task, tasks, desc="primitives scenes", **sweep_options(args))
    run.record_sweep("scenes")
    summ = summarise(rows)
    print("\nEarly cognitive vision (paper E §2.1): primitives of a 640x480 stereo pair, mean "
          f"over {n} jittered scene(s) per scenario (seed {args.seed})")
    print("paper (qualitative, Fig. 1): sparse, non-overlapping primitives on contours; "
          "no figures to compare")
    hdr = (f"{'scenario':<18}{'2D L':>6}{'3D':>6}{'pairs/s':>8}{'med mm':>7}{'<5mm surf':>10}"
           f"{'<5mm edge':>10}{'edge ori°':>10}{'on silh.':>9}{'edge recall':>12}")
    print(hdr)
    print("-" * len(hdr))

    def f(v, scale=1.0, p=1):
        return "-" if v is None else f"{scale * v:.{p}f}"

    for sc, a in summ.items():
        print(f"{sc:<18}{a['num_primitives_2d_left']:>6.0f}{a['num_primitives_3d']:>6.0f}"
              f"{a['frames_per_second']:>8.1f}{f(a['median_position_error_m'], 1e3, 2):>7}"
              f"{f(a['fraction_within_5mm'], 100):>10}"
              f"{f(a['fraction_within_5mm_of_true_edge'], 100):>10}"
              f"{f(a['median_true_edge_orientation_error_deg']):>10}"
              f"{f(a['fraction_of_edge_primitives_on_silhouettes'], 100):>9}"
              f"{f(a['visible_true_edge_recall'], 100):>12}")
    print("<5mm surf = within 5 mm of the nearest surface (anywhere on it); <5mm edge = within "
          "5 mm of a true crease or silhouette; edge recall = visible true edges within 5 mm of "
          f"a primitive. Timings with {sweep_options(args)['workers']} worker(s) on a shared "
          "CPU.")
    run.finish({"paper": "E §2.1 (qualitative: sparse, non-overlapping, on contours)",
                "goals": GOALS, "repeat": repeat, "scenes_per_scenario": n,
                "summary": summ, "results": rows},
               seeds=[[args.seed, t["index"]] for t in tasks])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published primitives result (means over the jittered scenes)."""
    def f(v, scale=1.0, p=1):
        return "–" if v is None else f"{scale * v:.{p}f}"

    lines = ["| scenario (scenes) | 2D / 3D primitives | pairs/s | median error to nearest "
             "surface | within 5 mm of a surface | within 5 mm of a true edge (crease or "
             "silhouette) | orientation error vs true edge | visible true edges recalled |",
             "|---|---|---|---|---|---|---|---|"]
    for sc, a in result["summary"].items():
        lines.append(
            f"| {sc} ({a['scenes']}) | {a['num_primitives_2d_left']:.0f} / "
            f"{a['num_primitives_3d']:.0f} | {a['frames_per_second']:.1f} | "
            f"{f(a['median_position_error_m'], 1e3, 2)} mm | "
            f"{f(a['fraction_within_5mm'], 100)} % | "
            f"{f(a['fraction_within_5mm_of_true_edge'], 100)} % | "
            f"{f(a['median_true_edge_orientation_error_deg'])}° | "
            f"{f(a['visible_true_edge_recall'], 100)} % |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
