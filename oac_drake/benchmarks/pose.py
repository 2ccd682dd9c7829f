"""Benchmark: paper A §V / Fig. 6 — pose error against the number of levels of the hierarchy,
and two registration baselines, one given the same information as the model.

Objects: the paper's three (three blobs; a square with a foreign square with one displaced edge;
a triangle in a very noisy scene) and two **non-symmetric** ones of ours (``lshape``: two
unequal lines meeting at a corner and a blob above the plane; ``hook``: a line ending in a
vertical arc, and a blob), each part its own class, with a distorted twin and uniform clutter
of every class in the noisy scene. For each object and each run j (its scene and the model's
random stream seeded from ``SeedSequence([seed, j])``; the default seed 1000 was never used,
development used the scenes of seeds 0–4): learn a hierarchy of up to ``max(levels)`` levels
from the reference scene, and for every height estimate the object's pose in the noisy scene
and in the noise-free scene. Errors: translation distance relative to the object size (std of
the reference observations about their centre) and rotation angle in degrees. Reported per
level: mean error of the paper's §IV estimate (coarse), of the verified+refined estimate, and of
the noise-free scene; mean + 3 std across runs and mean + 3 mean δt (Fig. 6's green and blue
lines).

Baselines on the same scenes: **FPFH + RANSAC + ICP** (Open3D) on the observation positions
only (geometry: blind to the classes the model sees, so the square and the triangle are
symmetric to it), and **FPFH + class-restricted RANSAC + class-aware ICP**
(:func:`oac_drake.registration.labelled_fpfh_ransac_icp`): the same pipeline given the classes,
correspondences only within a class — the fair comparison.

Each (object, run) is one task of the sweep. Paper (Fig. 6, read from the text): errors large
for shallow hierarchies, dropping and stabilising; the square's wrong shape discarded after
level 4; the triangle's translation error not below 0.1 (≈ 5 % of its edge). The paper's
figure is qualitative and on its own random scenes: "paper (other data)".

    oac-drake bench pose [--quick] [--levels 0-4,6,8] [--runs 3] [--seed S]
                         [--workers N | --address ADDR] [--json OUT] [--publish] [--plot PNG]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments

PAPER = {"blobs": "drops to a stable low value after a few levels",
         "square": "wrong shape discarded after level 4",
         "triangle": "translation error stays near 0.1 (~5% of edge)",
         "lshape": "(not in the paper: a non-symmetric object)",
         "hook": "(not in the paper: a non-symmetric object)"}
PAPER_EXPERIMENTS = ("blobs", "square", "triangle")
ASYMMETRIC = ("lshape", "hook")
BASELINES = ("fpfh", "fpfh_class")
T_OK, R_OK = 0.05, 5.0  # success: translation <= 5% of object size and rotation <= 5 deg


def _levels(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return sorted(set(out))


def asymmetric_shapes(name: str, distort: float = 0.0) -> list:
    """The parts of a non-symmetric object (``lshape`` or ``hook``); ``distort`` > 0 gives its
    deformed twin (the foreign object of the noisy scene)."""
    from oac_drake.geometry import quaternion as qt
    from oac_drake.pose.synthetic import blob, curve, line

    d = float(distort)
    if name == "lshape":
        return [line(0, (-0.6, -0.4, 0), (1.4 + 0.6 * d, -0.4, 0)),
                line(1, (-0.6, -0.4, 0), (-0.6, 0.8 - 0.5 * d, 0)),
                blob(2, (0.3 + 0.5 * d, 0.3, 0.7 - 0.4 * d), qt.from_axis_angle(
                    np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8]), 0.7))]
    if name == "hook":
        q_plane = qt.from_axis_angle(np.array([1.0, 0, 0]), np.pi / 2)   # arc in the x-z plane
        return [line(0, (-1.0, 0, 0), (0.8, 0, 0)),
                curve(1, (0.8, 0, 0.5 + 0.3 * d), 0.5, -np.pi / 2, np.pi / 2 - d, q_plane),
                blob(2, (-0.7 + 0.6 * d, 0.5, 0.3), qt.from_axis_angle(
                    np.array([0.0, 0.6, 0.8]), 1.1))]
    raise ValueError(f"unknown non-symmetric object {name!r}; expected one of {ASYMMETRIC}")


def make_scene(name: str, seed: int, n_per_shape: int = 50, clutter: float = 1.0):
    """The experiment ``name``: the paper's (:func:`oac_drake.pose.synthetic.make_experiment`)
    or a non-symmetric one, built like the paper's triangle scene (object, a distorted twin about
    3 sizes away, uniform clutter of every class)."""
    from oac_drake.pose.synthetic import make_experiment, scene_experiment

    if name in PAPER_EXPERIMENTS:
        return make_experiment(name, seed, n_per_shape)
    return scene_experiment(name, asymmetric_shapes(name),
                            lambda _rng: asymmetric_shapes(name, 0.7),
                            np.random.default_rng([seed, 78]), n_per_shape, clutter)


def run_seed(seed: int, j: int) -> int:
    """The scene/model seed of run ``j`` of a benchmark seeded with ``seed``."""
    from oac_drake.sweep import task_seed

    return int(task_seed(seed, j).generate_state(1)[0] % (2 ** 31 - 1))


def pose_task(task: dict) -> dict:
    """Task of the sweep: one object, one run (``task``: experiment, seed, run, levels,
    particles, restarts) → {"rows": per-level errors, "baseline": per-scene baseline errors}."""
    from oac_drake.pose.baseline import fpfh_ransac_icp
    from oac_drake.pose.model import HierarchicalModel
    from oac_drake.pose.synthetic import pose_errors
    from oac_drake.registration import labelled_fpfh_ransac_icp

    from oac_drake.optional import import_open3d

    import_open3d("the pose benchmark's baseline (FPFH+RANSAC+ICP)")
    name, j = task["experiment"], task["run"]
    s = run_seed(task["seed"], j)
    exp = make_scene(name, s)
    base = []
    for scene, obs in (("noisy", exp.noisy), ("clean", exp.clean)):
        for kind in BASELINES:
            if kind == "fpfh":
                r = fpfh_ransac_icp(exp.reference.positions, obs.positions, 0.1 * exp.size, s)
            else:
                r = labelled_fpfh_ransac_icp(exp.reference.positions, exp.reference.classes,
                                             obs.positions, obs.classes, 0.1 * exp.size, s)
            te, re = pose_errors(r.transform, exp)
            base.append(dict(experiment=name, run=j, scene_seed=s, scene=scene, kind=kind,
                             t_err=te, r_err=re, seconds=r.seconds))
    levels = task["levels"]
    full = HierarchicalModel(levels=max(levels), seed=s, n_particles=task["particles"],
                             n_restarts=task["restarts"])
    full.fit(*exp.reference.as_tuple())
    rows = []
    for L in levels:
        m = full.truncated(L)
        t0 = time.perf_counter()
        e = m.estimate_pose(*exp.noisy.as_tuple())
        dt = time.perf_counter() - t0
        ec = m.estimate_pose(*exp.clean.as_tuple())
        ct, cr = pose_errors(e.coarse_transform, exp)
        ft, fr = pose_errors(e.transform, exp)
        nt, nr = pose_errors(ec.coarse_transform, exp)
        rows.append(dict(experiment=name, run=j, scene_seed=s, levels=L, coarse_t=ct,
                         coarse_r=cr, refined_t=ft, refined_r=fr, clean_t=nt, clean_r=nr,
                         spread_t=e.translation_spread / exp.size,
                         spread_r=e.rotation_spread_deg, seconds=dt))
    return {"rows": rows, "baseline": base}


def summarise(rows, base, experiments, levels):
    out = {}
    for name in experiments:
        per = {}
        for L in levels:
            rs = [r for r in rows if r["experiment"] == name and r["levels"] == L]
            if not rs:
                continue
            a = {k: np.array([r[k] for r in rs]) for k in rs[0] if k not in ("experiment",)}
            ok_c = np.mean((a["coarse_t"] <= T_OK) & (a["coarse_r"] <= R_OK))
            ok_f = np.mean((a["refined_t"] <= T_OK) & (a["refined_r"] <= R_OK))
            per[L] = {k: float(np.mean(a[k])) for k in
                      ("coarse_t", "coarse_r", "refined_t", "refined_r", "clean_t", "clean_r",
                       "spread_t", "spread_r", "seconds")}
            per[L].update({"coarse_t_3sd": float(a["coarse_t"].mean() + 3 * a["coarse_t"].std()),
                           "coarse_r_3sd": float(a["coarse_r"].mean() + 3 * a["coarse_r"].std()),
                           "median_coarse_t": float(np.median(a["coarse_t"])),
                           "median_coarse_r": float(np.median(a["coarse_r"])),
                           "success_coarse": float(ok_c), "success_refined": float(ok_f),
                           "max_seconds": float(a["seconds"].max())})
        bsum = {}
        for kind in BASELINES:
            b = [x for x in base if x["experiment"] == name and x["scene"] == "noisy"
                 and x["kind"] == kind]
            if not b:
                continue
            bt = np.array([x["t_err"] for x in b])
            br = np.array([x["r_err"] for x in b])
            bsum[kind] = {"t_err": float(bt.mean()), "r_err": float(br.mean()),
                          "median_t": float(np.median(bt)), "median_r": float(np.median(br)),
                          "success": float(np.mean((bt <= T_OK) & (br <= R_OK))),
                          "seconds": float(np.mean([x["seconds"] for x in b]))}
        out[name] = {"per_level": per, "baseline_noisy": bsum, "paper": PAPER[name]}
    return out


def plot(summary, path):
    from matplotlib.figure import Figure

    names = list(summary)
    fig = Figure(figsize=(4.2 * len(names), 6.4))
    ax = fig.subplots(2, len(names), squeeze=False)
    for j, name in enumerate(names):
        per = summary[name]["per_level"]
        Ls = sorted(per)
        for i, (k, lab) in enumerate((("t", "translation error / object size"),
                                      ("r", "rotation error (deg)"))):
            a = ax[i, j]
            g = lambda key: np.maximum([per[L][key] for L in Ls], 1e-4)  # noqa: E731
            a.plot(Ls, g(f"coarse_{k}"), "k-", label="noisy, §IV estimate (mean)")
            a.plot(Ls, g(f"median_coarse_{k}"), "k:", lw=0.9, label="noisy, §IV estimate (median)")
            a.plot(Ls, g(f"coarse_{k}_3sd"), "g--", lw=0.8, label="mean + 3 sd across runs")
            a.plot(Ls, g(f"coarse_{k}") + 3 * g(f"spread_{k}"), "b--", lw=0.8,
                   label="mean + 3 mean δt (top features)")
            a.plot(Ls, g(f"clean_{k}"), "c-", label="noise-free scene")
            a.plot(Ls, g(f"refined_{k}"), "r-", label="noisy, verified + refined")
            for kind, color, lab in (("fpfh", "m", "FPFH+RANSAC+ICP, positions (noisy)"),
                                     ("fpfh_class", "tab:orange",
                                      "FPFH+class-RANSAC+ICP, with classes (noisy)")):
                b = summary[name]["baseline_noisy"].get(kind)
                if b:
                    a.axhline(max(b[f"{k}_err"], 1e-4), color=color, ls=":", label=lab)
            a.axhline(T_OK if k == "t" else R_OK, color="0.6", lw=0.6)
            a.set_yscale("log")
            a.set_xlabel("levels")
            a.set_ylabel(lab)
            if i == 0:
                a.set_title(name)
    ax[0, 0].legend(fontsize=6.5, loc="upper right")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench pose", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", default="0-4,6,8", help="levels to test, e.g. 0-20 or 0,1,2,4,8")
    ap.add_argument("--runs", type=int, default=3, help="runs (random scenes) per object")
    ap.add_argument("--experiments", default=",".join(PAPER_EXPERIMENTS + ASYMMETRIC))
    ap.add_argument("--particles", type=int, default=300)
    ap.add_argument("--restarts", type=int, default=1, help="BP runs averaged per estimate")
    ap.add_argument("--quick", action="store_true", help="levels 0,1,2, 1 run per object")
    ap.add_argument("--plot", default=None, help="write the Fig. 6-like PNG here")
    ap.add_argument("--replot", default=None, metavar="JSON",
                    help="only redraw --plot from the JSON of an earlier run")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    if args.replot:
        d = json.loads(Path(args.replot).read_text())
        summary = {k: {**v, "per_level": {int(L): x for L, x in v["per_level"].items()}}
                   for k, v in d["summary"].items()}
        plot(summary, args.plot or "pose_fig6.png")
        print(f"plot: {args.plot or 'pose_fig6.png'}")
        return 0
    run = Run("pose", argv, args)
    from oac_drake.sweep import run_tasks, sweep_options

    levels = _levels(args.levels)
    runs = args.runs
    if args.quick:
        levels, runs = [0, 1, 2], 1
    experiments = [e.strip() for e in args.experiments.split(",") if e.strip()]
    for e in experiments:
        if e not in PAPER:
            from oac_drake.errors import InputError

            raise InputError(f"--experiments: unknown object {e!r}; expected some of "
                             f"{', '.join(PAPER)}")
    tasks = [dict(experiment=e, seed=args.seed, run=j, levels=levels, particles=args.particles,
                  restarts=args.restarts) for e in experiments for j in range(runs)]
    out = run_tasks(pose_task, tasks, desc="pose runs", **sweep_options(args))
    run.record_sweep("runs")
    rows = [r for o in out for r in o["rows"]]
    base = [b for o in out for b in o["baseline"]]
    summary = summarise(rows, base, experiments, levels)
    for name in experiments:
        s = summary[name]
        print(f"\n== {name}  (paper Fig. 6, other data: {s['paper']})")
        print(f"{'lev':>3} {'§IV t':>7} {'§IV r°':>7} {'refined t':>9} {'ref r°':>7} "
              f"{'clean t':>7} {'clean r°':>8} {'δt t':>6} {'δt r°':>6} {'succ§IV':>7} "
              f"{'succRef':>7} {'sec':>5}")
        for L, v in s["per_level"].items():
            print(f"{L:>3} {v['coarse_t']:7.3f} {v['coarse_r']:7.2f} {v['refined_t']:9.3f} "
                  f"{v['refined_r']:7.2f} {v['clean_t']:7.3f} {v['clean_r']:8.2f} "
                  f"{v['spread_t']:6.3f} {v['spread_r']:6.2f} {v['success_coarse']:7.2f} "
                  f"{v['success_refined']:7.2f} {v['seconds']:5.2f}")
        for kind, label in (("fpfh", "FPFH+RANSAC+ICP (positions only)"),
                            ("fpfh_class", "FPFH+class-RANSAC+ICP (with classes)")):
            b = s["baseline_noisy"].get(kind)
            if b:
                print(f"baseline {label}, noisy: t {b['t_err']:.3f} (median {b['median_t']:.3f}),"
                      f" r {b['r_err']:.2f}° (median {b['median_r']:.2f}°), success "
                      f"{b['success']:.2f}, {b['seconds']:.2f} s")
    if args.plot:
        plot(summary, args.plot)
        print(f"plot: {args.plot}")
    run.finish({"summary": {k: {**v, "per_level": {str(L): x for L, x in v["per_level"].items()}}
                            for k, v in summary.items()},
                "rows": rows, "baseline": base, "levels": levels, "runs": runs,
                "particles": args.particles, "success_rule": {"t": T_OK, "r_deg": R_OK}},
               seeds=[[args.seed, j] for j in range(runs)])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published pose result: per object, the §IV estimate at 1 and 2
    levels and at the highest level, the verified + refined estimate at the lowest and the
    highest level, and both baselines (noisy scenes)."""
    levels = [int(L) for L in result["levels"]]
    lo = [L for L in (1, 2) if L in levels]
    hi = max(levels)
    n = result["runs"]

    def cell(v, key):
        return (f"{v[f'{key}_t']:.3f}, {v[f'{key}_r']:.1f}° "
                f"({v['success_' + ('coarse' if key == 'coarse' else 'refined')] * n:.0f}/{n})")

    lines = [f"| object | §IV estimate at {' / '.join(str(L) for L in lo)} levels | §IV at {hi} "
             f"levels | verified + refined at 0 / {hi} levels | FPFH+RANSAC+ICP (positions) | "
             "FPFH+class-RANSAC+class-ICP (same information as the model) |",
             "|---|---|---|---|---|---|"]
    for name, s in result["summary"].items():
        per = {int(L): v for L, v in s["per_level"].items()}
        coarse = " / ".join(cell(per[L], "coarse") for L in lo)
        refined = " / ".join(cell(per[L], "refined") for L in (min(levels), hi))
        bl = []
        for kind in BASELINES:
            b = s["baseline_noisy"].get(kind)
            bl.append("–" if not b else f"{b['t_err']:.3f}, {b['r_err']:.1f}° "
                                        f"({b['success'] * n:.0f}/{n})")
        lines.append(f"| {name} | {coarse} | {cell(per[hi], 'coarse')} | {refined} | "
                     f"{bl[0]} | {bl[1]} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
