"""``oac-drake nim``: NIM-CLASS / NIM-CLASS^TD classification on an ar13 data set (paper B).

``--dataset DIR`` is the layout ``oac-drake views --protocol ar13 --out DIR`` writes
(``DIR/index.json`` with, per view, the object, its class index, the view number 1..13, the
condition and the PNG path; view 1 is studied, views 2..13 are classified; see
:mod:`oac_drake.memory.ar13`). Prints the accuracy over the test views, split into occluded
(views 8–13) and unoccluded (2–7) ones, saves the memory of the study views
(``OUT/nim_memory.npz``, :mod:`oac_drake.modelio` kind ``nim_memory``) and optionally writes JSON
and a PNG.

Hard cases never abort the experiment: a view with no contour location (Canny finds no edge,
e.g. a near-black object on the black background) or with fewer than ``--s`` / ``--t`` is
counted and reported (``hard_cases`` in the JSON, a line on the terminal): a study view stores
the locations it has, a test view with none is counted not correct, one with fewer than t is
fixated at each of its locations (:func:`oac_drake.memory.nim_class.evaluate` ``hard="count"``).

``oac-drake nim classify IMAGE [IMAGE ...] --memory M`` classifies your own images with a saved
memory (the same front-end parameters are stored in the memory). The saved memory carries an
"unknown" threshold calibrated on perturbed copies of its study views
(:func:`oac_drake.memory.nim_class.calibrate_unknown`); ``nim classify`` answers **unknown** for an
image whose fixations stay farther than it from every class (with the evidence and the
threshold), and warns for a memory saved without one.
"""

from __future__ import annotations

import time
from pathlib import Path

from oac_drake.commands._common import add_common_arguments, finish, say


def add_model_arguments(p) -> None:
    """Front-end and memory parameters shared by ``oac-drake nim`` and ``bench nim``."""
    from oac_drake.memory.nim_class import NimParams
    from oac_drake.memory.nim_features import FeatureParams

    fd, nd = FeatureParams(), NimParams()
    g = p.add_argument_group("model parameters (paper B §2, §5)")
    g.add_argument("--patch-size", type=int, default=fd.patch_size,
                   help=f"fixated patch side in pixels (default {fd.patch_size})")
    g.add_argument("--scales", type=int, default=fd.n_scales,
                   help=f"steerable pyramid scales (default {fd.n_scales})")
    g.add_argument("--orientations", type=int, default=fd.n_orientations,
                   help=f"steerable pyramid orientations (default {fd.n_orientations})")
    g.add_argument("--pca-dim", type=int, default=nd.pca_dim,
                   help=f"PCA dimension of the local features (default {nd.pca_dim})")
    g.add_argument("--inhibition-radius", type=float, default=nd.inhibition_radius,
                   help="contour locations within this many pixels of a fixation count as "
                        f"visited (default {nd.inhibition_radius:g}; 0 = exact location only)")
    g.add_argument("--min-spatial-distance", type=float, default=nd.min_spatial_distance,
                   help="step (ii): spatial distances below this many pixels count as this "
                        f"(default {nd.min_spatial_distance:g}; 0 = a coincident pair has an "
                        "infinite ratio)")
    g.add_argument("--bayes", action="store_true",
                   help="Bayes-update rule instead of the nearest-neighbour label histogram")


def model_params(args):
    from oac_drake.memory.nim_class import NimParams
    from oac_drake.memory.nim_features import FeatureParams

    fp = FeatureParams(patch_size=args.patch_size, n_scales=args.scales,
                       n_orientations=args.orientations)
    npar = NimParams(pca_dim=args.pca_dim, inhibition_radius=args.inhibition_radius,
                     min_spatial_distance=args.min_spatial_distance,
                     rule="bayes" if args.bayes else "histogram")
    return fp, npar


