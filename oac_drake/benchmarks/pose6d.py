"""Benchmark: 6-DoF localisation of known objects lying on any of their stable faces (issue 21).

For each built-in everyday object (``oac_drake.objects.EVERYDAY_OBJECTS``):

1. **The model, learned the way the robot learns it.** The object is shown to the station's stereo
   head in turns, like the birth's accumulation turns it in the hand (paper E §4.1): floating
   above the table centre, turned about the vertical in 30° steps, then tilted about its x and
   y axes in 45° steps (28 views). Each view's 3D primitives near the object (where the hand
   would hold it: within its bounding sphere + 2 cm) are taken into the object frame O by the
   known pose, and a primitive is kept when another view saw it (within 4 mm, 20°), one per
   5 mm voxel: the accumulated model, in O, z up.
   :class:`~oac_drake.pose.localise.PoseLocaliser` learns from it
   (one paper-A model per stable face of the model's own hull — what the robot can compute).
2. **The scenes.** The stable faces of the object's true mesh (``trimesh.poses.compute_stable_
   poses``; poses within 25° merged; faces that the object's symmetry maps onto each other
   counted once; at most 4, most probable first); per face ``--placements`` placements on the
   table at a random yaw and position (from ``SeedSequence([seed, k])`` for object k). The
   object alone on the table; the robot's input is what the table-top segmentation gives: the
   3D primitives above the table (z > 4 mm) and the depth camera's points above it (the seen
   extent).
3. **Errors** (evaluation only): translation at the centre of the object's symmetry and rotation,
   against the nearest symmetry-equivalent of the true pose
   (:func:`~oac_drake.pose.symmetry.symmetric_pose_error`, symmetries of the true mesh with its
   part colours, :func:`~oac_drake.pose.symmetry.symmetry_rotations`), for the paper-A model's
   answer (each face's NBP estimate with its verification, the best-scoring face) and after the
   6-DoF refinement. Reported per object and per face: medians, the share within 5 mm / 5° (the
   issue's target: ≥ 90 %) and the share of outliers > 10 mm or > 10°.

Seeds: development runs used ``--seed 0``; the default 1000 is the evaluation seed.

    oac-drake bench pose6d [--objects box,can,...] [--placements 3] [--seed S] [--quick]
                           [--workers N] [--json OUT] [--publish]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments

T_OK, R_OK = 0.005, 5.0          # within: 5 mm and 5°
T_OUT, R_OUT = 0.010, 10.0       # outlier: > 10 mm or > 10°
TABLE_Z = 0.004                  # the table-top segmentation's height above the table (m)
HOLD_XYZ = (0.0, 0.02, 0.07)     # where the object is shown for the accumulated model


def in_roi(X) -> np.ndarray:
    """The table-top segmentation: points above the table (z > 4 mm) in the workspace in front
    of the arm (the EGA proposer's region, clear of the arm's base)."""
    X = np.asarray(X, float)
    return ((X[:, 2] > TABLE_Z) & (X[:, 2] < 0.30) & (np.abs(X[:, 0]) < 0.35)
            & (X[:, 1] > -0.25) & (X[:, 1] < 0.35))


def _rot(axis, deg) -> np.ndarray:
    from oac_drake.pose.symmetry import _rot as r

    return r(np.asarray(axis, float), np.radians(deg))


def object_points(name: str, n: int = 6000, seed: int = 0) -> np.ndarray:
    """The surface samples of the object's visual parts in O that
    :func:`~oac_drake.pose.symmetry.object_symmetry` uses (the same ``n`` and ``seed``): the
    object's extent for the accumulated model's neighbourhood."""
    import trimesh

    from oac_drake.objects import get_object, part_mesh

    pts = []
    for part in get_object(name).parts:
        if not part.visual:
            continue
        m = part_mesh(part)
        p, _ = trimesh.sample.sample_surface(m, max(50, int(n * m.area / 0.02)), seed=seed)
        pts.append(np.asarray(p))
    return np.concatenate(pts)


def object_faces(name: str, symmetry, max_faces: int = 4):
    """The test faces of the object (module docstring): (StableFace, z offset) pairs, the
    offset lifting the turned object so that it rests on z = 0."""
    from oac_drake.objects import get_object, object_mesh
    from oac_drake.pose.localise import stable_faces

    V = np.asarray(object_mesh(get_object(name)).vertices, float)
    faces = stable_faces(V, max_faces=12, include_reference=False, min_probability=0.03)
    kept = []
    for f in faces:
        # the same face up to a symmetry: S maps its down direction onto a kept one's
        if any(np.max((symmetry.rotations @ f.down_ref) @ g.down_ref) > np.cos(np.radians(20))
               for g, _ in kept):
            continue
        c = symmetry.center
        z = ((V - c) @ f.R.T + c)[:, 2].min()
        kept.append((f, float(-z)))
        if len(kept) >= max_faces:
            break
    return kept


class _Renderer:
    """One station with the object alone; the object teleported, the cameras read."""

    def __init__(self, name: str):
        from oac_drake.scenario import ObjectEntry, load_scenario
        from oac_drake.station.snapshot import station_snapshot

        sc = load_scenario("default")
        sc.objects = [ObjectEntry(name=name, model=name, position=[0.0, 0.0, 0.0])]
        sc.recognise = None
        self.name = name
        self.snap = station_snapshot(sc, settle=0.0)
        self.gt = self.snap.ground_truth()

    def render(self, X_WO):
        from oac_drake.perception.stereo import extract_primitives_3d

        st, ctx = self.snap.station, self.snap.context
        self.gt.set_object_pose(ctx, self.name, X_WO)
        img = lambda p: np.array(st.GetOutputPort(p).Eval(ctx).data[:, :, :3])  # noqa: E731
        _, _, P = extract_primitives_3d(img("left.rgb_image"), img("right.rgb_image"),
                                        self.snap.stereo)
        pc = st.GetOutputPort("rgbd.point_cloud_W").Eval(ctx)
        xyz = pc.xyzs().T.copy()
        xyz = xyz[np.all(np.isfinite(xyz), axis=1)]
        return P, xyz


def accumulated_model(r: _Renderer, radius: float):
    """The accumulated model of the object in O (module docstring, step 1)."""
    from oac_drake.perception.types import Primitives3D

    views = [_rot([0, 0, 1], a) for a in range(0, 360, 30)]
    views += [_rot([1, 0, 0], a) for a in range(45, 360, 45)]
    views += [_rot([0, 1, 0], a) for a in range(45, 360, 45)]
    views += [_rot([1, 0, 0], 90) @ _rot([0, 0, 1], 90), _rot([0, 1, 0], 90) @ _rot([1, 0, 0], 90)]
    c_O = np.array([0.0, 0.0, radius * 0.5])
    per = []
    for R in views:
        X = np.eye(4)
        X[:3, :3] = R
        X[:3, 3] = np.asarray(HOLD_XYZ) - R @ c_O
        P, _ = r.render(X)
        near = np.linalg.norm(P.X - X[:3, 3] - R @ c_O, axis=1) <= radius + 0.02
        per.append(P.subset(np.flatnonzero(near)).transformed(np.linalg.inv(X), "O"))
    from scipy.spatial import cKDTree

    keep = []
    for i, P in enumerate(per):
        if not len(P):
            continue
        others = [Q for j, Q in enumerate(per) if j != i and len(Q)]
        if not others:
            continue
        Q = Primitives3D.concatenate(others)
        d, j = cKDTree(Q.X).query(P.X, k=min(4, len(Q)), distance_upper_bound=0.004)
        d = d.reshape(len(P), -1)
        j = np.where(np.isfinite(d), j.reshape(len(P), -1), 0)
        al = np.abs(np.einsum("nkj,nj->nk", Q.direction[j], P.direction))
        ok = np.any(np.isfinite(d) & (al >= np.cos(np.radians(20))), axis=1)
        keep.append(P.subset(np.flatnonzero(ok)))
    M = Primitives3D.concatenate(keep) if keep else Primitives3D.empty("O")
    # one primitive per 5 mm voxel (the accumulator's merge), the first seen kept
    if len(M):
        key = np.floor(M.X / 0.005).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        M = M.subset(np.sort(first))
    return Primitives3D(M.X, M.direction, M.phase, M.color, M.confidence, M.length, "O")


def pose6d_task(task: dict) -> dict:
    """Task of the sweep: one object (``task``: object, index, seed, placements, quick,
    particles) → per-placement rows."""
    from oac_drake.pose.localise import PoseLocaliser
    from oac_drake.pose.symmetry import object_symmetry, symmetric_pose_error
    from oac_drake.sweep import task_rng

    name = task["object"]
    rng = task_rng(task["seed"], task["index"])
    sym = object_symmetry(name)                                           # evaluation
    radius = float(np.linalg.norm(object_points(name) - sym.center, axis=1).max())
    r = _Renderer(name)
    t0 = time.perf_counter()
    model = accumulated_model(r, radius)
    t_model = time.perf_counter() - t0
    t0 = time.perf_counter()
    loc = PoseLocaliser(model, seed=task["seed"], n_particles=task["particles"],
                        levels=task["levels"])
    t_fit = time.perf_counter() - t0
    faces = object_faces(name, sym, max_faces=2 if task["quick"] else 4)
    rows = []
    for fi, (face, z0) in enumerate(faces):
        for j in range(task["placements"]):
            yaw = float(rng.uniform(0, 360))
            xy = rng.uniform([-0.10, -0.04], [0.10, 0.10])
            # resting on the face (turned about the symmetry centre c, lifted by z0), then
            # turned about the vertical and moved on the table
            c, Rz = sym.center, _rot([0, 0, 1], yaw)
            X = np.eye(4)
            X[:3, :3] = Rz @ face.R
            X[:3, 3] = Rz @ (c - face.R @ c + np.r_[0.0, 0.0, z0]) + np.r_[xy, 0.0]
            P, cloud = r.render(X)
            S = P.subset(np.flatnonzero(in_roi(P.X)))
            E = cloud[in_roi(cloud)]
            row = dict(object=name, face=fi, placement=j, yaw_deg=yaw,
                       face_probability=face.probability, scene_primitives=len(S),
                       extent_points=len(E), model_primitives=len(model),
                       symmetry_order=sym.order)
            for kind, refine in (("model", False), ("refined", True)):
                t1 = time.perf_counter()
                try:
                    res = loc.localise(S, E, refine=refine)
                    te, re = symmetric_pose_error(res.T, X, sym)
                    row.update({f"{kind}_t": te, f"{kind}_r": re, f"{kind}_face": res.face,
                                f"{kind}_explained": res.fit.inlier_fraction})
                except Exception as e:  # noqa: BLE001 - a failed localisation is a miss
                    row.update({f"{kind}_t": float("inf"), f"{kind}_r": 180.0,
                                f"{kind}_face": -1, f"{kind}_error": str(e)[:200]})
                row[f"{kind}_seconds"] = time.perf_counter() - t1
            rows.append(row)
    return {"object": name, "rows": rows, "model_seconds": t_model, "fit_seconds": t_fit,
            "faces": len(faces), "model_faces": len(loc.faces),
            "symmetry_order": sym.order, "model_primitives": len(model)}


def _stats(rows, kind) -> dict:
    t = np.array([x[f"{kind}_t"] for x in rows], float)
    r = np.array([x[f"{kind}_r"] for x in rows], float)
    if not len(t):
        return {}
    return {"n": int(len(t)), "median_t_mm": float(np.median(t) * 1000),
            "median_r_deg": float(np.median(r)),
            "within": float(np.mean((t <= T_OK) & (r <= R_OK))),
            "outliers": float(np.mean((t > T_OUT) | (r > R_OUT))),
            "outliers_t": float(np.mean(t > T_OUT)), "outliers_r": float(np.mean(r > R_OUT))}


def summarise(rows) -> dict:
    out = {"all": {k: _stats(rows, k) for k in ("model", "refined")}, "objects": {}}
    for name in dict.fromkeys(x["object"] for x in rows):
        rs = [x for x in rows if x["object"] == name]
        per = {"all": {k: _stats(rs, k) for k in ("model", "refined")}, "faces": {}}
        for f in sorted({x["face"] for x in rs}):
            fr = [x for x in rs if x["face"] == f]
            per["faces"][str(f)] = {k: _stats(fr, k) for k in ("model", "refined")}
        out["objects"][name] = per
    return out


def _line(label, s) -> str:
    m, f = s["model"], s["refined"]
    return (f"{label:<14} {m['n']:>3}  {m['median_t_mm']:7.1f} {m['median_r_deg']:6.1f} "
            f"{m['within']:6.2f} {m['outliers']:6.2f}   {f['median_t_mm']:7.1f} "
            f"{f['median_r_deg']:6.1f} {f['within']:6.2f} {f['outliers']:6.2f}")


def main(argv: list[str]) -> int:
    from oac_drake.errors import InputError
    from oac_drake.objects import EVERYDAY_OBJECTS
    from oac_drake.sweep import run_tasks, sweep_options

    ap = argparse.ArgumentParser(prog="oac-drake bench pose6d", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default=",".join(EVERYDAY_OBJECTS))
    ap.add_argument("--placements", type=int, default=3, help="placements per stable face")
    ap.add_argument("--particles", type=int, default=100,
                    help="particles of each face model's NBP (PoseLocaliser's default)")
    ap.add_argument("--levels", type=int, default=1,
                    help="meta-feature levels of each face model (PoseLocaliser's default)")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    objs = [o.strip() for o in args.objects.split(",") if o.strip()]
    for o in objs:
        if o not in EVERYDAY_OBJECTS:
            raise InputError(f"--objects: unknown {o!r}; expected some of "
                             f"{', '.join(EVERYDAY_OBJECTS)}")
    if args.placements < 1:
        raise InputError(f"--placements: expected >= 1, got {args.placements}")
    placements = 1 if args.quick else args.placements
    run = Run("pose6d", argv, args)
    tasks = [dict(object=o, index=EVERYDAY_OBJECTS.index(o), seed=args.seed,
                  placements=placements, quick=bool(args.quick), particles=args.particles,
                  levels=args.levels)
             for o in objs]
    out = run_tasks(pose6d_task, tasks, desc="pose6d objects", **sweep_options(args))
    run.record_sweep("objects")
    rows = [x for o in out for x in o["rows"]]
    summary = summarise(rows)
    print(f"{'':<14} {'n':>3}  {'paper-A model (NBP per stable face)':<30}   "
          f"{'+ 6-DoF refinement':<30}")
    print(f"{'object / face':<14} {'':>3}  {'t mm':>7} {'r °':>6} {'≤5/5':>6} {'>10':>6}   "
          f"{'t mm':>7} {'r °':>6} {'≤5/5':>6} {'>10':>6}")
    for name, per in summary["objects"].items():
        print(_line(name, per["all"]))
        for f, s in per["faces"].items():
            print(_line(f"  face {f}", s))
    print(_line("all", summary["all"]))
    print(f"goal (issue 21): within 5 mm / 5° on >= 90 % of localisations; seed {args.seed}"
          f" ({'development' if args.seed == 0 else 'evaluation'})")
    run.finish({"summary": summary, "rows": rows,
                "objects": [{k: v for k, v in o.items() if k != "rows"} for o in out],
                "placements": placements, "goal": {"within_t_m": T_OK, "within_r_deg": R_OK,
                                                   "outlier_t_m": T_OUT, "outlier_r_deg": R_OUT,
                                                   "share": 0.9}},
               seeds=[[args.seed, t["index"]] for t in tasks])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table: per object (and face) the paper-A model's and the refined estimate's
    median errors, share within 5 mm / 5° and share of outliers (> 10 mm or > 10°)."""
    lines = ["| object / face | n | model: median t (mm), r (°) | model: ≤ 5 mm/5° | model: "
             "> 10 mm/10° | refined: median t (mm), r (°) | refined: ≤ 5 mm/5° | refined: "
             "> 10 mm/10° |", "|---|---|---|---|---|---|---|---|"]

    def row(label, s):
        m, f = s["model"], s["refined"]
        return (f"| {label} | {m['n']} | {m['median_t_mm']:.1f}, {m['median_r_deg']:.1f} | "
                f"{m['within']:.2f} | {m['outliers']:.2f} | {f['median_t_mm']:.1f}, "
                f"{f['median_r_deg']:.1f} | {f['within']:.2f} | {f['outliers']:.2f} |")

    for name, per in result["summary"]["objects"].items():
        lines.append(row(f"**{name}**", per["all"]))
        for f, s in per["faces"].items():
            lines.append(row(f"{name} face {f}", s))
    lines.append(row("**all**", result["summary"]["all"]))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
