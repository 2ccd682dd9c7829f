"""``oac-drake birth``: one "birth of the object" episode in the simulated station (paper E §3–§4).

Observe → propose EGAs → reduce (Table 1) → try EGAs until one succeeds (jaw width) → rotate the
object 5°/frame in front of the stereo head and accumulate its primitives → object model.
Writes to ``--out``: ``birth.json`` (figures), ``reduction_table.txt``, ``attempts.json``,
``model.ply`` (primitives in the object frame O, colour = middle colour), ``egas.png``,
``accumulation.png``, ``model.png``, ``summary.png`` and ``episode.html`` (Meshcat recording) unless
``--no-meshcat``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("birth", help="grasp reflex + accumulation: the birth of an object "
                                            "(paper E §3-§4)")
    p.add_argument("--scenario", required=True, help="scenario YAML")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--json", default=None, help="also write the JSON figures here")
    p.add_argument("--frames", type=int, default=36, help="accumulation frames (5°/frame)")
    p.add_argument("--max-attempts", type=int, default=6, help="EGAs tried at most")
    p.add_argument("--no-meshcat", action="store_true", help="no Meshcat recording")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=handler)


def _json_default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return str(o)


def _draw_in_meshcat(meshcat, res, X_WG) -> None:
    """EGAs of the first observation (closing-axis segments) and the born model (primitives as
    short segments in their colour, placed at the final gripper pose)."""
    import numpy as np
    from pydrake.geometry import Rgba

    if res.observations:
        e = res.observations[0].reduced
        half = np.maximum(e.opening, 0.02)[:, None] / 2
        p, y = e.position, e.X_WG[:, :3, 1]
        if len(e):
            meshcat.SetLineSegments("/birth/egas", (p - half * y).T, (p + half * y).T, 2.0,
                                    Rgba(1.0, 0.5, 0.0, 1.0))
    if res.object_born is not None and len(res.object_born.model):
        m = res.object_born.model.transformed(X_WG, "W")
        L = np.maximum(m.length, 0.004)[:, None] / 2
        meshcat.SetLineSegments("/birth/model", (m.X - L * m.direction).T,
                                (m.X + L * m.direction).T, 4.0, Rgba(0.1, 0.9, 0.2, 1.0))


def handler(args) -> int:
    import numpy as np

    from oac_drake.errors import ScenarioError
    from oac_drake.geometry.pointcloud_io import save_ply
    from oac_drake.oac import figures
    from oac_drake.oac.birth import BirthConfig, birth_summary, evaluate_birth, run_birth_episode
    from oac_drake.scenario import load_scenario
    from oac_drake.station import Station

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.frames < 1 or args.max_attempts < 1:
        raise ScenarioError("--frames and --max-attempts must be >= 1")
    scenario = load_scenario(args.scenario)
    meshcat = None
    if not args.no_meshcat:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
    st = Station(scenario, meshcat=meshcat, cameras=True)
    if meshcat is not None:
        st.start_recording()
    say = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    cfg = BirthConfig(frames=args.frames, max_attempts=args.max_attempts)
    res = run_birth_episode(st, cfg, progress=say)
    ev = evaluate_birth(st, res)
    summary = birth_summary(res, ev)
    # files
    if res.observations:
        obs = res.observations[0]
        (out / "reduction_table.txt").write_text(
            "\n\n".join(f"observation {o.index}\n" + o.table.format() for o in res.observations)
            + "\n")
        tried = [(int(i), a.success) for a, i in zip(
            [a for a in res.attempts if a.observation == 0], obs.order)]
        figures.save_egas_png(out / "egas.png", obs.left_rgb, obs.reduced, st.stereo_calibration.left,
                              obs.order, tried,
                              f"{len(obs.egas)} EGAs → {len(obs.reduced)} after reduction")
    (out / "attempts.json").write_text(json.dumps([a.as_dict() for a in res.attempts], indent=1,
                                                  default=_json_default))
    if res.object_born is not None:
        m = res.object_born.model
        save_ply(out / "model.ply", m.X, np.clip(m.color[:, 1], 0, 1))
        figures.save_model_png(out / "model.png", m)
        if res.accumulation_images:
            figures.save_accumulation_png(out / "accumulation.png", res.accumulation_images,
                                          res.reports)
    figures.save_summary_png(out / "summary.png", res, st.stereo_calibration.left)
    if meshcat is not None:
        _draw_in_meshcat(meshcat, res, st.X_WG())
        st.save_html(out / "episode.html")
    text = json.dumps(summary, indent=1, default=_json_default)
    (out / "birth.json").write_text(text)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(text)
    print(f"born: {summary['born']} ({summary['outcome']}); attempts: {summary['num_attempts']}; "
          f"EGA type: {summary['successful_ega_type']}; model: "
          f"{summary['model_num_primitives']} primitives; within 5 mm: "
          f"{summary['model_within_5mm_fraction']}; coverage: {summary['coverage']}; "
          f"alpha/beta/gamma: {summary['alpha']}/{summary['beta']}/{summary['gamma']}; "
          f"wall {summary['wall_seconds']:.1f} s; files in {out}")
    return 0
