"""Benchmark: never-seen objects on never-seen tables — born or not, and where each was lost.

Table ``t`` (:func:`oac_drake.object_sets.unseen_table`) is 1–5 generated user-style mesh files
(origins anywhere, mm/cm/m, Y-up, missing or broken materials, dark/light/low-contrast colours,
open meshes, several and thin parts, 2–20 cm) in random stable poses. **Tables ``seed ..
seed + N - 1``: seeds below 1000 are the development set, from 1000 on the evaluation set**
(the default ``--seed`` 1000; a range that mixes them is refused; docs/benchmarks.md). Per
table, the robot's explore phase runs through the public API
(:func:`oac_drake.oac.lifecycle.explore_config` + :func:`oac_drake.oac.episode.run_episode`:
birth after birth, until nothing more can be picked up). Then, from ground truth (evaluation
only, never seen by the robot), per object:

* **placement**: did it stay on the table and in the cameras' view while settling
  (:func:`oac_drake.station.placement.placement_issues` at
  :data:`~oac_drake.station.placement.WATCH_TIME`);
* **graspable**: some EGA-like grasp of its true mesh at its settled pose fits the jaws and is
  reachable (:func:`oac_drake.station.graspable.graspability`);
* **born**: a birth's grasp held it (the object nearest the grasp centre, by surface);
* **stage**: for an object not born, where it was lost
  (:func:`oac_drake.oac.failure_stages.attribute_failure`: placement, no primitives on it, no
  EGA after reduction X, closed on nothing, lost at lift, slipped while turning, model too
  small, budget, ...).

Figures: objects lost at placement, births among the graspable objects, false successes
(births whose grasp held no object or another one than it reported), objects per stage; a PNG
(bars per stage, graspable and not); JSON with provenance; per table with an object not born,
its Meshcat recording (static HTML, ``--recordings``: open it in a browser to replay the
episode).

    oac-drake bench unseen [--tables N] [--seed S] [--workers W | --address ADDR]
                           [--max-objects 6] [--t-max 900] [--png FILE] [--json OUT]
                           [--recordings DIR] [--no-seen-collision] [--no-lift]
    oac-drake bench unseen --settle-only --tables N --seed S     # placement only, no robot
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments

#: ground truth: a primitive (an EGA's primitive) this close (m) to an object's surface is on it
ON_OBJECT = 0.01
#: the funnel's reachability replay: at most this many of an object's EGAs go to the IK
FUNNEL_IK_CHECKS = 12


# ------------------------------------------------------------------------ the records builder
class _Surfaces:
    """True surfaces of the table's objects at the logged times (evaluation only): distances of
    points to each object, by KD-tree over dense surface samples."""

    def __init__(self, gt, logger, names, samples: int = 6000):
        import trimesh

        self._log = logger
        self._names = list(names)
        self._pts_O = {}
        for n in self._names:
            m = gt.object_mesh_O(n)
            p, _ = trimesh.sample.sample_surface_even(m, samples, seed=0)
            if len(p) < samples // 4:
                p, _ = trimesh.sample.sample_surface(m, samples, seed=0)
            self._pts_O[n] = np.vstack([p, np.asarray(m.vertices)])
        self._cache = {}

    def _tree(self, name: str, t: float):
        from scipy.spatial import cKDTree

        k = (name, self._log.index_at(t))
        if k not in self._cache:
            X = self._log.poses_at(t)[name]
            self._cache[k] = cKDTree(self._pts_O[name] @ X[:3, :3].T + X[:3, 3])
        return self._cache[k]

    def distances(self, points_W: np.ndarray, t: float) -> dict:
        """name → (N,) distances of ``points_W`` to the object's surface at time ``t``."""
        P = np.asarray(points_W, float).reshape(-1, 3)
        return {n: self._tree(n, t).query(P)[0] if len(P) else np.zeros(0) for n in self._names}

    def nearest(self, p_W, t: float, max_distance: float) -> str | None:
        d = {n: float(v[0]) for n, v in self.distances(np.asarray(p_W)[None], t).items()}
        if not d:
            return None
        n = min(d, key=d.get)
        return n if d[n] <= max_distance else None


