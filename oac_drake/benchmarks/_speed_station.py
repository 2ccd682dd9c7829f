"""The two station rows of ``oac-drake bench speed``: the station's real-time factor with the
stereo pair and the depth image sampled at 10 Hz, and the wall time of the default birth
episode (the OAC diagram simulated to ``born``), with its model quality beside it."""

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

    walls, sims, within, cpu = [], [], [], []
    for _ in range(1 if ctx.quick else max(1, min(ctx.repeats, 3))):
        t0, c0 = time.perf_counter(), time.process_time()
        run = run_episode(load_scenario("default"))
        walls.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        sims.append(run.result.sim_seconds)
        within.append(run.evaluation.get("model_within_5mm_fraction") or 0.0)
    k = int(np.argsort(walls)[len(walls) // 2])
    return make_row("birth episode, default scenario (build + simulate + evaluate)",
                    walls[k], "<= 8 s wall, same model quality", walls[k] <= 8.0,
                    accuracy="model within 5 mm", accuracy_value=within[k],
                    cpu_seconds=cpu[k], details=dict(sim_seconds=sims[k], walls=walls,
                                                     within_5mm=within))
