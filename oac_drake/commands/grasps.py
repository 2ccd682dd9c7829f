"""``oac-drake grasps``: convert grasps to the format your tools read (position + quaternion).

    oac-drake grasps out/grasp-boxes.json --format ros-yaml --valid-only --top 10

Reads an ``oac-drake grasp-boxes --json`` report (4×4 ``X_WG`` per hypothesis) or any grasp file
of :mod:`oac_drake.grasping.grasp_io`, and writes ``OUT/grasps.json`` (position + quaternion,
order stated: ``wxyz`` Drake by default, ``--quaternion-order xyzw`` for ROS/scipy),
``OUT/grasps.yaml`` (``--format ros-yaml``: ``geometry_msgs/PoseStamped``-shaped entries) or the
matrix layout (``--format matrix-json``). Exit code 3 when no grasp is left to write.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from oac_drake.commands._common import add_common_arguments, finish, say


def register(subparsers) -> None:
    from oac_drake.grasping.grasp_io import add_grasp_format_arguments

    p = subparsers.add_parser(
        "grasps", help="convert grasps (grasp-boxes report or grasp file) to JSON / ROS YAML "
                       "with position + quaternion, frame id, width and quality",
        description=__doc__.split("\n\n", 1)[1].replace("``", "'"))
    p.add_argument("input", metavar="FILE",
                   help="an `oac-drake grasp-boxes --json` report or a grasp file "
                        "(.json / .yaml)")
    p.add_argument("--valid-only", action="store_true",
                   help="keep only hypotheses marked valid (grasp-boxes)")
    p.add_argument("--top", type=int, default=None,
                   help="keep the N first grasps (after --valid-only); default: all")
    p.add_argument("--sort", action="store_true",
                   help="order by decreasing quality before --top")
    add_grasp_format_arguments(p)
    add_common_arguments(p, "grasps")
    p.set_defaults(func=handler)


def handler(args) -> int:
    from dataclasses import replace

    from oac_drake.errors import InputError
    from oac_drake.grasping.grasp_io import read_grasps, write_grasps

    gs = read_grasps(args.input)
    if args.frame_id != "world":           # the user names the frame of the poses
        gs = replace(gs, frame_id=args.frame_id)
    n_in = len(gs)
    if args.valid_only:
        if not gs.extra or "valid" not in gs.extra[0]:
            raise InputError(f"--valid-only: {args.input} has no 'valid' field per grasp")
        gs = gs.subset([i for i, e in enumerate(gs.extra) if e.get("valid")])
    if args.sort:
        gs = gs.subset(np.argsort(-gs.quality, kind="stable"))
    if args.top is not None:
        if args.top < 0:
            raise InputError(f"--top: expected >= 0, got {args.top}")
        gs = gs.subset(np.arange(min(args.top, len(gs))))
    out = Path(args.out) / "grasps"
    path = write_grasps(out, gs, args.format, args.quaternion_order)
    say(args, f"{len(gs)} of {n_in} grasps -> {path} ({args.format}, frame {gs.frame_id})")
    report = {"input": str(args.input), "output": str(path), "format": args.format,
              "num_input": n_in, "num_written": len(gs), "frame_id": gs.frame_id}
    return finish(args, report, ok=len(gs) > 0, reason="no grasp to write (check --valid-only "
                                                       "/ --top and the input)")
