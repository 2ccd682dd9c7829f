"""Real-time factor of the default scenario's station episode, without cameras and with the stereo
pair + depth rendered at 10 Hz (issue goal: >= 1.0 without cameras, >= 0.3 with).

    oac-drake bench station [--json OUT] [--quick]
"""

from __future__ import annotations

import argparse
import time

from oac_drake.jsonio import write_json


def episode(st, name: str) -> float:
    """Pre-grasp, approach, close, lift; returns the wall seconds spent simulating."""
    from oac_drake.station_episode import top_down_grasp_for

    X_pre, X_grasp, _ = top_down_grasp_for(st, name)
    q_pre = st.solve_ik(X_pre)
    t0 = time.perf_counter()
    st.move_joints(q_pre)
    st.open_gripper()
    st.move_linear(X_grasp)
    st.close_gripper()
    st.lift(0.12)
    return time.perf_counter() - t0


def measure(scenario_name: str, render_rate_hz: float, repeats: int) -> dict:
    from oac_drake.scenario import load_scenario
    from oac_drake.station import Station

    rtfs, frames = [], 0
    for _ in range(repeats):
        sc = load_scenario(scenario_name)
        st = Station(sc, cameras=render_rate_hz > 0, render_rate_hz=render_rate_hz)
        st.advance(0.05)
        t_sim0 = st.time
        wall = episode(st, sc.objects[0].name)
        rtfs.append((st.time - t_sim0) / wall)
        if st.cameras and st.image_evaluator is not None:
            frames = st.image_evaluator.frames
    return {"realtime_factor": min(rtfs), "realtime_factor_runs": rtfs, "frames_rendered": frames}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="oac-drake bench station", description=__doc__)
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--json", default=None, help="write the figures as JSON here")
    ap.add_argument("--quick", action="store_true", help="one run each instead of three")
    a = ap.parse_args(argv)
    reps = 1 if a.quick else 3
    no_cam = measure(a.scenario, 0.0, reps)
    cam = measure(a.scenario, 10.0, reps)
    res = {"scenario": a.scenario, "without_cameras": no_cam, "cameras_10hz": cam,
           "goal_without_cameras": 1.0, "goal_cameras_10hz": 0.3}
    print(f"station real-time factor ({a.scenario}, worst of {reps} runs of the grasp episode)")
    print(f"  {'configuration':<28}{'measured':>10}{'goal':>8}")
    print(f"  {'no cameras':<28}{no_cam['realtime_factor']:>10.2f}{'>= 1.0':>8}")
    print(f"  {'stereo + depth at 10 Hz':<28}{cam['realtime_factor']:>10.2f}{'>= 0.3':>8}"
          f"   ({cam['frames_rendered']} frames)")
    print("  (paper E reports no simulator figures: the real robot ran in real time)")
    if a.json:
        write_json(a.json, res)
        print(f"wrote {a.json}")
    return 0