def _funnel(obs, on: np.ndarray, cfg, stereo, feas) -> dict:
    """Per reduction (:data:`oac_drake.oac.failure_stages.REDUCTIONS`), how many of the EGAs of
    ``obs`` placed on an object (``on``: bool per EGA) remain: the proposer's own filters
    replayed on them (co-colority, the lift off the table, ROI, table collision, the
    seen-surface stage's removals as
    recorded when it filters), the reachability of up to
    :data:`FUNNEL_IK_CHECKS` with a fresh IK, and the count in the reduced list tried."""
    from oac_drake.grasping import ega as E
    from oac_drake.perception import relations as rel

    egas = obs.egas.subset(np.flatnonzero(on))
    out = {}
    cur = egas
    if len(cur):
        cc = rel.cocolority(obs.primitives, obs.pairs, stereo.left) if len(obs.pairs) else \
            np.zeros(0, bool)
        cur = cur.subset(E.filter_cocolor(cur, cc))
    out["co-colority"] = len(cur)
    cur = cfg.proposal.lift_egas(cur)[0]
    if len(cur):
        cur = cur.subset(E.filter_roi(cur, cfg.proposal.roi_lo, cfg.proposal.roi_hi))
    out["to region of interest"] = len(cur)
    if len(cur):
        cur = cur.subset(E.filter_table_collision(cur, **dict(cfg.proposal.table)))
    out["collision free (table/floor)"] = len(cur)
    gone = getattr(obs, "seen_hits", np.zeros((0, 4, 4)))
    removed = any(r[0] == E.SEEN_STAGE for r in obs.table.rows)   # "filter" mode only
    if len(cur) and len(gone) and removed:
        cur = cur.subset(np.flatnonzero(~E.poses_in(cur.X_WG, gone)))
    out["collision free (seen surfaces)"] = len(cur)
    n_reach = 0
    for k in range(min(len(cur), FUNNEL_IK_CHECKS)):
        if feas.reachable(cur.X_WG[k], float(cur.opening[k])):
            n_reach += 1
            break                     # one is enough: this reduction did not remove them all
    out["to reachable configurations"] = n_reach if len(cur) else 0
    out["IK budget, collinear groups or self-collision"] = int(_on_reduced(obs, on, cfg))
    return out


def _on_reduced(obs, on: np.ndarray, cfg) -> int:
    """How many of the reduced (tried) EGAs of ``obs`` are among the ones ``on`` the object
    (as generated, or backed off the table by the proposer's lift)."""
    if not len(obs.reduced) or not on.any():
        return 0
    from oac_drake.grasping.ega import poses_in

    mine = obs.egas.subset(np.flatnonzero(on))
    among = np.concatenate([mine.X_WG, cfg.proposal.lift_egas(mine)[0].X_WG])
    return int(poses_in(obs.reduced.X_WG, among).sum())


