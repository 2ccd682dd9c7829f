"""Benchmark: paper A §V / Fig. 6 — pose error against the number of levels of the hierarchy.

For each synthetic object (three blobs; a square with a foreign square with one displaced edge; a
triangle in a very noisy scene) and each seed: learn a hierarchy of up to ``max(levels)`` levels
from the reference scene, and for every height estimate the object's pose in the noisy scene and
in the noise-free scene. Errors: translation distance relative to the object size (std of the
reference observations about their centre) and rotation angle in degrees. Reported per level: mean
error of the paper's §IV estimate (coarse), of the verified+refined estimate, and of the noise-free
scene; mean + 3 std across runs and mean + 3 mean δt (Fig. 6's green and blue lines). Baseline:
FPFH + RANSAC + ICP (Open3D) on the observation positions of the same scenes.

Paper (Fig. 6, read from the text): errors large for shallow hierarchies, dropping and stabilising;
the square's wrong shape discarded after level 4; the triangle's translation error not below 0.1
(≈ 5 % of its edge).

    oac-drake bench pose [--quick] [--levels 0-20] [--seeds 5] [--json OUT] [--plot PNG]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

PAPER = {"blobs": "drops to a stable low value after a few levels",
         "square": "wrong shape discarded after level 4",
         "triangle": "translation error stays near 0.1 (~5% of edge)"}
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


def run(experiments, levels, seeds, n_particles, progress=True, n_restarts=1):
    from tqdm import tqdm

    from oac_drake.pose.baseline import fpfh_ransac_icp
    from oac_drake.pose.model import HierarchicalModel
    from oac_drake.pose.synthetic import make_experiment, pose_errors

    try:
        import open3d as o3d
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        have_o3d = True
    except ImportError:  # pragma: no cover
        have_o3d = False
    rows, base = [], []
    total = len(experiments) * len(seeds) * len(levels)
    bar = tqdm(total=total, desc="pose bench", disable=not progress, file=sys.stderr)
    for name in experiments:
        for seed in seeds:
            exp = make_experiment(name, seed)
            if have_o3d:
                for scene, obs in (("noisy", exp.noisy), ("clean", exp.clean)):
                    r = fpfh_ransac_icp(exp.reference.positions, obs.positions, 0.1 * exp.size, seed)
                    te, re = pose_errors(r.transform, exp)
                    base.append(dict(experiment=name, seed=seed, scene=scene, t_err=te, r_err=re,
                                     seconds=r.seconds))
            full = HierarchicalModel(levels=max(levels), seed=seed, n_particles=n_particles,
                                     n_restarts=n_restarts)
            full.fit(*exp.reference.as_tuple())
            for L in levels:
                m = full.truncated(L)
                t0 = time.perf_counter()
                e = m.estimate_pose(*exp.noisy.as_tuple())
                dt = time.perf_counter() - t0
                ec = m.estimate_pose(*exp.clean.as_tuple())
                ct, cr = pose_errors(e.coarse_transform, exp)
                ft, fr = pose_errors(e.transform, exp)
                nt, nr = pose_errors(ec.coarse_transform, exp)
                rows.append(dict(experiment=name, seed=seed, levels=L, coarse_t=ct, coarse_r=cr,
                                 refined_t=ft, refined_r=fr, clean_t=nt, clean_r=nr,
                                 spread_t=e.translation_spread / exp.size,
                                 spread_r=e.rotation_spread_deg, seconds=dt))
                bar.update(1)
    bar.close()
    return rows, base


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
        b = [x for x in base if x["experiment"] == name and x["scene"] == "noisy"]
        bsum = None
        if b:
            bt = np.array([x["t_err"] for x in b])
            br = np.array([x["r_err"] for x in b])
            bsum = {"t_err": float(bt.mean()), "r_err": float(br.mean()),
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
            b = summary[name]["baseline_noisy"]
            if b:
                a.axhline(max(b[f"{k}_err"], 1e-4), color="m", ls=":",
                          label="FPFH+RANSAC+ICP (noisy)")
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
    ap = argparse.ArgumentParser(prog="oac-drake bench pose", description=__doc__.split("\n")[0])
    ap.add_argument("--levels", default="0-20", help="levels to test, e.g. 0-20 or 0,1,2,4,8")
    ap.add_argument("--seeds", type=int, default=5, help="number of random seeds (runs)")
    ap.add_argument("--experiments", default="blobs,square,triangle")
    ap.add_argument("--particles", type=int, default=300)
    ap.add_argument("--restarts", type=int, default=1, help="BP runs averaged per estimate")
    ap.add_argument("--quick", action="store_true", help="levels 0,1,2,3,4,6 and 2 seeds")
    ap.add_argument("--json", default=None, help="write the results here")
    ap.add_argument("--plot", default=None, help="write the Fig. 6-like PNG here")
    ap.add_argument("--replot", default=None, metavar="JSON",
                    help="only redraw --plot from the JSON of an earlier run")
    args = ap.parse_args(argv)
    if args.replot:
        d = json.loads(Path(args.replot).read_text())
        summary = {k: {**v, "per_level": {int(L): x for L, x in v["per_level"].items()}}
                   for k, v in d["summary"].items()}
        plot(summary, args.plot or "pose_fig6.png")
        print(f"plot: {args.plot or 'pose_fig6.png'}")
        return 0
    levels = _levels(args.levels)
    seeds = list(range(args.seeds))
    if args.quick:
        levels, seeds = [0, 1, 2, 3, 4, 6], [0, 1]
    experiments = [e.strip() for e in args.experiments.split(",") if e.strip()]
    rows, base = run(experiments, levels, seeds, args.particles, n_restarts=args.restarts)
    summary = summarise(rows, base, experiments, levels)
    for name in experiments:
        s = summary[name]
        print(f"\n== {name}  (paper Fig. 6: {s['paper']})")
        print(f"{'lev':>3} {'§IV t':>7} {'§IV r°':>7} {'refined t':>9} {'ref r°':>7} "
              f"{'clean t':>7} {'clean r°':>8} {'δt t':>6} {'δt r°':>6} {'succ§IV':>7} "
              f"{'succRef':>7} {'sec':>5}")
        for L, v in s["per_level"].items():
            print(f"{L:>3} {v['coarse_t']:7.3f} {v['coarse_r']:7.2f} {v['refined_t']:9.3f} "
                  f"{v['refined_r']:7.2f} {v['clean_t']:7.3f} {v['clean_r']:8.2f} "
                  f"{v['spread_t']:6.3f} {v['spread_r']:6.2f} {v['success_coarse']:7.2f} "
                  f"{v['success_refined']:7.2f} {v['seconds']:5.2f}")
        b = s["baseline_noisy"]
        if b:
            print(f"baseline FPFH+RANSAC+ICP (noisy): t {b['t_err']:.3f} (median "
                  f"{b['median_t']:.3f}), r {b['r_err']:.2f}° (median {b['median_r']:.2f}°), "
                  f"success {b['success']:.2f}, {b['seconds']:.2f} s")
        best = min(s["per_level"], key=lambda L: (-s["per_level"][L]["success_refined"],
                                                  s["per_level"][L]["refined_t"]))
        v = s["per_level"][best]
        print(f"best level {best}: refined t {v['refined_t']:.3f} r {v['refined_r']:.2f}° "
              f"success {v['success_refined']:.2f} (goal t<=0.05, r<=5°, >= baseline)")
    if args.plot:
        plot(summary, args.plot)
        print(f"plot: {args.plot}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"summary": {k: {**v, "per_level": {
            str(L): x for L, x in v["per_level"].items()}} for k, v in summary.items()},
            "rows": rows, "baseline": base, "levels": levels, "seeds": seeds}, indent=1))
        print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
