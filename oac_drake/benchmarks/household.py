"""Benchmark: the birth of user-style mesh objects (issue: any user mesh, true contact).

Each object of ``scenarios/household.yaml`` — a mug OBJ with quads and no normals, a bowl STL in
millimetres, a two-part bottle GLB, a toy PLY open underneath, all loaded through the one mesh
import path and colliding as CoACD convex pieces — is put alone near the table centre (±2 cm)
with a random yaw, ``--episodes`` times, and a whole birth episode (paper E) runs in the OAC
diagram. Per object: the birth rate, the judged grasps that were false successes (caught by the
task sequencer: nothing moved with the hand), and the born models' accuracy against the true surface
(within 5 mm; ground truth, evaluation only). Episode ``(i, k)`` is seeded from
``np.random.SeedSequence([seed, i, k])``.

    oac-drake bench household [--episodes 3] [--seed S] [--workers N] [--json OUT] [--publish]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments


def household_episode(task: dict) -> dict:
    """One birth episode of one household object (``task``: the scenario YAML) → its row."""
    from oac_drake.oac.episode import birth_summary, run_episode
    from oac_drake.scenario import scenario_from_string

    sc = scenario_from_string(task["scene_yaml"], f"<household {task['object']}>")
    run = run_episode(sc)
    s = birth_summary(run.result, run.evaluation)
    return dict(object=task["object"], episode=task["episode"], born=s["born"],
                outcome=s["outcome"], attempts=s["num_attempts"],
                false_successes=s["false_successes"], ega_type=s["successful_ega_type"],
                model=s["model_num_primitives"], within_5mm=s["model_within_5mm_fraction"],
                grasped_object=run.evaluation.get("grasped_object"),
                wall_seconds=s["wall_seconds"], scene_yaml=task["scene_yaml"])


def scene_text(entry, seed_seq) -> str:
    """The object alone near the centre with a random yaw added to its own roll/pitch."""
    rng = np.random.default_rng(seed_seq)
    x, y = rng.uniform(-0.02, 0.02, 2)
    roll, pitch, yaw = entry.rpy_deg
    d = dict(name=entry.name, mesh=entry.mesh, scale=entry.scale,
             position=[round(float(x), 4), round(float(y), 4), 0.0],
             rpy_deg=[roll, pitch, round(float(yaw + rng.uniform(0, 360)), 1)])
    if entry.color is not None:
        d["color"] = entry.color
    if entry.mass is not None:
        d["mass"] = entry.mass
    import yaml

    return yaml.safe_dump(dict(seed=int(rng.integers(0, 2 ** 31 - 1)), objects=[d]))


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench household", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=3, help="episodes per object")
    ap.add_argument("--scenario", default="household")
    add_bench_arguments(ap, quick=False)
    args = ap.parse_args(argv)
    run = Run("household", argv, args)
    from oac_drake.resources import package_dir
    from oac_drake.scenario import load_scenario
    from oac_drake.sweep import run_tasks, sweep_options

    sc = load_scenario(args.scenario)
    tasks = [dict(object=o.name, episode=k, scene_yaml=scene_text(
        o, np.random.SeedSequence([args.seed, i, k]))) for i, o in enumerate(sc.objects)
        for k in range(args.episodes)]
    rows = run_tasks(household_episode, tasks, desc="household births", **sweep_options(args))
    run.record_sweep("episodes")
    root = str(package_dir()) + "/"
    for x in rows:     # published paths are relative to the installed oac_drake package
        x["scene_yaml"] = x["scene_yaml"].replace(root, "")
    per = {}
    for o in sc.objects:
        r = [x for x in rows if x["object"] == o.name]
        born = [x for x in r if x["born"] and x["grasped_object"] == o.name]
        w = [x["within_5mm"] for x in born if x["within_5mm"] is not None]
        per[o.name] = dict(episodes=len(r), birth_rate=len(born) / len(r) if r else None,
                           false_successes=int(sum(x["false_successes"] for x in r)),
                           mean_within_5mm=float(np.mean(w)) if w else None,
                           mesh=str(o.mesh).replace(root, ""))
    if not args.quiet:
        print(f"{'object':8s} {'episodes':>8s} {'born':>6s} {'false succ.':>11s} "
              f"{'within 5 mm':>11s}   mesh")
        for n, p in per.items():
            w = "-" if p["mean_within_5mm"] is None else f"{p['mean_within_5mm']:.2f}"
            print(f"{n:8s} {p['episodes']:8d} {p['birth_rate']:6.2f} {p['false_successes']:11d} "
                  f"{w:>11s}   {p['mesh'].rsplit('/', 1)[-1]}")
    run.finish(dict(objects=per, rows=rows, episodes_per_object=args.episodes,
                    seed_rule="object i, episode k: np.random.SeedSequence([seed, i, k])",
                    paths="mesh paths are relative to the installed oac_drake package"),
               seeds=[[args.seed, i, k] for i in range(len(sc.objects))
                      for k in range(args.episodes)])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published household result."""
    lines = ["| object (file) | episodes | birth rate | false successes caught | within 5 mm |",
             "|---|---|---|---|---|"]
    for n, p in result["objects"].items():
        w = "–" if p["mean_within_5mm"] is None else f"{p['mean_within_5mm']:.2f}"
        lines.append(f"| {n} ({p['mesh'].rsplit('/', 1)[-1]}) | {p['episodes']} | "
                     f"{p['birth_rate']:.2f} | {p['false_successes']} | {w} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
