"""Real-time factor of the station: the default scenario's reach–grasp–lift motion, without
cameras and with the stereo pair + depth sampled at 10 Hz (issue goals: >= 1.0 with cameras).

The diagram is the station (:func:`oac_drake.station.builder.build_station`) driven by a
pre-planned joint trajectory (``TrajectorySource`` → ``arm.desired_state``: pre-grasp, straight
approach, lift; planned with :mod:`oac_drake.station.planning` from a top-down grasp scripted
from ground truth) and a jaw-width schedule, plus — with cameras — a
:class:`~oac_drake.systems.frame_grabber.FrameGrabber` in continuous mode and a
``ZeroOrderHold`` of the depth image, both at 10 Hz: the cost of cameras running at 10 frames/s.
The factor is simulated seconds / wall seconds of one ``AdvanceTo`` over the whole motion.

``--seed S`` moves the scenario's objects by up to ±1 cm and turns them by up to ±10° (drawn
from ``np.random.SeedSequence([S, 0])``), so the motion differs from the one the station was
tuned on (the default scene as written, seed 0). The runs are timed one after the other in one
process (no ``--workers``: parallel runs would measure each other). Paper E reports no
simulator figures (its robot was real), so there is no paper column.

    oac-drake bench station [--json OUT] [--publish] [--quick] [--rate HZ] [--seed S]
"""

from __future__ import annotations

import argparse
import time

import numpy as np



def plan_motion(scenario, info, name: str):
    """(arm trajectory, width trajectory) of the scripted grasp-and-lift of object ``name``."""
    from oac_drake.oac.station_episode import scripted_grasp
    from oac_drake.station.planning import grasp_and_lift_plan

    egas, _ = scripted_grasp(scenario, name)
    return grasp_and_lift_plan(info.ik, info.q_home, egas.X_WG[0])


def measure(scenario_name: str, rate_hz: float, repeats: int, seed: int | None = None) -> dict:
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold
    from pydrake.systems.sensors import ImageDepth32F

    from oac_drake.scenario import load_scenario, scenario_from_string
    from oac_drake.station.builder import build_station
    from oac_drake.systems.frame_grabber import FrameGrabber

    rtfs, frames, sim_s = [], 0, []
    for _ in range(repeats):
        sc = load_scenario(scenario_name) if seed is None else scenario_from_string(
            scene_text(scenario_name, seed), f"<station benchmark, seed {seed}>")
        builder = DiagramBuilder()
        station, info = build_station(sc, cameras=rate_hz > 0)
        builder.AddNamedSystem("station", station)
        arm, width = plan_motion(sc, info, sc.objects[0].name)
        src = builder.AddNamedSystem("arm_plan", TrajectorySource(arm, output_derivative_order=1))
        builder.Connect(src.get_output_port(), station.GetInputPort("arm.desired_state"))
        wsrc = builder.AddNamedSystem("gripper_plan", TrajectorySource(width))
        builder.Connect(wsrc.get_output_port(), station.GetInputPort("gripper.width_command"))
        grab = None
        if rate_hz > 0:
            cam = info.stereo.left
            grab = builder.AddNamedSystem("frame_grabber", FrameGrabber(
                cam.width, cam.height, period=1.0 / rate_hz, continuous=True))
            for n in ("left.rgb_image", "right.rgb_image", "X_WG", "gripper.width_measured",
                      "gripper.jaw_positions"):
                builder.Connect(station.GetOutputPort(n), grab.GetInputPort(n))
            d = info.rgbd
            zoh = builder.AddNamedSystem("depth_hold", ZeroOrderHold(
                1.0 / rate_hz, AbstractValue.Make(ImageDepth32F(d.width, d.height))))
            builder.Connect(station.GetOutputPort("rgbd.depth_image"), zoh.get_input_port())
        diagram = builder.Build()
        sim = Simulator(diagram)
        sim.Initialize()
        t0 = time.perf_counter()
        sim.AdvanceTo(arm.end_time() + 0.5)
        wall = time.perf_counter() - t0
        rtfs.append(sim.get_context().get_time() / wall)
        sim_s.append(sim.get_context().get_time())
        if grab is not None:
            frames = grab.frame(grab.GetMyContextFromRoot(sim.get_context())).frame_id
    return {"realtime_factor": float(np.median(rtfs)), "realtime_factor_runs": rtfs,
            "frames_grabbed": int(frames), "sim_seconds": float(np.median(sim_s))}


def scene_text(scenario_name: str, seed: int) -> str:
    """The scenario moved by the evaluation jitter of ``seed`` (see the module docstring)."""
    from oac_drake.benchmarks._common import jittered_scenario
    from oac_drake.sweep import task_rng

    return jittered_scenario(scenario_name, task_rng(seed, 0), 0.01, random_yaw=False,
                             yaw_jitter_deg=10.0)


def main(argv: list[str]) -> int:
    from oac_drake.benchmarks._common import Run, add_bench_arguments

    ap = argparse.ArgumentParser(prog="oac-drake bench station", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--rate", type=float, default=10.0, help="camera frame rate (Hz)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per configuration")
    ap.add_argument("--quick", action="store_true", help="one run each instead of three")
    add_bench_arguments(ap, sweep=False)
    a = ap.parse_args(argv)
    run = Run("station", argv, a)
    reps = 1 if a.quick else a.repeats
    no_cam = measure(a.scenario, 0.0, reps, a.seed)
    cam = measure(a.scenario, a.rate, reps, a.seed)
    res = {"scenario": a.scenario, "without_cameras": no_cam, "cameras": cam,
           "camera_rate_hz": a.rate, "repeats": reps, "goal_cameras": 1.0,
           "scene_yaml": scene_text(a.scenario, a.seed)}
    print(f"station real-time factor ({a.scenario}, seed {a.seed}, median of {reps} runs of the "
          "grasp-and-lift)")
    print(f"  {'configuration':<30}{'measured':>10}{'goal':>8}")
    print(f"  {'no cameras':<30}{no_cam['realtime_factor']:>10.2f}{'-':>8}")
    print(f"  {f'stereo + depth at {a.rate:g} Hz':<30}{cam['realtime_factor']:>10.2f}"
          f"{'>= 1.0':>8}   ({cam['frames_grabbed']} frames)")
    print("  (paper E reports no simulator figures: the real robot ran in real time)")
    run.finish(res, seeds=[[a.seed, 0]])
    return 0


def markdown(result: dict, part: str | None = None) -> str:
    """The docs table of a published station result."""
    nc, c = result["without_cameras"], result["cameras"]
    runs = lambda r: ", ".join(f"{v:.2f}" for v in r["realtime_factor_runs"])  # noqa: E731
    return "\n".join([
        "| configuration | real-time factor (median) | runs | goal |", "|---|---|---|---|",
        f"| no cameras | {nc['realtime_factor']:.2f} | {runs(nc)} | – |",
        f"| stereo pair + depth at {result['camera_rate_hz']:g} Hz ({c['frames_grabbed']} "
        f"frames) | {c['realtime_factor']:.2f} | {runs(c)} | ≥ 1.0 |"])
