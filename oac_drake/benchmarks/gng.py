"""Benchmark: paper D's view memory (CCH + growing neural gas) with held-out sectors, on the
objects the scale was calibrated on *and* on ten objects it never saw.

    oac-drake bench gng [--quick] [--seeds 5] [--seed S] [--workers N | --address ADDR]
                        [--json OUT] [--publish] [--plot OUT.png]

**The scale rule, stated independently of the data.** Each CCH channel block sums to 110
(``DEFAULT_FEATURE_SCALE``), and the GNG runs with the paper's e_max = 25000 and r = 5000; no
number is fitted to the set it is reported on. The 110 was chosen (during development) so that
the paper's e_max and r gave the paper's 19 nodes on the ten built-in objects × 72 views: that
set is the **calibration set** and its node count is not a result. The **evaluation set** is
ten procedural objects (:mod:`oac_drake.object_sets`, set ``--seed``, default 1000) that no
setting was chosen on; its figures are the ones to compare.

**Held-out views.** For every object one contiguous 90° sector of its 72 views (start drawn
from ``SeedSequence([seed, object])``) is held out: 54 training views, 18 test views none of
which has a training neighbour on both sides. The square crop of each object comes from its
training silhouettes only (:func:`oac_drake.view_protocols.render_aloi_sectors`). The CCH
quantisation, the GNG and the labels are learnt from the training views; the paper's measures
(§IV: nodes, candidates per view, unique views, views with 2–3 candidates) are over the training
views like the paper's, and recognition (true object among the candidates) over the held-out
sector.

Each GNG seed j (the GNG's and the k-means' random state from ``SeedSequence([seed, j])``) of
each set is one task of the sweep. The paper's figures are for ALOI objects: "paper (other
data)".
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments

PAPER = {"nodes": 19, "mean_labels_per_view": 2.7, "unique_fraction": 0.06, "fraction_2_3": 0.80}
SECTOR_DEG = 90.0
_SETS: dict = {}


def save_view_set(path: Path, vs) -> Path:
    """Write a :class:`~oac_drake.view_protocols.SectorViewSet` as an .npz the tasks load."""
    import json

    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, images=vs.images, labels=vs.labels, angles_deg=vs.angles_deg, train=vs.train,
             meta=np.array(json.dumps({"objects": vs.objects, "sectors": vs.sectors,
                                       "crop_boxes": vs.crop_boxes})))
    return path


def load_view_set_npz(path: str):
    """The view set saved by :func:`save_view_set` (kept per process)."""
    import json

    from oac_drake.view_protocols import SectorViewSet

    key = str(Path(path).resolve())
    if key not in _SETS:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            _SETS.clear()
            _SETS[key] = SectorViewSet(z["images"], z["labels"], z["angles_deg"], z["train"],
                                       meta["objects"], meta["sectors"], meta["crop_boxes"])
    return _SETS[key]


def gng_task(task: dict) -> dict:
    """Task of the sweep: one GNG seed on one view set (``task``: path, set, seed, index) →
    the paper's measures on the training views and recognition of the held-out sector."""
    from oac_drake.memory.cch import CCHExtractor, views_without_foreground
    from oac_drake.memory.gng import GrowingNeuralGas
    from oac_drake.memory.view_memory import ViewMemory
    from oac_drake.sweep import task_seed

    vs = load_view_set_npz(task["path"])
    rs = int(task_seed(task["seed"], task["index"]).generate_state(1)[0] % (2 ** 31 - 1))
    tr, te = vs.train, ~vs.train
    t0 = time.perf_counter()
    cch = CCHExtractor(seed=rs)
    F_tr = cch.fit_transform(vs.images[tr])
    F_te = cch.transform(vs.images[te])
    t1 = time.perf_counter()
    mem = ViewMemory(cch, GrowingNeuralGas(random_state=rs)).fit_features(
        F_tr, vs.labels[tr], vs.objects, calibrate=False)   # the paper's steps (timed) only
    t2 = time.perf_counter()
    st = mem.statistics(F_tr, vs.labels[tr])
    ho = mem.statistics(F_te, vs.labels[te])
    g = mem.gng
    return {
        "set": task["set"], "index": task["index"], "random_state": rs,
        "gng_nodes": int(g.n_nodes_), "stored_keyframes": st["nodes"],
        "iterations": int(g.n_iter_), "converged": bool(g.converged_),
        **{k: st[k] for k in ("mean_labels_per_node", "mean_nodes_per_object",
                              "mean_labels_per_view", "unique_fraction", "fraction_2_3",
                              "candidates_histogram")},
        "holdout_accuracy": ho["accuracy"], "holdout_mean_candidates": ho["mean_labels_per_view"],
        "holdout_unique_fraction": ho["unique_fraction"],
        "train_views": int(tr.sum()), "test_views": int(te.sum()),
        # hard cases (counted, not an abort): views as dark as the background
        "views_without_foreground": views_without_foreground(
            vs.images, vs.labels, vs.objects, cch.background_threshold)["count"],
        "seconds_cch": round(t1 - t0, 3), "seconds_gng": round(t2 - t1, 3),
    }