def dataset_features(dataset, params, progress: bool = False):
    """Features of every study and test view of an :class:`Ar13Dataset`, computed once.

    Returns ``(study, study_labels, test, test_labels, test_views)``.
    """
    from oac_drake.memory.nim_features import extract_image_features

    views = list(dataset.study) + list(dataset.test)
    it = views
    if progress:
        from tqdm import tqdm

        it = tqdm(views, desc="features", unit="img", leave=False)
    feats = [extract_image_features(dataset.image(v), params) for v in it]
    ns = len(dataset.study)
    return (feats[:ns], [v.label for v in dataset.study], feats[ns:],
            [v.label for v in dataset.test], list(dataset.test))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "nim", help="saccade-based classification (NIM-CLASS / NIM-CLASS^TD, paper B); "
                    "`nim classify` uses a saved memory",
        description="Store s contour fixations of each study view (view 1) of an ar13 data set "
                    "and classify every test view (2..13) from t fixations: NIM-CLASS (random "
                    "fixations along contours, nearest-neighbour label histogram) or, with "
                    "--top-down, NIM-CLASS^TD (gist + saccades to the locations that best "
                    "separate the two most likely classes). Saves the study memory as "
                    "OUT/nim_memory.npz.\n\n"
                    "  oac-drake nim --dataset out/ar13 --top-down\n"
                    "  oac-drake nim classify photo.png --memory out/nim/nim_memory.npz")
    p.add_argument("--dataset",
                   help="directory written by `oac-drake views --protocol ar13 --out DIR` "
                        "(required to evaluate)")
    p.add_argument("--top-down", action="store_true", help="NIM-CLASS^TD (paper B §5)")
    p.add_argument("--s", type=int, default=100, help="storage fixations per study view")
    p.add_argument("--t", type=int, default=100, help="test fixations per test view")
    p.add_argument("--save", default=None,
                   help="where to write the study memory (default: OUT/nim_memory.npz)")
    p.add_argument("--plot", default=None,
                   help="PNG: accuracy after each fixation and the fixations on one test view")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_model_arguments(p)
    add_common_arguments(p, "nim")
    p.set_defaults(func=handler)
    sub = p.add_subparsers(dest="nim_action", metavar="ACTION")
    c = sub.add_parser("classify", help="classify images with a saved NIM memory",
                       description="Classify each image from t fixations along its contours with "
                                   "a saved memory (NIM-CLASS, or NIM-CLASS^TD with --top-down).")
    c.add_argument("images", nargs="+", metavar="IMAGE", help="image file(s)")
    c.add_argument("--memory", required=True, metavar="FILE",
                   help="NIM memory (oac-drake nim --dataset ... writes OUT/nim_memory.npz)")
    c.add_argument("--t", type=int, default=50,
                   help="fixations per image (at most the image's contour locations)")
    c.add_argument("--top-down", action="store_true", help="NIM-CLASS^TD (paper B §5)")
    add_common_arguments(c, "nim classify")
    c.set_defaults(func=classify_handler)


def result_figure(ds, tviews, test, correct, occ, mem, args, name):
    """Fixations on one (occluded) test view and accuracy vs t, as a
    :class:`matplotlib.figure.Figure` (no pyplot, no backend switch)."""
    import numpy as np
    from matplotlib.figure import Figure

    from oac_drake.memory.nim_class import NimSession

    ok = [k for k in range(len(tviews)) if len(test[k]) >= args.t]
    if not ok:
        return None
    j = next((k for k in ok if tviews[k].occluded), ok[0])
    sess = NimSession(mem, test[j], args.top_down, rng=args.seed)
    sess.run(args.t)
    fig = Figure(figsize=(10, 4.2))
    ax = fig.subplots(1, 2)
    ax[0].imshow(ds.image(tviews[j]))
    xy = sess.fixation_xy
    ax[0].plot(xy[:, 0], xy[:, 1], "-", color="cyan", lw=0.6, alpha=0.6)
    ax[0].scatter(xy[:, 0], xy[:, 1], c=np.arange(len(xy)), cmap="autumn", s=12)
    ax[0].set_title(f"{tviews[j].object} view {tviews[j].view} ({tviews[j].condition})\n"
                    f"→ {ds.objects[sess.decision]}", fontsize=9)
    ax[0].axis("off")
    ts = np.arange(1, args.t + 1)
    ax[1].plot(ts, 100 * correct.mean(0), "k", label="all")
    if occ.any():
        ax[1].plot(ts, 100 * correct[occ].mean(0), color="0.7", label="occluded")
    if (~occ).any():
        ax[1].plot(ts, 100 * correct[~occ].mean(0), color="0.35", label="unoccluded")
    ax[1].set_xlabel("test fixations t")
    ax[1].set_ylabel("% correct")
    ax[1].set_title(f"{name}, s = {args.s}", fontsize=9)
    ax[1].set_ylim(0, 100)
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    return fig


