"""The station episode of ``oac-drake station``: look, reach, grasp, lift, and write what happened.

Builds the scenario, renders the stereo pair and the depth image, moves the arm by IK to a
pre-grasp pose above the first object, opens the gripper, approaches along a straight line,
closes with the force limit, lifts, and writes ``left.png``, ``right.png``, ``depth.npy``,
``depth.png``, ``meshcat.html`` and ``station.json``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from oac_drake import gripper as pg70
from oac_drake.errors import IkError, ScenarioError
from oac_drake.scenario import Scenario


def top_down_grasp_for(station, name: str, approach_height: float = 0.12):
    """A top-down grasp of object ``name`` from its ground-truth pose and size: closes along the
    object's narrower horizontal axis that fits the PG 70 and grasps near the top.

    Returns (X_WG_pregrasp, X_WG_grasp, object_width_along_closing_axis).
    """
    from oac_drake.station import grasp_pose_top_down

    X_WO = station.X_WO(name)
    mesh = station.object_mesh_W(name)
    R = X_WO[:3, :3]
    v = np.asarray(mesh.vertices)
    # extents of the object along its own horizontal axes (as they lie in W)
    best = None
    for k in (0, 1):
        axis = R[:, k].copy()
        axis[2] = 0.0
        if np.linalg.norm(axis) < 1e-6:
            continue
        axis /= np.linalg.norm(axis)
        width = float(np.ptp(v @ axis))
        if width < pg70.MAX_OPENING - 0.008 and (best is None or width < best[1]):
            best = (axis, width)
    if best is None:
        raise ScenarioError(f"object '{name}' is wider than the PG 70's {pg70.MAX_OPENING * 1000:.0f} mm "
                            "opening along both horizontal axes; no top-down grasp")
    axis, width = best
    top = float(v[:, 2].max())
    bottom = float(v[:, 2].min())
    height = top - bottom
    z = bottom + max(pg70.PAD_DEPTH / 2 + 0.004, height - pg70.PAD_DEPTH / 2 - 0.008)
    centre = np.r_[(v[:, :2].max(0) + v[:, :2].min(0)) / 2, z]
    # centre of the object's extent along the closing axis and its perpendicular
    perp = np.array([-axis[1], axis[0], 0.0])
    c_ax = (v @ axis).max() / 2 + (v @ axis).min() / 2
    c_pp = (v @ perp).max() / 2 + (v @ perp).min() / 2
    centre[:2] = (axis * c_ax + perp * c_pp)[:2]
    X_grasp = grasp_pose_top_down(centre, axis)
    X_pre = X_grasp.copy()
    X_pre[2, 3] += approach_height
    return X_pre, X_grasp, width


def run_station_episode(scenario: Scenario, out_dir: str | Path, *, meshcat: bool = True,
                        progress: bool = True, object_name: str | None = None) -> dict:
    """Run the episode and write its files into ``out_dir``; returns the ``station.json`` dict."""
    import cv2
    from tqdm import tqdm

    from oac_drake.station import Station

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not scenario.objects:
        raise ScenarioError(f"{scenario.source}: the station episode needs at least one object")
    t_wall0 = time.perf_counter()
    mc = None
    if meshcat:
        from pydrake.geometry import Meshcat
        mc = Meshcat()
    phases = ["build", "render", "pre-grasp", "open", "approach", "close", "lift", "write"]
    bar = tqdm(total=len(phases), desc="station episode", disable=not progress, unit="phase")

    def phase(name):
        bar.set_postfix_str(name)

    phase("build")
    st = Station(scenario, meshcat=mc)
    if mc is not None:
        st.start_recording()
    bar.update()
    phase("render")
    st.advance(0.3)  # let the objects settle
    left, right = st.render_stereo()
    rgb, depth = st.render_rgbd()
    cv2.imwrite(str(out / "left.png"), cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(out / "right.png"), cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(out / "rgbd.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    np.save(out / "depth.npy", depth)
    finite = np.isfinite(depth)
    dvis = np.zeros(depth.shape, np.uint8)
    if finite.any():
        lo, hi = np.percentile(depth[finite], [1, 99])
        dvis[finite] = np.clip(255 * (1 - (depth[finite] - lo) / max(hi - lo, 1e-6)), 0, 255)
    cv2.imwrite(str(out / "depth.png"), cv2.applyColorMap(dvis, cv2.COLORMAP_VIRIDIS))
    bar.update()

    name = object_name or scenario.objects[0].name
    X_pre, X_grasp, obj_width = top_down_grasp_for(st, name)
    phase("pre-grasp")
    q_pre = st.solve_ik(X_pre, jaw_opening=pg70.MAX_OPENING)
    q_grasp = st.solve_ik(X_grasp, q_pre, jaw_opening=pg70.MAX_OPENING)
    ik_err = float(np.linalg.norm(st._ik.fk(q_grasp).translation() - X_grasp[:3, 3]))
    st.move_joints(q_pre)
    bar.update()
    phase("open")
    st.open_gripper()
    bar.update()
    phase("approach")
    st.move_linear(X_grasp)
    tracking_err = float(np.linalg.norm(st.X_WG()[:3, 3] - X_grasp[:3, 3]))
    bar.update()
    phase("close")
    width_closed = st.close_gripper()
    bar.update()
    phase("lift")
    z_obj0 = st.X_WO(name)[2, 3]
    z_g0 = st.X_WG()[2, 3]
    st.lift(0.12)
    st.advance(0.3)
    dz_obj = float(st.X_WO(name)[2, 3] - z_obj0)
    dz_g = float(st.X_WG()[2, 3] - z_g0)
    bar.update()
    phase("write")
    html = None
    if mc is not None:
        html = st.save_html(out / "meshcat.html")
    log = st.width_logger.FindLog(st.context)
    sim_s = st.time
    wall_s = time.perf_counter() - t_wall0
    result = {
        "scenario": scenario.source,
        "object": name,
        "sim_seconds": sim_s,
        "wall_seconds": wall_s,
        "realtime_factor": sim_s / wall_s,
        "gripper_width_m": {"t": log.sample_times().round(4).tolist(),
                            "width": log.data()[0].round(5).tolist()},
        "gripper_width_closed_m": width_closed,
        "object_width_m": obj_width,
        "ik_position_error_m": ik_err,
        "tracking_error_m": tracking_err,
        "object_lift_m": dz_obj,
        "gripper_lift_m": dz_g,
        "lifted": bool(dz_obj > 0.8 * dz_g and dz_g > 0.05),
        "files": sorted({p.name for p in out.iterdir()} | {"station.json"}),
        "meshcat_html": str(html) if html else None,
    }
    (out / "station.json").write_text(json.dumps(result, indent=1))
    bar.update()
    bar.close()
    return result
