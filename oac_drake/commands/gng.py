"""``oac-drake gng``: train the view memory (CCH + growing neural gas, paper D) on a view set."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from oac_drake.jsonio import write_json

#: e_max values of the paper's parameter evaluation (Fig. 3b: e_max ∈ [10000 : 50000]).
SWEEP_E_MAX = (10000, 15000, 20000, 25000, 30000, 35000, 40000, 45000, 50000)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "gng", help="train the CCH + growing-neural-gas view memory on a view set (paper D)",
        description="Learn CCH features (80 clusters per channel), train the growing neural gas "
                    "(paper D steps 1-11, termination on the smoothed error), label the nodes "
                    "(Eqs. 3-7) and report the paper's measures.")
    p.add_argument("--views", required=True, help="view-set directory (oac-drake views --out)")
    p.add_argument("--e-max", type=float, default=None, help="maximum node error (paper 25000)")
    p.add_argument("--r", type=float, default=None, help="termination range r (paper 5000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--holdout", action="store_true",
                   help="also train on every other view per object and classify the rest")
    p.add_argument("--sweep", action="store_true",
                   help="sweep e_max over 10000..50000 (Fig. 3b)")
    p.add_argument("--save", default=None, help="write the trained memory (.npz)")
    p.add_argument("--json", default=None, help="write the report as JSON")
    p.add_argument("--plot", default=None,
                   help="PNG: network in 2D (Fig. 2), error curve (Fig. 3a), Fig. 6 histogram; "
                        "with --sweep also <plot>_sweep.png (Fig. 3b)")
    p.set_defaults(func=handler)


def _gng(e_max, r, seed):
    from oac_drake.memory.gng import GrowingNeuralGas

    kw = {"random_state": seed}
    if e_max is not None:
        kw["e_max"] = float(e_max)
    if r is not None:
        kw["r"] = float(r)
    return GrowingNeuralGas(**kw)


def holdout_split(vs) -> tuple[np.ndarray, np.ndarray]:
    """Boolean train/test masks: per object, views in angle order alternate train/test."""
    train = np.zeros(len(vs.labels), bool)
    for c in np.unique(vs.labels):
        idx = np.flatnonzero(vs.labels == c)
        idx = idx[np.argsort(vs.angles_deg[idx], kind="stable")]
        train[idx[::2]] = True
    return train, ~train


def train_and_report(vs, e_max=None, r=None, seed=0, holdout=False, sweep=False,
                     sweep_seeds=(0, 1, 2)) -> tuple[dict, dict]:
    """Train on the whole view set; returns (report for JSON, artefacts for plotting)."""
    from oac_drake.errors import DataError
    from oac_drake.memory.cch import CCHExtractor
    from oac_drake.memory.view_memory import ViewMemory

    if len(vs.labels) < 2:
        raise DataError(f"view set: needs at least 2 views, got {len(vs.labels)}")
    t0 = time.perf_counter()
    cch = CCHExtractor(seed=seed)
    F = cch.fit_transform(vs.images)
    t2 = time.perf_counter()
    mem = ViewMemory(cch, _gng(e_max, r, seed))
    mem.fit_features(F, vs.labels, vs.objects)
    t3 = time.perf_counter()
    st = mem.statistics(F, vs.labels)
    g = mem.gng
    report = {
        "views": int(len(vs.labels)), "objects": list(vs.objects),
        **{k: st[k] for k in ("nodes", "mean_labels_per_node", "mean_nodes_per_object",
                              "mean_labels_per_view", "unique_fraction", "fraction_2_3",
                              "candidates_histogram")},
        "gng_nodes_before_pruning": int(g.n_nodes_),
        "iterations": int(g.n_iter_), "converged": bool(g.converged_),
        "e_max": float(g.e_max), "r": float(g.r), "feature_scale": float(cch.feature_scale),
        "seconds": t3 - t0, "seconds_cch": t2 - t0, "seconds_gng": t3 - t2,
    }
    art = {"memory": mem, "features": F, "labels": vs.labels}
    if holdout:
        tr, te = holdout_split(vs)
        if tr.sum() < 2 or te.sum() < 1:
            raise DataError("view set: too few views per object for a train/test split")
        cch_h = CCHExtractor(seed=seed)
        Fh = np.zeros_like(F)
        Fh[tr] = cch_h.fit_transform(vs.images[tr])
        Fh[te] = cch_h.transform(vs.images[te])
        mh = ViewMemory(cch_h, _gng(e_max, r, seed)).fit_features(Fh[tr], vs.labels[tr],
                                                                  vs.objects)
        sh = mh.statistics(Fh[te], vs.labels[te])
        report["holdout"] = {"train_views": int(tr.sum()), "test_views": int(te.sum()),
                             "nodes": sh["nodes"], "accuracy": sh["accuracy"],
                             "mean_candidates": sh["mean_labels_per_view"],
                             "unique_fraction": sh["unique_fraction"]}
    if sweep:
        rows = []
        for em in SWEEP_E_MAX:
            per = []
            for s in sweep_seeds:
                m = ViewMemory(cch, _gng(em, None if r is None else r * em / g.e_max, s))
                m.fit_features(F, vs.labels, vs.objects)
                q = m.statistics(F, vs.labels)
                per.append((q["nodes"], q["mean_labels_per_node"], q["mean_nodes_per_object"],
                            q["mean_labels_per_view"]))
            a = np.mean(per, 0)
            rows.append({"e_max": float(em), "nodes": float(a[0]),
                         "mean_labels_per_node": float(a[1]),
                         "mean_nodes_per_object": float(a[2]),
                         "mean_labels_per_view": float(a[3])})
        report["sweep"] = rows
    return report, art


def plot_report(report: dict, art: dict, path: str | Path) -> list[Path]:
    """Fig. 2 (network projected to 2D), Fig. 3a (E(t), M(t), band), Fig. 6 (candidates)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mem, F, y = art["memory"], art["features"], art["labels"]
    g = mem.gng
    mu = F.mean(0)
    _, _, Vt = np.linalg.svd(F - mu, full_matrices=False)
    P = Vt[:2].T
    f2, n2 = (F - mu) @ P, (mem.nodes - mu) @ P
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    cmap = plt.get_cmap("tab10")
    for c, name in enumerate(mem.object_names):
        sel = y == c
        ax[0].scatter(f2[sel, 0], f2[sel, 1], s=8, color=cmap(c % 10), label=name, alpha=0.7)
    for a, b in mem.edges:
        ax[0].plot(n2[[a, b], 0], n2[[a, b], 1], "k-", lw=1)
    ax[0].scatter(n2[:, 0], n2[:, 1], s=60, c="k", marker="o", zorder=3, label="nodes")
    ax[0].set_title(f"GNG: {mem.n_nodes} keyframes for {len(y)} views (Fig. 2)")
    ax[0].set_xlabel("eigenvector 1")
    ax[0].set_ylabel("eigenvector 2")
    ax[0].legend(fontsize=7, ncol=2, loc="best")
    E, M = g.history_["E"], g.history_["M"]
    t = np.arange(1, len(E) + 1)
    ax[1].plot(t, E, lw=0.6, color="0.6", label="E(t)")
    ax[1].plot(t, M, lw=1.5, color="C0", label="M(t) (200-iteration mean)")
    lo, hi = g.termination_band_
    if np.isfinite(lo):
        ax[1].axhline(lo, color="C3", ls="--", lw=1)
        ax[1].axhline(hi, color="C3", ls="--", lw=1, label=f"band (r = {g.r:g})")
    for it in g.insertions_:
        ax[1].axvline(it, color="C2", lw=0.3, alpha=0.5)
    ax[1].set_xlabel("iteration t")
    ax[1].set_ylabel("overall error")
    ax[1].set_title(f"error, e_max = {g.e_max:g}; {g.n_iter_} iterations (Fig. 3a)")
    ax[1].legend(fontsize=8)
    h = np.asarray(report["candidates_histogram"]) * 100
    k = np.arange(1, len(h) + 1)
    ax[2].bar(k, h, color="C1")
    ax[2].set_xticks(k)
    ax[2].set_xlabel("number of candidate objects")
    ax[2].set_ylabel("% of views")
    ax[2].set_title(f"views by candidates: mean {report['mean_labels_per_view']:.2f} (Fig. 6)")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    paths = [out]
    if "sweep" in report:
        rows = report["sweep"]
        em = [r["e_max"] for r in rows]
        fig, ax1 = plt.subplots(figsize=(6, 4))
        ax1.plot(em, [r["mean_labels_per_node"] for r in rows], "o-", color="C0",
                 label="mean labels per node L̄")
        ax1.set_xlabel("e_max")
        ax1.set_ylabel("L̄", color="C0")
        ax2 = ax1.twinx()
        ax2.plot(em, [r["mean_nodes_per_object"] for r in rows], "s-", color="C3",
                 label="mean nodes per object Ī")
        ax2.set_ylabel("Ī", color="C3")
        ax1.set_title("e_max sweep (Fig. 3b)")
        fig.tight_layout()
        sp = out.with_name(out.stem + "_sweep.png")
        fig.savefig(sp, dpi=80)
        plt.close(fig)
        paths.append(sp)
    return paths