def handler(args) -> int:
    import numpy as np

    from oac_drake.errors import InputError
    from oac_drake.memory.ar13 import load_ar13
    from oac_drake.memory.nim_class import calibrate_unknown, evaluate, hard_cases, store
    from oac_drake.modelio import save_nim_memory

    if not args.dataset:
        raise InputError("--dataset: required to evaluate (an ar13 directory); to classify "
                         "images use `oac-drake nim classify IMAGE --memory M`")
    t0 = time.perf_counter()
    fp, npar = model_params(args)
    ds = load_ar13(args.dataset)
    study, sl, test, tl, tviews = dataset_features(
        ds, fp, progress=not (args.no_progress or args.quiet))
    correct = evaluate(study, sl, test, tl, [args.s], args.t, args.top_down, seed=args.seed,
                       params=npar, hard="count")[0]              # (n_test, t)
    hard = hard_cases(study, test, args.s, args.t)
    occ = np.array([v.occluded for v in tviews])
    final = correct[:, -1]
    seconds = time.perf_counter() - t0
    name = "NIM-CLASS^TD" if args.top_down else "NIM-CLASS"
    per_view = {int(v): float(final[[tv.view == v for tv in tviews]].mean())
                for v in sorted({tv.view for tv in tviews})}
    mem = store(study, sl, args.s, picks=None, rng=args.seed, params=npar, allow_short=True)
    mem = calibrate_unknown(mem, [ds.image(v) for v in ds.study], sl, fp,
                            top_down=args.top_down, seed=args.seed)
    save = Path(args.save) if args.save else Path(args.out) / "nim_memory.npz"
    mpath = save_nim_memory(save, mem, fp, list(ds.objects), args.s)
    result = {
        "model": name, "dataset": str(args.dataset), "s": args.s, "t": args.t,
        "seed": args.seed, "rule": npar.rule, "n_test": int(final.size),
        "accuracy": float(final.mean()),
        "accuracy_occluded": float(final[occ].mean()) if occ.any() else None,
        "accuracy_unoccluded": float(final[~occ].mean()) if (~occ).any() else None,
        "accuracy_per_view": per_view,
        "accuracy_vs_t": correct.mean(axis=0).round(4).tolist(),
        "seconds": seconds, "memory": str(mpath),
        "hard_cases": _hard_report(hard, ds, tviews),
        "unknown_threshold": mem.unknown_threshold,
    }
    say(args, f"{name}  s={args.s} t={args.t} seed={args.seed}  on {ds.n_classes} classes, "
              f"{final.size} test views")
    say(args, f"  accuracy {100 * result['accuracy']:.1f}%   occluded "
              f"{100 * (result['accuracy_occluded'] or 0):.1f}%   unoccluded "
              f"{100 * (result['accuracy_unoccluded'] or 0):.1f}%   ({seconds:.1f} s)")
    say(args, "  per view: " + "  ".join(f"{v}:{100 * a:.0f}%" for v, a in per_view.items()))
    h = result["hard_cases"]
    if h["count"]:
        say(args, f"  hard cases: {len(h['test_views_without_contours'])} test views with no "
                  f"contour location (counted not correct), {len(h['test_views_short'])} with "
                  f"fewer than t={args.t}, {len(h['study_views_short'])} study views with fewer "
                  f"than s={args.s}; objects: {', '.join(h['objects']) or '-'}")
    say(args, f"memory -> {mpath} (unknown threshold: mean squared fixation distance "
              f"{mem.unknown_threshold:.3g})")
    if args.plot:
        fig = result_figure(ds, tviews, test, correct, occ, mem, args, name)
        if fig is not None:
            Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(args.plot, dpi=90)
        else:
            say(args, "  no plot: no test view has t contour locations")
    return finish(args, result, ok=True)


