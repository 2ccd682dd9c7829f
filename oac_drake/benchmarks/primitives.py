"""Benchmark: early cognitive vision front end (paper E §2) on the default and complex scenes.

For each scenario: 2D/3D primitive counts, time per 640×480 stereo pair (wall clock and process
CPU time, median of the repeats), and accuracy against the simulator's ground truth (distance of
each 3D primitive to the nearest scene surface, orientation vs. the true edge / surface
tangent). Paper E gives no numbers for its front end, only qualitative claims (sparse,
non-overlapping primitives on contours, Fig. 1); the goals here are the issue's: ≥ 10 pairs/s on
2 cores, median 3D error ≤ 3 mm at 0.6–1.0 m, ≥ 90 % within 5 mm.

Run: ``oac-drake bench primitives [--quick] [--json OUT]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from oac_drake.resources import scenario_path

SCENARIOS = ["default", "complex_clutter"]


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench primitives", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", help="write results as JSON")
    ap.add_argument("--quick", action="store_true", help="default scenario only, 3 repeats")
    ap.add_argument("--repeat", type=int, default=None, help="timed extractions per scenario")
    ap.add_argument("--out", help="also write overlays/PLY/HTML per scenario under this dir")
    ap.add_argument("--parallel", action="store_true",
                    help="left and right images in two threads (faster on idle cores)")
    args = ap.parse_args(argv)
    from tqdm import tqdm

    from oac_drake.commands.primitives import run_primitives

    np.random.seed(0)  # the pipeline is deterministic; fixed anyway
    scen = SCENARIOS[:1] if args.quick else SCENARIOS
    repeat = args.repeat or (3 if args.quick else 10)
    results = []
    for sc in tqdm(scen, desc="scenarios", file=sys.stderr):
        path = scenario_path(sc)
        out = None if args.out is None else str(Path(args.out) / path.stem)
        r = run_primitives(str(path), out, repeat=repeat, html=out is not None,
                           parallel=args.parallel)
        r["scenario"] = sc
        results.append(r)
    goals = {"frames_per_second": 10.0, "median_position_error_m": 0.003,
             "fraction_within_5mm": 0.90}
    print("\nEarly cognitive vision (paper E §2.1): primitives of a 640x480 stereo pair")
    print("paper (qualitative, Fig. 1): sparse, non-overlapping primitives on contours; "
          "3D primitives from stereo correspondences")
    hdr = f"{'scenario':<22}{'2D L':>6}{'3D':>6}{'pairs/s':>9}{'CPU ms':>8}{'1/CPU':>7}{'med mm':>8}" \
          f"{'p90 mm':>8}{'<5mm %':>8}{'ori deg':>8}{'on edges %':>11}"
    print(hdr)
    print("-" * len(hdr))
    for r in results:
        print(f"{Path(r['scenario']).stem:<22}{r['num_primitives_2d_left']:>6}"
              f"{r['num_primitives_3d']:>6}{r['frames_per_second']:>9.1f}"
              f"{r['cpu_seconds_per_frame'] * 1e3:>8.0f}"
              f"{1.0 / max(r['cpu_seconds_per_frame'], 1e-9):>7.1f}"
              f"{r['median_position_error_m'] * 1e3:>8.2f}{r['p90_position_error_m'] * 1e3:>8.2f}"
              f"{100 * r['fraction_within_5mm']:>8.1f}{r['median_orientation_error_deg']:>8.1f}"
              f"{100 * r['fraction_on_feature_edges']:>11.1f}")
    print(f"{'goal (issue 3)':<22}{'':>6}{'':>6}{'>= 10':>9}{'':>8}{'':>7}{'<= 3':>8}{'':>8}"
          f"{'>= 90':>8}")
    for r in results:
        print(f"{Path(r['scenario']).stem}: paper 'sparse, non-overlapping, on contours' -> "
              f"one 2D primitive per {r['pixels_per_primitive_2d']:.0f} px, spacing min "
              f"{r['min_spacing_px_2d']:.1f} / median {r['median_spacing_px_2d']:.1f} px "
              f"(patch ρ = {r['patch_size_px']:.0f} px), "
              f"{100 * r['fraction_on_feature_edges']:.0f}% of 3D primitives within 5 mm of a "
              f"true mesh edge, {100 * r['fraction_within_5mm']:.0f}% within 5 mm of a surface")
    print("pairs/s is wall clock on a CPU shared with other jobs (pessimistic); CPU ms is "
          "process CPU time (all threads), 1/CPU the rate one free core would give")
    report = {"benchmark": "primitives", "paper": "E §2.1 (qualitative: sparse, "
              "non-overlapping, on contours)", "goals": goals, "seed": 0,
              "repeat": repeat, "results": results}
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
