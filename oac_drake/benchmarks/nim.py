"""Benchmark: the s × t sweep of paper B (Tables 1 and 2, Figs. 3 and 4) on a fair AR-like set.

    oac-drake bench nim [--quick] [--repeats R] [--seed S] [--workers N | --address ADDR]
                        [--dataset DIR] [--validation DIR] [--params validated|given]
                        [--json OUT] [--publish] [--plots DIR]

**Test set.** The ten built-in objects rendered with the session protocol of
:func:`oac_drake.view_protocols.render_ar13_session`, session ``--seed`` (default 1000): one
study view per class, and 12 test views that each differ from it in pose (yaw ±10–25°, tilt
±6°) and scale (zoom 0.8–1.12, shift ±6 %) *as well as* in light or occlusion — like the AR
set's second session, where nothing matches the study image. (The earlier protocol kept views
5–13 at the study pose, so they were nearly the training image.)

**Hyperparameters** (patch size, pyramid scales, inhibition radius) are chosen on a
**validation set of other objects**: ten procedural objects (:mod:`oac_drake.object_sets`, set
0) rendered with the same protocol (session 0). Each grid point is scored by the mean accuracy
of NIM-CLASS and NIM-CLASS^TD over s, t ∈ ``--select-cells`` (1 repeat); the best one is then
run once on the test set. The test set is never used to choose anything (``--params given``
runs the command-line parameters instead, e.g. to reproduce a point of the grid).

For s, t ∈ {10, 20, ..., 100}: NIM-CLASS (bottom-up, Table 1) and NIM-CLASS^TD (top-down,
Table 2) accuracy over the 120 test views, averaged over ``repeats`` random draws of the
fixations (draw r of row s seeded by (seed, r, s), so a cell is the same for any ``--workers``).
Each (variant, repeat, s) is one task of the sweep; a worker computes the features of a data
set once and keeps them. Plots: heat maps of both tables and their difference, the Fig. 4
surfaces, and the Fig. 3 curve (t = 5 over s, occluded / unoccluded / all).

The paper's numbers are for faces of the AR database; ours for rendered objects: beside ours
they are "paper (other data)".
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments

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
    lines = [f"{name}: % correct, measured (paper, other data) — rows s, columns t"]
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


#: default hyperparameter grid searched on the validation set
DEFAULT_GRID = "patch_size=32,48,64;n_scales=3,4;inhibition_radius=0,16"
FEATURE_KEYS = ("patch_size", "n_scales", "n_orientations")
MEMORY_KEYS = ("pca_dim", "inhibition_radius", "min_spatial_distance", "rule")

_FEATURE_CACHE: dict = {}


def parse_grid(text: str) -> list[dict]:
    """``"patch_size=32,64;n_scales=3,4"`` → every combination as a dict (grid order)."""
    axes = []
    for part in [p for p in text.split(";") if p.strip()]:
        if "=" not in part:
            from oac_drake.errors import InputError

            raise InputError(f"--grid: expected NAME=V1,V2;... , got {part!r}")
        k, vals = part.split("=", 1)
        k = k.strip()
        if k not in FEATURE_KEYS + MEMORY_KEYS:
            from oac_drake.errors import InputError

            raise InputError(f"--grid: unknown parameter {k!r}; expected one of "
                             f"{', '.join(FEATURE_KEYS + MEMORY_KEYS)}")
        conv = str if k == "rule" else (float if k in ("inhibition_radius",
                                                      "min_spatial_distance") else int)
        axes.append([(k, conv(v)) for v in vals.split(",") if v.strip()])
    return [dict(c) for c in itertools.product(*axes)] if axes else [{}]


def split_params(base_fp, base_np, point: dict):
    """(FeatureParams, NimParams) of ``base`` with the grid point's values."""
    from dataclasses import replace

    fp = replace(base_fp, **{k: v for k, v in point.items() if k in FEATURE_KEYS})
    npar = replace(base_np, **{k: v for k, v in point.items() if k in MEMORY_KEYS})
    return fp, npar


