"""Benchmark: success rate of the grasp reflex (paper E §3.3: ~90 % on a simple scene, ~25 % on
a complex one; a success = one of (up to) six EGAs succeeded, footnote c).

Each episode builds the OAC diagram with the objects at random poses (fixed seeds) and simulates
it (one ``AdvanceTo``) until the supervisor, with ``until="grasped"``, has observed, reduced the
EGAs and tried up to six of them (re-observing when a failure changed the scene), judging each by
the jaw width and by holding the object through the lift. No accumulation.

Scenes: ``simple`` = paper E's simple plane, ``scenarios/simple_plane.yaml`` (one board on a
stem whose edges can be pinched) with the board's position jittered (±4 cm) and its yaw
randomised per episode; ``single`` (extra, not in the paper) = one everyday object alone on the
table (cycling over --objects) at a random position and yaw; ``clutter`` =
``scenarios/complex_clutter.yaml`` with every object's position jittered (±2 cm) and yaw
randomised; or any scenario file (jittered like the clutter).

Success is judged by the robot from the jaw width (the paper's rule); the column "truly lifted"
checks it against ground truth (the object in the hand rose >= 5 cm).

    oac-drake bench reflex [--quick] [--episodes N] [--scenes simple,clutter,single] [--json OUT]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from oac_drake.jsonio import write_json

from oac_drake.resources import scenario_path

# objects the 70 mm PG 70 can span in this simulation (can: 68 mm; mug and bowl collide as solid
# convex bodies, so their rims cannot be pinched; ball 70 mm): see docs/birth.md
SIMPLE_OBJECTS = ("block", "box", "bottle", "duck", "cone")
PAPER = {"simple": 0.90, "clutter": 0.25}
GOAL = {"simple": 0.90, "clutter": 0.40}
JITTER = {"simple": 0.04}


def scene_text(scene: str, k: int, rng: np.random.Generator, objects) -> str:
    import yaml

    if scene == "single":
        name = objects[k % len(objects)]
        x, y = rng.uniform([-0.08, -0.06], [0.08, 0.10])
        return (f"seed: {k}\nobjects:\n  - {{name: {name}, model: {name}, position: "
                f"[{x:.4f}, {y:.4f}, 0.0], rpy_deg: [0, 0, {rng.uniform(0, 360):.1f}]}}\n")
    files = {"clutter": "complex_clutter.yaml", "simple": "simple_plane.yaml"}
    path = scenario_path(files[scene][:-5]) if scene in files else Path(scene)
    data = yaml.safe_load(path.read_text())
    jitter = JITTER.get(scene, 0.02)
    for o in data.get("objects", []):
        if o.get("position") is not None:
            p = np.asarray(o["position"], float)
            p[:2] += rng.uniform(-jitter, jitter, 2)
            o["position"] = [round(float(v), 4) for v in p]
        o["rpy_deg"] = [0, 0, round(float(rng.uniform(0, 360)), 1)]
    data["seed"] = int(k)
    return yaml.safe_dump(data)


def _approach_z(params) -> float:
    """Vertical component of the approach (+z of G) of an attempt's 7 parameters (-1: down)."""
    from oac_drake.grasping.ega import rotation_from_rpy

    return round(float(rotation_from_rpy(np.asarray(params[3:6], float))[2, 2]), 3)


