"""``oac-drake run``: the most complete pipeline that exists, on a scenario (default: default).

That is the birth-of-the-object episode of paper E (observe → EGAs → grasp reflex → rotate and
accumulate → object model; ``oac-drake birth``); ``--pipeline station`` runs the simpler station
episode (IK reach, force-limited grasp, lift). It says plainly which one it ran.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("run", help="run the main job (the birth-of-the-object OAC loop) on a scenario")
    p.add_argument("--scenario", default="default", help="scenario YAML or name (default: default)")
    p.add_argument("--out", default="out/run", help="output directory (default: out/run)")
    p.add_argument("--pipeline", choices=["birth", "station"], default="birth",
                   help="birth (default: grasp reflex + accumulation) or station (grasp and lift)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from oac_drake.scenario import load_scenario

    sc = load_scenario(args.scenario)   # fails early, with the file and field, on a bad scenario
    out = Path(args.out)
    if args.pipeline == "birth":
        from oac_drake.commands import birth

        print(f"oac-drake run: running the birth-of-the-object episode (paper E: observe, propose "
              f"and reduce EGAs, grasp reflex judged by jaw width, rotate and accumulate) on "
              f"{sc.source}; outputs in {out}/")
        parser = argparse.ArgumentParser(prog="oac-drake")
        birth.register(parser.add_subparsers())
        bargs = parser.parse_args(["birth", "--scenario", sc.source, "--out", str(out)]
                                  + (["--quiet"] if args.quiet else []))
        return int(bargs.func(bargs) or 0)
    from oac_drake.commands.station import summary_lines
    from oac_drake.station_episode import run_station_episode

    print(f"oac-drake run: running the station episode (IK reach, force-limited grasp, lift of "
          f"the first object) on {sc.source}")
    r = run_station_episode(sc, out, progress=not args.quiet)
    print("\n".join(summary_lines(r)))
    print(f"outputs in {out}/ (station.json, left.png, right.png, depth.npy, meshcat.html)")
    return 0