def features_of(root: str, fp_dict: dict):
    """Features of every study and test view of the ar13 set ``root`` with FeatureParams
    ``fp_dict``, computed once per process (each worker keeps its own)."""
    from oac_drake.commands.nim import dataset_features
    from oac_drake.memory.ar13 import load_ar13
    from oac_drake.memory.nim_features import FeatureParams

    key = (str(Path(root).resolve()), tuple(sorted(fp_dict.items())))
    if key not in _FEATURE_CACHE:
        if len(_FEATURE_CACHE) >= 4:
            _FEATURE_CACHE.pop(next(iter(_FEATURE_CACHE)))
        ds = load_ar13(root)
        study, sl, test, tl, tviews = dataset_features(ds, FeatureParams(**fp_dict))
        _FEATURE_CACHE[key] = (study, sl, test, tl,
                               np.array([v.occluded for v in tviews]), [v.view for v in tviews])
    return _FEATURE_CACHE[key]


def nim_rows_task(task: dict) -> np.ndarray:
    """Task of the test sweep: (n_test, t_max) bool, correct or not after each fixation, for one
    variant (``top_down``), one repeat and one s (``task``: root, fp, np, s, t_max, top_down,
    seed, repeat)."""
    from oac_drake.memory.nim_class import NimParams, evaluate

    study, sl, test, tl, _, _ = features_of(task["root"], task["fp"])
    return evaluate(study, sl, test, tl, [task["s"]], task["t_max"], task["top_down"],
                    seed=task["seed"], repeat=task["repeat"],
                    params=NimParams(**task["np"]), hard="count")[0]


def nim_validation_task(task: dict) -> list[dict]:
    """Task of the validation sweep: for one front end (``task["fp"]``, features computed once)
    and each of its memory variants (``task["variants"]``: [{point, np}]), the accuracies on the
    validation set at every s, t in ``task["cells"]``, for both variants of the classifier."""
    from oac_drake.memory.nim_class import NimParams, evaluate

    study, sl, test, tl, _, _ = features_of(task["root"], task["fp"])
    cells = [int(c) for c in task["cells"]]
    n_min = _fewest(study)
    s_vals = [c for c in cells if c <= n_min]
    t_max = min(max(cells), _fewest(test))
    t_vals = [c for c in cells if c <= t_max]
    results = []
    for var in task["variants"]:
        out = {"point": var["point"], "s_values": s_vals, "t_values": t_vals}
        for name, td in (("bottom_up", False), ("top_down", True)):
            c = evaluate(study, sl, test, tl, s_vals, t_max, td, seed=task["seed"], repeat=0,
                         params=NimParams(**var["np"]), hard="count")
            acc = 100 * c.mean(axis=1)[:, np.asarray(t_vals) - 1]        # (S, T)
            out[name] = acc.round(2).tolist()
            out[f"{name}_mean"] = float(acc.mean())
        out["score"] = 0.5 * (out["bottom_up_mean"] + out["top_down_mean"])
        results.append(out)
    return results


def _fewest(feats) -> int:
    """Fewest contour locations of the views that have any (a view with none is a hard case,
    counted by ``nim_class.evaluate(hard="count")``, and does not cap s or t)."""
    n = [len(f) for f in feats if len(f)]
    return min(n) if n else 0