def episode_records(run, scenario, cfg, t_max: float):
    """The :class:`~oac_drake.oac.failure_stages.EpisodeRecords` of an explore run (ground
    truth from its logger; evaluation only), and the settled poses (name → X_WO at
    :data:`~oac_drake.station.placement.WATCH_TIME`)."""
    from oac_drake.oac.failure_stages import (AIM_DISTANCE, AttemptTruth, EpisodeRecords,
                                              ObjectTruth, budget_of)
    from oac_drake.station.builder import stereo_calibration
    from oac_drake.station.placement import (WATCH_TIME, geometry_centre, placement_issues,
                                             spec_of_entry)
    from oac_drake.station.planning import IkFeasibility
    from oac_drake.station.ik import RobotIk
    from oac_drake.systems.sequencing import TERMINAL

    oac, res = run.oac, run.result
    log, gt = oac.logger(), oac.ground_truth()
    names = [o.name for o in scenario.objects]
    stereo = stereo_calibration(scenario)
    X0, X1 = log.poses_at(0.0), log.poses_at(WATCH_TIME)
    centres = {o.name: geometry_centre(spec_of_entry(o), o.scale) for o in scenario.objects}
    issues = {i.name: i for i in placement_issues(X0, X1, centres, (stereo.left, stereo.right))
              if i.kind != "moved"}
    surf = _Surfaces(gt, log, names)
    q_home = np.deg2rad(np.asarray(scenario.arm_home_deg, float))
    feas = IkFeasibility(RobotIk(seed=scenario.seed + 7), q_home, cfg.executor.pregrasp_distance,
                         cfg.executor.side_pregrasp_distance)
    per = {n: dict(primitives=[], egas=[], funnel=[]) for n in names}
    for obs in res.observations:
        d = surf.distances(obs.primitives.X, obs.time)
        for n in names:
            on_p = d[n] <= ON_OBJECT if len(obs.primitives) else np.zeros(0, bool)
            per[n]["primitives"].append(int(on_p.sum()))
            on_e = (on_p[obs.egas.pair[:, 0]] if len(obs.egas) and len(on_p)
                    else np.zeros(len(obs.egas), bool))
            per[n]["egas"].append(int(on_e.sum()))
            per[n]["funnel"].append(_funnel(obs, on_e, cfg, stereo, feas) if on_e.any() else {})
    objects = {n: ObjectTruth(n, issues[n].reason if n in issues else None,
                              tuple(per[n]["primitives"]), tuple(per[n]["egas"]),
                              tuple(per[n]["funnel"])) for n in names}
    # attempts, with their accumulation records (an "accumulation" OAC record follows the
    # "grasp_reflex" record of the attempt it continued)
    acc_of, k = {}, -1
    for r in res.oac_records:
        if r.name == "grasp_reflex":
            k += 1
        elif r.name == "accumulation" and k >= 0:
            acc_of[k] = dict(stop_reason=r.outcome, born=bool(r.success))
    attempts = []
    for a in res.attempts:
        aimed = surf.nearest(np.asarray(a.params[:3], float), a.t_start, AIM_DISTANCE)
        attempts.append(AttemptTruth(a.index, a.observation, bool(a.success), a.reason,
                                     bool(a.false_success), tuple(a.touched), aimed,
                                     acc_of.get(a.index), str(getattr(a, "stage", "") or "")))
    s = oac.episode(run.context)
    born, births = [], []
    for oid, k in s.births:
        a = res.attempts[k]
        held = surf.nearest(np.asarray(a.params[:3], float), a.t_judge, AIM_DISTANCE)
        births.append(dict(object_id=oid, attempt=int(k), held=held))
        if held is not None:
            born.append(held)
    budget = budget_of(res.outcome, res.stage, t_max_reached=res.mode not in TERMINAL,
                       objects_born=int(res.objects_born), max_objects=cfg.explore.max_objects)
    rec = EpisodeRecords(objects=objects, attempts=attempts, born=tuple(born),
                         outcome=res.outcome, mode=res.mode, budget=budget)
    return rec, X1, births


# ------------------------------------------------------------------------------ the task
def unseen_table_task(task: dict) -> dict:
    """The task of the sweep: table ``task["table"]`` generated into ``task["dir"]``, the
    explore phase run on it, every object scored (module docstring) → the table's row. A table
    that raises is a row with its ``error`` (and traceback), not the end of the sweep. With
    ``task["isolate"]`` (default True) the table runs in a child process, so a failure that
    ends the process itself (a C++ check inside Drake, which Python cannot catch) is such a
    row too, instead of killing the worker and, after Dask's retries, the whole sweep."""
    seed = int(task["table"])
    if task.get("isolate", True):
        return _isolated_row(seed, task)
    try:
        return _table_row(seed, task)
    except Exception as e:  # noqa: BLE001 - one broken table is reported, the sweep goes on
        import traceback

        return _error_row(seed, f"{type(e).__name__}: {e}", traceback.format_exc())


