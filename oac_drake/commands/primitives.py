"""``oac-drake primitives``: early cognitive vision on a stereo pair (paper E §2).

Three sources of a stereo pair::

    oac-drake primitives --scenario default [--save-stereo]     # rendered by the station
    oac-drake primitives --stereo DIR                           # DIR/left.png right.png stereo.yaml
    oac-drake primitives --left L.png --right R.png --calib stereo.yaml [--calib more.yml]

Extracts 2D and 3D multi-modal primitives and writes to ``--out``: overlay PNGs, the 3D
primitives as a PLY that keeps every attribute (``primitives_3d_F.ply``, F the frame), a segment
PLY for viewers, an oac-drake model file (``primitives_3d_F.npz``, :mod:`oac_drake.modelio`),
the 2D primitives (``primitives_2d_left.npz``), a Meshcat HTML page and, with ``--json``, the
report: counts, timing and (for a scenario) accuracy against the simulator's ground truth (every
perception geometry of the scene as a mesh: objects, table, robot). Calibration files are
OpenCV's (:mod:`oac_drake.perception.stereo_files`); distortion is honoured. ``--save-stereo``
writes the rendered pair as such files (``OUT/stereo``), which ``--stereo`` reads back.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from oac_drake.commands._common import add_common_arguments, add_serve_argument, finish, say
from oac_drake.errors import InputError


def run_primitives(scenario_path: str, out_dir: str | None = None, repeat: int = 3,
                   html: bool = True, params2d=None, params3d=None,
                   figure: str | None = None, parallel: bool = False,
                   save_stereo: bool = False, meshcat=None) -> dict:
    """Run the front end on a scenario; returns the JSON-ready report (SI units).

    With ``out_dir`` the PNG overlays, the PLY/npz files and (if ``html``) the Meshcat HTML are
    written there; ``save_stereo`` also writes the rendered pair, its calibration and the RGBD
    depth as stereo files in ``out_dir/stereo`` (:func:`write_stereo_files`). ``meshcat``: the
    ``Meshcat`` to draw in (default: a new one when ``html``).
    """
    from oac_drake.perception.evaluation import (SceneSurfaces, evaluate_feature_edges,
                                                 evaluate_primitives_3d)
    from oac_drake.perception.io import draw_primitives_2d, save_primitives_ply
    from oac_drake.perception.stereo import extract_primitives_3d
    from oac_drake.scenario import load_scenario
    from oac_drake.station.snapshot import station_snapshot
    from oac_drake.systems.stereo_primitives import draw_primitives_3d

    if int(repeat) < 1:
        raise InputError(f"--repeat: expected >= 1, got {repeat}")
    scenario = load_scenario(scenario_path)
    if meshcat is None and html and out_dir is not None:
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

    meshes = snap.ground_truth().scene_meshes_W(snap.context)                 # evaluation
    surfaces = SceneSurfaces(meshes)
    spacing = (cKDTree(L.x).query(L.x, k=2)[0][:, 1] if len(L) > 1 else np.zeros(0))
    ev = evaluate_primitives_3d(P, surfaces)
    edges = evaluate_feature_edges(P, meshes, stereo.left)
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
        # against the true feature edges (creases > 30° and silhouettes seen by the left camera)
        "fraction_within_5mm_of_true_edge": edges["fraction_within_5mm_of_true_edge"],
        "median_true_edge_distance_m": edges["median_true_edge_distance_m"],
        "median_true_edge_orientation_error_deg":
            edges["median_true_edge_orientation_error_deg"],
        "fraction_of_edge_primitives_on_silhouettes":
            edges["fraction_of_edge_primitives_on_silhouettes"],
        "visible_true_edge_recall": edges["visible_edge_recall"],
        "num_visible_true_edge_samples": edges["num_visible_edge_samples"],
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
        matched = _matched_left(L, P, stereo)
        report["files"] = write_outputs(out_dir, left_rgb, right_rgb, L, R, P, matched,
                                        meshcat if html else None)
        if save_stereo:
            from oac_drake.perception.stereo_files import write_stereo_files

            paths = write_stereo_files(Path(out_dir) / "stereo", left_rgb, right_rgb, stereo,
                                       depth=snap.depth, depth_camera=snap.rgbd)
            report["files"] += [str(Path("stereo") / Path(v).name) for v in paths.values()]
    if figure is not None:
        from oac_drake.perception.figures import overview_figure

        fig = overview_figure(left_rgb, L, P, stereo, err, crop=(150, 60, 620, 420))
        Path(figure).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(figure, dpi=80)
    return report


def _matched_left(L, P, stereo) -> np.ndarray:
    """Left 2D primitives that a 3D primitive projects onto (within 0.5 px)."""
    from scipy.spatial import cKDTree

    matched = np.zeros(len(L), bool)
    if len(P) and len(L):
        uv, _ = stereo.left.project(P.X)
        d, k = cKDTree(L.x).query(uv)
        matched[k[d < 0.5]] = True
    return matched


def write_outputs(out_dir, left_rgb, right_rgb, L, R, P, matched=None, meshcat=None) -> list:
    """Overlays, PLY (full and segments), model npz, 2D npz and (with ``meshcat``) the HTML;
    returns the file names written in ``out_dir``."""
    import cv2

    from oac_drake.modelio import save_primitives
    from oac_drake.perception.io import (draw_primitives_2d, save_primitives_npz,
                                         save_primitives_ply)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, img, prims, hl in (("left", left_rgb, L, matched), ("right", right_rgb, R, None)):
        ov = draw_primitives_2d(img, prims, highlight=hl)
        cv2.imwrite(str(out / f"primitives_2d_{name}.png"), ov[:, :, ::-1])
        save_primitives_npz(out / f"primitives_2d_{name}.npz", prims)
        files += [f"primitives_2d_{name}.png", f"primitives_2d_{name}.npz"]
    stem = f"primitives_3d_{P.frame}"
    save_primitives_ply(out / f"{stem}.ply", P)
    save_primitives_ply(out / f"{stem}_segments.ply", P, segments=True)
    save_primitives(out / f"{stem}.npz", P, meta={"what": "3D primitives of a stereo pair"})
    files += [f"{stem}.ply", f"{stem}_segments.ply", f"{stem}.npz"]
    if meshcat is not None:
        draw_in_meshcat(meshcat, P)
        (out / "primitives_3d.html").write_text(meshcat.StaticHtml())
        files.append("primitives_3d.html")
    return files


#: how a camera frame (OpenCV: +x right, +y down, +z forward) is shown in Meshcat's z-up world
#: when there is no world pose: x right, the optical axis along +y, image "up" along +z
R_DISPLAY_CAMERA = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def draw_in_meshcat(meshcat, P) -> None:
    """Draw ``P`` under ``/primitives``: in W as they are; in a camera frame (e.g. "L", a
    calibration without ``X_WL``) rotated by :data:`R_DISPLAY_CAMERA`, with Meshcat's camera at
    the stereo camera looking at the primitives, so the page shows what that camera saw."""
    from oac_drake.systems.stereo_primitives import draw_primitives_3d

    if P.frame == "W":
        draw_primitives_3d(meshcat, P, "/primitives")
        return
    X = np.eye(4)
    X[:3, :3] = R_DISPLAY_CAMERA
    draw_primitives_3d(meshcat, P, "/primitives", X_WF=X)
    if len(P):
        target = R_DISPLAY_CAMERA @ np.median(P.X, axis=0)
        meshcat.SetCameraPose(np.zeros(3) - 0.05 * target, target)


def run_primitives_on_files(left, right=None, calib=None, out_dir: str | None = None,
                            rectify: str = "auto", repeat: int = 1, html: bool = True,
                            params2d=None, params3d=None, meshcat=None) -> dict:
    """Run the front end on a stereo pair from files (see
    :func:`oac_drake.perception.stereo_files.load_stereo_pair` for ``left``/``right``/``calib``);
    returns the JSON-ready report. The HTML page (``html``; drawn in ``meshcat`` or a new
    ``Meshcat``) shows the primitives in the calibration's frame: W with ``X_WL``, else the left
    camera's frame L (:func:`draw_in_meshcat`)."""
    from oac_drake.perception.stereo_files import extract_primitives_from_pair, load_stereo_pair

    if int(repeat) < 1:
        raise InputError(f"--repeat: expected >= 1, got {repeat}")
    t0 = time.perf_counter()
    pair = load_stereo_pair(left, right, calib, rectify)
    t_load = time.perf_counter() - t0
    times = []
    for _ in range(int(repeat)):
        t0 = time.perf_counter()
        L, R, P = extract_primitives_from_pair(pair, params2d, params3d)
        times.append(time.perf_counter() - t0)
    stereo = pair.stereo
    _, depth = stereo.left.project(P.X) if len(P) else (None, np.zeros(0))
    report = {
        "input": {"left": str(left), "right": None if right is None else str(right),
                  "calibration": pair.rig.source, "rectify": pair.mode,
                  "distortion": bool(pair.rig.distorted), "frame": P.frame},
        "image_size": [int(stereo.left.width), int(stereo.left.height)],
        "baseline_m": float(pair.rig.baseline),
        "num_primitives_2d_left": len(L),
        "num_primitives_2d_right": len(R),
        "num_primitives_3d": len(P),
        "seconds_per_frame": float(np.median(times)),
        "seconds_load_and_rectify": float(t_load),
        "median_depth_m": float(np.median(depth)) if len(P) else None,
        "mean_confidence": float(np.mean(P.confidence)) if len(P) else None,
    }
    if out_dir is not None:
        if meshcat is None and html:
            from pydrake.geometry import Meshcat

            meshcat = Meshcat()
        report["files"] = write_outputs(out_dir, pair.left_rgb, pair.right_rgb, L, R, P,
                                        _matched_left(L, P, stereo), meshcat)
        if pair.mode != "none":
            import cv2

            for name, img in (("left", pair.left_rgb), ("right", pair.right_rgb)):
                cv2.imwrite(str(Path(out_dir) / f"{pair.mode}_{name}.png"), img[:, :, ::-1])
                report["files"].append(f"{pair.mode}_{name}.png")
    return report


