"""Benchmark of paper C (MVBB decomposition for grasping): Table I, MVBB vs trimesh, Table III,
and the physics success of the best box grasp per shipped object vs random antipodal grasps.

    oac-drake bench mvbb [--quick] [--json OUT] [--figure PNG] [--no-physics]

Seeded (seed 0). Timings are wall-clock on a shared 2-core machine: pessimistic.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from oac_drake.jsonio import write_json

# Paper C, Table I: points, then (seconds, boxes) at t = 0.90, 0.94, 0.98
PAPER_TABLE_I = {"mug": (1725, [(4, 2), (6, 3), (8, 5)]), "duck": (1824, [(6, 3), (9, 5), (12, 8)]),
                 "bunny": (35947, [(5, 2), (11, 4), (30, 11)])}
GAINS = (0.90, 0.94, 0.98)


def _timed(f, repeat=1, cpu=False):
    """Best of ``repeat`` runs: wall seconds, or (wall, cpu) seconds of this process."""
    best, best_cpu, out = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = f()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return (out, best, best_cpu) if cpu else (out, best)


def table_i(shapes, repeat):
    from oac_drake.grasping.fit_split import fit_and_split

    rows = []
    print("\nTable I analogue: fit-and-split (grid 3, 200 samples, min 5 points); wall/CPU "
          "seconds, boxes; paper figures in brackets")
    print(f"{'model':8s} {'points':>7s} " + " ".join(f"{'t=' + str(t):>26s}" for t in GAINS))
    for name, pts in shapes.items():
        cells = []
        row = {"model": name, "points": int(len(pts)), "runs": []}
        for k, t in enumerate(GAINS):
            tree, sec, cpu = _timed(lambda: fit_and_split(pts, gain=t), repeat, cpu=True)
            paper = PAPER_TABLE_I.get(name, (None, [(None, None)] * 3))[1][k]
            row["runs"].append({"gain": t, "seconds": sec, "cpu_seconds": cpu,
                                "boxes": int(tree.num_leaves),
                                "paper_seconds": paper[0], "paper_boxes": paper[1]})
            cells.append(f"{sec:5.2f}/{cpu:4.2f}s {tree.num_leaves:2d}b [{paper[0]}s {paper[1]}b]")
        print(f"{name:8s} {len(pts):7d} " + " ".join(f"{c:>26s}" for c in cells))
        rows.append(row)
    return rows


def mvbb_vs_trimesh(shapes, repeat, reference_max_points=4000):
    import trimesh

    from oac_drake.grasping.mvbb import aabb, mvbb, mvbb_reference, pca_box

    rows = []
    print("\nRoot MVBB vs trimesh.bounds.oriented_bounds (volume ratio <= 1 and time ratio <= 1 "
          "are the goals); ref = near-exact face-normal reference")
    print(f"{'shape':8s} {'points':>7s} {'ours s':>8s} {'trimesh s':>9s} {'vol/trimesh':>11s} "
          f"{'vol/ref':>8s} {'vol/AABB':>8s} {'vol/PCA':>8s}")
    for name, pts in shapes.items():
        box, t_ours = _timed(lambda: mvbb(pts), repeat)
        (T, ext), t_tm = _timed(lambda: trimesh.bounds.oriented_bounds(pts), repeat)
        v_tm = float(np.prod(ext))
        ref = None
        if len(pts) <= reference_max_points:
            ref = mvbb_reference(pts).volume
        r = {"shape": name, "points": int(len(pts)), "seconds": t_ours, "trimesh_seconds": t_tm,
             "volume": box.volume, "trimesh_volume": v_tm,
             "volume_ratio_trimesh": box.volume / v_tm,
             "reference_volume": ref, "volume_ratio_reference": None if ref is None else
             box.volume / ref, "volume_ratio_aabb": box.volume / aabb(pts).volume,
             "volume_ratio_pca": box.volume / pca_box(pts).volume}
        rows.append(r)
        vr = "-" if ref is None else f"{box.volume / ref:.4f}"
        print(f"{name:8s} {len(pts):7d} {t_ours:8.3f} {t_tm:9.3f} {box.volume / v_tm:11.5f} "
              f"{vr:>8s} {r['volume_ratio_aabb']:8.3f} {r['volume_ratio_pca']:8.3f}")
    # random convex sets against the reference (the 2 % goal of the tests)
    rng = np.random.default_rng(0)
    ratios = []
    for k in range(20):
        p = (rng.normal(size=(300, 3)) if k % 2 else rng.uniform(-1, 1, (300, 3))) @ rng.normal(
            size=(3, 3))
        ratios.append(mvbb(p).volume / mvbb_reference(p).volume)
    print(f"random clouds (20 x 300 points): MVBB / reference volume max {max(ratios):.4f}, "
          f"mean {np.mean(ratios):.4f}")
    return rows, {"max": float(max(ratios)), "mean": float(np.mean(ratios))}


def table_iii(shapes):
    from oac_drake.grasping.box_grasps import STRATEGY_NAMES, box_grasp_hypotheses
    from oac_drake.grasping.fit_split import fit_and_split

    rows = []
    print("\nTable III analogue (PG 70, mu = 0.5, table at z = 0): valid hypotheses / overall "
          "faces (12 x boxes), best EPS_L1 and VOL_L1")
    print(f"{'box set':14s} {'grasp':7s} {'#valid':>6s} {'#overall':>8s} {'EPS_L1':>9s} "
          f"{'VOL_L1':>10s}")
    for name, pts in shapes.items():
        for t in (0.0,) + GAINS:
            tree = fit_and_split(pts, gain=t)
            H = box_grasp_hypotheses(pts, tree, table_z=0.0)
            label = f"{name} {'root' if t == 0 else f'{t:.2f}'}"
            for s in (0, 1):
                m = H.strategy == s
                v = H.valid & m
                fc = v & (H.epsilon > 0)
                eps = float(H.epsilon[fc].max()) if fc.any() else None
                vol = float(H.volume[fc].max()) if fc.any() else None
                rows.append({"shape": name, "gain": t, "strategy": STRATEGY_NAMES[s],
                             "valid": int(v.sum()), "overall": int(12 * tree.num_leaves),
                             "eps_l1": eps, "vol_l1": vol})
                print(f"{label:14s} {STRATEGY_NAMES[s]:7s} {int(v.sum()):6d} "
                      f"{12 * tree.num_leaves:8d} {('%.5f' % eps) if eps else '—':>9s} "
                      f"{('%.5f' % vol) if vol else '—':>10s}")
    return rows


def _pose(yaw_deg: float, xy=(0.0, 0.0)) -> np.ndarray:
    a = np.deg2rad(yaw_deg)
    X = np.eye(4)
    X[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    X[:2, 3] = xy
    return X


def physics(objects, poses):
    """Per object and pose (yaw about z): the best box grasp planned on the collision surface,
    the best planned on the visual surface, and one random antipodal grasp; each simulated."""
    from tqdm import tqdm

    from oac_drake.grasping.antipodal import random_antipodal_grasps
    from oac_drake.grasping.mvbb_pipeline import best_box_grasp
    from oac_drake.grasping.shapes import object_surface_points
    from oac_drake.systems.grasp_physics import simulate_grasp

    rows = []
    print("\nPhysics (Drake, PG 70 on a gantry, SAP 2 ms, approach-close-lift 10 cm-shake): per "
          f"object {len(poses)} poses (yaw {', '.join(str(int(y)) for y in poses)} deg); best-"
          "ranked box grasp planned on the collision surface Drake simulates / on the visual "
          "surface a camera sees, vs one random antipodal grasp per pose")
    for name in tqdm(objects, desc="objects", file=sys.stderr):
        phys_O = object_surface_points(name, 2000, seed=0, physical=True)
        vis_O = object_surface_points(name, 2000, seed=0, physical=False)
        row = {"object": name, "trials": []}
        for k, yaw in enumerate(poses):
            X_WO = _pose(yaw)
            tr = {"yaw_deg": float(yaw)}
            for key, pts_O in (("mvbb", phys_O), ("visual", vis_O)):
                pts = pts_O @ X_WO[:3, :3].T + X_WO[:3, 3]
                best = best_box_grasp(pts)
                if best is None:
                    tr[key] = {"success": False, "reason": "no valid box hypothesis",
                               "gain": None}
                else:
                    r = simulate_grasp(name, best.X_WG, best.opening, X_WO=X_WO)
                    tr[key] = {"success": bool(r.success), "reason": r.reason, "gain": best.gain,
                               "strategy": best.strategy, "epsilon": best.epsilon,
                               "wall_seconds": r.wall_seconds}
            pts = phys_O @ X_WO[:3, :3].T + X_WO[:3, 3]
            base = random_antipodal_grasps(pts, num=1, seed=1 + k)
            if base:
                r = simulate_grasp(name, base[0][0], base[0][1], X_WO=X_WO)
                tr["antipodal"] = {"success": bool(r.success), "reason": r.reason}
            else:
                tr["antipodal"] = {"success": False, "reason": "no antipodal grasp found"}
            row["trials"].append(tr)
        for key in ("mvbb", "visual", "antipodal"):
            row[key + "_successes"] = int(sum(t[key]["success"] for t in row["trials"]))
        rows.append(row)
    n = len(poses)
    print(f"{'object':8s} {'MVBB (collision pts)':>21s} {'MVBB (visual pts)':>18s} "
          f"{'random antipodal':>17s}  first failure reason")
    for r in rows:
        fails = [t[k]["reason"] for t in r["trials"] for k in ("mvbb",) if not t[k]["success"]]
        print(f"{r['object']:8s} {r['mvbb_successes']:>17d}/{n}  {r['visual_successes']:>14d}/{n}"
              f"  {r['antipodal_successes']:>13d}/{n}   {fails[0] if fails else ''}")
    tot = n * len(rows)
    rate = sum(r["mvbb_successes"] for r in rows) / tot
    vrate = sum(r["visual_successes"] for r in rows) / tot
    base = sum(r["antipodal_successes"] for r in rows) / tot
    print(f"success rate over {tot} trials: MVBB best box grasp {rate * 100:.0f}% (goal >= 90%), "
          f"planned on the visual surface {vrate * 100:.0f}%, random antipodal {base * 100:.0f}%")
    return rows, float(rate), float(vrate), float(base)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench mvbb", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one repetition, fewer baseline trials")
    ap.add_argument("--json", metavar="OUT")
    ap.add_argument("--figure", metavar="PNG", help="write the Fig. 6 analogue")
    ap.add_argument("--no-physics", action="store_true")
    args = ap.parse_args(argv)

    from oac_drake.grasping.shapes import shape_points
    from oac_drake.objects import EVERYDAY_OBJECTS

    shapes = {n: shape_points(n, seed=0) for n in ("mug", "duck", "bunny")}
    repeat = 1 if args.quick else 3
    result = {"seed": 0, "quick": args.quick}
    result["table_i"] = table_i(shapes, repeat)
    result["mvbb_vs_trimesh"], result["random_vs_reference"] = mvbb_vs_trimesh(shapes, repeat)
    bunny = next(r for r in result["table_i"] if r["model"] == "bunny")
    t98, c98 = bunny["runs"][2]["seconds"], bunny["runs"][2]["cpu_seconds"]
    print(f"goal: {bunny['points']} points at t = 0.98 in <= 0.5 s: {t98:.3f} s wall, "
          f"{c98:.3f} s CPU ({'met' if t98 <= 0.5 else 'NOT met'} in wall time; paper 30 s; "
          "the machine is shared, wall time is inflated by the load)")
    result["table_iii"] = table_iii(shapes)
    if not args.no_physics:
        poses = (0.0,) if args.quick else (0.0, 120.0, 240.0)
        rows, rate, vrate, base = physics(list(EVERYDAY_OBJECTS), poses)
        result["physics"] = {"rows": rows, "mvbb_success_rate": rate,
                             "mvbb_visual_success_rate": vrate, "antipodal_success_rate": base}
    if args.figure:
        from oac_drake.grasping.mvbb_plot import decomposition_figure

        decomposition_figure(shapes, path=args.figure)
        print(f"wrote {args.figure}")
    if args.json:
        write_json(args.json, result)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
