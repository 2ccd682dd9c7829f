"""``oac-drake run``: the main job — the OAC life cycle on a scenario (default: ``default``).

By default the whole cycle, each phase one simulation of the OAC diagram (one
``Simulator.AdvanceTo`` until its task sequencer reaches a terminal mode): **explore** the table —
every object the grasp reflex can pick up is born (paper E), learned into the object memory
(views, NIM samples, pose model, boxes, the grasp that worked) and put down in the known-objects
area; then, in a **new scene** (the scenario's objects re-placed at random by the experiment,
plus the ``recognise:`` distractors), **recognise** the known objects (NIM-CLASS^TD + GNG memory),
**localise** them (the learned pose models), **plan** (PDDL → pyperplan) and execute the plan with
the OACs (re-grasp with the stored grasps, place in the bin); and the grasp reflex from scratch
on the same new scene as the baseline. ``--until born`` runs the birth episode only (paper E);
``--pipeline station`` the station check (a grasp scripted from ground truth, then lift).
``--memory DIR`` starts knowing the objects saved there (the explore phase is skipped),
recognises, localises, plans and picks in the ``--scenario`` scene as given, and writes the
extended memory back; the scene's objects that carry the names they were learned under are
scored by ground truth (the memory's ``evaluation_identities.json``, never read by the robot);
with none, only the robot's answers are reported and the exit code follows its own verdicts. Exit code 0 when it did its job (an object born, the plan's
goal reached / lifted), 3 when it ran but did not, 1 on bad input.
"""

from __future__ import annotations

import sys
from pathlib import Path


def register(sub) -> None:
    from oac_drake.commands import birth
    from oac_drake.commands._common import HelpFormatter

    p = sub.add_parser("run", help="run the main job (the OAC life cycle) on a scenario",
                       description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter)
    birth.add_arguments(p, "run")
    p.add_argument("--until", choices=["cycle", "born"], default="cycle",
                   help="cycle: explore, remember, recognise, re-grasp, plan; born: the birth "
                        "episode only")
    p.add_argument("--memory", default=None, metavar="DIR",
                   help="object memory to start from (skips exploring) and to extend")
    p.add_argument("--recognise-seed", type=int, default=None,
                   help="seed of the experiment's new scene (default: the scenario's "
                        "recognise.seed)")
    p.add_argument("--max-objects", type=int, default=6, help="births at most when exploring")
    p.add_argument("--no-baseline", action="store_true",
                   help="skip the reflex-from-scratch baseline on the new scene")
    p.add_argument("--pipeline", choices=["oac", "station"], default="oac",
                   help="oac (the OAC diagram) or station (scripted grasp and lift)")
    p.set_defaults(func=run)


def run(args) -> int:
    from oac_drake.commands import birth
    from oac_drake.commands._common import finish, new_meshcat, serve_meshcat

    sc = birth.scenario_for(args)
    out = Path(args.out)
    if args.pipeline == "station":
        from oac_drake.commands.station import summary_lines
        from oac_drake.oac.station_episode import run_station_episode

        _note(args, f"oac-drake run: running the station episode (a top-down grasp scripted "
                    f"from ground truth, force-limited close, lift of the first object) on "
                    f"{sc.source}")
        mc = new_meshcat(args)
        r = run_station_episode(sc, out, meshcat=mc or False, progress=not args.quiet)
        say(args, "\n".join(summary_lines(r)))
        rc = finish(args, r, ok=r["lifted"], reason=f"the object was not lifted: "
                                                    f"{r['outcome']}")
        serve_meshcat(args, mc)
        return rc
    if args.until == "born":
        _note(args, f"oac-drake run: simulating the OAC diagram on {sc.source}: the birth-of-the-"
              f"object episode (paper E: observe, propose and reduce EGAs, grasp reflex judged "
              f"by the jaw width, rotate and accumulate); outputs in {out}/")
        return birth.handler(args)
    _note(args, f"oac-drake run: the OAC life cycle on {sc.source}: explore (birth after birth, "
          f"learning each object), then a new scene: recognise, localise, plan and re-grasp; "
          f"outputs in {out}/")
    return run_cycle(args, sc, out)


