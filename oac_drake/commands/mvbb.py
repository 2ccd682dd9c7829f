"""``oac-drake mvbb`` and ``oac-drake grasp-boxes`` (paper C: MVBB decomposition, box grasps).

    oac-drake mvbb FILE [--gain 0.9] [--min-points 5] [--json OUT] [--html OUT]
    oac-drake grasp-boxes [FILE] [--object NAME] [--gain 0.9] [--simulate] [--json OUT]
                          [--format json|ros-yaml|matrix-json]

FILE is a mesh (.obj .ply .stl .off .glb .gltf: its vertices, read through the station's mesh
import) or a point cloud (.ply .pcd .npy .xyz .txt .pts .csv), in the file's units times --scale.
``grasp-boxes`` writes its grasps to ``OUT/grasps.json`` (or ``.yaml``) as position + quaternion
with the order stated (docs/formats.md). Exit code 0 when it did its job (a decomposition; for
grasp-boxes its hypotheses, and with --simulate at least one succeeding in physics), 3 when it
ran but did not, 1 on bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from oac_drake.errors import InputError


def register(subparsers) -> None:
    from oac_drake.commands._common import HelpFormatter, add_common_arguments
    from oac_drake.grasping.grasp_io import add_grasp_format_arguments

    p = subparsers.add_parser("mvbb", help="MVBB fit-and-split decomposition of a point/mesh file "
                                           "(paper C)", formatter_class=HelpFormatter,
                              description="Minimum-volume bounding boxes and the fit-and-split "
                                          "decomposition of paper C on a mesh or point cloud.")
    p.add_argument("file", help="mesh (.obj .ply .stl .off .glb .gltf: vertices) or point cloud "
                                "(.ply .pcd .npy .xyz .txt .pts .csv)")
    _common(p)
    p.add_argument("--html", metavar="OUT", help="write a Meshcat HTML page of points and boxes")
    add_common_arguments(p, "mvbb")
    p.set_defaults(func=_mvbb)

    g = subparsers.add_parser("grasp-boxes", help="box grasp hypotheses with quality (paper C "
                                                  "§VI); --simulate tries them in Drake",
                              formatter_class=HelpFormatter,
                              description="Box grasp hypotheses of paper C (12 per box face pair "
                                          "set, quality ε and wrench-space volume) on a mesh, a "
                                          "point cloud or a built-in object; --simulate tries "
                                          "them with a free-floating PG 70 in Drake.")
    g.add_argument("file", nargs="?", help="points/mesh file (optional with --object)")
    g.add_argument("--object", metavar="NAME", help="a built-in object (oac_drake.objects); its "
                   "surface is sampled if FILE is not given, and it is the body simulated")
    g.add_argument("--surface", choices=("visual", "collision"), default="visual",
                   help="with --object and no FILE: sample the visual surface (what a camera "
                        "sees) or the collision surface Drake simulates")
    _common(g)
    g.add_argument("--table-z", type=float, default=None,
                   help="height of the supporting table in the file's frame (default: none; "
                        "0 with --object or a mesh resting on z=0 when simulating)")
    g.add_argument("--simulate", action="store_true",
                   help="execute the valid hypotheses with the PG 70 in Drake (approach, close, "
                        "lift, shake) and report each outcome")
    g.add_argument("--max-sim", type=int, default=None,
                   help="simulate only the N best valid hypotheses (default: every valid one)")
    g.add_argument("--top", type=int, default=10, help="hypotheses to print")
    g.add_argument("--html", metavar="OUT", help="write a Meshcat HTML page of the points, the "
                   "boxes and the three best grasps")
    add_grasp_format_arguments(g)
    from oac_drake.sweep import add_sweep_arguments

    add_sweep_arguments(g)
    add_common_arguments(g, "grasp-boxes")
    g.set_defaults(func=_grasp_boxes)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gain", type=float, default=0.90,
                   help="gain threshold t of Eq. 2: split only if Theta* < t (paper 0.90-0.98)")
    p.add_argument("--min-points", type=int, default=5, help="minimum points per box (paper: 5 "
                   "for models, 20 for stereo data)")
    p.add_argument("--grid", type=int, default=3, help="MVBB direction grid (paper: 3)")
    p.add_argument("--samples", type=int, default=200, help="MVBB sample size (paper: 200)")
    p.add_argument("--scale", type=float, default=1.0,
                   help="multiply the file's coordinates by this (e.g. 0.001 for millimetres)")


def _decompose(points, args):
    from oac_drake.grasping.fit_split import fit_and_split

    t0 = time.perf_counter()
    tree = fit_and_split(points, gain=args.gain, min_points=args.min_points, grid=args.grid,
                         samples=args.samples, seed=args.seed)
    return tree, time.perf_counter() - t0


def _tree_json(points, tree, seconds) -> dict:
    d = {"num_points": int(len(points)), "seconds": float(seconds)}
    d.update(tree.as_dict())
    d["num_leaves"] = int(tree.num_leaves)
    return d


def _print_tree(points, tree, seconds) -> None:
    r = tree.root
    print(f"{len(points)} points, {tree.num_leaves} leaf boxes ({tree.num_nodes} nodes) "
          f"in {seconds:.3f} s")
    print(f"root: extent {r.extent.round(5).tolist()} volume {r.volume:.6g}")
    for k, b in enumerate(tree.leaf_boxes()):
        print(f"  leaf {k}: {b.num_points:6d} pts  extent {b.extent.round(5).tolist()}  "
              f"centre {b.center.round(5).tolist()}")


def _mvbb(args) -> int:
    from oac_drake.geometry.pointcloud_io import load_points

    from oac_drake.commands._common import finish

    points = load_points(args.file, args.scale)
    tree, seconds = _decompose(points, args)
    if not args.quiet:
        _print_tree(points, tree, seconds)
    if args.html:
        write_html(args.html, points, tree)
    return finish(args, _tree_json(points, tree, seconds), ok=tree.num_leaves > 0,
                  reason="no box")


def write_html(path, points, tree, hyps=None) -> Path:
    """Meshcat static HTML: the points, the transparent leaf boxes, the best grasps."""
    import numpy as np
    from pydrake.geometry import Meshcat, Rgba
    from pydrake.perception import PointCloud

    from oac_drake.systems.mvbb_planner import draw_box_tree, draw_grasps

    meshcat = Meshcat()
    pc = PointCloud(len(points))
    pc.mutable_xyzs()[:] = np.asarray(points, np.float32).T
    size = max(float(np.ptp(points, axis=0).max()) / 300.0, 1e-4)
    meshcat.SetObject("mvbb/points", pc, size, Rgba(0.2, 0.2, 0.2, 1))
    draw_box_tree(meshcat, tree)
    if hyps is not None:
        draw_grasps(meshcat, hyps)
    c = np.asarray(points).mean(axis=0)
    r = max(float(np.ptp(points, axis=0).max()), 1e-3)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetCameraPose(c + r * np.array([2.2, -2.2, 1.6]), c)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(meshcat.StaticHtml())
    print(f"wrote {out}")
    return out


def _grasp_boxes(args) -> int:
    import numpy as np

    from oac_drake.grasping.box_grasps import REASONS, STRATEGY_NAMES, box_grasp_hypotheses

    spec = None
    X_WO = np.eye(4)
    table_z = args.table_z
    if args.object:
        from oac_drake.objects import get_object

        spec = get_object(args.object)
    if args.file:
        from oac_drake.geometry.pointcloud_io import load_geometry

        geom = load_geometry(args.file, args.scale)
        points = geom.points
        if spec is None and args.simulate:
            if not geom.is_mesh:
                raise InputError(f"{args.file}: --simulate needs a mesh file or --object NAME "
                                 "to know the body to simulate (a point cloud has no surface)")
            from oac_drake.objects import mesh_object_spec

            spec = mesh_object_spec(Path(args.file).stem, args.file, scale=args.scale)
            zmin = float(points[:, 2].min())
            X_WO[2, 3] = -zmin  # rest the mesh on the table
            points = points - [0.0, 0.0, zmin]
    elif spec is not None:
        from oac_drake.grasping.shapes import object_surface_points

        points = object_surface_points(args.object, 2000, seed=args.seed,
                                       physical=args.surface == "collision")
    else:
        raise InputError("grasp-boxes: give a FILE or --object NAME")
    if table_z is None and (spec is not None):
        table_z = 0.0
    tree, seconds = _decompose(points, args)
    _print_tree(points, tree, seconds)
    t0 = time.perf_counter()
    hyps = box_grasp_hypotheses(points, tree, table_z=table_z, seed=args.seed)
    t_h = time.perf_counter() - t0
    nv = int(hyps.valid.sum())
    print(f"{len(hyps)} hypotheses ({12 * tree.num_leaves} faces x strategies), {nv} valid, "
          f"{int(hyps.force_closure.sum())} force closure; {t_h:.2f} s")
    print(" rank  box face close strategy  width    epsilon   volume     reason")
    for i in range(min(args.top, len(hyps))):
        print(f" {i:4d} {hyps.box[i]:4d} {hyps.face[i]:4d} {hyps.closing_axis[i]:5d} "
              f"{STRATEGY_NAMES[hyps.strategy[i]]:8s} {hyps.width[i]:.4f}  {hyps.epsilon[i]:.5f}  "
              f"{hyps.volume[i]:.3e}  {REASONS[hyps.reason[i]]}")
    data = _tree_json(points, tree, seconds)
    data["hypotheses"] = hyps.as_dicts()
    if args.simulate:
        from oac_drake.station.physics_sweep import simulate_grasps

        idx = np.flatnonzero(hyps.valid)
        if args.max_sim is not None:
            idx = idx[:max(0, args.max_sim)]
        results = simulate_grasps(spec, hyps.X_WG[idx], hyps.opening[idx], X_WO,
                                  workers=args.workers, address=args.address,
                                  progress=not args.quiet)
        for i, r in zip(idx, results):
            data["hypotheses"][i]["physics"] = r.as_dict()
            print(f"  rank {i}: {'SUCCESS' if r.success else 'fail   '} {r.reason}; lift "
                  f"{r.lift_achieved * 100:.1f} cm, width {r.final_width * 1000:.1f} mm, "
                  f"{r.wall_seconds:.2f} s wall")
        if results:
            print(f"physics: {sum(r.success for r in results)}/{len(results)} succeeded")
    from oac_drake.commands._common import finish
    from oac_drake.grasping.grasp_io import grasps_from_box_hypotheses, write_grasps

    gp = write_grasps(Path(args.out) / "grasps", grasps_from_box_hypotheses(hyps, args.frame_id),
                      args.format, args.quaternion_order)
    data["grasps_file"] = str(gp)
    if args.html:
        write_html(args.html, points, tree, hyps)
    if args.simulate:
        n_ok = sum(1 for h in data["hypotheses"] if h.get("physics", {}).get("success"))
        return finish(args, data, ok=n_ok > 0, reason="no simulated grasp succeeded")
    return finish(args, data, ok=len(hyps) > 0, reason="no grasp hypothesis")
