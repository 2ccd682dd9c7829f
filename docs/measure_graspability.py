"""Which EGA types grasp each built-in object at its default pose (docs/station.md, "Built-in
objects"). Not part of the package: a one-off measurement whose output the docs quote.

Each object alone on the table at the pose of ``oac-drake bench birth`` (position (0, 0, 0), the
yaw that benchmark draws for it with seed 0), one grasp-reflex episode per EGA type: the
supervisor's :func:`oac_drake.oac.birth.run_birth_episode` with ``accumulate=False`` and that type
ranked first (``ProposalParams.type_priority = (t,)``; the other types are still tried after it).
A type "grasps" the object when an attempt of that type is judged successful by the jaw width and
the object truly rose >= 5 cm (ground truth, evaluation only).

    PYTHONPATH=. python docs/measure_graspability.py [--objects mug,bowl] [--types 1,2,3,4]
        [--json docs/graspability.json]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

ALL = ("block", "box", "bottle", "duck", "cone", "can", "mug", "ball", "bowl", "book", "plate")


def default_yaws(seed: int = 0) -> dict:
    """The yaw (deg) ``oac-drake bench birth`` gives each object (same rng sequence)."""
    rng = np.random.default_rng(seed)
    return {name: float(rng.uniform(0, 90)) for name in ALL}


def episode(name: str, yaw: float, ega_type: int | None, max_attempts: int = 6) -> dict:
    from oac_drake.oac.birth import BirthConfig, run_birth_episode
    from oac_drake.scenario import scenario_from_string
    from oac_drake.station import Station

    text = (f"seed: 0\nobjects:\n  - {{name: {name}, model: {name}, position: [0.0, 0.0, 0.0], "
            f"rpy_deg: [0, 0, {yaw:.1f}]}}\n")
    st = Station(scenario_from_string(text, f"<graspability {name}>"), cameras=True)
    z0 = st.X_WO(name)[2, 3]
    cfg = BirthConfig(max_attempts=max_attempts)
    if ega_type is not None:
        cfg = replace(cfg, proposal=replace(cfg.proposal, type_priority=(ega_type,)))
    t0 = time.perf_counter()
    res = run_birth_episode(st, cfg, accumulate=False)
    lifted = bool(st.X_WO(name)[2, 3] - z0 > 0.05)
    ok = [a for a in res.attempts if a.success]
    return dict(object=name, yaw_deg=round(yaw, 1), ranked_first=ega_type,
                success=bool(ok), success_type=ok[0].ega_type if ok else None,
                truly_lifted=lifted and bool(ok),
                attempts=[dict(ega_type=a.ega_type, success=a.success, reason=a.reason[:80],
                               width_mm=round(a.final_width * 1000, 1)) for a in res.attempts],
                outcome=res.outcome, wall_seconds=round(time.perf_counter() - t0, 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default=",".join(ALL))
    ap.add_argument("--types", default="1,2,3,4", help="EGA types ranked first, one episode each "
                    "('none': one episode with the default ranking)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    yaws = default_yaws()
    types = [None] if args.types == "none" else [int(t) for t in args.types.split(",")]
    rows = []
    for name in [o for o in args.objects.split(",") if o]:
        for t in types:
            r = episode(name, yaws[name], t)
            rows.append(r)
            print(f"{name:7s} first EGA{t}: {'HELD by EGA' + str(r['success_type']) if r['success'] else 'not held':16s} "
                  f"lifted={r['truly_lifted']}  {[(a['ega_type'], a['success']) for a in r['attempts']]}  "
                  f"{r['wall_seconds']} s", flush=True)
    summary = {}
    for r in rows:
        s = summary.setdefault(r["object"], set())
        if r["truly_lifted"]:
            s.add(r["success_type"])
    print("\nobject   EGA types that grasped it")
    for name, s in summary.items():
        print(f"{name:8s} {sorted(s) if s else 'none'}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(rows=rows, summary={k: sorted(v) for k, v in summary.items()}), f,
                      indent=1)


if __name__ == "__main__":
    main()