def _error_row(seed: int, error: str, trace: str) -> dict:
    """The row of a table that could not be run to its end: no objects, the error and the
    last 2000 characters of its traceback (or of what its process printed)."""
    from oac_drake.object_sets import table_split

    return dict(table=seed, split=table_split(seed), objects=[], births=[], false_births=0,
                caught_false_successes=0, error=error, traceback=trace[-2000:])


def _isolated_row(seed: int, task: dict) -> dict:
    """:func:`unseen_table_task` in a child Python process (``subprocess``: Dask's worker
    processes may not fork multiprocessing children); the row comes back as strict JSON. A
    child that dies gives an error row with its exit code and the last lines it printed."""
    import subprocess
    import sys
    import tempfile

    from oac_drake import jsonio

    with tempfile.TemporaryDirectory(prefix="oac_unseen_") as d:
        task_file, row_file = Path(d) / "task.json", Path(d) / "row.json"
        jsonio.write_json(task_file, dict(task, isolate=False))
        code = ("import sys; from oac_drake.benchmarks.unseen import _child_main; "
                "_child_main(sys.argv[1], sys.argv[2])")
        p = subprocess.run([sys.executable, "-c", code, str(task_file), str(row_file)],
                           capture_output=True, text=True, errors="replace")
        if p.returncode == 0 and row_file.is_file():
            return jsonio.strict_loads(row_file.read_text())
    said = [ln for ln in (p.stderr or "").splitlines()
            if ln.strip() and "vtk" not in ln.lower() and "Warning: In" not in ln]
    return _error_row(seed, f"the table's simulation process ended with exit code "
                            f"{p.returncode}: {said[-1] if said else 'no message'}",
                      "\n".join(said[-15:]))


def _child_main(task_path: str, row_path: str) -> None:
    """The child process of :func:`_isolated_row`: one table, its row written as JSON."""
    from oac_drake import jsonio

    task = jsonio.strict_loads(Path(task_path).read_text())
    jsonio.write_json(row_path, unseen_table_task(task))


