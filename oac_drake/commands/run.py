"""``oac-drake run``: the most complete pipeline that exists, on a scenario (default: default).

Today that is the birth-of-the-object episode (grasp reflex + accumulation, paper E) when its
module is present, otherwise the station episode (reach, grasp, lift). It says which it ran.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path


def _birth_available() -> bool:
    try:
        return importlib.util.find_spec("oac_drake.oac.episode") is not None
    except ModuleNotFoundError:
        return False


def register(sub) -> None:
    p = sub.add_parser("run", help="run the main job (the most complete OAC pipeline) on a scenario")
    p.add_argument("--scenario", default="default", help="scenario YAML or name (default: default)")
    p.add_argument("--out", default="out/run", help="output directory (default: out/run)")
    p.add_argument("--pipeline", choices=["auto", "birth", "station"], default="auto",
                   help="which pipeline (default: the most complete one available)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from oac_drake.scenario import load_scenario

    sc = load_scenario(args.scenario)
    pipeline = args.pipeline
    if pipeline == "auto":
        pipeline = "birth" if _birth_available() else "station"
    if pipeline == "birth":
        from oac_drake.oac.episode import run_birth_command

        print(f"oac-drake run: running the birth-of-the-object episode (grasp reflex + "
              f"accumulation, paper E) on {sc.source}")
        return run_birth_command(sc, Path(args.out), progress=not args.quiet)
    from oac_drake.commands.station import summary_lines
    from oac_drake.station_episode import run_station_episode

    print(f"oac-drake run: running the station episode (IK reach, force-limited grasp, lift of "
          f"the first object) on {sc.source}")
    r = run_station_episode(sc, args.out, progress=not args.quiet)
    print("\n".join(summary_lines(r)))
    print(f"outputs in {args.out}/ (station.json, left.png, right.png, depth.npy, meshcat.html)")
    return 0
