"""``oac-drake run``: the main job — the OAC diagram on a scenario (default: ``default``).

Builds the OAC diagram (the station and every module as one Drake diagram) and simulates it with
one ``Simulator.AdvanceTo`` until the supervisor reaches a terminal mode: the birth-of-the-object
episode of paper E (observe → EGAs → grasp reflex judged by the jaw width → rotate and
accumulate → object model). ``--pipeline station`` runs the station check instead (a grasp
scripted from ground truth, then lift). It says plainly which one it ran. Exit code 0 when it
did its job (an object born / lifted), 3 when it ran but did not, 1 on bad input.
"""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    from oac_drake.commands import birth
    from oac_drake.commands._common import HelpFormatter

    p = sub.add_parser("run", help="run the main job (the OAC diagram: birth of an object) on a "
                                   "scenario", description=__doc__.split("\n\n")[0],
                       formatter_class=HelpFormatter)
    birth.add_arguments(p, "run")
    p.add_argument("--pipeline", choices=["birth", "station"], default="birth",
                   help="birth (grasp reflex + accumulation) or station (scripted grasp, lift)")
    p.set_defaults(func=run)


def run(args) -> int:
    from oac_drake.commands import birth
    from oac_drake.commands._common import finish

    sc = birth.scenario_for(args)
    out = Path(args.out)
    if args.pipeline == "birth":
        print(f"oac-drake run: simulating the OAC diagram on {sc.source}: the birth-of-the-object "
              f"episode (paper E: observe, propose and reduce EGAs, grasp reflex judged by the jaw "
              f"width, rotate and accumulate); outputs in {out}/", flush=True)
        return birth.handler(args)
    from oac_drake.commands.station import summary_lines
    from oac_drake.oac.station_episode import run_station_episode

    print(f"oac-drake run: running the station episode (a top-down grasp scripted from ground "
          f"truth, force-limited close, lift of the first object) on {sc.source}")
    r = run_station_episode(sc, out, meshcat=not args.no_meshcat, progress=not args.quiet)
    if not args.quiet:
        print("\n".join(summary_lines(r)))
        print(f"outputs in {out}/ (station.json, left.png, right.png, depth.npy, meshcat.html)")
    return finish(args, r, ok=r["lifted"], reason=f"the object was not lifted: {r['outcome']}")
