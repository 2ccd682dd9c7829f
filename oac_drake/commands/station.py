"""``oac-drake station``: build a scenario and run the reach–grasp–lift station episode.

The grasp is scripted from ground truth (a top-down grasp planned from the object's true pose
and size, :mod:`oac_drake.oac.station_episode`): the command checks the station, not the robot's
perception. Exit code 0 when the object was lifted, 3 when it was not."""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    from oac_drake.commands._common import HelpFormatter, add_common_arguments, add_serve_argument

    p = sub.add_parser("station", help="build a scenario, grasp and lift its first object with a "
                                       "grasp scripted from ground truth; write camera images, "
                                       "depth, Meshcat HTML and station.json",
                       description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--scenario", default="default",
                   help="scenario YAML file, or the name of a built-in one")
    p.add_argument("--object", default=None, help="object to grasp (default: the first one); "
                                                   "its grasp is planned from ground truth")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the scenario's random choices; default: the scenario's own")
    p.add_argument("--no-meshcat", action="store_true", help="skip the Meshcat recording")
    add_serve_argument(p)
    add_common_arguments(p, "station")
    p.set_defaults(func=run)


def summary_lines(r: dict) -> list[str]:
    return [
        f"object            {r['object']}",
        f"sim / wall        {r['sim_seconds']:.2f} s / {r['wall_seconds']:.2f} s "
        f"(real-time factor of the simulation {r['realtime_factor']:.2f})",
        f"IK position error {_mm(r['ik_position_error_m'])} mm "
        f"(tracking {_mm(r['tracking_error_m'])} mm)",
        f"jaw width closed  {_mm(r['gripper_width_closed_m'])} mm "
        f"(object {_mm(r['object_width_m'])} mm)",
        f"lifted            {r['lifted']} (object rose {_mm(r['object_lift_m'], 0)} mm, "
        f"gripper {_mm(r['gripper_lift_m'], 0)} mm)",
        f"outcome           {r['outcome']}",
    ]


def _mm(v, digits: int = 2) -> str:
    return "-" if v is None else f"{v * 1000:.{digits}f}"


def run(args) -> int:
    from oac_drake.commands._common import finish, new_meshcat, say, serve_meshcat
    from oac_drake.commands.birth import scenario_for
    from oac_drake.oac.station_episode import run_station_episode

    sc = scenario_for(args)
    mc = new_meshcat(args)
    r = run_station_episode(sc, args.out, meshcat=mc or False, progress=not args.quiet,
                            object_name=args.object)
    say(args, "\n".join(summary_lines(r)))
    say(args, f"wrote {Path(args.out) / 'station.json'} and images/depth/meshcat.html in "
              f"{args.out}")
    rc = finish(args, r, ok=r["lifted"], reason=f"the object was not lifted: {r['outcome']}")
    serve_meshcat(args, mc)
    return rc