def ensure_sets(args) -> tuple[Path, Path | None]:
    """The test set (rendered from the built-ins, session --seed, unless --dataset exists) and
    the validation set (procedural objects set 0, session --validation-seed)."""
    test_root = Path(args.dataset) if args.dataset else (
        Path("build") / f"ar13_session{args.seed}")
    if not (test_root / "index.json").is_file():
        from oac_drake.objects import EVERYDAY_OBJECTS
        from oac_drake.view_protocols import render_ar13_session

        print(f"rendering the ar13 test session {args.seed} of the built-in objects into "
              f"{test_root} ...")
        render_ar13_session(list(EVERYDAY_OBJECTS), test_root, seed=args.seed,
                            progress=not args.no_progress)
    if args.params != "validated":
        return test_root, None
    val_root = Path(args.validation) if args.validation else (
        Path("build") / f"ar13_validation{args.validation_seed}")
    if not (val_root / "index.json").is_file():
        from oac_drake.object_sets import procedural_objects
        from oac_drake.view_protocols import render_ar13_session

        print(f"rendering the validation set (procedural objects set {args.validation_seed}, "
              f"session {args.validation_seed}) into {val_root} ...")
        render_ar13_session(procedural_objects(args.validation_seed, 10), val_root,
                            seed=args.validation_seed, progress=not args.no_progress)
    if val_root.resolve() == test_root.resolve():
        from oac_drake.errors import InputError

        raise InputError("--validation: the validation set must not be the test set")
    return test_root, val_root


