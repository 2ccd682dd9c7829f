"""``oac-drake primitives``: early cognitive vision on a scenario's stereo pair (paper E §2).

Renders the stereo pair of the scenario, extracts 2D and 3D multi-modal primitives, writes
overlay PNGs, a PLY of the 3D primitives, a Meshcat HTML page and a JSON report with counts,
timing and accuracy against the simulator's ground truth (every perception geometry of the
scene as a mesh: objects, table, robot).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from oac_drake.errors import InputError


def run_primitives(scenario_path: str, out_dir: str | None = None, repeat: int = 3,
                   html: bool = True, params2d=None, params3d=None,
                   figure: str | None = None, parallel: bool = False) -> dict:
    """Run the front end on a scenario; returns the JSON-ready report (SI units).

    With ``out_dir`` the PNG overlays, the ``.ply`` and (if ``html``) the Meshcat HTML are
    written there.
    """
    from oac_drake.perception.evaluation import SceneSurfaces, evaluate_primitives_3d
    from oac_drake.perception.io import draw_primitives_2d, save_primitives_ply
    from oac_drake.perception.stereo import extract_primitives_3d
    from oac_drake.scenario import load_scenario
    from oac_drake.station.snapshot import station_snapshot
    from oac_drake.systems.stereo_primitives import draw_primitives_3d

    if int(repeat) < 1:
        raise InputError(f"--repeat: expected >= 1, got {repeat}")
    scenario = load_scenario(scenario_path)
    meshcat = None
    if html and out_dir is not None:
        from pydrake.geometry import Meshcat
        meshcat = Meshcat()
    t0 = time.perf_counter()
    snap = station_snapshot(scenario, settle=0.0, meshcat=meshcat)   # the scene as placed
    t_build = time.perf_counter() - t0
    left_rgb, right_rgb = snap.left_rgb, snap.right_rgb
    stereo = snap.stereo
    times, cpu = [], []
    for _ in range(int(repeat)):
        t0, c0 = time.perf_counter(), time.process_time()
        L, R, P = extract_primitives_3d(left_rgb, right_rgb, stereo, params2d, params3d,
                                        parallel=parallel)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    from scipy.spatial import cKDTree

    surfaces = SceneSurfaces(snap.ground_truth().scene_meshes_W(snap.context))   # evaluation
    spacing = (cKDTree(L.x).query(L.x, k=2)[0][:, 1] if len(L) > 1 else np.zeros(0))
    ev = evaluate_primitives_3d(P, surfaces)
    _, depth = stereo.left.project(P.X) if len(P) else (None, np.zeros(0))
    in_range = (depth >= 0.6) & (depth <= 1.0)
    err = ev["position_error_m"]
    report = {
        "scenario": str(scenario_path),
        "image_size": [int(stereo.left.width), int(stereo.left.height)],
        "num_primitives_2d_left": len(L),
        "num_primitives_2d_right": len(R),
        "num_primitives_3d": len(P),
        "seconds_per_frame": float(np.median(times)),
        "frames_per_second": float(1.0 / max(np.median(times), 1e-9)),
        "cpu_seconds_per_frame": float(np.median(cpu)),
        "seconds_build_station_and_render": float(t_build),
        "median_position_error_m": ev["median_position_error_m"],
        "p90_position_error_m": ev["p90_position_error_m"],
        "fraction_within_5mm": ev["fraction_within_5mm"],
        "median_orientation_error_deg": ev["median_orientation_error_deg"],
        "fraction_on_feature_edges": ev["fraction_on_feature_edges"],
        "median_depth_m": float(np.median(depth)) if len(P) else float("nan"),
        "fraction_depth_0p6_to_1p0m": float(np.mean(in_range)) if len(P) else 0.0,
        "median_position_error_m_depth_0p6_to_1p0m":
            float(np.median(err[in_range])) if np.any(in_range) else float("nan"),
        "fraction_within_5mm_depth_0p6_to_1p0m":
            float(np.mean(err[in_range] <= 0.005)) if np.any(in_range) else 0.0,
        "mean_confidence": float(np.mean(P.confidence)) if len(P) else 0.0,
        # the paper's qualitative claims, quantified: sparse, non-overlapping, on contours
        "pixels_per_primitive_2d": float(stereo.left.width * stereo.left.height / max(len(L), 1)),
        "min_spacing_px_2d": float(spacing.min()) if len(spacing) else float("nan"),
        "median_spacing_px_2d": float(np.median(spacing)) if len(spacing) else float("nan"),
        "patch_size_px": float(np.median(L.size)) if len(L) else float("nan"),
    }
    if out_dir is not None:
        import cv2

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        matched = np.zeros(len(L), bool)
        if len(P) and len(L):
            uv, _ = stereo.left.project(P.X)
            d, k = cKDTree(L.x).query(uv)
            matched[k[d < 0.5]] = True
        for name, img, prims, hl in (("left", left_rgb, L, matched), ("right", right_rgb, R, None)):
            ov = draw_primitives_2d(img, prims, highlight=hl)
            cv2.imwrite(str(out / f"primitives_2d_{name}.png"), ov[:, :, ::-1])
        save_primitives_ply(out / "primitives_3d_W.ply", P)
        files = ["primitives_2d_left.png", "primitives_2d_right.png", "primitives_3d_W.ply"]
        if meshcat is not None:
            draw_primitives_3d(meshcat, P, "/primitives")
            (out / "primitives_3d.html").write_text(meshcat.StaticHtml())
            files.append("primitives_3d.html")
        report["files"] = files
    if figure is not None:
        from oac_drake.perception.figures import overview_figure
        overview_figure(figure, left_rgb, L, P, stereo, err, crop=(150, 60, 620, 420))
    return report


def _handler(args) -> int:
    report = run_primitives(args.scenario, args.out, repeat=args.repeat, html=not args.no_html,
                            figure=args.figure, parallel=args.parallel)
    text = json.dumps(report, indent=2)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text + "\n")
    print(f"2D primitives: left {report['num_primitives_2d_left']}, right "
          f"{report['num_primitives_2d_right']}; 3D primitives: {report['num_primitives_3d']}")
    print(f"time per stereo pair: {report['seconds_per_frame'] * 1e3:.1f} ms wall "
          f"({report['frames_per_second']:.1f} pairs/s), "
          f"{report['cpu_seconds_per_frame'] * 1e3:.1f} ms CPU (all threads)")
    print(f"3D position error: median {report['median_position_error_m'] * 1e3:.2f} mm, "
          f"p90 {report['p90_position_error_m'] * 1e3:.2f} mm, within 5 mm "
          f"{100 * report['fraction_within_5mm']:.1f}%; orientation error median "
          f"{report['median_orientation_error_deg']:.1f} deg")
    print(f"outputs in {args.out}" + (f", JSON {args.json}" if args.json else ""))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "primitives", help="2D/3D multi-modal primitives of a scenario's stereo pair (paper E §2)",
        description="Render the scenario's stereo pair, extract 2D and 3D primitives, write "
                    "overlay PNGs, a PLY, a Meshcat HTML and a JSON report with accuracy "
                    "against the simulator's ground truth.")
    p.add_argument("--scenario", required=True, help="scenario YAML (e.g. scenarios/default.yaml)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--json", help="write the report as JSON to this file")
    p.add_argument("--repeat", type=int, default=3,
                   help="extractions to time (median reported; default 3)")
    p.add_argument("--no-html", action="store_true", help="skip the Meshcat HTML")
    p.add_argument("--parallel", action="store_true",
                   help="extract the two images' primitives in two threads")
    p.add_argument("--figure", help="also write a 4-panel summary PNG (as in docs/perception.md)")
    p.set_defaults(func=_handler)
