"""Benchmark: speed of the algorithm cores against their peers, measured side by side in one run.

    oac-drake bench speed [--rows mvbb,mvbb_meshes,fit_split,...] [--repeats 5] [--seed 0]
                          [--quick] [--json OUT]

One table: row, peer, peer time, our time, ratio (ours / peer), goal, pass/fail, and the accuracy
figure that must not get worse (ours and, where there is one, the peer's). Timings are medians of
``--repeats`` runs, ours and the peer's interleaved (peer, ours, peer, ours, ...), so a change of
machine load hits both; the load (``os.getloadavg``) is printed and stored with the results.
Where the peer is a published figure (paper C's 30 s) it is not re-measured.

Rows are a registry (:data:`ROWS`, name → function ``(SpeedContext) -> dict``) so other modules
can add theirs — e.g. a plug-in ``oac_drake/benchmarks/_speed_station.py`` (imported by
:func:`load_row_modules` before the arguments are parsed)::

    from oac_drake.benchmarks.speed import SpeedContext, make_row, register_row

    @register_row("station_rtf")
    def station_rtf(ctx: SpeedContext) -> dict:
        ...                                   # time it ctx.repeats times
        return make_row("station_rtf", seconds=..., goal="RTF >= 1.0", passed=...,
                        accuracy="real-time factor", accuracy_value=...)

Inputs: the shapes shipped in ``oac_drake/models/shapes``, the object meshes in
``oac_drake/models/objects`` and trimesh primitives, clouds sampled from them (seeded) with 300
to 1M points; pose scenes of :mod:`oac_drake.pose.synthetic`; the 10 × 72 ALOI-protocol views
rendered once into ``build/speed/`` (cached); the ar13 data set of :mod:`oac_drake.memory.ar13`
(rendered into ``build/ar13`` when missing, as ``bench nim`` does); a synthetic 640×480 stereo
pair (:mod:`oac_drake.perception.synthetic`).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from oac_drake.jsonio import write_json


@dataclass
class SpeedContext:
    """What every row function gets: repetitions, seed, quick mode and a cache folder."""

    repeats: int = 5
    seed: int = 0
    quick: bool = False
    cache_dir: Path = field(default_factory=lambda: Path("build") / "speed")


RowFunction = Callable[[SpeedContext], dict]
#: name → row function; ``--rows`` picks from these, in this order
ROWS: dict[str, RowFunction] = {}


#: name -> function printing a row's details after the table (registered by plug-ins)
PRINTERS: dict[str, Callable[[dict], None]] = {}


def register_row(name: str) -> Callable[[RowFunction], RowFunction]:
    """Decorator adding a row function ``(SpeedContext) -> dict`` (see :func:`make_row`)."""
    def deco(fn: RowFunction) -> RowFunction:
        ROWS[name] = fn
        return fn
    return deco


def make_row(row: str, seconds: float | None, goal: str, passed: bool | None,
             peer: str | None = None, peer_seconds: float | None = None,
             accuracy: str = "", accuracy_value: float | None = None,
             peer_accuracy_value: float | None = None, details: dict | None = None,
             cpu_seconds: float | None = None) -> dict:
    """One row of the table (all numbers finite or None)."""
    ratio = None
    if seconds is not None and peer_seconds:
        ratio = seconds / peer_seconds
    return {"row": row, "peer": peer, "peer_seconds": peer_seconds, "seconds": seconds,
            "cpu_seconds": cpu_seconds, "ratio": ratio, "goal": goal, "passed": passed,
            "accuracy": accuracy, "accuracy_value": accuracy_value,
            "peer_accuracy_value": peer_accuracy_value, "details": details or {}}


def finite(obj):
    """``obj`` with numpy scalars/arrays as Python values and NaN/inf replaced by None (strict
    JSON)."""
    if isinstance(obj, dict):
        return {str(k): finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return finite(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def timed_pair(ours: Callable[[], object], peer: Callable[[], object] | None, repeats: int,
               warmup: bool = True):
    """Median wall seconds of ``ours`` and ``peer`` run interleaved ``repeats`` times, ours' median
    process CPU seconds, and the last results: (t_ours, t_peer, cpu_ours, out_ours, out_peer)."""
    out_o = out_p = None
    if warmup:  # imports, JIT compilation, caches
        out_o = ours()
        out_p = peer() if peer is not None else None
    to, tp, co = [], [], []
    for _ in range(max(1, repeats)):
        if peer is not None:
            t0 = time.perf_counter()
            out_p = peer()
            tp.append(time.perf_counter() - t0)
        t0, c0 = time.perf_counter(), time.process_time()
        out_o = ours()
        to.append(time.perf_counter() - t0)
        co.append(time.process_time() - c0)
    return (statistics.median(to), statistics.median(tp) if tp else None,
            statistics.median(co), out_o, out_p)


# ---------------------------------------------------------------------------------------------
# rows


def mvbb_inputs(seed: int, quick: bool) -> dict:
    """name → (N, 3) points: shipped shapes, object-mesh vertices, trimesh primitives' vertices,
    and clouds sampled (seeded) from four meshes at 300 ... 1M points."""
    import trimesh

    from oac_drake.geometry.pointcloud_io import load_points
    from oac_drake.resources import model_path

    out = {}
    for f in sorted(model_path("shapes").glob("*.ply")):
        out[f"shapes/{f.stem}"] = np.asarray(load_points(f), float)
    objs = {}
    for f in sorted(model_path("objects").glob("*.obj")):
        m = trimesh.load(f, force="mesh")
        objs[f.stem] = m
        out[f"objects/{f.stem}"] = np.asarray(m.vertices, float)
    prims = {"box": trimesh.creation.box((0.1, 0.06, 0.04)),
             "cylinder": trimesh.creation.cylinder(0.03, 0.1),
             "capsule": trimesh.creation.capsule(0.1, 0.03),
             "icosphere": trimesh.creation.icosphere(3, radius=0.05)}
    for k, m in prims.items():
        out[f"trimesh/{k}"] = np.asarray(m.vertices, float)
    sizes = (300, 3000, 30000) if quick else (300, 3000, 30000, 100000, 1000000)
    for name, m in (("box", prims["box"]), ("capsule", prims["capsule"]),
                    ("icosphere", prims["icosphere"]), ("bowl", objs.get("bowl"))):
        if m is None:
            continue
        for n in sizes:
            pts, _ = trimesh.sample.sample_surface(m, n, seed=seed)
            out[f"cloud/{name}/{n}"] = np.asarray(pts, float)
    return out


@register_row("mvbb")
def row_mvbb(ctx: SpeedContext) -> dict:
    import trimesh

    from oac_drake.grasping.mvbb import mvbb

    cases = []
    for name, pts in mvbb_inputs(ctx.seed, ctx.quick).items():
        t_o, t_p, c_o, box, (T, ext) = timed_pair(
            lambda: mvbb(pts, seed=ctx.seed), lambda: trimesh.bounds.oriented_bounds(pts),
            ctx.repeats)
        v_p = float(np.prod(ext))
        cases.append({"input": name, "points": int(len(pts)), "seconds": t_o, "cpu_seconds": c_o,
                      "trimesh_seconds": t_p, "time_ratio": t_o / t_p,
                      "volume_ratio": box.volume / v_p if v_p > 0 else None})
    tr = [c["time_ratio"] for c in cases]
    vr = [c["volume_ratio"] for c in cases if c["volume_ratio"] is not None]
    med_o = statistics.median(c["seconds"] for c in cases)
    med_p = statistics.median(c["trimesh_seconds"] for c in cases)
    ok = statistics.median(tr) <= 1.0 and max(vr) <= 1.0005
    return make_row("mvbb root (median of %d inputs)" % len(cases), med_o,
                    "time ratio <= 1.0 (median), volume ratio <= 1.00", ok,
                    peer="trimesh oriented_bounds", peer_seconds=med_p,
                    accuracy="max volume / trimesh", accuracy_value=max(vr),
                    cpu_seconds=statistics.median(c["cpu_seconds"] for c in cases),
                    details={"median_time_ratio": statistics.median(tr),
                             "max_time_ratio": max(tr), "cases": cases})


@register_row("fit_split")
def row_fit_split(ctx: SpeedContext) -> dict:
    from oac_drake.grasping.fit_split import fit_and_split
    from oac_drake.grasping.shapes import shape_points

    pts = shape_points("bunny", seed=0)
    t_o, _, c_o, tree, _ = timed_pair(lambda: fit_and_split(pts, gain=0.98, seed=ctx.seed),
                                      None, ctx.repeats)
    leaves = tree.leaves
    frac = float(tree.volumes()[leaves].sum() / tree.volumes()[0])
    return make_row(f"fit-and-split, {len(pts)} points, t = 0.98", t_o, "<= 0.3 s",
                    t_o <= 0.3, peer="paper C Table I (bunny, 35 947 points)",
                    peer_seconds=30.0, accuracy="leaves (paper 11); leaf volume / root",
                    accuracy_value=float(tree.num_leaves), cpu_seconds=c_o,
                    details={"leaves": int(tree.num_leaves), "leaf_volume_fraction": frac,
                             "paper_boxes": 11})


def _aloi_views(ctx: SpeedContext):
    from oac_drake.objects import EVERYDAY_OBJECTS
    from oac_drake.views import load_view_set, render_aloi

    d = ctx.cache_dir / "views_aloi72"
    if not (d / "index.json").is_file():
        print(f"rendering the 10 x 72 ALOI-protocol views into {d} (once) ...", file=sys.stderr)
        render_aloi(list(EVERYDAY_OBJECTS), d, n_views=72, progress=False)
    return load_view_set(d)


@register_row("cch_gng")
def row_cch_gng(ctx: SpeedContext) -> dict:
    from oac_drake.memory.cch import CCHExtractor
    from oac_drake.memory.gng import GrowingNeuralGas
    from oac_drake.memory.view_memory import ViewMemory

    vs = _aloi_views(ctx)

    def run():
        cch = CCHExtractor(seed=ctx.seed)
        F = cch.fit_transform(vs.images)
        mem = ViewMemory(cch, GrowingNeuralGas(random_state=ctx.seed))
        mem.fit_features(F, vs.labels, vs.objects, calibrate=False)   # the paper's steps only
        return mem, F

    t_o, _, c_o, (mem, F), _ = timed_pair(run, None, ctx.repeats)
    # held-out recognition (not timed): train on even angles, classify the odd ones
    idx = np.arange(len(vs.labels))
    tr, te = idx % 2 == 0, idx % 2 == 1
    cch = CCHExtractor(seed=ctx.seed)
    Ftr = cch.fit_transform(vs.images[tr])
    Fte = cch.transform(vs.images[te])
    mh = ViewMemory(cch, GrowingNeuralGas(random_state=ctx.seed)).fit_features(
        Ftr, vs.labels[tr], vs.objects, calibrate=False)
    acc = float(mh.statistics(Fte, vs.labels[te])["accuracy"])
    st = mem.statistics(F, vs.labels)
    return make_row(f"CCH + GNG, {len(set(vs.labels.tolist()))} objects x "
                    f"{len(vs.labels) // max(1, len(set(vs.labels.tolist())))} views", t_o,
                    "<= 1 s total", t_o <= 1.0, accuracy="held-out accuracy (even/odd views)",
                    accuracy_value=acc, cpu_seconds=c_o,
                    details={"nodes": int(st["nodes"]),
                             "mean_labels_per_view": float(st["mean_labels_per_view"]),
                             "views": int(len(vs.labels))})


@register_row("pose")
def row_pose(ctx: SpeedContext) -> dict:
    from oac_drake.pose.baseline import fpfh_ransac_icp
    from oac_drake.pose.model import HierarchicalModel
    from oac_drake.pose.synthetic import make_experiment, pose_errors

    from oac_drake.optional import OptionalDependencyError, import_open3d

    try:
        import_open3d("the speed row 'pose'")
    except OptionalDependencyError:  # pragma: no cover
        return make_row("pose, 2-level model", None, "time ratio <= 1.0", None,
                        peer="Open3D FPFH+RANSAC+ICP (not installed)")
    t_ok, r_ok = 0.05, 5.0
    seeds = (0, 1) if ctx.quick else (0, 1, 2, 3, 4)
    scenes = []
    for name in ("blobs", "square", "triangle"):
        for s in seeds:
            exp = make_experiment(name, s)
            m = HierarchicalModel(levels=2, seed=s)
            m.fit(*exp.reference.as_tuple())
            t_o, t_p, c_o, est, reg = timed_pair(
                lambda: m.estimate_pose(*exp.noisy.as_tuple()),
                lambda: fpfh_ransac_icp(exp.reference.positions, exp.noisy.positions,
                                        0.1 * exp.size, s), ctx.repeats)
            te, re = pose_errors(est.transform, exp)
            pe, pr = pose_errors(reg.transform, exp)
            scenes.append({"experiment": name, "seed": s, "seconds": t_o, "cpu_seconds": c_o,
                           "peer_seconds": t_p, "t_err": te, "r_err": re,
                           "success": bool(te <= t_ok and re <= r_ok), "peer_t_err": pe,
                           "peer_r_err": pr, "peer_success": bool(pe <= t_ok and pr <= r_ok)})
    t_o = statistics.median(x["seconds"] for x in scenes)
    t_p = statistics.median(x["peer_seconds"] for x in scenes)
    succ = float(np.mean([x["success"] for x in scenes]))
    psucc = float(np.mean([x["peer_success"] for x in scenes]))
    return make_row(f"pose, 2-level model ({len(scenes)} noisy scenes, median)", t_o,
                    "time ratio <= 1.0 at >= peer success", t_o <= t_p and succ >= psucc,
                    peer="Open3D FPFH + RANSAC + ICP", peer_seconds=t_p,
                    accuracy="success (t <= 5% size, r <= 5 deg)", accuracy_value=succ,
                    peer_accuracy_value=psucc,
                    cpu_seconds=statistics.median(x["cpu_seconds"] for x in scenes),
                    details={"scenes": scenes})


@register_row("nim")
def row_nim(ctx: SpeedContext) -> dict:
    from oac_drake.memory.ar13 import load_ar13
    from oac_drake.memory.nim_class import NimParams, evaluate
    from oac_drake.memory.nim_features import FeatureParams

    root = Path("build") / "ar13"
    if not (root / "index.json").is_file():
        from oac_drake.views import render_ar13

        print(f"rendering the ar13 protocol into {root} ...", file=sys.stderr)
        render_ar13(None, root, image_size=256, progress=False)
    ds = load_ar13(root)
    repeats = 1 if ctx.quick else 5
    grid = list(range(10, 101, 10))

    def run():
        from oac_drake.commands.nim import dataset_features

        study, sl, test, tl, _ = dataset_features(ds, FeatureParams())
        out = {}
        for td in (False, True):
            runs = [evaluate(study, sl, test, tl, grid, 100, td, seed=ctx.seed, repeat=r,
                             params=NimParams()) for r in range(repeats)]
            out[td] = 100 * np.mean(runs, axis=0).mean(axis=1)      # (S, t) % correct
        return out

    t_o, _, c_o, acc, _ = timed_pair(run, None, 1, warmup=False)
    bu, td = acc[False], acc[True]
    return make_row(f"NIM Tables 1-2 (10 x 10 cells, {repeats} repeats, features included)",
                    t_o, "<= 120 s", t_o <= 120.0,
                    accuracy="NIM-CLASS^TD % at s = t = 100 (paper 92.2)",
                    accuracy_value=float(td[-1, 99]), cpu_seconds=c_o,
                    details={"bottom_up_s100_t100": float(bu[-1, 99]),
                             "top_down_s100_t100": float(td[-1, 99]),
                             "table1": bu[:, 9::10].round(2), "table2": td[:, 9::10].round(2)})


def _stereo_scene(seed: int):
    from oac_drake.perception.synthetic import box_polygons, render_polygons, stereo_head

    st = stereo_head()
    rng = np.random.default_rng(seed)
    polys = [np.array([[-0.4, -0.3, 0], [0.4, -0.3, 0], [0.4, 0.3, 0], [-0.4, 0.3, 0]], float)]
    cols = [(120, 110, 100)]
    for _ in range(6):
        faces = box_polygons((rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15), 0.04),
                             rng.uniform(0.04, 0.1, 3), yaw=rng.uniform(0, 3))
        col = tuple(int(v) for v in rng.integers(40, 250, 3))
        polys += faces
        cols += [col] * len(faces)
    L, R = (render_polygons(c, polys, cols) for c in (st.left, st.right))
    return st, L, R


@register_row("primitives")
def row_primitives(ctx: SpeedContext) -> dict:
    import cv2
    from threadpoolctl import threadpool_limits

    from oac_drake.perception.stereo import extract_primitives_3d

    st, L, R = _stereo_scene(ctx.seed)
    n_cv = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with threadpool_limits(limits=1):
            t_o, _, c_o, out, _ = timed_pair(lambda: extract_primitives_3d(L, R, st), None,
                                             max(ctx.repeats, 10))
    finally:
        cv2.setNumThreads(n_cv)
    l2, _, p3 = out
    return make_row("stereo primitives, 640x480 pair, one core", t_o, ">= 30 pairs/s",
                    1.0 / t_o >= 30.0, accuracy="3D primitives",
                    accuracy_value=float(len(p3.X)), cpu_seconds=c_o,
                    details={"pairs_per_second": 1.0 / t_o, "primitives_2d_left": len(l2.x)})


# ---------------------------------------------------------------------------------------------


def _fmt(v, spec):
    return "—" if v is None else format(v, spec)


def print_table(rows: list[dict], header: bool = True, file=None) -> None:
    hdr = (f"{'row':<52}{'peer':<30}{'peer s':>9}{'ours s':>9}{'ratio':>8}{'CPU s':>8}  "
           f"{'goal':<38}{'pass':>5}  accuracy (ours / peer)")
    if header:
        print(hdr, file=file)
        print("-" * len(hdr), file=file)
    for r in rows:
        acc = f"{r['accuracy']}: {_fmt(r['accuracy_value'], '.6g')}"
        if r.get("peer_accuracy_value") is not None:
            acc += f" / {_fmt(r['peer_accuracy_value'], '.6g')}"
        ok = {True: "yes", False: "NO", None: "—"}[r["passed"]]
        print(f"{r['row'][:51]:<52}{(r['peer'] or '—')[:29]:<30}"
              f"{_fmt(r['peer_seconds'], '.4f'):>9}{_fmt(r['seconds'], '.4f'):>9}"
              f"{_fmt(r['ratio'], '.3f'):>8}{_fmt(r.get('cpu_seconds'), '.3f'):>8}  "
              f"{r['goal'][:37]:<38}{ok:>5}  {acc}", file=file)


def load_row_modules() -> list[str]:
    """Import the row plug-ins ``oac_drake/benchmarks/_speed_*.py`` (their ``@register_row``
    functions join :data:`ROWS`; the leading underscore keeps them out of ``oac-drake bench``'s
    list). Returns the module names."""
    import importlib
    import pkgutil

    import oac_drake.benchmarks as pkg

    names = _plugin_names("oac_drake.benchmarks._speed_*", pkgutil.iter_modules(pkg.__path__))
    for n in names:
        importlib.import_module(f"oac_drake.benchmarks.{n}")
    return names


def _plugin_names(pattern: str, modules) -> list[str]:
    """Names of the modules matching ``pattern`` (the pattern also tells
    :mod:`oac_drake.benchmarks._sources` that this benchmark runs them)."""
    import fnmatch

    prefix = pattern.rsplit(".", 1)[1]
    return sorted(m.name for m in modules if fnmatch.fnmatchcase(m.name, prefix))


def main(argv: list[str]) -> int:
    load_row_modules()
    ap = argparse.ArgumentParser(prog="oac-drake bench speed", description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default=",".join(ROWS),
                    help=f"comma-separated rows (default all: {', '.join(ROWS)})")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per measurement (median)")
    ap.add_argument("--quick", action="store_true",
                    help="fewer inputs: clouds up to 30k points, 2 pose seeds, 1 NIM repeat")
    from oac_drake.benchmarks._common import Run, add_bench_arguments

    add_bench_arguments(ap, quick=False, sweep=False)   # --seed --json --publish --quiet
    args = ap.parse_args(argv)
    run = Run("speed", argv, args)
    names = [n.strip() for n in args.rows.split(",") if n.strip()]
    unknown = [n for n in names if n not in ROWS]
    if unknown:
        print(f"bench speed: unknown rows {unknown}; available: {', '.join(ROWS)}",
              file=sys.stderr)
        return 2
    ctx = SpeedContext(repeats=args.repeats, seed=args.seed, quick=args.quick)
    load0 = os.getloadavg()
    rows = []
    for n in names:
        t0 = time.perf_counter()
        r = ROWS[n](ctx)
        r["name"] = n
        r["row_wall_seconds"] = time.perf_counter() - t0
        r["load_after"] = list(os.getloadavg())
        rows.append(r)
        print(f"[{n}: {r['row_wall_seconds']:.1f} s, load {os.getloadavg()[0]:.2f}]",
              file=sys.stderr)
        print_table([r], header=False, file=sys.stderr)
    load1 = os.getloadavg()
    print()
    print_table(rows)
    print(f"\nload average (1/5/15 min) before {load0[0]:.2f}/{load0[1]:.2f}/{load0[2]:.2f}, "
          f"after {load1[0]:.2f}/{load1[1]:.2f}/{load1[2]:.2f} on {os.cpu_count()} cores; "
          f"medians of {args.repeats} interleaved runs, wall clock")
    for r in rows:
        if r["name"] == "mvbb":
            d = r["details"]
            print(f"mvbb: time ratio median {d['median_time_ratio']:.3f}, max "
                  f"{d['max_time_ratio']:.3f} over {len(d['cases'])} inputs; per input:")
            for c in d["cases"]:
                print(f"  {c['input']:<26}{c['points']:>8} pts  ours {c['seconds'] * 1e3:8.1f} ms"
                      f"  trimesh {c['trimesh_seconds'] * 1e3:8.1f} ms  time "
                      f"{c['time_ratio']:.2f}x  volume {c['volume_ratio']:.5f}x")
        elif r["name"] in PRINTERS:
            PRINTERS[r["name"]](r)
    run.finish(finite({"seed": args.seed, "repeats": args.repeats, "quick": args.quick,
                       "load_before": list(load0), "load_after": list(load1),
                       "cpu_count": os.cpu_count(), "rows": rows}), seeds=[args.seed])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published speed result: each row with the peer, the ratio, the goal
    and the accuracy that must not get worse; ``part="mvbb_meshes"``: the per-mesh times and
    volumes of that row."""
    def f(v, p=3):
        return "–" if v is None else (f"{v:.{p}f}" if isinstance(v, float) else str(v))

    if part == "mvbb_meshes":
        rows = [r for r in result["rows"] if r.get("name") == "mvbb_meshes"]
        if not rows:
            return "*The published speed result has no `mvbb_meshes` row.*"
        d = rows[0]["details"]
        lines = ["| mesh | vertices | first call ours / trimesh ms | ratio | warm ours / trimesh ms "
                 "| ratio | volume / trimesh |", "|---|---|---|---|---|---|---|"]
        for c in d["cases"]:
            lines.append(f"| {c['input']} | {c['points']} | {c['cold_seconds'] * 1e3:.1f} / "
                         f"{c['trimesh_cold_seconds'] * 1e3:.1f} | {c['cold_ratio']:.2f} | "
                         f"{c['seconds'] * 1e3:.1f} / {c['trimesh_seconds'] * 1e3:.1f} | "
                         f"{c['time_ratio']:.2f} | {c['volume_ratio']:.5f} |")
        lines.append(f"| **median** | | | **{d['median_cold_ratio']:.2f}** | | "
                     f"**{d['median_warm_ratio']:.2f}** | max {rows[0]['accuracy_value']:.5f} |")
        return "\n".join(lines)

    lines = ["| row | peer | peer s | ours s | ratio | goal | met | accuracy |",
             "|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        acc = r.get("accuracy") or ""
        if r.get("accuracy_value") is not None:
            acc += f" {f(r['accuracy_value'])}"
        if r.get("peer_accuracy_value") is not None:
            acc += f" (peer {f(r['peer_accuracy_value'])})"
        lines.append(f"| {r.get('row', r.get('name'))} | {r.get('peer') or '–'} | "
                     f"{f(r.get('peer_seconds'))} | {f(r.get('seconds'))} | "
                     f"{f(r.get('ratio'), 2)} | {r.get('goal', '')} | "
                     f"{'yes' if r.get('passed') else ('no' if r.get('passed') is False else '–')}"
                     f" | {acc.strip()} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
