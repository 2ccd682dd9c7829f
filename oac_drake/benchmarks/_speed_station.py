"""The station rows of ``oac-drake bench speed``: the station's real-time factor with the
stereo pair and the depth image sampled at 10 Hz, the wall time of the default birth episode
(the OAC diagram simulated to ``born``, with its outcome and model quality beside it) and of the
default life cycle (``oac-drake run``: explore + recognise + the reflex baseline, with its
outcomes). Wall and CPU seconds (``time.process_time``) are both recorded: on a shared machine
the CPU seconds are the comparable figure; the load is in the report."""

from __future__ import annotations

import time

import numpy as np

from oac_drake.benchmarks.speed import SpeedContext, make_row, register_row


@register_row("station_rtf")
def row_station_rtf(ctx: SpeedContext) -> dict:
    from oac_drake.benchmarks.station import measure

    r = measure("default", 10.0, 1 if ctx.quick else max(1, min(ctx.repeats, 3)))
    rtf = r["realtime_factor"]
    return make_row("station with stereo + depth at 10 Hz", None, "RTF >= 1.0", rtf >= 1.0,
                    accuracy="real-time factor (median)", accuracy_value=rtf,
                    details=dict(runs=r["realtime_factor_runs"], frames=r["frames_grabbed"]))


@register_row("birth_episode")
def row_birth_episode(ctx: SpeedContext) -> dict:
    from oac_drake.oac.episode import run_episode
    from oac_drake.scenario import load_scenario

    walls, sims, within, cpu, outcomes = [], [], [], [], []
    for _ in range(1 if ctx.quick else max(1, min(ctx.repeats, 3))):
        t0, c0 = time.perf_counter(), time.process_time()
        run = run_episode(load_scenario("default"))
        walls.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        sims.append(run.result.sim_seconds)
        within.append(run.evaluation.get("model_within_5mm_fraction") or 0.0)
        outcomes.append(dict(born=bool(run.result.born), object=run.result.grasped_object,
                             attempts=len(run.result.attempts)))
    k = int(np.argsort(walls)[len(walls) // 2])
    same = all(o["born"] and o["object"] == BIRTH_OBJECT for o in outcomes)
    return make_row("birth episode, default scenario (build + simulate + evaluate)",
                    walls[k], f"<= 8 s wall, {BIRTH_OBJECT} born, >= 95 % within 5 mm",
                    bool(walls[k] <= 8.0 and same and min(within) >= 0.95),
                    accuracy="model within 5 mm", accuracy_value=within[k],
                    cpu_seconds=cpu[k], details=dict(sim_seconds=sims[k], walls=walls, cpu=cpu,
                                                     within_5mm=within, outcomes=outcomes))


#: what the default birth has always given (the reference physics, docs/speed.md): the block
BIRTH_OBJECT = "block"


@register_row("lifecycle")
def row_lifecycle(ctx: SpeedContext) -> dict:
    """The default ``oac-drake run``: explore, recognise in the new scene, the reflex baseline
    (:func:`oac_drake.oac.lifecycle.run_lifecycle`), with what it achieved."""
    from oac_drake.oac.lifecycle import run_lifecycle
    from oac_drake.scenario import load_scenario

    walls, cpu, sims, outs = [], [], [], []
    for _ in range(1 if ctx.quick else max(1, min(ctx.repeats, 3))):
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_lifecycle(load_scenario("default"))
        walls.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        sims.append(sum(p.run.result.sim_seconds for p in res.phases.values()
                        if p.run is not None))
        m = res.metrics
        outs.append(dict(born=m["born"], plan_success=m["plan_success"],
                         recognition_accuracy=m["recognition_accuracy"],
                         phase_wall_seconds=m["phase_wall_seconds"]))
    k = int(np.argsort(walls)[len(walls) // 2])
    return make_row("life cycle, default scenario (oac-drake run: explore + recognise + "
                    "baseline)", walls[k], "<= 60 s wall", bool(walls[k] <= 60.0),
                    accuracy="objects born", accuracy_value=float(len(outs[k]["born"])),
                    cpu_seconds=cpu[k], details=dict(sim_seconds_explore_recognise=sims[k],
                                                     walls=walls, cpu=cpu, outcomes=outs))