def aggregate(runs: list[dict]) -> dict:
    def agg(key):
        v = np.array([r[key] for r in runs], float)
        return {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}

    keys = ("gng_nodes", "stored_keyframes", "mean_labels_per_view", "unique_fraction",
            "fraction_2_3", "mean_labels_per_node", "mean_nodes_per_object", "holdout_accuracy",
            "holdout_mean_candidates", "seconds_cch", "seconds_gng")
    out = {k: agg(k) for k in keys}
    out["converged"] = int(sum(r["converged"] for r in runs))
    out["candidates_histogram"] = np.mean([r["candidates_histogram"] for r in runs], 0).tolist()
    return out


def render_sets(args, n_views: int) -> dict:
    """Render (or reuse) the calibration and evaluation view sets; {set: npz path}."""
    from oac_drake.object_sets import procedural_objects
    from oac_drake.objects import EVERYDAY_OBJECTS
    from oac_drake.view_protocols import render_aloi_sectors

    cache = Path(args.cache)
    sets = {"calibration": (list(EVERYDAY_OBJECTS), "builtin"),
            "evaluation": (procedural_objects(args.seed, 10), f"procedural{args.seed}")}
    paths = {}
    for name, (objs, tag) in sets.items():
        p = cache / f"gng_{tag}_seed{args.seed}_{n_views}v.npz"
        if not p.is_file():
            print(f"rendering the {name} set ({len(objs)} objects x {n_views} views) ...")
            vs = render_aloi_sectors(objs, seed=args.seed, n_views=n_views, sector_deg=SECTOR_DEG,
                                     progress=not args.quiet)
            save_view_set(p, vs)
        paths[name] = str(p)
    return paths


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench gng", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="36 views per object, 2 GNG seeds")
    ap.add_argument("--seeds", type=int, default=5, help="GNG seeds per set (default 5)")
    ap.add_argument("--cache", default=str(Path("build") / "bench_gng"),
                    help="where the rendered view sets are kept (reused when present)")
    ap.add_argument("--plot", default=None, help="PNG of the evaluation set's first run")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    run = Run("gng", argv, args)
    from oac_drake.sweep import run_tasks, sweep_options

    n_views = 36 if args.quick else 72
    n_seeds = 2 if args.quick else args.seeds
    paths = render_sets(args, n_views)
    tasks = [dict(path=paths[s], set=s, seed=args.seed, index=j)
             for s in ("calibration", "evaluation") for j in range(n_seeds)]
    runs = run_tasks(gng_task, tasks, desc="gng seeds", **sweep_options(args))
    run.record_sweep("gng seeds")
    res = {"views_per_object": n_views, "sector_deg": SECTOR_DEG, "gng_seeds": n_seeds,
           "scale_rule": {"feature_scale": 110.0, "e_max": 25000.0, "r": 5000.0,
                          "calibrated_on": "calibration set (10 built-ins x 72 views)"},
           "sets": {}, "paper": PAPER}
    for s in ("calibration", "evaluation"):
        rs = [r for r in runs if r["set"] == s]
        vs = load_view_set_npz(paths[s])
        res["sets"][s] = {"objects": vs.objects, "sectors": vs.sectors, **aggregate(rs),
                          "runs": rs}
    c, e = res["sets"]["calibration"], res["sets"]["evaluation"]
    print(f"\npaper D §IV vs oac-drake ({n_views} views per object, held-out {SECTOR_DEG:.0f}° "
          f"sector, {n_seeds} GNG seeds; e_max 25000, r 5000, CCH scale 110 fixed)")
    print(f"{'measure':<38}{'paper (other data)':>19}{'calibration set':>17}"
          f"{'evaluation set':>16}")

    def mm(d, pct=False):
        f = 100 if pct else 1
        return f"{f * d['mean']:.2f} ({f * d['min']:.0f}-{f * d['max']:.0f})" if not pct else \
            f"{f * d['mean']:.0f}%"

    rows = [("GNG nodes", "19 (18-20)", mm(c["gng_nodes"]), mm(e["gng_nodes"])),
            ("stored keyframes with labels", "-", mm(c["stored_keyframes"]),
             mm(e["stored_keyframes"])),
            ("candidate objects per view", "2.7", f"{c['mean_labels_per_view']['mean']:.2f}",
             f"{e['mean_labels_per_view']['mean']:.2f}"),
            ("uniquely identified views", "6%", mm(c["unique_fraction"], True),
             mm(e["unique_fraction"], True)),
            ("views with 2-3 candidates", "80%", mm(c["fraction_2_3"], True),
             mm(e["fraction_2_3"], True)),
            ("held-out sector: true object in cands", "-", mm(c["holdout_accuracy"], True),
             mm(e["holdout_accuracy"], True)),
            ("held-out sector: candidates per view", "-",
             f"{c['holdout_mean_candidates']['mean']:.2f}",
             f"{e['holdout_mean_candidates']['mean']:.2f}"),
            ("GNG + labelling seconds", "-", f"{c['seconds_gng']['mean']:.2f}",
             f"{e['seconds_gng']['mean']:.2f}")]
    for name, p, a, b in rows:
        print(f"{name:<38}{p:>19}{a:>17}{b:>16}")
    print("calibration set = the 10 built-ins the CCH scale was chosen on (its node count is "
          "not a result); evaluation set = 10 procedural objects never tuned on")
    if args.plot:
        _plot(paths["evaluation"], runs, args.plot)
    run.finish(res, seeds=[[args.seed, j] for j in range(n_seeds)])
    return 0