def _handler(args) -> int:
    from oac_drake.commands._common import new_meshcat, serve_meshcat

    if args.left or args.right or args.calib:
        missing = [n for n, v in (("--left", args.left), ("--right", args.right),
                                  ("--calib", args.calib)) if not v]
        if missing:
            raise InputError(f"{', '.join(missing)}: a stereo pair from files needs --left, "
                             "--right and --calib (or --stereo DIR)")
    mc = new_meshcat(args, wanted=not args.no_html)
    html = mc is not None
    if args.scenario:
        report = run_primitives(args.scenario, args.out, repeat=args.repeat, html=html,
                                figure=args.figure, parallel=args.parallel,
                                save_stereo=args.save_stereo, meshcat=mc)
    else:
        if args.save_stereo or args.figure:
            raise InputError("--save-stereo and --figure: only with --scenario (the figure "
                             "shows errors against the simulator's ground truth)")
        if args.stereo:
            report = run_primitives_on_files(args.stereo, None, None, args.out, args.rectify,
                                             args.repeat, html, meshcat=mc)
        else:
            report = run_primitives_on_files(args.left, args.right, args.calib, args.out,
                                             args.rectify, args.repeat, html, meshcat=mc)
    say(args, f"2D primitives: left {report['num_primitives_2d_left']}, right "
              f"{report['num_primitives_2d_right']}; 3D primitives: "
              f"{report['num_primitives_3d']}")
    say(args, f"time per stereo pair: {report['seconds_per_frame'] * 1e3:.1f} ms wall")
    if "median_position_error_m" in report and report["num_primitives_3d"]:
        say(args, f"3D position error: median {report['median_position_error_m'] * 1e3:.2f} mm, "
                  f"p90 {report['p90_position_error_m'] * 1e3:.2f} mm, within 5 mm "
                  f"{100 * report['fraction_within_5mm']:.1f}%; orientation error median "
                  f"{report['median_orientation_error_deg']:.1f} deg")
    say(args, f"outputs in {args.out}")
    rc = finish(args, report, ok=report["num_primitives_3d"] > 0,
                reason="no 3D primitive was reconstructed (no stereo match: check the "
                       "calibration, the image order left/right and --rectify)")
    serve_meshcat(args, mc)
    return rc


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "primitives", help="2D/3D multi-modal primitives of a stereo pair (paper E §2)",
        description="Extract 2D and 3D multi-modal primitives (paper E §2) of a stereo pair: "
                    "rendered from a scenario (with accuracy against the simulator's ground "
                    "truth), or your own images with an OpenCV stereo calibration (K1 D1 K2 D2 "
                    "R T + image size; distortion honoured). Writes overlay PNGs, the 3D "
                    "primitives as PLY (all attributes) and as an oac-drake model file (.npz), a "
                    "Meshcat HTML and, with --json, a report.\n\n"
                    "  oac-drake primitives --scenario default --save-stereo\n"
                    "  oac-drake primitives --stereo out/primitives/stereo\n"
                    "  oac-drake primitives --left L.png --right R.png --calib stereo.yaml")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", help="scenario YAML or built-in name (e.g. default)")
    src.add_argument("--stereo", metavar="DIR",
                     help="directory with left.png, right.png and stereo.yaml (or left.yaml + "
                          "right.yaml ROS camera_info), as --save-stereo writes it")
    src.add_argument("--left", metavar="IMAGE", help="left image (with --right and --calib)")
    p.add_argument("--right", metavar="IMAGE", help="right image")
    p.add_argument("--calib", metavar="FILE", action="append",
                   help="OpenCV FileStorage stereo calibration (stereo.yaml; repeat to merge "
                        "intrinsics.yml + extrinsics.yml), or --calib left.yaml --calib "
                        "right.yaml (ROS camera_info)")
    p.add_argument("--rectify", choices=("auto", "none", "undistort", "stereo"), default="auto",
                   help="files: auto = undistort only if the calibration has distortion; "
                        "undistort = each image onto its own K; stereo = cv2.stereoRectify; "
                        "none = use the images as they are")
    p.add_argument("--repeat", type=int, default=3,
                   help="extractions to time (the median is reported)")
    p.add_argument("--no-html", action="store_true", help="skip the Meshcat HTML")
    add_serve_argument(p)
    p.add_argument("--parallel", action="store_true",
                   help="scenario: extract the two images' primitives in two threads")
    p.add_argument("--save-stereo", action="store_true",
                   help="scenario: also write the rendered pair as stereo files in OUT/stereo "
                        "(left/right.png, stereo.yaml, left/right.yaml, depth.png/.npy)")
    p.add_argument("--figure", help="scenario: also write a 4-panel summary PNG "
                                    "(as in docs/perception.md)")
    add_common_arguments(p, "primitives")
    p.set_defaults(func=_handler)