def print_report(report: dict) -> None:
    print(f"views {report['views']}, objects {len(report['objects'])}: nodes {report['nodes']}, "
          f"mean labels/node {report['mean_labels_per_node']:.2f}, mean nodes/object "
          f"{report['mean_nodes_per_object']:.2f}, mean labels/view "
          f"{report['mean_labels_per_view']:.2f}, unique {100 * report['unique_fraction']:.0f}%, "
          f"2-3 candidates {100 * report['fraction_2_3']:.0f}%, {report['iterations']} "
          f"iterations, {report['seconds']:.2f} s (CCH {report['seconds_cch']:.2f} s, GNG + labels "
          f"{report['seconds_gng']:.2f} s)")
    if "holdout" in report:
        h = report["holdout"]
        print(f"held-out views: {h['test_views']} classified, true object among candidates "
              f"{100 * h['accuracy']:.1f}%, mean candidates {h['mean_candidates']:.2f}")
    for row in report.get("sweep", []):
        print(f"  e_max {row['e_max']:>7.0f}: nodes {row['nodes']:5.1f}  L̄ "
              f"{row['mean_labels_per_node']:.2f}  Ī {row['mean_nodes_per_object']:.2f}")


def handler(args) -> int:
    from oac_drake.views import load_view_set

    vs = load_view_set(args.views)
    report, art = train_and_report(vs, args.e_max, args.r, args.seed, args.holdout, args.sweep)
    print_report(report)
    if args.save:
        p = art["memory"].save(args.save)
        print(f"memory -> {p}")
    if args.plot:
        for p in plot_report(report, art, args.plot):
            print(f"plot -> {p}")
    if args.json:
        write_json(args.json, report)
    return 0
