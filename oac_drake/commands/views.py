"""``oac-drake views``: render view sets of single objects in Drake (ALOI or AR-like 13 views)."""

from __future__ import annotations

import argparse
import time

from oac_drake.commands._common import add_common_arguments, finish, say


def _size(text: str):
    parts = text.lower().replace("x", ",").split(",")
    try:
        vals = [int(p) for p in parts if p.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or WxH, got {text!r}") from None
    if len(vals) == 1:
        return (vals[0], vals[0])
    if len(vals) == 2:
        return tuple(vals)
    raise argparse.ArgumentTypeError(f"expected N or WxH, got {text!r}")


def _color(text):
    if text is None:
        return None
    from oac_drake.errors import InputError

    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--color: expected R,G,B in 0..1, got {text!r}") from None
    return vals


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "views", help="render view sets of objects on black (ALOI protocol, or ar13)",
        description="Render each object alone on a black background from a fixed camera and "
                    "write PNGs plus DIR/index.json. aloi: the object turned about the vertical "
                    "axis in --views equal steps (paper D). ar13: 13 views per object like one AR "
                    "face-database session: study, 3 pose changes, 3 lights, 6 occluded (paper B).")
    p.add_argument("--objects", default=None,
                   help="comma-separated built-in names and/or mesh paths (.obj .ply .stl .off "
                        ".glb .gltf) (default: all built-ins for ar13; required for aloi unless "
                        "'all')")
    p.add_argument("--protocol", choices=["aloi", "ar13"], default="aloi",
                   help="aloi: turntable views (paper D); ar13: AR-like 13 views (paper B)")
    p.add_argument("--views", type=int, default=72, help="aloi: views per object")
    p.add_argument("--size", type=_size, default=None,
                   help="output image size N or WxH (default 192 for aloi, 256 for ar13)")
    p.add_argument("--elevation", type=float, default=None,
                   help="camera elevation in degrees (default 15 aloi, 8 ar13)")
    p.add_argument("--color", default=None,
                   help="aloi: paint every object in one colour R,G,B (0..1), e.g. 0.7,0.7,0.7")
    p.add_argument("--sheet", default=None,
                   help="also write a contact sheet PNG (one row per object)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_common_arguments(p, "views")
    p.set_defaults(func=handler)


def handler(args) -> int:
    from oac_drake.errors import InputError
    from oac_drake.objects import EVERYDAY_OBJECTS
    from oac_drake.views import contact_sheet, render_aloi, render_ar13

    if args.views < 1:
        raise InputError(f"--views: expected >= 1 views per object, got {args.views}")
    objects = args.objects
    if objects == "all":
        objects = ",".join(EVERYDAY_OBJECTS)
    t0 = time.perf_counter()
    if args.protocol == "aloi":
        if not objects:
            raise InputError("--objects: required for --protocol aloi (names, mesh paths or 'all')")
        index = render_aloi(objects, args.out, n_views=args.views,
                            image_size=args.size or 192,
                            elevation_deg=15.0 if args.elevation is None else args.elevation,
                            progress=not (args.no_progress or args.quiet),
                            color=_color(args.color))
    else:
        index = render_ar13(objects, args.out, image_size=args.size or 256,
                            elevation_deg=8.0 if args.elevation is None else args.elevation,
                            progress=not (args.no_progress or args.quiet))
    dt = time.perf_counter() - t0
    say(args, f"{len(index['views'])} views of {len(index['objects'])} objects "
              f"({', '.join(index['objects'])}) -> {args.out}/index.json in {dt:.1f} s")
    report = {"protocol": args.protocol, "objects": list(index["objects"]),
              "num_views": len(index["views"]), "index": f"{args.out}/index.json",
              "seconds": dt}
    if args.sheet:
        report["sheet"] = str(contact_sheet(args.out, args.sheet))
        say(args, f"contact sheet -> {report['sheet']}")
    return finish(args, report, ok=len(index["views"]) > 0, reason="no view was rendered")