def say(args, text: str) -> None:
    from oac_drake.commands._common import say as _say

    _say(args, text, flush=True)


def _note(args, text: str) -> None:
    """What the command is about to do: progress, so on standard error (docs/cli.md)."""
    if not args.quiet:
        print(text, file=sys.stderr, flush=True)


def run_cycle(args, sc, out: Path) -> int:
    from oac_drake.commands._common import finish, serve_meshcat
    from oac_drake.errors import InputError
    from oac_drake.jsonio import write_json
    from oac_drake.progress import EpisodeProgress
    from oac_drake.cognition.knowledge import load_knowledge, save_knowledge
    from oac_drake.oac.lifecycle import load_identities, run_lifecycle, save_identities

    if args.max_objects < 1:
        raise InputError(f"--max-objects: expected >= 1, got {args.max_objects}")
    kb, ids, X_ref = None, {}, {}
    if args.memory and (Path(args.memory) / "index.json").is_file():
        kb = load_knowledge(args.memory)
        ids, X_ref = load_identities(args.memory)
        scene_names = {o.name for o in sc.objects}
        named = sorted(n for n in ids.values() if n in scene_names)
        if not args.quiet:
            print(f"starting from the object memory {args.memory}: {', '.join(kb.ids)}; "
                  f"recognising in {sc.source} as given; "
                  + (f"scored by ground truth for {', '.join(named)} (names as when learned)"
                     if named else "no ground-truth scoring (no object of the scene carries a "
                     "name it was learned under): only the robot's answers"), file=sys.stderr)
    meshcats = []

    def new_meshcat():
        from pydrake.geometry import Meshcat

        mc = Meshcat()
        meshcats.append(mc)
        if not args.quiet:
            print(f"Meshcat (live): {mc.web_url()}", file=sys.stderr, flush=True)
        return mc

    progress = EpisodeProgress("run", disable=args.quiet)
    res = run_lifecycle(sc, knowledge=kb, recognise_seed=args.recognise_seed,
                        meshcat_factory=None if args.no_meshcat and not args.serve
                        else new_meshcat, progress=progress,
                        baseline=not args.no_baseline and (kb is None or bool(ids)),
                        max_objects=args.max_objects, identities=ids, reference_poses=X_ref,
                        scene_as_given=kb is not None)
    out.mkdir(parents=True, exist_ok=True)
    m = res.metrics
    m["scenario"] = sc.source
    files = write_cycle_files(res, out, args)
    mem_dir = save_knowledge(res.knowledge, out / "memory", command="oac-drake run")
    save_identities(mem_dir, res.identities, res.reference_poses)
    if args.memory:
        save_knowledge(res.knowledge, args.memory, command="oac-drake run")
        save_identities(args.memory, res.identities, res.reference_poses)
    m["files"] = sorted(files + ["memory/", "lifecycle.json"])
    write_json(out / "lifecycle.json", m)
    say(args, cycle_summary(m, out))
    if kb is not None and not m.get("ground_truth_scoring", True):
        # a user's own scene: no ground truth to judge the goal by; done when it planned and
        # every planned pick held its object (the robot's own verdicts)
        picks = m.get("regrasp_attempts", [])
        m["plan_success"] = None
        ok = bool(res.plans) and bool(picks) and all(p["picked"] for p in picks)
    else:
        ok = bool(m["objects_born"] or kb is not None) and bool(m.get("plan_success"))
    rc = finish(args, m, ok=ok, reason="the plan's goal was not reached in the simulator"
                if m["objects_born"] or kb is not None else "no object was born")
    serve_meshcat(args, *meshcats)
    return rc


