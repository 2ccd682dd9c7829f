"""``oac-drake pose``: hierarchical pose model + NBP pose recovery (paper A).

Two uses::

    oac-drake pose --experiment triangle --levels 2          # the §V synthetic experiments
    oac-drake pose --model MODEL --scene SCENE              # your object model, your scene

MODEL is a saved pose model (:mod:`oac_drake.modelio` kind ``pose_model``: paper A's
estimate alone) or 3D primitives of the object (a ``primitives3d`` model file such as a born
object model in frame O, or a PLY from :func:`~oac_drake.perception.io.save_primitives_ply`).
Primitives are localised in 6-DoF (``--method 6dof``, the default:
:class:`~oac_drake.pose.localise.PoseLocaliser`, one paper-A model per stable face of the
model's hull, then a 6-DoF refinement; the object may lie on any face in the scene) or by the
paper-A model alone (``--method model``). Either way the reference face's paper-A model is saved
as ``OUT/pose_model.npz``. The appearance codebook's size is chosen from the model
(:func:`~oac_drake.pose.primitives.auto_classes`) unless ``--classes`` is given. SCENE is 3D
primitives (model file or PLY), a stereo directory (``left.png``, ``right.png``,
``stereo.yaml``: primitives are extracted first) or a scenario (YAML file or built-in name:
rendered by the station, primitives extracted). The result is the rigid motion taking the
model's frame to the scene's frame (X_scene = T X_model; for a model in O and a scene in W that
is X_WO), as a 4×4 matrix and as position + quaternion. The pose counts as found when at least
``--min-inliers`` of the scene primitives near the moved model (within 1 cm of its hull) agree
with it (a scene's other objects do not count against it).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from oac_drake.commands._common import add_common_arguments, finish, say


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "pose", help="paper A: hierarchical model + NBP pose recovery (synthetic §V scenes, or "
                     "--model M --scene S on your data)",
        description="Learn a hierarchical SE(3) feature model and recover an object's pose by "
                    "nonparametric belief propagation (paper A). Without --model: a §V synthetic "
                    "experiment. With --model M --scene S: M a saved pose model or the object's "
                    "3D primitives (localised in 6-DoF on any stable face; a paper-A model is "
                    "saved as OUT/pose_model.npz), S 3D primitives, a stereo directory or a "
                    "scenario. Exit code 3 when no pose was found or fewer than --min-inliers "
                    "of the scene's primitives near the object agree with it.\n\n"
                    "  oac-drake pose --experiment triangle\n"
                    "  oac-drake pose --model out/birth/model_O.npz --scene out/primitives/stereo")
    p.add_argument("--experiment", default="triangle",
                   help="synthetic experiment: blobs | square | triangle")
    p.add_argument("--model", metavar="FILE",
                   help="pose model (.npz) or object primitives (.npz model file / .ply)")
    p.add_argument("--scene", metavar="PATH",
                   help="scene primitives (.npz / .ply), stereo directory, or scenario (YAML "
                        "file or built-in name, rendered by the station)")
    p.add_argument("--method", choices=("6dof", "model"), default="6dof",
                   help="--model primitives: 6-DoF localisation over the stable faces with "
                        "refinement (default; its face models have 1 level and 100 particles, "
                        "--levels/--particles set the saved paper-A model), or the paper-A "
                        "model alone")
    p.add_argument("--levels", type=int, default=2, help="meta-feature levels (0-20)")
    p.add_argument("--classes", type=int, default=None,
                   help="--model primitives: appearance classes of the codebook (default: "
                        "chosen from the model so that every class is well populated)")
    p.add_argument("--particles", type=int, default=300, help="particles per density")
    p.add_argument("--clean", action="store_true",
                   help="synthetic: use the noise-free scene")
    p.add_argument("--min-inliers", type=float, default=0.3,
                   help="--scene: the pose counts as found when at least this fraction of the "
                        "scene primitives near the moved model agree with it")
    add_common_arguments(p, "pose")
    p.set_defaults(func=handler)


def pose_record(T: np.ndarray) -> dict:
    """A 4×4 rigid transform as matrix, position and quaternion in both orders."""
    from oac_drake.geometry import quaternion as qt

    T = np.asarray(T, float)
    q = qt.from_matrix(T[:3, :3][None])[0]
    if q[0] < 0:
        q = -q
    return {"matrix": T.tolist(), "position": T[:3, 3].tolist(),
            "quaternion_wxyz": q.tolist(), "quaternion_xyzw": [q[1], q[2], q[3], q[0]]}


def _synthetic(args) -> int:
    from oac_drake.errors import InputError
    from oac_drake.pose.model import HierarchicalModel
    from oac_drake.pose.synthetic import EXPERIMENTS, make_experiment, pose_errors

    if args.experiment not in EXPERIMENTS:
        raise InputError(f"--experiment: unknown {args.experiment!r}; expected one of "
                         f"{', '.join(EXPERIMENTS)}")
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
    say(args, model.summary())
    say(args, f"scene: {args.experiment} ({'noise-free' if args.clean else 'noisy'}), "
              f"{len(scene)} observations, object size {exp.size:.3f}")
    say(args, f"§IV estimate (mean transform of {len(est.top_features)} top features): "
              f"translation error {ct:.3f} × size, rotation error {cr:.2f}°, "
              f"δt = {est.translation_spread / exp.size:.3f} × size, "
              f"{est.rotation_spread_deg:.2f}°")
    say(args, f"verified + refined: translation error {te:.3f} × size, rotation error "
              f"{re:.2f}° (kept {est.inlier_fraction:.0%} of the observations)")
    say(args, f"fit {t_fit:.2f} s, estimate {t_est:.2f} s")
    out = {"experiment": args.experiment, "levels": args.levels, "seed": args.seed,
           "transform": est.transform, "coarse_transform": est.coarse_transform,
           "ground_truth": exp.T, "pose": pose_record(est.transform),
           "translation_error": te, "rotation_error_deg": re,
           "coarse_translation_error": ct, "coarse_rotation_error_deg": cr,
           "translation_spread": est.translation_spread,
           "rotation_spread_deg": est.rotation_spread_deg,
           "object_size": exp.size, "fit_seconds": t_fit, "estimate_seconds": t_est}
    return finish(args, out, ok=True)


def load_scene_primitives(path):
    """3D primitives of a scene: a primitives file (.npz / .ply), a stereo directory, or a
    scenario (a .yaml/.yml file or a built-in name) rendered by the station."""
    from oac_drake.modelio import load_primitives

    p = Path(path)
    if p.is_dir():
        from oac_drake.perception.stereo_files import extract_primitives_from_files

        return extract_primitives_from_files(p)[2]
    if p.suffix.lower() in (".yaml", ".yml") or (not p.suffix and not p.exists()):
        from oac_drake.perception.stereo import extract_primitives_3d
        from oac_drake.scenario import load_scenario
        from oac_drake.station.snapshot import station_snapshot

        snap = station_snapshot(load_scenario(p if p.suffix else p.name), settle=0.0)
        return extract_primitives_3d(snap.left_rgb, snap.right_rgb, snap.stereo)[2]
    return load_primitives(p)


def _fit_hint(e, n: int, classes) -> str:
    return (f"{e} — the model has {n} primitives; "
            + ("drop --classes to let the codebook size be chosen from the model, or give "
               "fewer classes" if classes else "it is too small for a pose model"))


def _on_data(args) -> int:
    from oac_drake.errors import InputError
    from oac_drake.modelio import load_pose_model, read_header, save_pose_model
    from oac_drake.pose.codebook import primitive_appearance
    from oac_drake.pose.primitives import fit_primitive_model, primitive_poses

    if not args.scene:
        raise InputError("--scene: required with --model (scene primitives, a stereo "
                         "directory or a scenario)")
    if not 0 <= args.min_inliers <= 1:
        raise InputError(f"--min-inliers: expected a fraction in [0, 1], got {args.min_inliers}")
    if args.classes is not None and args.classes < 1:
        raise InputError(f"--classes: expected >= 1, got {args.classes}")
    mpath = Path(args.model)
    report = {"model": str(mpath), "scene": str(args.scene), "seed": args.seed}
    t0 = time.perf_counter()
    kind = "primitives3d" if mpath.suffix.lower() == ".ply" else read_header(mpath).get("kind")
    localiser = None
    if kind == "pose_model":
        model = load_pose_model(mpath)
        if model.input_kind != "primitives3d":
            raise InputError(f"{mpath}: this pose model was fitted on poses + class labels, not "
                             "on 3D primitives; use the Python API (HierarchicalModel."
                             "estimate_pose) for such scenes")
        model_frame = model.reference_frame
    elif kind == "primitives3d":
        from oac_drake.modelio import load_primitives

        prims = load_primitives(mpath)
        model_frame = prims.frame
        try:
            model = fit_primitive_model(prims, n_classes=args.classes, levels=args.levels,
                                        seed=args.seed, n_particles=args.particles)
        except InputError as e:
            raise InputError(f"{mpath}: " + _fit_hint(e, len(prims), args.classes)) from e
        if args.method == "6dof":
            from oac_drake.pose.localise import PoseLocaliser, stable_faces

            # a model in W stood on the table as it was learned (its own pose is a face); a
            # born model's frame O is the gripper's at the grasp, whose z need not be up: only
            # the faces of its hull
            faces = stable_faces(prims.X, include_reference=prims.frame == "W")
            localiser = PoseLocaliser(prims, n_classes=model.codebook.n_classes,
                                      seed=args.seed, faces=faces)
            report["stable_faces"] = len(faces)
        report["classes"] = int(model.codebook.n_classes)
        saved = save_pose_model(Path(args.out) / "pose_model.npz", model, "primitives3d",
                                meta={"frame": prims.frame, "fitted_from": str(mpath)})
        report["pose_model"] = str(saved)
        say(args, f"fitted a pose model on {len(prims)} primitives of {mpath} "
                  f"({model.codebook.n_classes} appearance classes) -> {saved}")
    else:
        raise InputError(f"{mpath}: a {kind!r} model; --model expects a pose_model or "
                         "primitives3d file")
    t_model = time.perf_counter() - t0
    scene = load_scene_primitives(args.scene)
    if len(scene) == 0:
        raise InputError(f"{args.scene}: the scene has no 3D primitives")
    p, q = primitive_poses(scene)
    t0 = time.perf_counter()
    try:
        if localiser is not None:
            # a scene in W has the table top at z = 0 (the station's convention)
            loc = localiser.localise_in_scene(scene, table_z=0.0 if scene.frame == "W"
                                              else None)
            T, T_coarse = loc.T, loc.T_model
            agree, near = localiser.agreement(T, scene)
            spread_t = spread_r = None
        else:
            est = model.estimate_pose(p, q, appearance=primitive_appearance(scene))
            T, T_coarse = est.transform, est.coarse_transform
            near = len(scene)   # the paper-A model's kept share of the whole scene
            agree = int(round(est.inlier_fraction * near))
            spread_t, spread_r = est.translation_spread, est.rotation_spread_deg
    except InputError as e:       # the scene was read, but nothing of the model was found
        report.update({"frames": {"from": model_frame, "to": scene.frame},
                       "num_scene_primitives": len(scene)})
        return finish(args, report, ok=False, reason=f"no pose found: {e}")
    t_est = time.perf_counter() - t0
    frac = agree / max(near, 1)
    report.update({
        "frames": {"from": model_frame, "to": scene.frame,
                   "meaning": f"X_{scene.frame}{model_frame}: maps model coordinates "
                              f"({model_frame}) to scene coordinates ({scene.frame})"},
        "method": "6dof" if localiser is not None else "model",
        "pose": pose_record(T), "coarse_pose": pose_record(T_coarse),
        "translation_spread_m": spread_t, "rotation_spread_deg": spread_r,
        "inlier_fraction": frac, "agreeing_primitives": int(agree),
        "primitives_near_the_object": int(near), "num_scene_primitives": len(scene),
        "levels": int(model.built_levels), "model_seconds": t_model, "estimate_seconds": t_est})
    pos = T[:3, 3]
    say(args, f"pose X_{scene.frame}{model_frame}: position [{pos[0]:.4f}, {pos[1]:.4f}, "
              f"{pos[2]:.4f}] m, quaternion (w x y z) "
              f"{np.round(report['pose']['quaternion_wxyz'], 4).tolist()}; {agree} of the "
              f"{near} scene primitives near the object agree ({frac:.0%}; {len(scene)} in the "
              "scene)")
    ok = frac >= args.min_inliers and agree >= 3
    return finish(args, report, ok=ok,
                  reason=f"only {frac:.0%} of the {near} scene primitives near the object agree "
                         f"with the best pose (--min-inliers {args.min_inliers:g})")


def handler(args) -> int:
    from oac_drake.errors import InputError

    if not 0 <= args.levels <= 50:
        raise InputError(f"--levels: expected 0..50, got {args.levels}")
    if args.model:
        return _on_data(args)
    if args.scene:
        raise InputError("--scene: give the object with --model (a pose model or its "
                         "primitives)")
    return _synthetic(args)
