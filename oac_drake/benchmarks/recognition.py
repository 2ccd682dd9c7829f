"""Benchmark: recognition that needs appearance — shape alone, appearance alone and fused, with
look-alikes and unknown objects, on views rendered in Drake (issue 21 item 1).

    oac-drake bench recognition [--quick] [--trials 3] [--seed S] [--workers N | --address A]
                                [--json OUT] [--publish]

**What the robot knows.** Four objects, as the explore phase of ``scenarios/lookalikes.yaml``
would learn them: ``block`` and ``block_blue`` (one size, two colours), ``can`` and ``box``.
Each is learned from what it shows while it turns in the hand: 72 views, 18 about its vertical
axis at each of 10°, 25°, 40° and 55° elevation, the masked region cropped square and resized
to 128 px (:data:`oac_drake.cognition.knowledge.STUDY_SIZE`); 12 of them, evenly spaced, are
also NIM study images (``--study-views``); its learned shape is its height and horizontal
extent. The memories are learned exactly as the robot's
(:func:`oac_drake.cognition.knowledge.learn_memories`: GNG view memory with its held-out
unknown threshold, NIM-CLASS memory of the study images with its threshold from perturbed study
views, calibrated with as many fixations as it will make).

**What it is shown.** Per trial, every object below seen 8 times "on the table": a random yaw,
the camera 17.5°, 32.5° or 47.5° above the horizontal (between the training elevations: the
farthest from them), the image gain × U(0.95, 1.05), each view cropped to its own silhouette
(the station's lights do not change between learning and recognition); the hypothesis's size
as the RGBD segmentation measures it — height + N(0, 2 mm), horizontal extent × U(0.8, 1) (one
view sees part of it) + N(0, 2 mm). The objects:

* the 4 **known** ones (answer: their id);
* 5 **look-alikes** of the known sizes (``oac_drake.objects.LOOKALIKES``: ``block_striped``,
  ``can_red``, ``can_label``, ``box_blue``, ``box_handle``) and 4 objects of other sizes never
  learned (``duck``, ``cone``, ``ball``, ``mug``) — all **unknown** (answer: unknown).

Each hypothesis gets the GNG candidates of its view, 30 NIM-CLASS^TD saccades (``--saccades``)
and its size, and the three rules of
:func:`oac_drake.cognition.recognition.decide` answer: ``shape`` (size alone), ``appearance``
(GNG + NIM-CLASS^TD, open set) and ``fused``. Reported per rule: accuracy over all hypotheses,
over known and unknown ones, the unknowns' **false-accept rate** (answered as a known object;
look-alikes and other sizes apart) and the known objects' false-reject rate. The issue's target:
fused ≥ 0.95 where shape alone ≤ 0.6, false accept ≤ 5 %. No paper has this experiment.

Trial k draws its views, noise, the GNG / k-means / NIM random states from
``SeedSequence([seed, k])``. Set with ``--seed 0`` (development, by looking at its rows): the
unknown thresholds' margins (GNG × 4.5, NIM × 1.0), the acceptance rule (every channel within
its threshold), the 12 study views and 30 saccades (5 study views and 12 saccades, today's
robot, gave 0.86 fused on the development seed); the default ``--seed 1000`` is the evaluation,
run once after that (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments

KNOWN = ("block", "block_blue", "can", "box")
LOOKALIKE_UNKNOWN = ("block_striped", "can_red", "can_label", "box_blue", "box_handle")
OTHER_UNKNOWN = ("duck", "cone", "ball", "mug")
TRAIN_VIEWS = 72
STUDY_VIEWS = 12                           # NIM study images per object, evenly spaced
TRAIN_ELEVATIONS = (10.0, 25.0, 40.0, 55.0)   # 18 views each: the object turning in the hand
TEST_ELEVATIONS = (17.5, 32.5, 47.5)       # the stereo head looking down at the table
TEST_EXPOSURE = (0.95, 1.05)               # image gain of a table view
TEST_VIEWS = 8
SACCADES = 30
IMAGE = 128
_SETS: dict = {}


@dataclass(frozen=True)
class Learned:
    """What the robot learned of one known object (the fields the knowledge base reads)."""

    id: str
    view_images: np.ndarray
    study_images: tuple
    height: float
    footprint: float
    grasps: tuple = field(default=())


def object_shape(name: str) -> tuple[float, float]:
    """(height, largest horizontal extent) of a built-in standing on the table (m)."""
    from oac_drake.cognition.knowledge import horizontal_extent
    from oac_drake.objects import get_object, object_mesh

    m = object_mesh(get_object(name))
    V = np.asarray(m.vertices, float)
    return float(V[:, 2].max() - V[:, 2].min()), horizontal_extent(V)


def _crop(rgb, mask, size=IMAGE):
    from oac_drake.views import apply_crop, crop_box

    return apply_crop(rgb, crop_box([mask]), (size, size))


def render_set(path: Path, seed: int, trials: int, test_views: int, progress: bool) -> Path:
    """Render the training views of the known objects and every trial's table views of all the
    objects into one .npz (Drake: :class:`oac_drake.views.ViewRenderer`)."""
    from oac_drake.sweep import task_rng
    from oac_drake.views import ViewRenderer, resolve_objects

    names = list(KNOWN + LOOKALIKE_UNKNOWN + OTHER_UNKNOWN)
    objs = resolve_objects(names)
    known = [objs[names.index(k)] for k in KNOWN]
    train_imgs = np.zeros((len(KNOWN), TRAIN_VIEWS, IMAGE, IMAGE, 3), np.uint8)
    per = TRAIN_VIEWS // len(TRAIN_ELEVATIONS)
    for e, el in enumerate(TRAIN_ELEVATIONS):
        ren = ViewRenderer(known, render_size=2 * IMAGE, elevation_deg=el)
        for i in range(len(KNOWN)):
            for v in range(per):
                ren.show(i, yaw_deg=360.0 * v / per + 180.0 * e / per)
                train_imgs[i, e * per + v] = _crop(*ren.render())
    rens = {el: ViewRenderer(objs, render_size=2 * IMAGE, elevation_deg=el)
            for el in TEST_ELEVATIONS}
    test_imgs = np.zeros((trials, len(names), test_views, IMAGE, IMAGE, 3), np.uint8)
    meta = np.zeros((trials, len(names), test_views, 3))        # yaw, elevation, exposure
    it = range(trials)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="rendering table views", leave=False)
    for k in it:
        rng = task_rng(seed, 10_000 + k)
        for i in range(len(names)):
            for v in range(test_views):
                yaw = float(rng.uniform(0, 360))
                el = TEST_ELEVATIONS[int(rng.integers(len(TEST_ELEVATIONS)))]
                gain = float(rng.uniform(*TEST_EXPOSURE))
                ren = rens[el]
                ren.show(i, yaw_deg=yaw)
                img = _crop(*ren.render()).astype(np.float64) * gain
                test_imgs[k, i, v] = np.clip(np.rint(img), 0, 255).astype(np.uint8)
                meta[k, i, v] = (yaw, el, gain)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, train=train_imgs, test=test_imgs, meta=meta,
                        names=np.array(names))
    return path


def _load(path: str) -> dict:
    key = str(Path(path).resolve())
    if key not in _SETS:
        with np.load(path, allow_pickle=False) as z:
            _SETS.clear()
            _SETS[key] = {k: z[k] for k in z.files}
    return _SETS[key]


def study_indices(n: int = STUDY_VIEWS) -> tuple[int, ...]:
    """Indices of ``n`` study views evenly spaced over the :data:`TRAIN_VIEWS` training views."""
    return tuple(int(v) for v in np.linspace(0, TRAIN_VIEWS, int(n), endpoint=False))


def learn(train: np.ndarray, seed: int, saccades: int = SACCADES, study=None):
    """The knowledge base of the known objects from their training views (module docstring);
    the NIM threshold is calibrated with ``saccades`` fixations, as many as it will see."""
    from oac_drake.cognition.knowledge import learn_memories

    study = study_indices() if study is None else tuple(study)
    objs = []
    for i, k in enumerate(KNOWN):
        h, f = object_shape(k)
        objs.append(Learned(k, train[i], tuple(train[i][j] for j in study), h, f))
    return learn_memories(objs, seed=seed, nim_calibration_t=saccades)


def recognition_task(task: dict) -> dict:
    """One trial: learn, then every table view through the three rules."""
    from oac_drake.cognition.recognition import Hypothesis, appearance_evidence
    from oac_drake.memory.nim_class import classify
    from oac_drake.memory.nim_features import extract_image_features
    from oac_drake.sweep import task_rng

    data = _load(task["path"])
    k = int(task["index"])
    rng = task_rng(task["seed"], k)
    rs = int(rng.integers(2 ** 31 - 1))
    t0 = time.perf_counter()
    kb = learn(data["train"], rs, int(task.get("saccades", SACCADES)),
               task.get("study"))
    t1 = time.perf_counter()
    names = [str(n) for n in data["names"]]
    rows = []
    for i, name in enumerate(names):
        h, f = object_shape(name)
        for v in range(data["test"].shape[2]):
            img = data["test"][k, i, v]
            hyp = Hypothesis(len(rows), np.arange(3), np.zeros(3),
                             height=h + float(rng.normal(0, 0.002)),
                             footprint=f * float(rng.uniform(0.8, 1.0))
                             + float(rng.normal(0, 0.002)))
            cand = kb.view_memory.classify(img)
            feats = extract_image_features(img, kb.nim_feature_params)
            c = classify(kb.nim_memory, feats, min(int(task.get("saccades", SACCADES)),
                                                   len(feats)), top_down=True,
                         rng=np.random.default_rng([rs, i, v]))
            prob = c.beliefs / c.beliefs.sum()
            app = appearance_evidence(kb.ids, cand, c.evidence, kb.nim_class_ids, prob)
            rows.append({"object": name, "view": v, "truth": name if name in KNOWN else None,
                         "kind": ("known" if name in KNOWN else "lookalike"
                                  if name in LOOKALIKE_UNKNOWN else "other"),
                         "height": hyp.height, "footprint": hyp.footprint,
                         "gng_sq_distances": app.gng_sq_distances.tolist(),
                         "gng_threshold": app.gng_threshold,
                         "gng_activations": app.gng_activations.tolist(),
                         "nim_sq_distances": app.nim_sq_distances.tolist(),
                         "nim_threshold": app.nim_threshold,
                         "nim_probabilities": app.nim_probabilities.tolist(),
                         "fixations": int(c.evidence.fixations),
                         "gng_sq_distance": float(cand.sq_distance),
                         "nim_evidence": float(c.evidence.min_sq_distance)})
    return {"index": k, "random_state": rs, "rows": rows,
            "gng_threshold": float(kb.view_memory.unknown_threshold),
            "nim_threshold": float(kb.nim_memory.unknown_threshold),
            "gng_nodes": int(kb.view_memory.n_nodes),
            "seconds_learn": round(t1 - t0, 2), "seconds_test": round(time.perf_counter() - t1, 2)}


def decisions(row: dict, params=None) -> dict:
    """The three rules' answers for one stored hypothesis (its evidence as recorded by
    :func:`recognition_task`), with ``params`` (:class:`FusionParams`; default the robot's)."""
    from oac_drake.cognition.recognition import (MODES, Appearance, FusionParams, Hypothesis,
                                                 decide)

    params = params or FusionParams()
    shapes = [Learned(k, np.zeros(0), (), *object_shape(k)) for k in KNOWN]
    hyp = Hypothesis(0, np.arange(3), np.zeros(3), row["height"], row["footprint"])
    app = Appearance(np.asarray(row["gng_sq_distances"], float), row["gng_threshold"],
                     np.asarray(row["gng_activations"], float),
                     np.asarray(row["nim_sq_distances"], float), row["nim_threshold"],
                     np.asarray(row["nim_probabilities"], float), int(row["fixations"]),
                     float(row["gng_sq_distance"]))
    return {m: decide(list(KNOWN), shapes, hyp, app, m, params).object_id for m in MODES}


def score(rows: list[dict], params=None) -> dict:
    """Per rule: accuracy (all, known, unknown), false-accept rates of the unknowns (all,
    look-alikes, other sizes), false-reject rate of the known objects, and the confusions."""
    from oac_drake.cognition.recognition import MODES

    said_all = [decisions(r, params) for r in rows]
    out = {}
    for m in MODES:
        said = [d[m] for d in said_all]
        ok = np.array([s == r["truth"] for s, r in zip(said, rows)])
        kind = np.array([r["kind"] for r in rows])
        said_known = np.array([s is not None for s in said])
        known = kind == "known"
        conf: dict = {}
        for s, r in zip(said, rows):
            key = f"{r['object']} -> {s or 'unknown'}"
            conf[key] = conf.get(key, 0) + 1
        out[m] = {"accuracy": float(ok.mean()), "accuracy_known": float(ok[known].mean()),
                  "accuracy_unknown": float(ok[~known].mean()),
                  "false_accept": float(said_known[~known].mean()),
                  "false_accept_lookalike": float(said_known[kind == "lookalike"].mean()),
                  "false_accept_other": float(said_known[kind == "other"].mean()),
                  "false_reject_known": float((~said_known[known]).mean()),
                  "hypotheses": int(len(rows)), "confusions": dict(sorted(conf.items()))}
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench recognition", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=3, help="trials (learn + test), default 3")
    ap.add_argument("--saccades", type=int, default=SACCADES,
                    help=f"NIM-CLASS^TD fixations per hypothesis (default {SACCADES}; the "
                         "recognise phase makes 12 today)")
    ap.add_argument("--study-views", type=int, default=STUDY_VIEWS,
                    help=f"NIM study images per known object, evenly spaced over its training "
                         f"views (default {STUDY_VIEWS}; the object memory keeps 5 today)")
    ap.add_argument("--cache", default=str(Path("build") / "bench_recognition"),
                    help="where the rendered views are kept (reused when present)")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    run = Run("recognition", argv, args)
    from oac_drake.cognition.recognition import MODES
    from oac_drake.sweep import run_tasks, sweep_options

    trials = 1 if args.quick else int(args.trials)
    views = 4 if args.quick else TEST_VIEWS
    path = Path(args.cache) / f"recognition_seed{args.seed}_{trials}t_{views}v.npz"
    if not path.is_file():
        print(f"rendering {len(KNOWN)} known x {TRAIN_VIEWS} training views and "
              f"{trials} x {len(KNOWN + LOOKALIKE_UNKNOWN + OTHER_UNKNOWN)} objects x {views} "
              "table views ...")
        render_set(path, args.seed, trials, views, progress=not args.quiet)
    if not 2 <= args.study_views <= TRAIN_VIEWS or args.saccades < 1:
        from oac_drake.errors import InputError

        raise InputError(f"--study-views: expected 2..{TRAIN_VIEWS}, --saccades >= 1; got "
                         f"{args.study_views}, {args.saccades}")
    study = study_indices(args.study_views)
    tasks = [dict(path=str(path), seed=args.seed, index=k, saccades=args.saccades,
                  study=list(study)) for k in range(trials)]
    res_trials = run_tasks(recognition_task, tasks, desc="recognition trials",
                           **sweep_options(args))
    run.record_sweep("recognition trials")
    rows = [r for t in res_trials for r in t["rows"]]
    res = {"known": list(KNOWN), "lookalikes": list(LOOKALIKE_UNKNOWN),
           "other_unknown": list(OTHER_UNKNOWN), "trials": trials, "views_per_object": views,
           "train_views": TRAIN_VIEWS, "saccades": int(args.saccades),
           "study_views": list(study),
           "rules": score(rows), "per_trial": [
               {k: v for k, v in t.items() if k != "rows"} | {"rules": {
                   m: {q: s for q, s in sc.items() if q != "confusions"}
                   for m, sc in score(t["rows"]).items()}} for t in res_trials],
           "target": {"fused_accuracy": ">= 0.95", "shape_accuracy": "<= 0.6",
                      "false_accept": "<= 0.05"},
           "rows": rows}
    R = res["rules"]
    print(f"\nrecognition on rendered table views: {len(KNOWN)} known objects (2 of one size), "
          f"{len(LOOKALIKE_UNKNOWN)} look-alikes, {len(OTHER_UNKNOWN)} unknowns of other sizes; "
          f"{trials} trial(s) x {views} views per object = {len(rows)} hypotheses")
    print(f"{'rule':<12}{'accuracy':>10}{'known':>8}{'unknown':>9}{'false accept':>14}"
          f"{'  (look-alike':>14}{' other)':>8}{'false reject':>14}")
    for m in MODES:
        s = R[m]
        print(f"{m:<12}{s['accuracy']:>10.3f}{s['accuracy_known']:>8.3f}"
              f"{s['accuracy_unknown']:>9.3f}{s['false_accept']:>14.3f}"
              f"{s['false_accept_lookalike']:>14.3f}{s['false_accept_other']:>8.3f}"
              f"{s['false_reject_known']:>14.3f}")
    print("target (issue 21): fused >= 0.95 where shape alone <= 0.6, false accept <= 0.05 "
          "(no paper figure: not in the papers)")
    run.finish(res, seeds=[[args.seed, k] for k in range(trials)])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published recognition result: the three rules side by side."""
    R = result["rules"]
    lines = ["| rule | accuracy | known | unknown | false accept (all) | look-alikes | "
             "other sizes | known rejected |", "|---|---|---|---|---|---|---|---|"]
    for m in ("shape", "appearance", "fused"):
        s = R[m]
        lines.append(f"| {m} | **{s['accuracy']:.3f}** | {s['accuracy_known']:.3f} | "
                     f"{s['accuracy_unknown']:.3f} | **{s['false_accept']:.3f}** | "
                     f"{s['false_accept_lookalike']:.3f} | {s['false_accept_other']:.3f} | "
                     f"{s['false_reject_known']:.3f} |")
    lines.append(f"| *hypotheses* | {R['fused']['hypotheses']} ({result['trials']} trials × "
                 f"{len(result['known']) + len(result['lookalikes']) + len(result['other_unknown'])}"
                 f" objects × {result['views_per_object']} views) | | | | | | |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
