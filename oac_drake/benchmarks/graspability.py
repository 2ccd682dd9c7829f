"""Benchmark: which EGA types grasp each built-in object at its default pose (docs/station.md,
"Built-in objects").

Each object alone on the table at the pose of ``oac-drake bench birth`` (position (0, 0, 0), the
yaw that benchmark draws for it with seed 0). The EGAs of one observation are proposed and
reduced as the robot does (stereo → primitives → EGAs → reductions with the robot-only IK,
on the scene at rest). Then, per EGA type, reduced EGAs of that type are executed by the OAC
diagram's task sequencer with that EGA as its only candidate (``grasp_source="given"``,
``until="grasped"``: pre-grasp, approach, force-limited close, judge by the jaw width, lift),
each in a fresh diagram (so a failed try does not disturb the next): in rank order, at most two
per approach class (from above / from the side / tilted) and at most ``--tries`` per type,
stopping at the first success. A type "grasps" the object when an attempt is judged successful
and the object truly rose >= 5 cm (ground truth, evaluation only), in these tries or in the
plain reflex run (six attempts in the reflex's own ranking, as ``oac-drake bench reflex``).

    oac-drake bench graspability [--objects mug,bowl] [--tries 4] [--json OUT]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from oac_drake.jsonio import write_json

ALL = ("block", "box", "bottle", "duck", "cone", "can", "mug", "ball", "bowl", "book", "plate")


def default_yaws(seed: int = 0) -> dict:
    """The yaw (deg) ``oac-drake bench birth`` gives each object (same rng sequence)."""
    rng = np.random.default_rng(seed)
    return {name: float(rng.uniform(0, 90)) for name in ALL}


def _scene(name: str, yaw: float):
    from oac_drake.scenario import scenario_from_string

    text = (f"seed: 0\nobjects:\n  - {{name: {name}, model: {name}, position: [0.0, 0.0, 0.0], "
            f"rpy_deg: [0, 0, {yaw:.1f}]}}\n")
    return scenario_from_string(text, f"<graspability {name}>")


def _observe(sc, cfg):
    """The reduced, ranked EGAs of one observation of the scene at rest (the robot's
    proposal: extractor + EGA proposer with the robot-only IK)."""
    from oac_drake.grasping.ega import propose_egas
    from oac_drake.perception.stereo import extract_primitives_3d
    from oac_drake.station.planning import IkFeasibility
    from oac_drake.station.snapshot import station_snapshot

    snap = station_snapshot(sc, settle=cfg.explore.settle_time)
    _, _, P = extract_primitives_3d(snap.left_rgb, snap.right_rgb, snap.stereo)
    feas = IkFeasibility(snap.info.ik, snap.info.q_home, cfg.executor.pregrasp_distance,
                         cfg.executor.side_pregrasp_distance)
    prop = propose_egas(P, [snap.stereo.left, snap.stereo.right], cfg.proposal, feas.reachable,
                        feas.self_collision_free, cfg.max_ik_checks)
    return prop.reduced


def _try(sc, name, cfg, egas=None):
    """One diagram episode until grasped: the reflex (``egas`` None) or the given EGAs."""
    from oac_drake.oac.episode import lifted_object, run_episode

    if egas is not None:
        cfg = cfg.with_(explore__grasp_source="given", explore__max_attempts=len(egas))
    run = run_episode(sc, cfg, t_max=180.0, evaluate=False, grasp_candidates=egas)
    ok = [a for a in run.result.attempts if a.success]
    lifted = False
    if ok:
        z0 = {n: p[2] for n, p in run.oac.logger().positions_at(0.0).items()}
        obj, lifted = lifted_object(run.oac, run.context, z0)
        lifted = lifted and obj == name
    return run.result, ok, lifted


def _approach_class(egas, i) -> str:
    az = float(egas.approach[i, 2])
    return "above" if az < -0.9 else ("side" if abs(az) < 0.26 else "tilted")


def measure(name: str, yaw: float, tries: int = 4) -> dict:
    from oac_drake.oac.config import OacConfig

    cfg = OacConfig().with_(explore__until="grasped")
    t0 = time.perf_counter()
    sc = _scene(name, yaw)
    res, ok, lifted = _try(sc, name, cfg)
    reflex_row = dict(success=bool(ok), ega_type=ok[0].ega_type if ok else None, lifted=lifted,
                      attempts=[a.ega_type for a in res.attempts], outcome=res.outcome)
    E = _observe(sc, cfg)
    per_type = {}
    for t in (1, 2, 3, 4):
        idx = [i for i in range(len(E)) if int(E.ega_type[i]) == t]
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
            r, okk, lift = _try(sc, name, cfg, E.subset([i]))
            a = r.attempts[0] if r.attempts else None
            rows.append(dict(approach=_approach_class(E, i), success=bool(okk), lifted=lift,
                             reason=a.reason[:70] if a else r.outcome[:70],
                             width_mm=round(a.final_width * 1000, 1) if a else None,
                             params=np.round(E.params[i], 4).tolist()))
            if lift:
                break
        per_type[t] = dict(available=len(idx), tried=rows,
                           grasps=any(r["lifted"] for r in rows))
    types = {t for t, v in per_type.items() if v["grasps"]}
    if reflex_row["lifted"]:
        types.add(reflex_row["ega_type"])
    return dict(object=name, yaw_deg=round(yaw, 1), reflex=reflex_row, per_type=per_type,
                grasping_types=sorted(types),
                wall_seconds=round(time.perf_counter() - t0, 1))


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench graspability", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default=",".join(ALL))
    ap.add_argument("--tries", type=int, default=4, help="EGAs tried per type at most")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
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
            write_json(args.json, out)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
