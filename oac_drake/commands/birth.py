"""``oac-drake birth``: one "birth of the object" episode in the OAC diagram (paper E §3–§4).

Builds the OAC diagram of the scenario (:func:`oac_drake.oac.diagram.build_oac_diagram`),
simulates it with one ``Simulator.AdvanceTo`` until the task sequencer reaches a terminal mode
(observe → propose EGAs → reduce (Table 1) → try EGAs until one succeeds (jaw width) → rotate
the object 5°/frame in front of the stereo head and accumulate its primitives → object model),
then evaluates the model against ground truth (evaluation only) and writes to ``--out``:
``birth.json`` (figures), ``reduction_table.txt``, ``attempts.json``, ``model.ply`` (primitives
in the object frame O, colour = middle colour), ``egas.png``, ``accumulation.png``, ``model.png``,
``summary.png`` and ``episode.html`` (Meshcat recording) unless ``--no-meshcat``.
Exit code 0 when an object was born, 3 when the episode ran but nothing was born (the JSON report
says why), 1 on bad input.
"""

from __future__ import annotations

import sys
from pathlib import Path

def register(subparsers) -> None:
    from oac_drake.commands._common import HelpFormatter

    p = subparsers.add_parser(
        "birth", help="grasp reflex + accumulation: the birth of an object (paper E §3-§4)",
        description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter)
    add_arguments(p, "birth")
    p.set_defaults(func=handler)


def add_arguments(p, command: str) -> None:
    """The options of ``birth`` (and ``run``), with the common ones (--out, --json, --seed,
    --quiet)."""
    from oac_drake.commands._common import add_common_arguments

    p.add_argument("--scenario", default="default", help="scenario YAML file or built-in name")
    p.add_argument("--frames", type=int, default=36, help="accumulation frames (5°/frame)")
    p.add_argument("--max-attempts", type=int, default=6, help="EGAs tried at most")
    p.add_argument("--t-max", type=float, default=240.0, help="simulated seconds at most")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the scenario's random choices (free-spot placement, IK "
                        "restarts); default: the scenario's own seed")
    p.add_argument("--no-meshcat", action="store_true", help="no Meshcat (no episode.html)")
    add_common_arguments(p, command)


def scenario_for(args):
    """The scenario of ``--scenario``, with ``--seed`` applied."""
    from oac_drake.scenario import load_scenario

    sc = load_scenario(args.scenario)   # fails early, with the file and field, on a bad scenario
    if args.seed is not None:
        sc.seed = int(args.seed)
    return sc


def handler(args) -> int:
    from oac_drake.commands._common import finish
    from oac_drake.errors import InputError
    from oac_drake.oac.config import OacConfig

    if args.frames < 1 or args.max_attempts < 1 or not args.t_max > 0:
        raise InputError(f"--frames ({args.frames}) and --max-attempts ({args.max_attempts}) "
                         f"must be >= 1 and --t-max ({args.t_max}) > 0")
    scenario = scenario_for(args)
    cfg = OacConfig().with_(explore__frames=args.frames, explore__max_attempts=args.max_attempts)
    run, summary = run_and_write(scenario, cfg, Path(args.out), meshcat=not args.no_meshcat,
                                 quiet=args.quiet, t_max=args.t_max)
    return finish(args, summary, ok=run.result.born,
                  reason=f"nothing was born: {run.result.outcome}")


def run_and_write(scenario, cfg, out: Path, *, meshcat: bool, quiet: bool, t_max: float):
    """Run the episode (:func:`oac_drake.oac.episode.run_episode`), write the files, print the
    result line; returns the :class:`~oac_drake.oac.episode.EpisodeRun` and the summary."""
    from oac_drake.oac.episode import birth_summary, run_episode

    out.mkdir(parents=True, exist_ok=True)
    mc = None
    if meshcat:
        from pydrake.geometry import Meshcat

        mc = Meshcat()
        if not quiet:
            print(f"Meshcat (live): {mc.web_url()}", file=sys.stderr, flush=True)
    say = None if quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    run = run_episode(scenario, cfg, meshcat=mc, t_max=t_max, progress=say)
    summary = birth_summary(run.result, run.evaluation)
    summary["scenario"] = scenario.source
    write_birth_files(run, out, summary)
    if not quiet:
        print(f"born: {summary['born']} ({summary['outcome']}); attempts: {summary['num_attempts']}; "
          f"EGA type: {summary['successful_ega_type']}; model: "
          f"{summary['model_num_primitives']} primitives; within 5 mm: "
          f"{_fmt(summary['model_within_5mm_fraction'])}; coverage: {_fmt(summary['coverage'])}; "
          f"alpha/beta/gamma: {_fmt(summary['alpha'])}/{_fmt(summary['beta'])}/"
          f"{_fmt(summary['gamma'])}; {summary['sim_seconds']:.1f} s simulated in "
          f"{summary['wall_seconds']:.1f} s wall (x{_fmt(summary['realtime_factor'])}); "
          f"files in {out}")
    return run, summary


def _fmt(v):
    return "-" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))


def write_birth_files(run, out: Path, summary: dict) -> None:
    import numpy as np

    from oac_drake.jsonio import write_json
    from oac_drake.oac import figures
    from oac_drake.oac.episode import save_meshcat_html

    res, cam = run.result, run.oac.info.stereo.left
    if res.observations:
        obs = res.observations[0]
        write_observation_files(run, obs, out)
        (out / "reduction_table.txt").write_text(
            "\n\n".join(f"observation {o.index}\n" + o.table.format() for o in res.observations)
            + "\n")
        tried = [(int(i), a.success) for a, i in zip(
            [a for a in res.attempts if a.observation == 0], obs.order)]
        figures.save_egas_png(out / "egas.png", obs.left_rgb, obs.reduced, cam, obs.order, tried,
                              f"{len(obs.egas)} EGAs → {len(obs.reduced)} after reduction")
    write_json(out / "attempts.json", [a.as_dict() for a in res.attempts])
    if res.object_born is not None:
        from oac_drake.modelio import save_primitives
        from oac_drake.perception.io import save_primitives_ply

        m = res.object_born.model
        save_primitives(out / "model_O.npz", m, meta={"frame": "O = G at the grasp"})
        save_primitives_ply(out / "model.ply", m)     # direction, both colours, confidence
        figures.save_model_png(out / "model.png", m)
        if res.accumulation_images:
            figures.save_accumulation_png(out / "accumulation.png", res.accumulation_images,
                                          res.reports)
    figures.save_summary_png(out / "summary.png", res, cam)
    if run.oac.meshcat is not None:
        save_meshcat_html(run.oac, out / "episode.html")
    write_json(out / "birth.json", summary)


def write_observation_files(run, obs, out: Path) -> None:
    """The first observation's stereo pair and calibration as stereo files
    (:func:`oac_drake.perception.stereo_files.write_stereo_files`), with the RGBD depth of the
    same scene at rest (the station at the instant of the observation, before the arm moved)."""
    from oac_drake.perception.stereo_files import write_stereo_files
    from oac_drake.station.snapshot import station_snapshot

    info = run.oac.info
    snap = station_snapshot(run.oac.scenario, settle=obs.frame.time)
    write_stereo_files(out, obs.left_rgb, obs.right_rgb, info.stereo, depth=snap.depth,
                       depth_camera=info.rgbd)
