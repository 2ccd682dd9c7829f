"""``oac-drake station``: build a scenario and run the reach–grasp–lift station episode."""

from __future__ import annotations

import json
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("station", help="build a scenario, grasp and lift its first object, write "
                                       "camera images, depth, Meshcat HTML and station.json")
    p.add_argument("--scenario", default="default",
                   help="scenario YAML file, or the name of one under scenarios/ (default: default)")
    p.add_argument("--out", default="out/station", help="output directory (default: out/station)")
    p.add_argument("--object", default=None, help="object to grasp (default: the first one)")
    p.add_argument("--no-meshcat", action="store_true", help="skip the Meshcat recording")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def summary_lines(r: dict) -> list[str]:
    return [
        f"object            {r['object']}",
        f"sim / wall        {r['sim_seconds']:.2f} s / {r['wall_seconds']:.2f} s "
        f"(real-time factor {r['realtime_factor']:.2f})",
        f"IK position error {r['ik_position_error_m'] * 1000:.2f} mm "
        f"(tracking {r['tracking_error_m'] * 1000:.2f} mm)",
        f"jaw width closed  {r['gripper_width_closed_m'] * 1000:.1f} mm "
        f"(object {r['object_width_m'] * 1000:.1f} mm)",
        f"lifted            {r['lifted']} (object rose {r['object_lift_m'] * 1000:.0f} mm, "
        f"gripper {r['gripper_lift_m'] * 1000:.0f} mm)",
    ]


def run(args) -> int:
    from oac_drake.scenario import load_scenario
    from oac_drake.station_episode import run_station_episode

    sc = load_scenario(args.scenario)
    r = run_station_episode(sc, args.out, meshcat=not args.no_meshcat, progress=not args.quiet,
                            object_name=args.object)
    print("\n".join(summary_lines(r)))
    print(f"wrote {Path(args.out) / 'station.json'} and images/depth/meshcat.html in {args.out}")
    return 0