def cycle_summary(m: dict, out: Path) -> str:
    def f(v, p=2):
        return "-" if v is None else (f"{v:.{p}f}" if isinstance(v, float) else str(v))

    return (f"life cycle: {m['objects_born']}/{m['objects_on_table']} objects born "
            f"({', '.join(m['born']) or 'none'}), {m['false_successes']} false successes; "
            f"recognition {f(m['recognition_accuracy'])}; pose median "
            f"{f(None if m['pose_translation_error_m'] is None else m['pose_translation_error_m'] * 1000, 1)} mm / "
            f"{f(m['pose_rotation_error_deg'], 1)}°; re-grasp first attempt "
            f"{f(m['regrasp_first_attempt_success'])} vs reflex "
            f"{f(m['reflex_first_attempt_success'])}; plan of {m['plan_length']} steps, goal "
            f"{m['goal']} {'reached' if m['plan_success'] else 'not reached'}; wall "
            f"{', '.join(f'{k} {v:.0f} s' for k, v in m['phase_wall_seconds'].items())}; "
            f"files in {out}")


def write_cycle_files(res, out: Path, args) -> list[str]:
    """Today's birth files (of the explore phase), the PDDL, the plan, the episode page and the
    report; returns the file names written."""
    import html

    from oac_drake.commands.birth import write_birth_files
    from oac_drake.cognition import pddl
    from oac_drake.oac.episode import birth_summary, save_meshcat_html
    from oac_drake.report import write_report

    files = []
    ex = res.phases.get("explore")
    rec = res.phases.get("recognise")
    if ex is not None:
        summary = birth_summary(ex.run.result, ex.run.evaluation)
        summary["scenario"] = ex.scenario.source
        write_birth_files(ex.run, out, summary)
        files += ["birth.json", "attempts.json", "reduction_table.txt", "summary.png"]
        if ex.run.result.object_born is not None:
            files += ["model.ply", "model.png"]
    (out / "domain.pddl").write_text(pddl.TASK_DOMAIN)
    (out / "problem.pddl").write_text(res.problem or "")
    # every planner call: why it was asked, what it decided, its steps and their validation
    (out / "plan.txt").write_text("\n\n".join(p["text"] for p in res.plans)
                                  + ("\n" if res.plans else ""))
    from oac_drake.jsonio import write_json

    write_json(out / "oac_records.json", pddl.oac_records(
        res.knowledge, {oid for oid, _, _ in (rec.run.oac.episode(rec.run.context).poses
                                              if rec else ())}))
    files += ["domain.pddl", "problem.pddl", "plan.txt", "oac_records.json"]
    pages = []
    for name, ph in res.phases.items():
        if ph.run is not None and ph.run.oac.meshcat is not None:
            p = save_meshcat_html(ph.run.oac, out / f"episode_{name}.html")
            pages.append((name, Path(p).read_text()))
            Path(p).unlink()
    if pages:
        body = "".join(f"<h2>{html.escape(n)}</h2><iframe srcdoc=\"{html.escape(t)}\" "
                       f"style='width:100%;height:520px;border:0'></iframe>" for n, t in pages)
        (out / "episode.html").write_text(
            "<!doctype html><html><head><meta charset='utf-8'><title>oac-drake life cycle: "
            "Meshcat recordings</title></head><body style='font-family:sans-serif'>"
            "<h1>The OAC life cycle, phase by phase (Meshcat recordings)</h1>" + body
            + "</body></html>")
        files.append("episode.html")
    cam = (ex or rec).run.oac.info.stereo.left
    table = ""
    if ex is not None and ex.run.result.observations:
        table = ex.run.result.observations[0].table.format()
    write_report(out / "report.html", res.metrics, kb=res.knowledge,
                 explore=ex.run if ex else None, recognise=rec.run if rec else None,
                 plan=[p["text"] for p in res.plans] or res.plan, cam=cam,
                 reduction_table=table)
    files.append("report.html")
    return files
