"""Benchmark: the s × t sweep of paper B (Tables 1 and 2, Figs. 3 and 4) on the ar13 protocol.

    oac-drake bench nim [--dataset DIR] [--repeats R] [--quick] [--json OUT] [--plots DIR]

For s, t ∈ {10, 20, ..., 100}: NIM-CLASS (bottom-up, Table 1) and NIM-CLASS^TD (top-down,
Table 2) accuracy over the 120 test views (10 classes × views 2..13), averaged over ``repeats``
random draws of the fixations (seed fixed). Features of every candidate fixation are computed
once per image and reused by every cell; stored fixations are nested over s and NIM-CLASS's test
fixations over t, and NIM-CLASS^TD reads its decision after each saccade, so one pass per
(s, repeat) gives a whole row. Plots: heat maps of both tables and their difference, the Fig. 4
surfaces, and the Fig. 3 curve (t = 5 over s, occluded / unoccluded / all).

The data set is rendered with ``oac_drake.views.render_ar13`` when DIR has no index.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from oac_drake.jsonio import write_json

PAPER_TABLE1 = np.array([  # NIM-CLASS, rows s = 10..100, columns t = 10..100 (paper B Table 1)
    [16.0, 18.2, 20.6, 22.1, 23.6, 23.7, 24.4, 25.3, 25.5, 26.2],
    [21.3, 26.3, 29.5, 32.1, 35.5, 38.3, 39.3, 41.1, 42.7, 43.5],
    [26.5, 32.8, 38.1, 42.5, 46.3, 49.0, 52.0, 53.3, 55.5, 57.3],
    [30.0, 39.5, 45.7, 51.1, 55.1, 58.6, 60.8, 63.1, 64.5, 66.8],
    [34.0, 45.2, 51.7, 57.0, 61.8, 64.9, 68.0, 70.0, 71.5, 73.7],
    [36.7, 49.2, 57.0, 62.7, 66.9, 70.7, 73.7, 75.3, 77.3, 78.5],
    [39.8, 52.9, 61.8, 67.7, 71.2, 75.3, 77.8, 79.6, 80.9, 82.5],
    [42.7, 57.0, 65.9, 70.9, 75.4, 77.9, 80.7, 82.9, 84.3, 85.4],
    [45.7, 60.1, 68.3, 73.8, 78.3, 81.1, 83.3, 84.8, 85.9, 87.4],
    [47.6, 63.1, 71.3, 77.0, 80.6, 83.2, 84.7, 87.1, 87.8, 89.0]])
PAPER_TABLE2 = np.array([  # NIM-CLASS^TD (paper B Table 2)
    [48.4, 47.4, 46.1, 45.0, 44.4, 43.5, 41.4, 40.6, 40.0, 39.3],
    [58.0, 61.0, 62.8, 63.6, 64.6, 64.0, 65.2, 64.5, 64.1, 64.7],
    [60.1, 66.1, 68.6, 70.8, 72.0, 73.0, 74.2, 74.6, 75.4, 75.9],
    [63.1, 68.5, 71.8, 74.1, 76.6, 77.7, 79.3, 80.1, 80.9, 81.9],
    [64.6, 71.1, 74.6, 77.6, 79.5, 80.5, 82.1, 83.6, 84.1, 84.8],
    [66.5, 72.6, 76.7, 79.2, 82.2, 82.6, 85.0, 85.8, 86.4, 87.2],
    [68.0, 75.0, 79.3, 81.3, 83.5, 85.4, 86.2, 87.6, 88.1, 89.1],
    [69.1, 76.8, 80.2, 83.0, 85.1, 86.7, 87.9, 88.6, 89.3, 89.8],
    [70.0, 77.1, 81.4, 84.7, 86.1, 87.7, 88.8, 89.9, 90.1, 91.0],
    [71.4, 78.6, 82.6, 85.5, 87.4, 89.1, 90.0, 90.5, 91.4, 92.2]])
GRID = list(range(10, 101, 10))


def _table(name: str, acc: np.ndarray, paper: np.ndarray, s_values, t_values) -> str:
    lines = [f"{name}: % correct, measured (paper) — rows s, columns t"]
    lines.append("  s\\t " + "".join(f"{t:>13d}" for t in t_values))
    for i, s in enumerate(s_values):
        cells = []
        for t in t_values:
            m = acc[i, t - 1]
            pi, pj = (s // 10 - 1, t // 10 - 1)
            ok = s in GRID and t in GRID
            cells.append(f"{m:6.1f} ({paper[pi, pj]:4.1f})" if ok else f"{m:6.1f}       ")
        lines.append(f"  {s:4d} " + "".join(f"{c:>13s}" for c in cells))
    return "\n".join(lines)


def _plots(out: Path, s_values, t_values, bu, td, fig3) -> list[str]:
    from matplotlib.figure import Figure
    import mpl_toolkits.mplot3d  # noqa: F401  (the "3d" projection)

    out.mkdir(parents=True, exist_ok=True)
    files = []
    ti = np.asarray(t_values) - 1
    B, T = bu[:, ti], td[:, ti]
    fig = Figure(figsize=(13, 4))
    axes = fig.subplots(1, 3)
    for ax, data, title, cmap, lim in (
            (axes[0], B, "NIM-CLASS (Table 1)", "viridis", (0, 100)),
            (axes[1], T, "NIM-CLASS$^{TD}$ (Table 2)", "viridis", (0, 100)),
            (axes[2], T - B, "TD − bottom-up (points)", "RdBu", (-10, 10))):
        im = ax.imshow(data, origin="lower", cmap=cmap, vmin=lim[0], vmax=lim[1], aspect="auto")
        ax.set_xticks(range(len(t_values)), t_values, fontsize=7)
        ax.set_yticks(range(len(s_values)), s_values, fontsize=7)
        ax.set_xlabel("test fixations t")
        ax.set_ylabel("storage fixations s")
        ax.set_title(title, fontsize=10)
        for i in range(data.shape[0]):
            for j in range(data.shape[1]):
                txt = f"{data[i, j]:.0f}" if cmap == "viridis" else f"{data[i, j]:+.1f}"
                ax.text(j, i, txt, ha="center", va="center", fontsize=5.5,
                        color="w" if cmap == "viridis" and data[i, j] < 60 else "k")
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    p = out / "nim_tables.png"
    fig.savefig(p, dpi=80)
    files.append(str(p))

    fig = Figure(figsize=(6.5, 5))
    ax = fig.add_subplot(projection="3d")
    S, Tm = np.meshgrid(s_values, t_values, indexing="ij")
    ax.plot_surface(Tm, S, B, color="0.6", alpha=0.8, edgecolor="k", lw=0.2)
    ax.plot_surface(Tm, S, T, color="tab:orange", alpha=0.7, edgecolor="k", lw=0.2)
    ax.set_xlabel("t")
    ax.set_ylabel("s")
    ax.set_zlabel("% correct")
    ax.set_zlim(max(0.0, 10 * np.floor(min(B.min(), T.min()) / 10) - 10), 100)
    ax.set_title("Fig. 4: NIM-CLASS (grey) and NIM-CLASS$^{TD}$ (orange)", fontsize=9)
    p = out / "nim_surface.png"
    fig.savefig(p, dpi=80)
    files.append(str(p))

    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    sv = fig3["s"]
    for key, color, label in (("bu_unoccluded", "0.35", "NIM-CLASS unoccluded"),
                              ("bu_occluded", "0.7", "NIM-CLASS occluded"),
                              ("bu_all", "k", "NIM-CLASS all")):
        ax.plot(sv, fig3[key], color=color, label=label)
    for key, ls, label in (("td_unoccluded", "--", "TD unoccluded"),
                           ("td_occluded", ":", "TD occluded"), ("td_all", "-.", "TD all")):
        ax.plot(sv, fig3[key], ls, color="tab:orange", label=label)
    ax.set_xlabel("storage fixations s")
    ax.set_ylabel("% correct at t = 5")
    ax.set_ylim(0, 100)
    ax.set_title("Fig. 3: t = 5 over s", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / "nim_fig3.png"
    fig.savefig(p, dpi=80)
    files.append(str(p))
    return files


def main(argv: list[str]) -> int:
    from oac_drake.commands.nim import add_model_arguments, dataset_features, model_params
    from oac_drake.memory.ar13 import load_ar13
    from oac_drake.memory.nim_class import evaluate

    ap = argparse.ArgumentParser(prog="oac-drake bench nim", description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", default=str(Path("build") / "ar13"),
                    help="ar13 data set directory (rendered there if it has no index.json)")
    ap.add_argument("--repeats", type=int, default=5,
                    help="random fixation draws averaged per cell (default 5)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true",
                    help="s, t in {10, 20, 40, 70, 100}, 2 repeats")
    ap.add_argument("--s-values", default=None, help="comma-separated s values (overrides)")
    ap.add_argument("--t-values", default=None, help="comma-separated t values (overrides)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--plots", default=str(Path("build") / "bench_nim"),
                    help="directory for nim_tables.png, nim_surface.png, nim_fig3.png")
    ap.add_argument("--no-progress", action="store_true")
    add_model_arguments(ap)
    args = ap.parse_args(argv)
    fp, npar = model_params(args)
    s_values = [10, 20, 40, 70, 100] if args.quick else GRID
    t_values = [10, 20, 40, 70, 100] if args.quick else GRID
    repeats = min(args.repeats, 2) if args.quick else args.repeats
    if args.s_values:
        s_values = sorted(int(v) for v in args.s_values.split(","))
    if args.t_values:
        t_values = sorted(int(v) for v in args.t_values.split(","))
    fig3_s = sorted(set(s_values) | ({5, 15, 30, 50} if args.quick else {5, 150, 200}))
    if args.s_values:
        fig3_s = list(s_values)
    t0 = time.perf_counter()

    root = Path(args.dataset)
    if not (root / "index.json").is_file():
        from oac_drake.views import render_ar13

        print(f"rendering the ar13 protocol into {root} ...")
        render_ar13(None, root, image_size=256, progress=not args.no_progress)
    ds = load_ar13(root)
    study, sl, test, tl, tviews = dataset_features(ds, fp, progress=not args.no_progress)
    t_feat = time.perf_counter() - t0
    n_min = min(len(f) for f in study)
    fig3_s = [s for s in fig3_s if s <= n_min or s in s_values]
    occ = np.array([v.occluded for v in tviews])
    t_max = max(t_values)
    s_all = sorted(set(s_values) | set(fig3_s))
    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        progress = tqdm(total=2 * repeats * len(s_all) * len(test), desc="sweep", unit="img",
                        leave=False)
    corr = {}
    for td in (False, True):
        runs = [evaluate(study, sl, test, tl, s_all, t_max, td, seed=args.seed, repeat=r,
                         params=npar, progress=progress) for r in range(repeats)]
        corr[td] = np.mean(runs, axis=0)                       # (len(s_all), n_test, t_max)
    if progress is not None:
        progress.close()
    seconds = time.perf_counter() - t0
    rows = [s_all.index(s) for s in s_values]
    bu = 100 * corr[False][rows].mean(axis=1)                  # (S, t_max)
    td = 100 * corr[True][rows].mean(axis=1)
    fr = [s_all.index(s) for s in fig3_s]
    fig3 = {"s": fig3_s, "t": 5}
    for key, c in (("bu", corr[False]), ("td", corr[True])):
        fig3[f"{key}_all"] = (100 * c[fr, :, 4].mean(axis=1)).round(2).tolist()
        fig3[f"{key}_occluded"] = (100 * c[fr][:, occ, 4].mean(axis=1)).round(2).tolist()
        fig3[f"{key}_unoccluded"] = (100 * c[fr][:, ~occ, 4].mean(axis=1)).round(2).tolist()

    print(_table("Table 1, NIM-CLASS", bu, PAPER_TABLE1, s_values, t_values))
    print(_table("Table 2, NIM-CLASS^TD", td, PAPER_TABLE2, s_values, t_values))
    ti = np.asarray(t_values) - 1
    diff = td[:, ti] - bu[:, ti]
    mask = (np.asarray(s_values)[:, None] >= 20) & (np.asarray(t_values)[None, :] <= 40)
    i100 = s_values.index(100) if 100 in s_values else len(s_values) - 1
    final_bu, final_td = float(bu[i100, t_max - 1]), float(td[i100, t_max - 1])
    c100 = {k: corr[k][s_all.index(s_values[i100]), :, t_max - 1] for k in (False, True)}
    goals = {
        "td_at_s100_t100_ge_92": final_td >= 92.0,
        "td_ahead_all_cells_s_ge_20_t_le_40": bool(np.all(diff[mask] > 0)),
        "sweep_le_600_s": seconds <= 600.0,
    }
    print(f"\ns = t = {s_values[i100]}: NIM-CLASS {final_bu:.1f}% (paper 89.0), NIM-CLASS^TD "
          f"{final_td:.1f}% (paper 92.2)")
    print(f"  unoccluded: NIM-CLASS {100 * c100[False][~occ].mean():.1f}% (paper 96.8), TD "
          f"{100 * c100[True][~occ].mean():.1f}% (paper 97.4)")
    print(f"  occluded:   NIM-CLASS {100 * c100[False][occ].mean():.1f}%, TD "
          f"{100 * c100[True][occ].mean():.1f}%")
    print(f"TD − bottom-up over cells s >= 20, t <= 40: min {diff[mask].min():+.1f}, mean "
          f"{diff[mask].mean():+.1f} points; over all cells mean {diff.mean():+.1f}")
    print("Fig. 3 (t = 5): s " + " ".join(f"{s:>5d}" for s in fig3_s))
    for key in ("bu_unoccluded", "bu_occluded", "bu_all", "td_all"):
        print(f"  {key:14s}" + " ".join(f"{v:5.1f}" for v in fig3[key]))
    print(f"goals: {goals}")
    print(f"time: {seconds:.1f} s total ({t_feat:.1f} s features), {repeats} repeats, "
          f"{len(s_all)} s values (shared CPU: pessimistic)")
    files = _plots(Path(args.plots), s_values, t_values, bu, td, fig3) if args.plots else []
    result = {
        "benchmark": "nim", "paper": "B, Tables 1-2, Figs. 3-4", "seed": args.seed,
        "repeats": repeats, "quick": args.quick, "dataset": str(root),
        "s_values": s_values, "t_values": t_values,
        "table1_bottom_up": bu[:, ti].round(2).tolist(),
        "table2_top_down": td[:, ti].round(2).tolist(),
        "paper_table1": PAPER_TABLE1.tolist(), "paper_table2": PAPER_TABLE2.tolist(),
        "accuracy_s100_t100": {"bottom_up": final_bu, "top_down": final_td,
                               "paper_bottom_up": 89.0, "paper_top_down": 92.2},
        "accuracy_occluded": {"bottom_up": float(100 * c100[False][occ].mean()),
                              "top_down": float(100 * c100[True][occ].mean())},
        "accuracy_unoccluded": {"bottom_up": float(100 * c100[False][~occ].mean()),
                                "top_down": float(100 * c100[True][~occ].mean()),
                                "paper_bottom_up": 96.8, "paper_top_down": 97.4},
        "td_minus_bu_min_s_ge_20_t_le_40": float(diff[mask].min()),
        "fig3": fig3, "goals": goals, "seconds": seconds, "seconds_features": t_feat,
        "plots": files,
        "params": {"features": fp.__dict__, "memory": {k: v for k, v in npar.__dict__.items()}},
    }
    if args.json:
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
