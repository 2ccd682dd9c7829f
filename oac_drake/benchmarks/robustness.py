"""Benchmark: no knife edges — is the birth's outcome robust to perturbations far below anything
a user could control?

For each scenario (default: the README's ``default`` and paper E's ``simple_plane``), ``--runs``
births of the OAC diagram (task ``birth``), each on the scenario perturbed by
:func:`perturbed_scenario`: every object moved by U(±0.5 mm) in x and y and turned by
U(±0.5°) about the vertical, the stereo head and the RGBD camera shifted by U(±0.5 mm) (about
±0.4 px at the table: sub-pixel), another scenario seed. Run ``k`` of scenario ``i`` is drawn
from ``np.random.SeedSequence([seed, i, k])``. An outcome that flips under such perturbations
depends on rounding — on the machine, not on the scene — and is a bug (the goal: born in
≥ 19 of 20 runs). Reported per scenario: runs born, the attempts and looks each took, the stage
of every failure, wall seconds.

    oac-drake bench robustness [--scenarios default,simple_plane] [--runs 20] [--seed S]
                               [--workers N | --address ADDR] [--json OUT] [--publish]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from oac_drake.benchmarks._common import Run, add_bench_arguments

TIMING_KEYS = ("wall_seconds",)
GOAL = 19 / 20


def perturbed_scenario(name: str, rng: np.random.Generator, position_m: float = 0.0005,
                       yaw_deg: float = 0.5, camera_m: float = 0.0005) -> str:
    """YAML text of the scenario ``name`` (built-in or a file) with every placed object moved by
    U(±``position_m``) in x and y and turned by U(±``yaw_deg``), the cameras shifted by
    U(±``camera_m``) on each axis, and a new scenario seed — all from ``rng``."""
    import yaml

    from oac_drake.errors import InputError
    from oac_drake.resources import scenario_path
    from pathlib import Path

    p = Path(name)
    path = p if p.suffix else scenario_path(name)
    if not path.is_file():
        raise InputError(f"scenario '{name}': no such built-in scenario or file")
    data = yaml.safe_load(path.read_text()) or {}
    data["seed"] = int(rng.integers(0, 2 ** 31 - 1))
    for o in data.get("objects", []):
        if o.get("position") is not None:
            q = np.asarray(o["position"], float)
            q[:2] += rng.uniform(-position_m, position_m, 2)
            o["position"] = [float(v) for v in q]
        r = [float(v) for v in (o.get("rpy_deg") or [0, 0, 0])]
        r[2] += float(rng.uniform(-yaw_deg, yaw_deg))
        o["rpy_deg"] = r
    from oac_drake.scenario import Scenario

    sc = Scenario()
    stereo = data.setdefault("stereo", {}).setdefault("camera", {})
    stereo["position"] = [float(v) for v in np.asarray(stereo.get(
        "position", sc.stereo.camera.position), float) + rng.uniform(-camera_m, camera_m, 3)]
    rgbd = data.setdefault("rgbd", {})
    rgbd["position"] = [float(v) for v in np.asarray(rgbd.get("position", sc.rgbd.position),
                                                     float) + rng.uniform(-camera_m, camera_m, 3)]
    return yaml.safe_dump(data)


def robustness_episode(task: dict) -> dict:
    """The sweep's task: one birth on a perturbed scenario → its row."""
    from oac_drake.oac.episode import run_episode
    from oac_drake.scenario import scenario_from_string

    t0 = time.perf_counter()
    sc = scenario_from_string(task["scene_yaml"], f"<{task['scenario']} perturbed>")
    run = run_episode(sc, t_max=task["t_max"], evaluate=False)
    res = run.result
    return dict(scenario=task["scenario"], run=task["run"], born=bool(res.born),
                mode=res.mode, outcome=res.outcome, stage=res.stage,
                attempts=len(res.attempts),
                looks=len({o.frame.frame_id for o in res.observations}),
                failures=[a.stage or a.reason[:40] for a in res.attempts if not a.success],
                sim_seconds=round(res.sim_seconds, 3),
                wall_seconds=round(time.perf_counter() - t0, 2))


def summarise(rows: list[dict]) -> dict:
    out = {}
    for name in dict.fromkeys(r["scenario"] for r in rows):
        rs = [r for r in rows if r["scenario"] == name]
        born = sum(r["born"] for r in rs)
        stages: dict = {}
        for r in rs:
            for s in r["failures"]:
                stages[s] = stages.get(s, 0) + 1
        out[name] = dict(runs=len(rs), born=born, born_rate=born / len(rs),
                         goal=GOAL, met=born / len(rs) >= GOAL,
                         mean_attempts=float(np.mean([r["attempts"] for r in rs])),
                         max_attempts=max(r["attempts"] for r in rs),
                         failure_stages=stages,
                         median_wall_seconds=float(np.median([r["wall_seconds"] for r in rs])))
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench robustness", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", default="default,simple_plane")
    ap.add_argument("--runs", type=int, default=20, help="perturbed births per scenario")
    ap.add_argument("--t-max", type=float, default=400.0, help="simulated seconds per birth")
    add_bench_arguments(ap)
    args = ap.parse_args(argv)
    from oac_drake.errors import InputError
    from oac_drake.sweep import run_tasks, sweep_options

    if args.runs < 1:
        raise InputError(f"--runs: expected >= 1, got {args.runs}")
    run = Run("robustness", argv, args)
    names = [s for s in args.scenarios.split(",") if s]
    tasks = [dict(scenario=n, run=k, t_max=args.t_max, scene_yaml=perturbed_scenario(
        n, np.random.default_rng(np.random.SeedSequence([args.seed, i, k]))))
             for i, n in enumerate(names) for k in range(args.runs)]
    rows = run_tasks(robustness_episode, tasks, desc="perturbed births", **sweep_options(args))
    run.record_sweep("births")
    summ = summarise(rows)
    print(f"{'scenario':14s} {'born':>9s} {'goal':>6s} {'attempts':>9s} {'wall s':>7s}  "
          f"failure stages")
    for name, s in summ.items():
        print(f"{name:14s} {s['born']:4d}/{s['runs']:<4d} {'>=19/20':>6s} "
              f"{s['mean_attempts']:9.1f} {s['median_wall_seconds']:7.1f}  "
              f"{s['failure_stages'] or '-'}")
    run.finish(dict(summary=summ, rows=rows,
                    seed_rule="run k of scenario i: np.random.SeedSequence([seed, i, k])"),
               seeds=[[args.seed, i, k] for i in range(len(names)) for k in range(args.runs)])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published robustness result."""
    lines = ["| scenario | born (perturbed runs) | goal | mean attempts | failure stages |",
             "|---|---|---|---|---|"]
    for name, s in result["summary"].items():
        st = ", ".join(f"{k}: {v}" for k, v in s["failure_stages"].items()) or "–"
        lines.append(f"| {name} | {s['born']}/{s['runs']} | ≥ 19/20 | "
                     f"{s['mean_attempts']:.1f} | {st} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
