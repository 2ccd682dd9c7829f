"""``oac-drake gng``: train the view memory (CCH + growing neural gas, paper D) on a view set,
and classify new images with a saved memory.

    oac-drake gng --views DIR [--e-max 25000] [--plot P.png]     # train; saves OUT/view_memory.npz
    oac-drake gng classify IMAGE [IMAGE ...] --memory M.npz      # candidates of each image

Training also calibrates the memory's "unknown" threshold (held-out views, the rule of
:mod:`oac_drake.memory.view_memory`); ``gng classify`` answers **unknown** for an image whose
nearest keyframe is farther than it (with the distance and the threshold), and warns when the
memory was saved without one.

``--views DIR`` is a view set written by ``oac-drake views`` (``DIR/index.json``) or a folder of
your own images, one sub-folder per object (``DIR/cup/*.png``, ``DIR/box/*.png``; objects on a
black background, as paper D's ALOI protocol). The memory is an oac-drake model file
(:mod:`oac_drake.modelio`, kind ``view_memory``).

Hard cases are counted, never an abort: views with no pixel above the CCH background threshold
(an object as dark as the black background) have an all-zero CCH; the report's ``hard_cases``
names their objects and the terminal says so.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from oac_drake.commands._common import add_common_arguments, finish, say

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")

#: e_max values of the paper's parameter evaluation (Fig. 3b: e_max ∈ [10000 : 50000]).
SWEEP_E_MAX = (10000, 15000, 20000, 25000, 30000, 35000, 40000, 45000, 50000)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "gng", help="train the CCH + growing-neural-gas view memory on a view set (paper D); "
                    "`gng classify` recognises images with a saved memory",
        description="Learn CCH features (80 clusters per channel), train the growing neural gas "
                    "(paper D steps 1-11, termination on the smoothed error), label the nodes "
                    "(Eqs. 3-7), report the paper's measures and save the memory "
                    "(OUT/view_memory.npz).\n\n"
                    "  oac-drake gng --views out/views\n"
                    "  oac-drake gng --views my_objects/        # my_objects/<object>/*.png\n"
                    "  oac-drake gng classify photo.png --memory out/gng/view_memory.npz\n\n"
                    "Exit code 3 when the termination criterion was not met within the "
                    "iteration limit (the memory is still saved).")
    p.add_argument("--views", help="view-set directory (`oac-drake views --out`) or a folder "
                                   "with one sub-folder of images per object (required to train)")
    p.add_argument("--e-max", type=float, default=None,
                   help="maximum node error (default: the paper's 25000)")
    p.add_argument("--r", type=float, default=None,
                   help="termination range r (default: the paper's 5000)")
    p.add_argument("--holdout", action="store_true",
                   help="also hold out one contiguous 90° sector of views per object (its start "
                        "drawn from --seed), train on the rest and classify the held-out views")
    p.add_argument("--sweep", action="store_true",
                   help="sweep e_max over 10000..50000 (Fig. 3b)")
    p.add_argument("--save", default=None,
                   help="where to write the trained memory (default: OUT/view_memory.npz)")
    p.add_argument("--plot", default=None,
                   help="PNG: network in 2D (Fig. 2), error curve (Fig. 3a), Fig. 6 histogram; "
                        "with --sweep also <plot>_sweep.png (Fig. 3b)")
    add_common_arguments(p, "gng")
    p.set_defaults(func=handler)
    sub = p.add_subparsers(dest="gng_action", metavar="ACTION")
    c = sub.add_parser("classify", help="candidates of images from a saved view memory",
                       description="Classify each image with a saved view memory (paper D §II-E: "
                                   "nearest keyframe, its objects and activations). Images must "
                                   "show the object on a black background like the training "
                                   "views.")
    c.add_argument("images", nargs="+", metavar="IMAGE", help="image file(s)")
    c.add_argument("--memory", required=True, metavar="FILE",
                   help="view memory (oac-drake gng --views ... writes OUT/view_memory.npz)")
    add_common_arguments(c, "gng classify")
    c.set_defaults(func=classify_handler)


def load_views(directory):
    """A view set from ``DIR/index.json`` (``oac-drake views``) or from image sub-folders, one
    per object (``DIR/<object>/*.png``; all images of one size)."""
    import cv2

    from oac_drake.errors import DataError
    from oac_drake.views import ViewSet, load_view_set

    d = Path(directory)
    if not d.is_dir():
        raise DataError(f"view set '{d}': no such directory")
    if (d / "index.json").is_file():
        return load_view_set(d)
    folders = sorted(f for f in d.iterdir() if f.is_dir()
                     and any(x.suffix.lower() in IMAGE_SUFFIXES for x in f.iterdir()))
    if not folders:
        raise DataError(f"view set '{d}': no index.json (render one with `oac-drake views`) and "
                        "no sub-folders of images (expected DIR/<object>/*.png)")
    images, labels, names, shape = [], [], [], None
    for c, f in enumerate(folders):
        names.append(f.name)
        for img_path in sorted(x for x in f.iterdir() if x.suffix.lower() in IMAGE_SUFFIXES):
            img = cv2.imread(str(img_path), cv2.IMREAD_COLOR)
            if img is None:
                raise DataError(f"{img_path}: OpenCV cannot read this image")
            if shape is None:
                shape = img.shape
            elif img.shape != shape:
                raise DataError(f"{img_path}: is {img.shape[1]}x{img.shape[0]}, expected "
                                f"{shape[1]}x{shape[0]} like the first image (resize your views "
                                "to one size)")
            images.append(img[:, :, ::-1])
            labels.append(c)
    n = len(labels)
    return ViewSet(np.stack(images), np.array(labels), names, np.zeros(n),
                   [{"object": names[y], "class": int(y)} for y in labels], "folders")


def _gng(e_max, r, seed):
    from oac_drake.memory.gng import GrowingNeuralGas

    kw = {"random_state": seed}
    if e_max is not None:
        kw["e_max"] = float(e_max)
    if r is not None:
        kw["r"] = float(r)
    return GrowingNeuralGas(**kw)


def holdout_split(vs, seed: int = 0, sector_deg: float = 90.0) -> tuple[np.ndarray, np.ndarray]:
    """Boolean train/test masks: per object, the views in angle order (file order for image
    folders) of one contiguous ``sector_deg`` sector are held out, the sector's start drawn from
    ``SeedSequence([seed, object])`` — no held-out view has training neighbours on both sides
    (alternating views would leave each test view 2.5° from two training views). A view set
    from ``oac-drake views`` was cropped over all its views; ``oac-drake bench gng`` crops from
    the training views only."""
    from oac_drake.sweep import task_rng

    train = np.ones(len(vs.labels), bool)
    for c in np.unique(vs.labels):
        idx = np.flatnonzero(vs.labels == c)
        idx = idx[np.argsort(vs.angles_deg[idx], kind="stable")]
        n = len(idx)
        k = min(max(1, int(round(n * sector_deg / 360.0))), n - 1)
        if k < 1:
            continue
        start = int(task_rng(seed, int(c)).integers(n))
        train[idx[(start + np.arange(k)) % n]] = False
    return train, ~train


def train_and_report(vs, e_max=None, r=None, seed=0, holdout=False, sweep=False,
                     sweep_seeds=(0, 1, 2)) -> tuple[dict, dict]:
    """Train on the whole view set; returns (report for JSON, artefacts for plotting)."""
    from oac_drake.errors import DataError
    from oac_drake.memory.cch import CCHExtractor, views_without_foreground
    from oac_drake.memory.view_memory import ViewMemory

    if len(vs.labels) < 2:
        raise DataError(f"view set: needs at least 2 views, got {len(vs.labels)}")
    t0 = time.perf_counter()
    cch = CCHExtractor(seed=seed)
    F = cch.fit_transform(vs.images)
    t2 = time.perf_counter()
    mem = ViewMemory(cch, _gng(e_max, r, seed))
    mem.fit_features(F, vs.labels, vs.objects, calibrate=False)
    t3 = time.perf_counter()
    hard = views_without_foreground(vs.images, vs.labels, vs.objects, cch.background_threshold)
    mem.calibrate_unknown(F, vs.labels)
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
        "unknown_threshold": mem.unknown_threshold, "unknown_rule": mem.unknown_rule,
        "seconds": t3 - t0, "seconds_cch": t2 - t0, "seconds_gng": t3 - t2,
        # hard cases, counted (never an abort): views as dark as the background have an
        # all-zero CCH; they train and are recognised only as "nothing"
        "hard_cases": {"views_without_foreground": hard["count"], "objects": hard["objects"]},
    }
    art = {"memory": mem, "features": F, "labels": vs.labels}
    if holdout:
        tr, te = holdout_split(vs, seed)
        if tr.sum() < 2 or te.sum() < 1:
            raise DataError("view set: too few views per object for a train/test split")
        cch_h = CCHExtractor(seed=seed)
        Fh = np.zeros_like(F)
        Fh[tr] = cch_h.fit_transform(vs.images[tr])
        Fh[te] = cch_h.transform(vs.images[te])
        mh = ViewMemory(cch_h, _gng(e_max, r, seed)).fit_features(Fh[tr], vs.labels[tr],
                                                                  vs.objects)
        sh = mh.statistics(Fh[te], vs.labels[te])
        d_te = np.array([c.sq_distance for c in mh.classify_many(Fh[te])])
        report["holdout"] = {"train_views": int(tr.sum()), "test_views": int(te.sum()),
                             "nodes": sh["nodes"], "accuracy": sh["accuracy"],
                             "mean_candidates": sh["mean_labels_per_view"],
                             "unique_fraction": sh["unique_fraction"],
                             "unknown_threshold": mh.unknown_threshold,
                             "accepted_as_known": float(np.mean(d_te <= mh.unknown_threshold))}
    if sweep:
        rows = []
        for em in SWEEP_E_MAX:
            per = []
            for s in sweep_seeds:
                m = ViewMemory(cch, _gng(em, None if r is None else r * em / g.e_max, s))
                m.fit_features(F, vs.labels, vs.objects, calibrate=False)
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


def report_figures(report: dict, art: dict) -> list:
    """Fig. 2 (network projected to 2D), Fig. 3a (E(t), M(t), band), Fig. 6 (candidates) as one
    :class:`matplotlib.figure.Figure`, plus the Fig. 3b sweep figure when the report has one.
    Made without pyplot (no backend switch): they show inline in a notebook."""
    import matplotlib
    from matplotlib.figure import Figure

    mem, F, y = art["memory"], art["features"], art["labels"]
    g = mem.gng
    mu = F.mean(0)
    _, _, Vt = np.linalg.svd(F - mu, full_matrices=False)
    P = Vt[:2].T
    f2, n2 = (F - mu) @ P, (mem.nodes - mu) @ P
    fig = Figure(figsize=(15, 4.6))
    ax = fig.subplots(1, 3)
    cmap = matplotlib.colormaps["tab10"]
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
    figs = [fig]
    if "sweep" in report:
        rows = report["sweep"]
        em = [r["e_max"] for r in rows]
        fig = Figure(figsize=(6, 4))
        ax1 = fig.subplots()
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
        figs.append(fig)
    return figs


def plot_report(report: dict, art: dict, path: str | Path) -> list[Path]:
    """Save :func:`report_figures` to ``path`` (and ``<path>_sweep.png``); returns the paths."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, fig in enumerate(report_figures(report, art)):
        p = out if k == 0 else out.with_name(out.stem + "_sweep.png")
        fig.savefig(p, dpi=80)
        paths.append(p)
    return paths


def print_report(report: dict) -> None:
    print(f"views {report['views']}, objects {len(report['objects'])}: nodes {report['nodes']}, "
          f"mean labels/node {report['mean_labels_per_node']:.2f}, mean nodes/object "
          f"{report['mean_nodes_per_object']:.2f}, mean labels/view "
          f"{report['mean_labels_per_view']:.2f}, unique {100 * report['unique_fraction']:.0f}%, "
          f"2-3 candidates {100 * report['fraction_2_3']:.0f}%, {report['iterations']} "
          f"iterations, {report['seconds']:.2f} s (CCH {report['seconds_cch']:.2f} s, GNG + labels "
          f"{report['seconds_gng']:.2f} s)")
    hc = report.get("hard_cases", {})
    if hc.get("views_without_foreground"):
        print(f"hard cases: {hc['views_without_foreground']} views with no foreground pixel "
              f"(as dark as the background; all-zero CCH): " + ", ".join(
                  f"{k} {v}" for k, v in hc["objects"].items()))
    print(f"unknown threshold: squared distance {report['unknown_threshold']:.1f} to the nearest "
          f"keyframe (held-out rule, docs/gng.md)")
    if "holdout" in report:
        h = report["holdout"]
        print(f"held-out views: {h['test_views']} classified, true object among candidates "
              f"{100 * h['accuracy']:.1f}%, mean candidates {h['mean_candidates']:.2f}, "
              f"accepted as known {100 * h['accepted_as_known']:.1f}%")
    for row in report.get("sweep", []):
        print(f"  e_max {row['e_max']:>7.0f}: nodes {row['nodes']:5.1f}  L̄ "
              f"{row['mean_labels_per_node']:.2f}  Ī {row['mean_nodes_per_object']:.2f}")


def handler(args) -> int:
    from oac_drake.errors import InputError

    if not args.views:
        raise InputError("--views: required to train (a view set or image folders); to classify "
                         "use `oac-drake gng classify IMAGE --memory M`")
    vs = load_views(args.views)
    report, art = train_and_report(vs, args.e_max, args.r, args.seed, args.holdout, args.sweep)
    report["views_dir"] = str(args.views)
    if not args.quiet:
        print_report(report)
    from oac_drake.modelio import save_view_memory

    save = Path(args.save) if args.save else Path(args.out) / "view_memory.npz"
    if save.suffix != ".npz":
        save = save.with_name(save.name + ".npz")
    p = save_view_memory(save, art["memory"])
    report["memory"] = str(p)
    say(args, f"memory -> {p}")
    if args.plot:
        for p in plot_report(report, art, args.plot):
            say(args, f"plot -> {p}")
    return finish(args, report, ok=report["converged"],
                  reason=f"the GNG termination criterion c(t) was not met within "
                         f"{report['iterations']} iterations (the memory was saved; raise e_max "
                         "or r, or give more views)")


def classify_handler(args) -> int:
    from oac_drake.modelio import load_view_memory
    from oac_drake.perception.stereo_files import read_image_rgb

    mem = load_view_memory(args.memory)
    results, empty = [], []
    thr = mem.unknown_threshold
    if thr is None:
        import sys

        print(f"warning: {args.memory} has no 'unknown' threshold (saved by an older oac-drake); "
              "its labels below are the nearest keyframe's, however far the image is from "
              "every view it learned. Train it again with `oac-drake gng --views DIR` to get "
              "one.", file=sys.stderr)
    for f in args.images:
        img = read_image_rgb(f)
        c = mem.classify(img)
        fg = bool(np.any(img.max(axis=2) > mem.cch.background_threshold))
        if not fg:
            empty.append(str(f))
        known = c.known
        cands = " / ".join(f"{o} {a:.2f}" for o, a in zip(c.objects, c.activations))
        results.append({"image": str(f), "verdict": "unknown" if known is False else c.best,
                        "known": known, "best": c.best, "unique": bool(c.unique),
                        "candidates": list(c.objects),
                        "activations": [float(a) for a in c.activations],
                        "keyframe": int(c.node), "sq_distance": float(c.sq_distance),
                        "threshold": thr, "foreground": fg})
        if known is False:
            line = (f"{f}: unknown (squared distance {c.sq_distance:.1f} to the nearest keyframe "
                    f"> threshold {thr:.1f}; nearest: {cands})")
        elif known is None:
            line = f"{f}: {cands}   (d² {c.sq_distance:.1f}; no threshold: see the warning)"
        else:
            line = f"{f}: {cands}   (d² {c.sq_distance:.1f} <= threshold {thr:.1f})"
        say(args, line + ("" if fg else "   (no foreground pixel: nothing to recognise)"))
    report = {"memory": str(args.memory), "objects": list(mem.object_names),
              "unknown_threshold": thr, "results": results}
    return finish(args, report, ok=not empty,
                  reason=f"no foreground pixel (all at or below the background threshold "
                         f"{mem.cch.background_threshold}) in {', '.join(empty)}")