def _plot(path: str, runs, out: str) -> None:
    from oac_drake.commands.gng import plot_report
    from oac_drake.memory.cch import CCHExtractor, views_without_foreground
    from oac_drake.memory.gng import GrowingNeuralGas
    from oac_drake.memory.view_memory import ViewMemory

    vs = load_view_set_npz(path)
    r0 = next(r for r in runs if r["set"] == "evaluation")
    tr = vs.train
    cch = CCHExtractor(seed=r0["random_state"])
    F = cch.fit_transform(vs.images[tr])
    mem = ViewMemory(cch, GrowingNeuralGas(random_state=r0["random_state"])).fit_features(
        F, vs.labels[tr], vs.objects, calibrate=False)
    rep = {"candidates_histogram": r0["candidates_histogram"],
           "mean_labels_per_view": r0["mean_labels_per_view"]}
    for p in plot_report(rep, {"memory": mem, "features": F, "labels": vs.labels[tr]}, out):
        print(f"plot -> {p}")


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published gng result: the paper's measures on both sets."""
    c, e = result["sets"]["calibration"], result["sets"]["evaluation"]

    def mm(d):
        return f"{d['mean']:.1f} ({d['min']:.0f}–{d['max']:.0f})"

    def pct(d):
        return f"{100 * d['mean']:.0f} %"

    lines = ["| measure | paper D §IV (other data: ALOI) | calibration set (10 built-ins; "
             "scale chosen here) | evaluation set (10 procedural objects, never tuned on) |",
             "|---|---|---|---|",
             f"| GNG nodes | 19 (18–20) | {mm(c['gng_nodes'])} | {mm(e['gng_nodes'])} |",
             f"| stored keyframes (labelled nodes) | – | {mm(c['stored_keyframes'])} | "
             f"{mm(e['stored_keyframes'])} |",
             f"| candidate objects per view | 2.7 | {c['mean_labels_per_view']['mean']:.2f} | "
             f"{e['mean_labels_per_view']['mean']:.2f} |",
             f"| uniquely identified views | 6 % | {pct(c['unique_fraction'])} | "
             f"{pct(e['unique_fraction'])} |",
             f"| views with 2–3 candidates | 80 % | {pct(c['fraction_2_3'])} | "
             f"{pct(e['fraction_2_3'])} |",
             f"| held-out 90° sector: true object among candidates | – | "
             f"{100 * c['holdout_accuracy']['mean']:.1f} % (min "
             f"{100 * c['holdout_accuracy']['min']:.1f}) | "
             f"{100 * e['holdout_accuracy']['mean']:.1f} % (min "
             f"{100 * e['holdout_accuracy']['min']:.1f}) |",
             f"| held-out sector: candidates per view | – | "
             f"{c['holdout_mean_candidates']['mean']:.2f} | "
             f"{e['holdout_mean_candidates']['mean']:.2f} |",
             f"| GNG runs converged (criterion c(t)) | – | {c['converged']}/{len(c['runs'])} | "
             f"{e['converged']}/{len(e['runs'])} |"]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
