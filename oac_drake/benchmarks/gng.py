"""Benchmark: paper D's view memory on 10 built-in objects × 72 views rendered in Drake.

Renders the ALOI-protocol view set (or reuses ``--views DIR``), learns the CCH quantisation,
trains the growing neural gas with the paper's parameters for several seeds, labels the nodes
and prints the paper's figures beside ours (§IV: 19 nodes (18–20), 2.7 candidates per view,
6% unique views, 80% with 2–3 candidates), then the held-out recognition (train on even
angles, classify the odd ones).

    oac-drake bench gng [--quick] [--seeds 5] [--views DIR] [--color R,G,B] [--json OUT]
                        [--plot OUT.png]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from oac_drake.jsonio import write_json

PAPER = {"nodes": 19, "mean_labels_per_view": 2.7, "unique_fraction": 0.06, "fraction_2_3": 0.80}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench gng", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="36 views per object, 2 seeds")
    ap.add_argument("--seeds", type=int, default=5, help="GNG seeds (default 5)")
    ap.add_argument("--views", default=None, help="reuse a rendered view set instead")
    ap.add_argument("--color", default=None,
                    help="render every object in one colour R,G,B (0..1): a shape-only set, "
                         "closer to the paper's similar-coloured ALOI objects")
    ap.add_argument("--json", default=None)
    ap.add_argument("--plot", default=None, help="PNG of the seed-0 network / error / Fig. 6")
    args = ap.parse_args(argv)

    from oac_drake.commands.gng import plot_report, train_and_report
    from oac_drake.objects import EVERYDAY_OBJECTS
    from oac_drake.views import load_view_set, render_aloi

    n_views = 36 if args.quick else 72
    seeds = list(range(2 if args.quick else args.seeds))
    render_s = None
    if args.views:
        vdir = Path(args.views)
    else:
        vdir = Path(tempfile.mkdtemp(prefix="oac_gng_views_"))
        names = list(EVERYDAY_OBJECTS)
        t0 = time.perf_counter()
        color = None if args.color is None else tuple(float(v) for v in args.color.split(","))
        render_aloi(names, vdir, n_views=n_views, progress=True, color=color)
        render_s = time.perf_counter() - t0
    vs = load_view_set(vdir)

    runs = []
    art0 = None
    for s in seeds:
        rep, art = train_and_report(vs, seed=s, holdout=True)
        runs.append(rep)
        if art0 is None:
            art0 = (rep, art)
        print(f"  seed {s}: {rep['nodes']} nodes, {rep['mean_labels_per_view']:.2f} candidates "
              f"per view, unique {100 * rep['unique_fraction']:.0f}%, held-out "
              f"{100 * rep['holdout']['accuracy']:.1f}%, {rep['seconds']:.2f} s")

    def agg(key, sub=None):
        v = np.array([(r[sub][key] if sub else r[key]) for r in runs], float)
        return float(v.mean()), float(v.min()), float(v.max())

    nodes = agg("nodes")
    raw = agg("gng_nodes_before_pruning")
    res = {
        "benchmark": "gng", "objects": vs.objects, "views": int(len(vs.labels)),
        "views_per_object": n_views, "seeds": seeds,
        "nodes_mean": nodes[0], "nodes_min": nodes[1], "nodes_max": nodes[2],
        "gng_nodes_mean": raw[0], "gng_nodes_min": raw[1], "gng_nodes_max": raw[2],
        "mean_labels_per_view": agg("mean_labels_per_view")[0],
        "unique_fraction": agg("unique_fraction")[0],
        "fraction_2_3": agg("fraction_2_3")[0],
        "mean_labels_per_node": agg("mean_labels_per_node")[0],
        "mean_nodes_per_object": agg("mean_nodes_per_object")[0],
        "candidates_histogram": np.mean([r["candidates_histogram"] for r in runs], 0).tolist(),
        "train_seconds_mean": agg("seconds")[0],
        "cch_seconds_mean": agg("seconds_cch")[0],
        "gng_seconds_mean": agg("seconds_gng")[0],
        "iterations_mean": agg("iterations")[0],
        "holdout_accuracy": agg("accuracy", "holdout")[0],
        "holdout_accuracy_min": agg("accuracy", "holdout")[1],
        "holdout_mean_candidates": agg("mean_candidates", "holdout")[0],
        "render_seconds": render_s, "color": args.color,
        "paper": PAPER,
        "runs": runs,
    }
    res["goals"] = {
        "nodes_15_25": 15 <= nodes[1] and nodes[2] <= 25,
        "candidates_le_2_7": res["mean_labels_per_view"] <= 2.7,
        "holdout_ge_95": res["holdout_accuracy"] >= 0.95,
        "gng_training_le_2s": res["gng_seconds_mean"] <= 2.0,
    }
    print()
    print(f"paper D §IV vs oac-drake ({len(vs.objects)} objects x {n_views} views, "
          f"{len(seeds)} seeds; timings on a shared 2-core machine are pessimistic)")
    print(f"{'measure':<34}{'paper':>10}{'ours':>16}")
    rows = [
        ("GNG nodes", "19 (18-20)", f"{raw[0]:.1f} ({raw[1]:.0f}-{raw[2]:.0f})"),
        ("keyframes with labels (stored)", "-", f"{nodes[0]:.1f} ({nodes[1]:.0f}-{nodes[2]:.0f})"),
        ("candidate objects per view", "2.7", f"{res['mean_labels_per_view']:.2f}"),
        ("uniquely identified views", "6%", f"{100 * res['unique_fraction']:.0f}%"),
        ("views with 2-3 candidates", "80%", f"{100 * res['fraction_2_3']:.0f}%"),
        ("mean labels per node", "-", f"{res['mean_labels_per_node']:.2f}"),
        ("mean nodes per object", "-", f"{res['mean_nodes_per_object']:.2f}"),
        ("held-out: true object in cands", ">=95% goal", f"{100 * res['holdout_accuracy']:.1f}%"),
        ("held-out: candidates per view", "-", f"{res['holdout_mean_candidates']:.2f}"),
        ("GNG + labelling seconds", "<=2 s goal", f"{res['gng_seconds_mean']:.2f}"),
        (f"CCH (k-means + {len(vs.labels)} CCHs) s", "-", f"{res['cch_seconds_mean']:.2f}"),
    ]
    for name, p, o in rows:
        print(f"{name:<34}{p:>10}{o:>16}")
    print("goals: " + ", ".join(f"{k}={'met' if v else 'NOT met'}" for k, v in res["goals"].items()))
    if args.plot and art0 is not None:
        for p in plot_report(art0[0], art0[1], args.plot):
            print(f"plot -> {p}")
    if args.json:
        write_json(args.json, res)
        print(f"json -> {args.json}")
    return 0
