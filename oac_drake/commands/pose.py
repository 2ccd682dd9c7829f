"""``oac-drake pose``: learn a hierarchical model of a synthetic object and recover its pose (paper A).

    oac-drake pose --experiment triangle --levels 2 --seed 0 [--json OUT]
"""

from __future__ import annotations

from oac_drake.jsonio import write_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "pose", help="paper A: hierarchical model + NBP pose recovery on a §V synthetic scene")
    p.add_argument("--experiment", default="triangle", help="blobs | square | triangle")
    p.add_argument("--levels", type=int, default=2, help="meta-feature levels (0-20)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--particles", type=int, default=300)
    p.add_argument("--clean", action="store_true", help="use the noise-free scene")
    p.add_argument("--json", default=None, help="write the estimate and errors here")
    p.set_defaults(func=handler)


def handler(args) -> int:
    import time
    from pathlib import Path

    from oac_drake.errors import InputError
    from oac_drake.pose.model import HierarchicalModel
    from oac_drake.pose.synthetic import EXPERIMENTS, make_experiment, pose_errors

    if args.experiment not in EXPERIMENTS:
        raise InputError(f"--experiment: unknown {args.experiment!r}; expected one of "
                         f"{', '.join(EXPERIMENTS)}")
    if not 0 <= args.levels <= 50:
        raise InputError(f"--levels: expected 0..50, got {args.levels}")
    exp = make_experiment(args.experiment, args.seed)
    t0 = time.perf_counter()
    model = HierarchicalModel(levels=args.levels, seed=args.seed, n_particles=args.particles)
    model.fit(*exp.reference.as_tuple())
    t_fit = time.perf_counter() - t0
    scene = exp.clean if args.clean else exp.noisy
    t0 = time.perf_counter()
    est = model.estimate_pose(*scene.as_tuple())
    t_est = time.perf_counter() - t0
    te, re = pose_errors(est.transform, exp)
    ct, cr = pose_errors(est.coarse_transform, exp)
    print(model.summary())
    print(f"scene: {args.experiment} ({'noise-free' if args.clean else 'noisy'}), "
          f"{len(scene)} observations, object size {exp.size:.3f}")
    print(f"§IV estimate (mean transform of {len(est.top_features)} top features): "
          f"translation error {ct:.3f} × size, rotation error {cr:.2f}°, "
          f"δt = {est.translation_spread / exp.size:.3f} × size, {est.rotation_spread_deg:.2f}°")
    print(f"verified + refined: translation error {te:.3f} × size, rotation error {re:.2f}° "
          f"(kept {est.inlier_fraction:.0%} of the observations)")
    print(f"fit {t_fit:.2f} s, estimate {t_est:.2f} s")
    if args.json:
        out = {"experiment": args.experiment, "levels": args.levels, "seed": args.seed,
               "transform": est.transform.tolist(), "coarse_transform":
               est.coarse_transform.tolist(), "ground_truth": exp.T.tolist(),
               "translation_error": te, "rotation_error_deg": re,
               "coarse_translation_error": ct, "coarse_rotation_error_deg": cr,
               "translation_spread": est.translation_spread,
               "rotation_spread_deg": est.rotation_spread_deg,
               "object_size": exp.size, "fit_seconds": t_fit, "estimate_seconds": t_est}
        write_json(args.json, out)
    return 0
