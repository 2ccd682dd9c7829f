"""Which EGA types grasp each built-in object at its default pose (docs/station.md, "Built-in
objects"). Not part of the package: a one-off measurement whose output the docs quote.

Each object alone on the table at the pose of ``oac-drake bench birth`` (position (0, 0, 0), the
yaw that benchmark draws for it with seed 0). The grasp reflex of the supervisor
(:mod:`oac_drake.oac.birth`) observes the scene once (stereo → primitives → EGAs → reductions,
``observe``). Then, per EGA type, reduced EGAs of that type are executed by the reflex's own
``execute_ega`` (pre-grasp, approach, force-limited close, judge by the jaw width, lift), each
in a freshly built station (so a failed try does not disturb the next): in rank order, at most
two per approach class (from above / from the side / tilted) and at most ``--tries`` per type,
stopping at the first success. A type "grasps" the object when an attempt is judged successful
and the object truly rose >= 5 cm (ground truth, evaluation only), in these tries or in the
plain reflex run: (``run_birth_episode(..., accumulate=False)``, six attempts in
the reflex's own ranking), as ``oac-drake bench reflex`` runs it.

    PYTHONPATH=. python docs/measure_graspability.py [--objects mug,bowl] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

ALL = ("block", "box", "bottle", "duck", "cone", "can", "mug", "ball", "bowl", "book", "plate")


def default_yaws(seed: int = 0) -> dict:
    """The yaw (deg) ``oac-drake bench birth`` gives each object (same rng sequence)."""
    rng = np.random.default_rng(seed)
    return {name: float(rng.uniform(0, 90)) for name in ALL}


def _station(name: str, yaw: float):
    from oac_drake.scenario import scenario_from_string
    from oac_drake.station import Station

    text = (f"seed: 0\nobjects:\n  - {{name: {name}, model: {name}, position: [0.0, 0.0, 0.0], "
            f"rpy_deg: [0, 0, {yaw:.1f}]}}\n")
    return Station(scenario_from_string(text, f"<graspability {name}>"), cameras=True)


def _approach_class(egas, i) -> str:
    az = float(egas.approach[i, 2])
    return "above" if az < -0.9 else ("side" if abs(az) < 0.26 else "tilted")


def measure(name: str, yaw: float, tries: int = 4) -> dict:
    from oac_drake.oac.birth import BirthConfig, execute_ega, observe, run_birth_episode

    cfg = BirthConfig()
    t0 = time.perf_counter()
    st = _station(name, yaw)
    z0 = st.X_WO(name)[2, 3]
    reflex = run_birth_episode(st, cfg, accumulate=False)
    ok = [a for a in reflex.attempts if a.success]
    reflex_row = dict(success=bool(ok), ega_type=ok[0].ega_type if ok else None,
                      lifted=bool(ok) and bool(st.X_WO(name)[2, 3] - z0 > 0.05),
                      attempts=[a.ega_type for a in reflex.attempts], outcome=reflex.outcome)
    obs = observe(_station(name, yaw), cfg)
    E = obs.reduced
    per_type = {}
    for t in (1, 2, 3, 4):
        idx = [int(i) for i in obs.order if int(E.ega_type[i]) == t]
        chosen, used = [], {}
        for i in idx:
            c = _approach_class(E, i)
            if used.get(c, 0) < 2:
                chosen.append(i)
                used[c] = used.get(c, 0) + 1
            if len(chosen) >= tries:
                break
        rows = []
        for i in chosen:
            st = _station(name, yaw)
            z0 = st.X_WO(name)[2, 3]
            a = execute_ega(st, E, i, cfg, len(rows), 0)
            lifted = bool(a.success and st.X_WO(name)[2, 3] - z0 > 0.05)
            rows.append(dict(approach=_approach_class(E, i), success=a.success, lifted=lifted,
                             reason=a.reason[:70], width_mm=round(a.final_width * 1000, 1),
                             params=np.round(a.params, 4).tolist()))
            if lifted:
                break
        per_type[t] = dict(available=len(idx), tried=rows,
                           grasps=any(r["lifted"] for r in rows))
    types = {t for t, v in per_type.items() if v["grasps"]}
    if reflex_row["lifted"]:
        types.add(reflex_row["ega_type"])
    return dict(object=name, yaw_deg=round(yaw, 1), reflex=reflex_row, per_type=per_type,
                grasping_types=sorted(types),
                wall_seconds=round(time.perf_counter() - t0, 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default=",".join(ALL))
    ap.add_argument("--tries", type=int, default=4, help="EGAs tried per type at most")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    yaws = default_yaws()
    out = []
    for name in [o for o in args.objects.split(",") if o]:
        r = measure(name, yaws[name], args.tries)
        out.append(r)
        pt = r["per_type"]
        print(f"{name:7s} yaw {r['yaw_deg']:5.1f}  grasped by EGA {r['grasping_types'] or 'none'}  "
              f"(available/tried: " + ", ".join(f"{t}:{v['available']}/{len(v['tried'])}"
                                                for t, v in pt.items())
              + f")  reflex: {'EGA' + str(r['reflex']['ega_type']) if r['reflex']['lifted'] else 'failed'}"
              f"  {r['wall_seconds']} s", flush=True)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