def main(argv: list[str]) -> int:
    from dataclasses import asdict

    from oac_drake.commands.nim import add_model_arguments, model_params
    from oac_drake.sweep import run_tasks, sweep_options

    ap = argparse.ArgumentParser(prog="oac-drake bench nim", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default=None,
                    help="ar13 test set directory (default build/ar13_session<seed>, rendered "
                         "there with the session protocol if it has no index.json)")
    ap.add_argument("--validation", default=None,
                    help="ar13 validation set for choosing the hyperparameters (default "
                         "build/ar13_validation<validation-seed>: procedural objects)")
    ap.add_argument("--validation-seed", type=int, default=0,
                    help="procedural object set and session of the validation set")
    ap.add_argument("--params", choices=("validated", "given"), default="validated",
                    help="validated: choose the grid point best on the validation set; given: "
                         "use the model parameters of the command line")
    ap.add_argument("--grid", default=DEFAULT_GRID,
                    help="hyperparameter grid searched on the validation set")
    ap.add_argument("--select-cells", default="10,40,100",
                    help="s and t values whose mean accuracy scores a grid point")
    ap.add_argument("--repeats", type=int, default=5,
                    help="random fixation draws averaged per cell (default 5)")
    ap.add_argument("--quick", action="store_true",
                    help="s, t in {10, 20, 40, 70, 100}, 2 repeats, a 2-point grid")
    ap.add_argument("--s-values", default=None, help="comma-separated s values (overrides)")
    ap.add_argument("--t-values", default=None, help="comma-separated t values (overrides)")
    ap.add_argument("--plots", default=str(Path("build") / "bench_nim"),
                    help="directory for nim_tables.png, nim_surface.png, nim_fig3.png")
    ap.add_argument("--no-progress", action="store_true")
    add_model_arguments(ap)
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    if args.quiet:
        args.no_progress = True
    run = Run("nim", argv, args)
    fp0, np0 = model_params(args)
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
    test_root, val_root = ensure_sets(args)
    opts = sweep_options(args)

    validation = None
    fp, npar = fp0, np0
    if val_root is not None:
        grid = parse_grid("patch_size=32,64" if args.quick and args.grid == DEFAULT_GRID
                          else args.grid)
        cells = [int(v) for v in args.select_cells.split(",") if v.strip()]
        by_fp: dict = {}
        for point in grid:
            f, m = split_params(fp0, np0, point)
            key = tuple(sorted(asdict(f).items()))
            by_fp.setdefault(key, (asdict(f), []))[1].append({"point": point, "np": asdict(m)})
        vtasks = [dict(root=str(val_root), fp=f, variants=v, cells=cells,
                       seed=args.validation_seed) for f, v in by_fp.values()]
        scores = [r for rs in run_tasks(nim_validation_task, vtasks, desc="nim validation",
                                        **opts) for r in rs]
        run.record_sweep("validation grid")
        best = int(np.argmax([v["score"] for v in scores]))
        fp, npar = split_params(fp0, np0, scores[best]["point"])
        validation = {"dataset": str(val_root), "grid": args.grid if not args.quick else
                      "patch_size=32,64", "cells": cells, "points": scores,
                      "chosen": scores[best]["point"], "chosen_score": scores[best]["score"]}
        print("validation (other objects): grid point -> mean % correct BU / TD over s, t in "
              f"{cells}")
        for v in scores:
            mark = "  <- chosen" if v is scores[best] else ""
            print(f"  {v['point']}: {v['bottom_up_mean']:.1f} / {v['top_down_mean']:.1f}{mark}")
    t_feat0 = time.perf_counter()
    from oac_drake.memory.nim_class import hard_cases

    study, _, test, _, occ, _ = features_of(str(test_root), asdict(fp))
    t_feat = time.perf_counter() - t_feat0
    n_min = _fewest(study)
    fig3_s = [s for s in fig3_s if s <= n_min or s in s_values]
    t_max = max(t_values)
    s_all = sorted(set(s_values) | set(fig3_s))
    tasks = [dict(root=str(test_root), fp=asdict(fp), np=asdict(npar), s=s, t_max=t_max,
                  top_down=td, seed=args.seed, repeat=r)
             for td in (False, True) for r in range(repeats) for s in s_all]
    out = run_tasks(nim_rows_task, tasks, desc="nim test sweep", **opts)
    run.record_sweep("test sweep")
    corr = {}
    for td in (False, True):
        arr = np.zeros((repeats, len(s_all), len(test), t_max))
        for task, c in zip(tasks, out):
            if task["top_down"] == td:
                arr[task["repeat"], s_all.index(task["s"])] = c
        corr[td] = arr.mean(axis=0)                        # (len(s_all), n_test, t_max)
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
        "td_ahead_all_cells_s_ge_20_t_le_40": bool(np.all(diff[mask] > 0)) if mask.any() else None,
        "sweep_le_600_s": seconds <= 600.0,
    }
    print(f"\ns = t = {s_values[i100]}: NIM-CLASS {final_bu:.1f}% (paper, other data: 89.0), "
          f"NIM-CLASS^TD {final_td:.1f}% (paper, other data: 92.2)")
    print(f"  unoccluded: NIM-CLASS {100 * c100[False][~occ].mean():.1f}% (paper, other data: "
          f"96.8), TD {100 * c100[True][~occ].mean():.1f}% (paper, other data: 97.4)")
    print(f"  occluded:   NIM-CLASS {100 * c100[False][occ].mean():.1f}%, TD "
          f"{100 * c100[True][occ].mean():.1f}%")
    if mask.any():
        print(f"TD − bottom-up over cells s >= 20, t <= 40: min {diff[mask].min():+.1f}, mean "
              f"{diff[mask].mean():+.1f} points; over all cells mean {diff.mean():+.1f}")
    print("Fig. 3 (t = 5): s " + " ".join(f"{s:>5d}" for s in fig3_s))
    for key in ("bu_unoccluded", "bu_occluded", "bu_all", "td_all"):
        print(f"  {key:14s}" + " ".join(f"{v:5.1f}" for v in fig3[key]))
    hard = hard_cases(study, test, max(s_all), t_max)
    if any(hard.values()):
        print(f"hard cases (counted, not correct when they have no contour location): "
              f"{len(hard['test_empty'])} test views without contours, "
              f"{len(hard['test_short'])} with fewer than t = {t_max}, "
              f"{len(hard['study_empty']) + len(hard['study_short'])} study views short of s")
    print(f"goals: {goals}")
    print(f"time: {seconds:.1f} s total ({t_feat:.1f} s test features here), {repeats} repeats, "
          f"{len(s_all)} s values, {opts['workers']} worker(s)")
    files = _plots(Path(args.plots), s_values, t_values, bu, td, fig3) if args.plots else []
    result = {
        "paper": "B, Tables 1-2, Figs. 3-4 (AR faces: other data)",
        "repeats": repeats, "quick": args.quick, "dataset": str(test_root),
        "protocol": "ar13 session (every test view changes pose and scale as well as light or "
                    "occlusion)",
        "validation": validation,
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
        "td_minus_bu_min_s_ge_20_t_le_40": float(diff[mask].min()) if mask.any() else None,
        "td_minus_bu_mean_s_ge_20_t_le_40": float(diff[mask].mean()) if mask.any() else None,
        "td_minus_bu_at_t10": ([round(float(v), 2) for v in diff[:, list(t_values).index(10)]]
                               if 10 in t_values else None),
        "fig3": fig3, "goals": goals, "seconds": seconds, "seconds_test_features": t_feat,
        "plots": files, "hard_cases": {k: len(v) for k, v in hard.items()},
        "params": {"features": asdict(fp), "memory": asdict(npar),
                   "chosen_on": "validation set" if validation else "command line"},
    }
    run.finish(result, seeds=[[args.seed, r] for r in range(repeats)])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """Docs tables of a published nim result: ``None`` the headline figures beside the paper's,
    ``"validation"`` the grid searched on the validation set."""
    if part == "validation":
        v = result["validation"]
        if not v:
            return "(parameters given on the command line: no validation search)"
        keys = list(v["points"][0]["point"]) if v["points"] else []
        lines = ["| " + " | ".join(keys) + " | NIM-CLASS | NIM-CLASS^TD | score |",
                 "|" + "---|" * (len(keys) + 3)]
        for p in v["points"]:
            mark = " (chosen)" if p["point"] == v["chosen"] else ""
            lines.append("| " + " | ".join(f"{p['point'][k]:g}" for k in keys) +
                         f" | {p['bottom_up_mean']:.1f} | {p['top_down_mean']:.1f} | "
                         f"{p['score']:.1f}{mark} |")
        return "\n".join(lines)
    a, o, u = (result["accuracy_s100_t100"], result["accuracy_occluded"],
               result["accuracy_unoccluded"])
    lines = ["| | paper (other data: AR faces) | measured |", "|---|---|---|",
             f"| NIM-CLASS, s = t = 100 | 89.0 % | {a['bottom_up']:.1f} % |",
             f"| NIM-CLASS^TD, s = t = 100 | 92.2 % | {a['top_down']:.1f} % |",
             f"| unoccluded views, BU / TD | 96.8 / 97.4 % | {u['bottom_up']:.1f} / "
             f"{u['top_down']:.1f} % |",
             f"| occluded views, BU / TD | – | {o['bottom_up']:.1f} / {o['top_down']:.1f} % |"]
    if result.get("td_minus_bu_at_t10"):
        d = result["td_minus_bu_at_t10"]
        lines.append(f"| TD − BU at t = 10, s = {result['s_values'][0]} … "
                     f"{result['s_values'][-1]} | +32 … +21 points | {d[0]:+.1f} … {d[-1]:+.1f} "
                     "points |")
    if result.get("td_minus_bu_mean_s_ge_20_t_le_40") is not None:
        lines.append(f"| TD − BU over s ≥ 20, t ≤ 40 | TD ahead everywhere | min "
                     f"{result['td_minus_bu_min_s_ge_20_t_le_40']:+.1f}, mean "
                     f"{result['td_minus_bu_mean_s_ge_20_t_le_40']:+.1f} points |")
    f3 = result["fig3"]
    if 100 in f3["s"]:
        k = f3["s"].index(100)
        lines.append(f"| Fig. 3, t = 5, s = 100: unoccluded / occluded (BU) | lower when "
                     f"occluded | {f3['bu_unoccluded'][k]:.1f} / {f3['bu_occluded'][k]:.1f} % |")
    p = result["params"]["features"]
    m = result["params"]["memory"]
    lines.append(f"| parameters (chosen on the {result['params']['chosen_on']}) | – | patch "
                 f"{p['patch_size']} px, {p['n_scales']} scales, inhibition radius "
                 f"{m['inhibition_radius']:g} px |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
