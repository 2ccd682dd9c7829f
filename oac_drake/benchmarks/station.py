"""Real-time factor of the station: the default scenario's reach–grasp–lift motion, without
cameras and with the stereo pair + depth sampled at 10 Hz (issue goals: >= 1.0 with cameras).

The diagram is the station (:func:`oac_drake.station.builder.build_station`) driven by a
pre-planned joint trajectory (``TrajectorySource`` → ``arm.desired_state``: pre-grasp, straight
approach, lift; planned with :mod:`oac_drake.station.planning` from a top-down grasp scripted
from ground truth) and a jaw-width schedule, plus — with cameras — a
:class:`~oac_drake.systems.frame_grabber.FrameGrabber` in continuous mode and a
``ZeroOrderHold`` of the depth image, both at 10 Hz: the cost of cameras running at 10 frames/s.
The factor is simulated seconds / wall seconds of one ``AdvanceTo`` over the whole motion.

    oac-drake bench station [--json OUT] [--quick] [--rate HZ]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from oac_drake.jsonio import write_json


def plan_motion(scenario, info, name: str):
    """(arm trajectory, width trajectory) of the scripted grasp-and-lift of object ``name``."""
    from oac_drake.oac.station_episode import scripted_grasp
    from oac_drake.station.planning import grasp_and_lift_plan

    egas, _ = scripted_grasp(scenario, name)
    return grasp_and_lift_plan(info.ik, info.q_home, egas.X_WG[0])


def measure(scenario_name: str, rate_hz: float, repeats: int) -> dict:
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource, ZeroOrderHold
    from pydrake.systems.sensors import ImageDepth32F

    from oac_drake.scenario import load_scenario
    from oac_drake.station.builder import build_station
    from oac_drake.systems.frame_grabber import FrameGrabber

    rtfs, frames = [], 0
    for _ in range(repeats):
        sc = load_scenario(scenario_name)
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
        if grab is not None:
            frames = grab.frame(grab.GetMyContextFromRoot(sim.get_context())).frame_id
    return {"realtime_factor": float(np.median(rtfs)), "realtime_factor_runs": rtfs,
            "frames_grabbed": int(frames)}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench station", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--rate", type=float, default=10.0, help="camera frame rate (Hz)")
    ap.add_argument("--json", default=None, help="write the figures as JSON here")
    ap.add_argument("--quick", action="store_true", help="one run each instead of three")
    a = ap.parse_args(argv)
    reps = 1 if a.quick else 3
    no_cam = measure(a.scenario, 0.0, reps)
    cam = measure(a.scenario, a.rate, reps)
    res = {"scenario": a.scenario, "without_cameras": no_cam, "cameras": cam,
           "camera_rate_hz": a.rate, "goal_cameras": 1.0}
    print(f"station real-time factor ({a.scenario}, median of {reps} runs of the grasp-and-lift)")
    print(f"  {'configuration':<30}{'measured':>10}{'goal':>8}")
    print(f"  {'no cameras':<30}{no_cam['realtime_factor']:>10.2f}{'-':>8}")
    print(f"  {f'stereo + depth at {a.rate:g} Hz':<30}{cam['realtime_factor']:>10.2f}"
          f"{'>= 1.0':>8}   ({cam['frames_grabbed']} frames)")
    print("  (paper E reports no simulator figures: the real robot ran in real time)")
    if a.json:
        write_json(a.json, res)
        print(f"wrote {a.json}")
    return 0