def settle_table_task(task: dict) -> dict:
    """``--settle-only``: table ``task["table"]`` generated and its objects settled alone on
    the table for ``task["seconds"]`` (no robot; :func:`oac_drake.station.placement.
    settle_scenario`) → per object how far it moved and the placement issues."""
    import warnings

    from oac_drake.object_sets import table_split, unseen_table
    from oac_drake.station.placement import settle_scenario

    seed = int(task["table"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc, meshes = unseen_table(seed, task["dir"])
        r = settle_scenario(sc, float(task["seconds"]))
    return dict(table=seed, split=table_split(seed),
                objects=[dict(name=m.name, shape=m.shape, file=Path(m.path).name,
                              moved_mm=round(1000 * r.moved_m(m.name), 2)) for m in meshes],
                issues=[i.as_dict() for i in r.issues])


def _table_row(seed: int, task: dict) -> dict:
    import warnings

    from oac_drake.object_sets import table_split, unseen_table
    from oac_drake.oac.episode import run_episode
    from oac_drake.oac.failure_stages import attribute_failure
    from oac_drake.oac.lifecycle import explore_config
    from oac_drake.station.graspable import graspability
    from oac_drake.station.ik import RobotIk

    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc, meshes = unseen_table(seed, task["dir"])
        cfg = explore_config(int(task["max_objects"]))
        if not task.get("seen_collision", True):
            cfg = cfg.with_(seen_collision=False)
        if not task.get("lift", True):
            cfg = cfg.with_(proposal__lift=None)
        meshcat = None
        if task.get("recordings"):
            from pydrake.geometry import Meshcat

            meshcat = Meshcat()
        run = run_episode(sc, cfg, meshcat=meshcat, t_max=float(task["t_max"]))
    warned = sorted({f"{w.category.__name__}: {w.message}" for w in caught
                     if w.category.__name__ in ("MeshMaterialWarning", "MeshUnitsWarning",
                                                "PlacementWarning")})
    rec, settled, births = episode_records(run, sc, cfg, float(task["t_max"]))
    gt = run.oac.ground_truth()
    ik = RobotIk(seed=seed + 11)
    q_home = np.deg2rad(np.asarray(sc.arm_home_deg, float))
    rows = []
    for m in meshes:
        mesh_W = gt.object_mesh_O(m.name)
        mesh_W.apply_transform(settled[m.name])
        g = graspability(mesh_W, ik, q_home=q_home, seed=seed)
        a = attribute_failure(m.name, rec)
        rows.append(dict(name=m.name, born=a.stage == "born", graspable=g.graspable,
                         graspability=g.as_dict(), placement=rec.objects[m.name].placement,
                         stage=a.stage, detail=a.detail, attempts=list(a.attempts),
                         properties={k: v for k, v in m.as_dict().items() if k != "path"},
                         file=Path(m.path).name))
    res = run.result
    recording = None
    if meshcat is not None and any(not r["born"] for r in rows):
        from oac_drake.oac.episode import save_meshcat_html

        recording = save_meshcat_html(run.oac, Path(task["recordings"]) /
                                      f"table_{seed:05d}.html")
    return dict(table=seed, split=table_split(seed), objects=rows, outcome=res.outcome,
                recording=recording,
                mode=res.mode, attempts=len(res.attempts), observations=len(res.observations),
                births=births, false_births=sum(b["held"] is None for b in births),
                caught_false_successes=int(res.false_successes),
                sim_seconds=round(res.sim_seconds, 2),
                wall_seconds=round(time.perf_counter() - t0, 1), warnings=warned,
                reasons=[a.reason[:100] for a in res.attempts])


# ------------------------------------------------------------------------------ summary, figure
def summarise(tables: list[dict]) -> dict:
    """Totals over the tables: objects, lost at placement, graspable, born (of the graspable
    and of the others), false successes, counts per stage (of the objects not born)."""
    from oac_drake.oac.failure_stages import count_stages, Attribution

    objs = [o for t in tables for o in t["objects"]]
    grasp = [o for o in objs if o["graspable"]]
    born_g = sum(o["born"] for o in grasp)
    births = sum(len(t["births"]) for t in tables)
    false_b = sum(t["false_births"] for t in tables)
    not_born = [o for o in objs if not o["born"]]
    stages = count_stages([Attribution(o["name"], o["stage"], "") for o in not_born])
    stages_g = count_stages([Attribution(o["name"], o["stage"], "") for o in not_born
                             if o["graspable"]])
    return dict(
        tables=len(tables), objects=len(objs), graspable=len(grasp),
        born=sum(o["born"] for o in objs), born_graspable=born_g,
        born_of_graspable=(born_g / len(grasp)) if grasp else None,
        born_not_graspable=sum(o["born"] for o in objs if not o["graspable"]),
        lost_at_placement=sum(o["stage"] == "placement" for o in objs),
        births=births, false_births=false_b,
        false_success_rate=(false_b / births) if births else None,
        caught_false_successes=sum(t["caught_false_successes"] for t in tables),
        stages=stages, stages_graspable=stages_g,
        unattributed=sum(not o["stage"] for o in not_born),
        table_errors=[dict(table=t["table"], error=t["error"]) for t in tables if t.get("error")],
        goals=dict(lost_at_placement=0, born_of_graspable=0.8, false_success_rate=0.02))


def stage_figure(summary: dict):
    """Objects not born per stage (bars: graspable / not graspable), plus the born ones, as a
    :class:`matplotlib.figure.Figure` (no pyplot, no backend switch)."""
    from matplotlib.figure import Figure

    st = dict(summary["stages"])
    sg = summary["stages_graspable"]
    labels = ["born"] + list(st)
    g = [summary["born_graspable"]] + [sg.get(k, 0) for k in st]
    n = [summary["born_not_graspable"]] + [st[k] - sg.get(k, 0) for k in st]
    fig = Figure(figsize=(8.5, 0.45 * len(labels) + 1.6))
    ax = fig.subplots()
    y = np.arange(len(labels))[::-1]
    ax.barh(y, g, color="C0", label="graspable (ground truth)")
    ax.barh(y, n, left=g, color="0.75", label="not graspable")
    ax.set_yticks(y)
    ax.set_yticklabels(labels, fontsize=8)
    ax.set_xlabel("objects")
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    rate = summary["born_of_graspable"]
    ax.set_title(f"unseen tables: {summary['tables']} tables, {summary['objects']} objects, "
                 f"born {summary['born_graspable']}/{summary['graspable']} graspable"
                 + ("" if rate is None else f" ({100 * rate:.0f} %)"), fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


def main(argv: list[str]) -> int:
    from oac_drake.commands._common import EXIT_NOT_ACHIEVED, EXIT_OK
    from oac_drake.geometry.mesh_import import cache_dir
    from oac_drake.object_sets import check_table_seeds
    from oac_drake.sweep import run_tasks, sweep_options

    ap = argparse.ArgumentParser(prog="oac-drake bench unseen", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tables", type=int, default=100, help="tables seed .. seed + N - 1")
    ap.add_argument("--max-objects", type=int, default=6, help="births per table at most")
    ap.add_argument("--t-max", type=float, default=900.0,
                    help="simulated seconds per table at most (the time budget)")
    ap.add_argument("--dir", default=None,
                    help="where the tables' mesh files are written (default: the cache, "
                         "$OAC_DRAKE_CACHE/unseen_tables)")
    ap.add_argument("--settle-only", action="store_true",
                    help="only generate the tables and let their objects settle alone on the "
                         "table (no robot): placement issues and how far each object moved")
    ap.add_argument("--png", default="out/bench_unseen/unseen_stages.png",
                    help="the figure: objects per stage (PNG)")
    ap.add_argument("--recordings", default="out/bench_unseen/recordings",
                    help="directory of the Meshcat recordings (static HTML, one per table with "
                         "an object not born: table_NNNNN.html); '' for none")
    ap.add_argument("--no-seen-collision", action="store_true",
                    help="the ablation: the proposer without the seen-surface collision stage "
                         "(OacConfig.seen_collision=False)")
    ap.add_argument("--no-lift", action="store_true",
                    help="the ablation: no shallower grasps for low objects (EGAs that reach "
                         "into the table are removed, as in the paper; ProposalParams.lift=None)")
    add_bench_arguments(ap, quick=False)
    args = ap.parse_args(argv)
    split = check_table_seeds(args.seed, args.tables)
    run = Run("unseen", argv, args)
    d = Path(args.dir) if args.dir else cache_dir() / "unseen_tables"
    if args.settle_only:
        return _settle_main(args, run, d)
    rec_dir = str(Path(args.recordings).resolve()) if args.recordings else ""
    tasks = [dict(table=args.seed + k, dir=str(d), max_objects=args.max_objects,
                  t_max=args.t_max, recordings=rec_dir,
                  seen_collision=not args.no_seen_collision, lift=not args.no_lift)
             for k in range(args.tables)]
    tables = run_tasks(unseen_table_task, tasks, desc="unseen tables", **sweep_options(args))
    run.record_sweep("tables")
    s = summarise(tables)

    def f(v, p=2):
        return "-" if v is None else f"{v:.{p}f}"

    if not args.quiet:
        print(f"unseen tables {args.seed}..{args.seed + args.tables - 1} ({split} set): "
              f"{s['objects']} objects, {s['graspable']} graspable (ground truth)")
        print(f"  lost at placement     {s['lost_at_placement']}   (goal 0)")
        print(f"  born of graspable     {s['born_graspable']}/{s['graspable']} = "
              f"{f(s['born_of_graspable'])}   (goal >= 0.80); born not graspable "
              f"{s['born_not_graspable']}")
        print(f"  false successes       {s['false_births']}/{s['births']} births = "
              f"{f(s['false_success_rate'])}   (goal <= 0.02); caught by the robot "
              f"{s['caught_false_successes']}")
        print("  not born, per stage (graspable ones in brackets):")
        for k, v in s["stages"].items():
            print(f"    {k:44s} {v:4d}  ({s['stages_graspable'].get(k, 0)})")
        for e in s["table_errors"]:
            print(f"  table {e['table']} could not run (its objects are not in the counts "
                  f"above): {e['error']}")
        recs = [t["recording"] for t in tables if t.get("recording")]
        if recs:
            print(f"  Meshcat recordings of the {len(recs)} tables with an object not born -> "
                  f"{Path(recs[0]).parent}")
        print("  (the papers report no figure on these objects: no paper column)")
    if args.png:
        p = Path(args.png)
        p.parent.mkdir(parents=True, exist_ok=True)
        stage_figure(s).savefig(p, dpi=90)
        print(f"figure -> {p}")
    run.finish(dict(summary=s, tables=tables, split=split,
                    seed_rule="table t: objects SeedSequence([t, i]), layout "
                              "SeedSequence([t, 999983]); t < 1000 development, >= 1000 "
                              "evaluation"),
               seeds=[args.seed + k for k in range(args.tables)])
    return EXIT_OK if tables and not s["table_errors"] else EXIT_NOT_ACHIEVED


def _settle_main(args, run, d: Path) -> int:
    from oac_drake.commands._common import EXIT_NOT_ACHIEVED, EXIT_OK
    from oac_drake.sweep import run_tasks, sweep_options

    tasks = [dict(table=args.seed + k, dir=str(d), seconds=1.5) for k in range(args.tables)]
    rows = run_tasks(settle_table_task, tasks, desc="settling tables", **sweep_options(args))
    run.record_sweep("tables")
    objs = [o for r in rows for o in r["objects"]]
    issues = [i for r in rows for i in r["issues"]]
    moved = [o["moved_mm"] for o in objs]
    summ = dict(tables=len(rows), objects=len(objs), issues=len(issues),
                left=sum(i["kind"] != "moved" for i in issues),
                max_moved_mm=max(moved) if moved else None,
                median_moved_mm=float(np.median(moved)) if moved else None)
    print(f"settling {len(rows)} tables ({args.seed}..{args.seed + args.tables - 1}), "
          f"{len(objs)} objects, 1.5 s alone on the table: {summ['left']} left the table or "
          f"the view, {summ['issues'] - summ['left']} moved > 2 cm / turned > 25°; moved "
          f"median {summ['median_moved_mm']} mm, max {summ['max_moved_mm']} mm "
          f"(the 0.5 mm settling drop included)")
    for i in issues:
        print(f"  {i['reason']}")
    run.finish(dict(summary=summ, tables=rows, settle_only=True),
               seeds=[args.seed + k for k in range(args.tables)])
    return EXIT_OK if not issues else EXIT_NOT_ACHIEVED


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published unseen result (figures beside the issue's goals)."""
    s = result["summary"]

    def f(v):
        return "–" if v is None else f"{v:.2f}"

    rows = [("tables / objects", f"{s['tables']} / {s['objects']}", "–"),
            ("objects lost at placement", str(s["lost_at_placement"]), "0"),
            ("born of the graspable (ground truth)", f"{s['born_graspable']}/{s['graspable']} "
             f"= {f(s['born_of_graspable'])}", "≥ 0.80"),
            ("false successes (births)", f"{s['false_births']}/{s['births']} = "
             f"{f(s['false_success_rate'])}", "≤ 0.02")]
    rows += [(f"not born: {k}", f"{v} ({s['stages_graspable'].get(k, 0)} graspable)", "–")
             for k, v in s["stages"].items()]
    return "\n".join(["| figure | measured | goal |", "|---|---|---|"]
                     + [f"| {a} | {b} | {c} |" for a, b, c in rows])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
