"""Benchmark: what ``--workers N`` buys — the same reflex episodes with 1 worker and with N.

Builds the episodes of ``oac-drake bench reflex`` (scenes ``--scenes``, ``--episodes`` per
scene, seed ``--seed``), runs them in this process (``--workers 1``: no cluster) and then on a
local Dask cluster of ``--workers`` processes, and reports both wall times, their ratio and
whether every episode's result (all but its timings) is identical. The load average before and
after each run is recorded: on a machine other people use, the ratio says as much about their
load as about the executor (docs/benchmarks.md).

    oac-drake bench sweep_speedup [--episodes 8] [--scenes simple,clutter] [--workers 2]
                                  [--seed S] [--json OUT] [--publish]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from oac_drake.benchmarks._common import Run, add_bench_arguments


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def main(argv: list[str]) -> int:
    from oac_drake.benchmarks.reflex import (SIMPLE_OBJECTS, episode_identity, reflex_episode,
                                             scene_text)
    from oac_drake.sweep import run_tasks, task_rng

    ap = argparse.ArgumentParser(prog="oac-drake bench sweep_speedup", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=8, help="reflex episodes per scene")
    ap.add_argument("--scenes", default="simple,clutter")
    ap.add_argument("--max-attempts", type=int, default=6)
    add_bench_arguments(ap, quick=False)
    args = ap.parse_args(argv)
    if args.address is None and args.workers < 2:
        from oac_drake.errors import InputError

        raise InputError("--workers: give the N (>= 2) to compare with one worker")
    run = Run("sweep_speedup", argv, args)
    scenes = [s for s in args.scenes.split(",") if s]
    tasks = [dict(scene=sc, episode=k, max_attempts=args.max_attempts,
                  scene_yaml=scene_text(sc, k, task_rng(args.seed, k), SIMPLE_OBJECTS))
             for sc in scenes for k in range(args.episodes)]
    out = {}
    for label, kw in (("one", dict(workers=1)),
                      ("many", dict(workers=args.workers, address=args.address))):
        load0 = _load()
        t0 = time.perf_counter()
        rows = run_tasks(reflex_episode, tasks, desc=f"reflex, {label}",
                         progress=not args.quiet, **kw)
        wall = time.perf_counter() - t0
        run.record_sweep(label)
        out[label] = dict(workers=run.sweeps[-1]["workers"], engine=run.sweeps[-1]["engine"],
                          wall_seconds=round(wall, 2), load_before=load0, load_after=_load(),
                          episode_seconds=round(sum(r["seconds"] for r in rows), 2),
                          rows=rows)
    same = ([episode_identity(r) for r in out["one"]["rows"]]
            == [episode_identity(r) for r in out["many"]["rows"]])
    ratio = out["many"]["wall_seconds"] / out["one"]["wall_seconds"]
    print(f"{len(tasks)} reflex episodes ({', '.join(scenes)}; seed {args.seed})")
    print(f"{'run':<28}{'wall s':>9}{'sum of episode s':>18}{'load before':>13}"
          f"{'load after':>12}")
    for label in ("one", "many"):
        o = out[label]
        print(f"{o['engine'] + ', ' + str(o['workers']) + ' worker(s)':<28}"
              f"{o['wall_seconds']:>9.1f}{o['episode_seconds']:>18.1f}"
              f"{o['load_before'][0]:>13.2f}{o['load_after'][0]:>12.2f}")
    print(f"wall-time ratio {out['many']['workers']} workers / 1 worker: {ratio:.2f} (goal <= 0.6 "
          f"on 2 idle cores); per-episode results identical: {same}")
    run.finish({"episodes": len(tasks), "scenes": scenes, "identical": same,
                "wall_ratio": round(ratio, 3), "runs": out, "cores": os.cpu_count()},
               seeds=[[args.seed, k] for k in range(args.episodes)])
    return 0 if same else 1


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published speed-up measurement."""
    r = result["runs"]
    lines = ["| run | workers | wall s | sum of per-episode s | load average (1 min) before → "
             "after |", "|---|---|---|---|---|"]
    for label in ("one", "many"):
        o = r[label]
        lines.append(f"| {o['engine']} | {o['workers']} | {o['wall_seconds']:.1f} | "
                     f"{o['episode_seconds']:.1f} | {o['load_before'][0]:.2f} → "
                     f"{o['load_after'][0]:.2f} |")
    lines.append(f"| **ratio** | | **{result['wall_ratio']:.2f}** | | per-episode results "
                 f"identical: **{'yes' if result['identical'] else 'NO'}** "
                 f"({result['episodes']} episodes) |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