def _hard_report(hard: dict, ds, tviews) -> dict:
    """The ``hard_cases`` of the JSON: views (object, view number) with no or too few contour
    locations, and the objects they belong to."""
    study = list(ds.study)

    def name(v):
        return {"object": v.object, "view": int(v.view)}

    out = {"study_views_without_contours": [name(study[i]) for i in hard["study_empty"]],
           "study_views_short": [name(study[i]) for i in hard["study_short"]
                                 + hard["study_empty"]],
           "test_views_without_contours": [name(tviews[j]) for j in hard["test_empty"]],
           "test_views_short": [name(tviews[j]) for j in hard["test_short"]]}
    objs = sorted({v["object"] for k in out for v in out[k]})
    out["objects"] = objs
    out["count"] = len(out["study_views_short"]) + len(out["test_views_without_contours"]) + len(
        out["test_views_short"])
    return out


def classify_handler(args) -> int:
    import numpy as np

    from oac_drake.memory.nim_class import classify
    from oac_drake.memory.nim_features import extract_image_features
    from oac_drake.modelio import load_nim_memory
    from oac_drake.perception.stereo_files import read_image_rgb

    model = load_nim_memory(args.memory)
    thr = model.memory.unknown_threshold
    if thr is None:
        import sys

        print(f"warning: {args.memory} has no 'unknown' threshold (saved by an older oac-drake); "
              "the classes below are NIM's votes, however unlike every study image the image "
              "is. Store it again with `oac-drake nim --dataset DIR` to get one.",
              file=sys.stderr)
    results = []
    for f in args.images:
        feats = extract_image_features(read_image_rgb(f), model.feature_params)
        if len(feats) == 0:
            from oac_drake.errors import InputError

            raise InputError(f"{f}: no contour locations (Canny found no edges); NIM fixates "
                             "along contours")
        t = min(int(args.t), len(feats))
        c = classify(model.memory, feats, t, top_down=args.top_down, rng=args.seed)
        if model.memory.rule == "bayes":          # log-posteriors → posterior
            z = np.exp(c.beliefs - c.beliefs.max())
            prob = z / z.sum()
        else:                                      # label histogram → its fractions
            prob = c.beliefs / c.beliefs.sum()
        ev = c.evidence
        name = model.class_names[c.label]
        results.append({"image": str(f), "verdict": "unknown" if c.known is False else name,
                        "known": c.known, "label": int(c.label),
                        "class": name, "fixations": t,
                        "beliefs": [float(b) for b in c.beliefs],
                        "probabilities": [float(v) for v in prob],
                        "evidence": [float(v) for v in ev.class_mean_sq_distance],
                        "min_evidence": ev.min_sq_distance, "threshold": thr,
                        "fixations_xy": np.round(c.fixations_xy, 2).tolist()})
        if c.known is False:
            say(args, f"{f}: unknown (mean squared fixation distance {ev.min_sq_distance:.3g} "
                      f"to the closest class, {model.class_names[ev.best_class]}, > threshold "
                      f"{thr:.3g}; NIM's vote: {name}; {t} fixations)")
        elif c.known is None:
            say(args, f"{f}: {name} ({t} fixations; evidence {ev.min_sq_distance:.3g}, no "
                      "threshold: see the warning)")
        else:
            say(args, f"{f}: {name} ({t} fixations; evidence {ev.min_sq_distance:.3g} <= "
                      f"threshold {thr:.3g})")
    report = {"memory": str(args.memory), "classes": list(model.class_names),
              "top_down": bool(args.top_down), "seed": args.seed, "unknown_threshold": thr,
              "results": results}
    return finish(args, report, ok=True)
