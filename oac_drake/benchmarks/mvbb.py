"""Benchmark of paper C (MVBB decomposition for grasping): Table I, MVBB vs trimesh, Table III,
and the physics success of the best box grasp per shipped object vs random antipodal grasps.

    oac-drake bench mvbb [--quick] [--seed S] [--workers N | --address ADDR] [--json OUT]
                         [--publish] [--figure PNG] [--no-physics]

Seeds: the point sets of Tables I and III are sampled with ``SeedSequence([seed, 0])``; physics
trial k of object i (its yaw, drawn in the k-th third of the turn, the surface samples the grasp
is planned on and the random antipodal grasp) from ``SeedSequence([seed, 1 + 3 i + k])``. The
default seed 1000 was not used in development (which used seed 0 and yaws 0°, 120°, 240°).
Physics trials are the tasks of the sweep. Table I/III timings are wall-clock in this process
on a shared 2-core machine (pessimistic).

The paper's Table I/III models (mug, duck, bunny) are not ours: we decompose our own point sets
of the paper's point counts, so its figures stand as "paper (other data)".
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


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
          "seconds, boxes; [paper, other data: its own models]")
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


def mvbb_vs_trimesh(shapes, repeat, reference_max_points=4000, seed=0):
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
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0]))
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


def trial_pose(seed: int, i: int, k: int, n_poses: int) -> tuple[float, int]:
    """(yaw in degrees, sampling seed) of physics trial k of object i."""
    from oac_drake.sweep import task_rng

    rng = task_rng(seed, 1 + n_poses * i + k)
    yaw = (360.0 / n_poses) * (k + float(rng.uniform(0, 1)))
    return round(yaw, 2), int(rng.integers(0, 2 ** 31 - 1))


def mvbb_physics_task(task: dict) -> dict:
    """Task of the sweep: one object at one pose (``task``: object, yaw_deg, sample_seed): the
    best box grasp planned on the collision surface, the best planned on the visual surface and
    one random antipodal grasp, each simulated."""
    from oac_drake.grasping.antipodal import random_antipodal_grasps
    from oac_drake.grasping.mvbb_pipeline import best_box_grasp
    from oac_drake.grasping.shapes import object_surface_points
    from oac_drake.station.grasp_physics import simulate_grasp

    name, yaw, ss = task["object"], task["yaw_deg"], task["sample_seed"]
    X_WO = _pose(yaw)
    tr = {"object": name, "yaw_deg": float(yaw), "sample_seed": ss}
    phys_O = object_surface_points(name, 2000, seed=ss, physical=True)
    vis_O = object_surface_points(name, 2000, seed=ss, physical=False)
    for key, pts_O in (("mvbb", phys_O), ("visual", vis_O)):
        pts = pts_O @ X_WO[:3, :3].T + X_WO[:3, 3]
        best = best_box_grasp(pts)
        if best is None:
            tr[key] = {"success": False, "reason": "no valid box hypothesis", "gain": None}
        else:
            r = simulate_grasp(name, best.X_WG, best.opening, X_WO=X_WO)
            tr[key] = {"success": bool(r.success), "reason": r.reason, "gain": best.gain,
                       "strategy": best.strategy, "epsilon": best.epsilon,
                       "wall_seconds": r.wall_seconds}
    pts = phys_O @ X_WO[:3, :3].T + X_WO[:3, 3]
    base = random_antipodal_grasps(pts, num=1, seed=ss + 1)
    if base:
        r = simulate_grasp(name, base[0][0], base[0][1], X_WO=X_WO)
        tr["antipodal"] = {"success": bool(r.success), "reason": r.reason}
    else:
        tr["antipodal"] = {"success": False, "reason": "no antipodal grasp found"}
    return tr


def physics(objects, n_poses: int, seed: int, sweep: dict):
    """Per object, ``n_poses`` trials (:func:`mvbb_physics_task`) through the sweep."""
    from oac_drake.sweep import run_tasks

    tasks = []
    for i, name in enumerate(objects):
        for k in range(n_poses):
            yaw, ss = trial_pose(seed, i, k, n_poses)
            tasks.append(dict(object=name, yaw_deg=yaw, sample_seed=ss))
    print("\nPhysics (Drake, PG 70 on a gantry, SAP 2 ms, approach-close-lift 10 cm-shake): per "
          f"object {n_poses} poses (random yaw in each {360 // n_poses}° sector); best-ranked box "
          "grasp planned on the collision surface Drake simulates / on the visual surface a "
          "camera sees, vs one random antipodal grasp per pose")
    trials = run_tasks(mvbb_physics_task, tasks, desc="physics trials", **sweep)
    rows = []
    for name in objects:
        row = {"object": name, "trials": [t for t in trials if t["object"] == name]}
        for key in ("mvbb", "visual", "antipodal"):
            row[key + "_successes"] = int(sum(t[key]["success"] for t in row["trials"]))
        rows.append(row)
    n = n_poses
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
    from oac_drake.benchmarks._common import Run, add_bench_arguments

    ap = argparse.ArgumentParser(prog="oac-drake bench mvbb", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one repetition, one pose per object")
    ap.add_argument("--poses", type=int, default=3, help="physics trials per object")
    ap.add_argument("--figure", metavar="PNG", help="write the Fig. 6 analogue")
    ap.add_argument("--no-physics", action="store_true")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    run = Run("mvbb", argv, args)
    from oac_drake.grasping.shapes import shape_points
    from oac_drake.objects import EVERYDAY_OBJECTS
    from oac_drake.sweep import sweep_options, task_seed

    shape_seed = int(task_seed(args.seed, 0).generate_state(1)[0] % (2 ** 31 - 1))
    shapes = {n: shape_points(n, seed=shape_seed) for n in ("mug", "duck", "bunny")}
    repeat = 1 if args.quick else 3
    result = {"quick": args.quick, "shape_seed": shape_seed}
    result["table_i"] = table_i(shapes, repeat)
    result["mvbb_vs_trimesh"], result["random_vs_reference"] = mvbb_vs_trimesh(
        shapes, repeat, seed=args.seed)
    bunny = next(r for r in result["table_i"] if r["model"] == "bunny")
    t98, c98 = bunny["runs"][2]["seconds"], bunny["runs"][2]["cpu_seconds"]
    print(f"goal: {bunny['points']} points at t = 0.98 in <= 0.5 s: {t98:.3f} s wall, "
          f"{c98:.3f} s CPU ({'met' if t98 <= 0.5 else 'NOT met'} in wall time; paper, other "
          "data: 30 s; the machine is shared, wall time is inflated by the load)")
    result["table_iii"] = table_iii(shapes)
    if not args.no_physics:
        n_poses = 1 if args.quick else args.poses
        rows, rate, vrate, base = physics(list(EVERYDAY_OBJECTS), n_poses, args.seed,
                                          sweep_options(args))
        run.record_sweep("physics trials")
        result["physics"] = {"rows": rows, "poses_per_object": n_poses,
                             "mvbb_success_rate": rate, "mvbb_visual_success_rate": vrate,
                             "antipodal_success_rate": base}
    if args.figure:
        from oac_drake.grasping.mvbb_plot import decomposition_figure

        decomposition_figure(shapes, path=args.figure)
        print(f"wrote {args.figure}")
    run.finish(result, seeds=[[args.seed, 0]])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """Docs tables of a published mvbb result: ``"table_i"`` (fit-and-split time and boxes
    beside the paper's, other data), ``"trimesh"`` (root MVBB against trimesh's oriented
    bounds), ``"table_iii"`` (valid hypotheses and best qualities), ``"physics"`` (success per
    object)."""
    if part == "trimesh":
        lines = ["| shape (points) | MVBB s | trimesh s | volume / trimesh | volume / near-exact "
                 "reference | volume / AABB | volume / PCA box |", "|---|---|---|---|---|---|---|"]
        for r in result["mvbb_vs_trimesh"]:
            ref = "–" if r["volume_ratio_reference"] is None else \
                f"{r['volume_ratio_reference']:.4f}"
            lines.append(f"| {r['shape']} ({r['points']}) | {r['seconds']:.3f} | "
                         f"{r['trimesh_seconds']:.3f} | {r['volume_ratio_trimesh']:.5f} | {ref} | "
                         f"{r['volume_ratio_aabb']:.3f} | {r['volume_ratio_pca']:.3f} |")
        rr = result["random_vs_reference"]
        lines.append(f"| 20 random clouds (300) | | | | max {rr['max']:.4f}, mean "
                     f"{rr['mean']:.4f} | | |")
        return "\n".join(lines)
    if part == "table_iii":
        lines = ["| box set | approach | valid / overall hypotheses | best EPS_L1 | best VOL_L1 |",
                 "|---|---|---|---|---|"]
        for r in result["table_iii"]:
            g = "root" if r["gain"] == 0 else f"t = {r['gain']:.2f}"
            e = "–" if r["eps_l1"] is None else f"{r['eps_l1']:.4f}"
            v = "–" if r["vol_l1"] is None else f"{r['vol_l1']:.5f}"
            lines.append(f"| {r['shape']} {g} | {r['strategy']} | {r['valid']} / {r['overall']} | "
                         f"{e} | {v} |")
        return "\n".join(lines)
    if part == "table_i":
        lines = ["| model (points) | t | boxes | paper boxes (other data) | seconds wall / CPU | "
                 "paper seconds (other data) |", "|---|---|---|---|---|---|"]
        for row in result["table_i"]:
            for r in row["runs"]:
                lines.append(f"| {row['model']} ({row['points']}) | {r['gain']:.2f} | "
                             f"{r['boxes']} | {r['paper_boxes'] if r['paper_boxes'] else '–'} | "
                             f"{r['seconds']:.3f} / {r['cpu_seconds']:.3f} | "
                             f"{r['paper_seconds'] if r['paper_seconds'] else '–'} |")
        return "\n".join(lines)
    ph = result.get("physics")
    if not ph:
        return "(run without physics)"
    n = ph["poses_per_object"]
    lines = ["| object | best box grasp (collision surface) | best box grasp (visual surface) "
             "| random antipodal |", "|---|---|---|---|"]
    for r in ph["rows"]:
        lines.append(f"| {r['object']} | {r['mvbb_successes']}/{n} | {r['visual_successes']}/{n} "
                     f"| {r['antipodal_successes']}/{n} |")
    lines.append(f"| **all** | **{100 * ph['mvbb_success_rate']:.0f} %** | "
                 f"{100 * ph['mvbb_visual_success_rate']:.0f} % | "
                 f"{100 * ph['antipodal_success_rate']:.0f} % |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