def run_episode(text: str, max_attempts: int, hold_squeeze=None):
    """One reflex episode through the OAC diagram (``until="grasped"``: no accumulation);
    returns (result, grasped object, truly lifted) — the last two from ground truth, for the
    evaluation only."""
    from oac_drake.oac.episode import lifted_object, run_episode as run_oac
    from oac_drake.scenario import scenario_from_string
    from oac_drake.systems.supervisor import SupervisorConfig

    sc = scenario_from_string(text, "<reflex benchmark>")
    cfg = SupervisorConfig(until="grasped", max_attempts=max_attempts, hold_squeeze=hold_squeeze)
    run = run_oac(sc, cfg, t_max=180.0, evaluate=False)
    res = run.result
    obj, lifted = None, False
    if any(a.success for a in res.attempts):
        log = run.oac.logger()
        z0 = {n: p[2] for n, p in log.positions_at(0.0).items()}
        obj, lifted = lifted_object(run.oac, run.context, z0)
    return res, obj, lifted


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench reflex", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=20, help="episodes per scene")
    ap.add_argument("--scenes", default="simple,clutter")
    ap.add_argument("--objects", default=",".join(SIMPLE_OBJECTS),
                    help="objects cycled through in the simple scene")
    ap.add_argument("--max-attempts", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hold-squeeze", type=float, default=None,
                    help="after a successful close hold at measured width - this (mm); default: "
                         "keep closing (the coupled PG 70 jaws centre the object themselves)")
    ap.add_argument("--quick", action="store_true", help="4 episodes per scene")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    n = 4 if args.quick else args.episodes
    objects = [o for o in args.objects.split(",") if o]
    from tqdm import tqdm

    results = {}
    for scene in [s for s in args.scenes.split(",") if s]:
        rng = np.random.default_rng(args.seed)
        eps = []
        for k in tqdm(range(n), desc=f"reflex {scene}"):
            text = scene_text(scene, k, rng, objects)
            t0 = time.perf_counter()
            res, obj, lifted = run_episode(
                text, args.max_attempts,
                None if args.hold_squeeze is None else args.hold_squeeze / 1000.0)
            eps.append(dict(
                episode=k, success=any(a.success for a in res.attempts), grasped=obj,
                truly_lifted=bool(lifted),
                attempts=len(res.attempts), successes=sum(a.success for a in res.attempts),
                ega_types=[a.ega_type for a in res.attempts],
                reasons=[a.reason[:80] for a in res.attempts], outcome=res.outcome,
                params=[a.params for a in res.attempts],     # (x, y, z, roll, pitch, yaw, δ)
                approach_z=[_approach_z(a.params) for a in res.attempts],
                observations=len(res.observations),
                first_object=(text.split("model: ")[1].split(",")[0] if scene == "single"
                              else None),
                scene_yaml=text,
                reduction_table=res.observations[0].table.as_dicts() if res.observations else [],
                sim_seconds=round(res.sim_seconds, 2),
                seconds=round(time.perf_counter() - t0, 2)))
        n_att = sum(e["attempts"] for e in eps)
        results[scene] = dict(
            episodes=len(eps), success_rate=float(np.mean([e["success"] for e in eps])),
            truly_lifted_rate=float(np.mean([e["truly_lifted"] for e in eps])),
            per_attempt_success=(sum(e["successes"] for e in eps) / n_att) if n_att else None,
            mean_attempts=float(np.mean([e["attempts"] for e in eps])),
            mean_seconds=float(np.mean([e["seconds"] for e in eps])),
            paper=PAPER.get(scene), goal=GOAL.get(scene), runs=eps)
    print(f"{'scene':10s} {'episodes':>8s} {'success':>8s} {'paper':>6s} {'goal':>6s} "
          f"{'per-attempt':>11s} {'truly lifted':>12s} {'s/episode':>9s}")
    for s, r in results.items():
        pa = "-" if r["per_attempt_success"] is None else f"{r['per_attempt_success']:.2f}"
        print(f"{s:10s} {r['episodes']:8d} {r['success_rate']:8.2f} "
              f"{(r['paper'] or float('nan')):6.2f} {(r['goal'] or float('nan')):6.2f} "
              f"{pa:>11s} {r['truly_lifted_rate']:12.2f} {r['mean_seconds']:9.1f}")
    if "single" in results:
        per = {}
        for e in results["single"]["runs"]:
            per.setdefault(e["first_object"], []).append(e["success"])
        print("single-object scene per object: " + ", ".join(f"{k} {np.mean(v):.2f} ({len(v)})"
                                                     for k, v in per.items()))
    if args.json:
        write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
