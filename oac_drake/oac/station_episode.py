"""The station episode of ``oac-drake station``: look, reach, grasp, lift — through the OAC
diagram, with a **scripted grasp planned from ground truth**.

The grasp is a top-down grasp of one object planned from its true pose and size
(:func:`oac_drake.station.ground_truth.top_down_grasp_for`): this episode checks the station
(IK, tracking, force-limited closing, jaw width, lifting), not the robot's perception. It is fed
to the task sequencer as its only grasp candidate (``grasp_source="given"``, ``until="grasped"``),
so it runs the same modes as the grasp reflex: pre-grasp, straight approach, close until the jaw
width settles, judge, lift. Writes the cameras at the end as stereo files (``left.png``,
``right.png``, ``stereo.yaml``, ``left.yaml``/``right.yaml``, ``depth.png`` in mm, ``depth.npy``),
``rgbd.png``, ``depth_vis.png``, ``meshcat.html`` and ``station.json``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from oac_drake.errors import ScenarioError
from oac_drake.scenario import Scenario


def scripted_grasp(scenario: Scenario, name: str):
    """(Egas with the one top-down grasp of ``name`` as an EGA4, object width): planned from the
    objects' placements in a fresh context of the scenario's station (ground truth)."""
    from oac_drake import gripper as pg70
    from oac_drake.grasping.ega import Egas
    from oac_drake.station.builder import build_station
    from oac_drake.station.ground_truth import GroundTruth, top_down_grasp_for

    station, _ = build_station(scenario, cameras=False)
    ctx = station.CreateDefaultContext()
    _, X_grasp, width = top_down_grasp_for(GroundTruth(station, scenario), ctx, name)
    opening = min(pg70.MAX_OPENING, width + 0.02)
    return Egas(X_grasp[None], [opening], [4], [[0, 0]], [0], [1.0]), width


def run_station_episode(scenario: Scenario, out_dir: str | Path, *, meshcat: bool = True,
                        progress: bool = True, object_name: str | None = None) -> dict:
    """Run the episode and write its files into ``out_dir``; returns the ``station.json`` dict."""
    import cv2

    from oac_drake.jsonio import write_json
    from oac_drake.oac.episode import run_episode, save_meshcat_html
    from oac_drake.oac.config import OacConfig

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not scenario.objects:
        raise ScenarioError(f"{scenario.source}: the station episode needs at least one object")
    name = object_name or scenario.objects[0].name
    if name not in [o.name for o in scenario.objects]:
        raise ScenarioError(f"{scenario.source}: no object named '{name}'; objects: "
                            f"{', '.join(o.name for o in scenario.objects)}")
    t_wall0 = time.perf_counter()
    egas, obj_width = scripted_grasp(scenario, name)
    mc = None
    if meshcat:
        from pydrake.geometry import Meshcat

        mc = Meshcat()
    cfg = OacConfig().with_(explore__until="grasped", explore__grasp_source="given",
                            explore__max_attempts=1, explore__settle_time=0.3)
    say = (lambda m: print(m, flush=True)) if progress else None
    run = run_episode(scenario, cfg, meshcat=mc, t_max=60.0, progress=say, evaluate=False,
                      grasp_candidates=egas)
    oac, ctx, res = run.oac, run.context, run.result
    d = oac.diagram
    # the cameras at the end of the episode (object lifted)
    left = d.GetOutputPort("left.rgb_image").Eval(ctx).data[:, :, :3]
    right = d.GetOutputPort("right.rgb_image").Eval(ctx).data[:, :, :3]
    rgb = d.GetOutputPort("rgbd.rgb_image").Eval(ctx).data[:, :, :3]
    depth = np.array(d.GetOutputPort("rgbd.depth_image").Eval(ctx).data[:, :, 0], np.float32)
    from oac_drake.perception.stereo_files import write_stereo_files

    write_stereo_files(out, np.ascontiguousarray(left), np.ascontiguousarray(right),
                       oac.info.stereo, depth=depth, depth_camera=oac.info.rgbd)
    cv2.imwrite(str(out / "rgbd.png"), cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    finite = np.isfinite(depth)
    dvis = np.zeros(depth.shape, np.uint8)
    if finite.any():
        lo, hi = np.percentile(depth[finite], [1, 99])
        dvis[finite] = np.clip(255 * (1 - (depth[finite] - lo) / max(hi - lo, 1e-6)), 0, 255)
    cv2.imwrite(str(out / "depth_vis.png"), cv2.applyColorMap(dvis, cv2.COLORMAP_VIRIDIS))
    html = save_meshcat_html(oac, out / "meshcat.html") if mc is not None else None
    # evaluation (ground truth): IK and tracking at the grasp, the object's rise
    log, gt = oac.logger(), oac.ground_truth()
    X_grasp = egas.X_WG[0]
    att = res.attempts[0] if res.attempts else None
    ik_err = track_err = dz_obj = dz_g = None
    if att is not None:
        q = oac.info.ik.solve(X_grasp, oac.info.q_home, oac.info.q_home)
        ik_err = float(np.linalg.norm(oac.info.ik.fk(q).translation() - X_grasp[:3, 3]))
        k0, kj, k1 = (log.index_at(att.t_start), log.index_at(att.t_judge),
                      log.index_at(att.t_end))
        track_err = float(np.linalg.norm(log.X_WG[kj][:3, 3] - X_grasp[:3, 3]))
        i = gt.object_names.index(name)
        dz_obj = float(log.positions[k1][i][2] - log.positions[k0][i][2])
        dz_g = float(log.X_WG[k1][2, 3] - log.X_WG[kj][2, 3])
    wall_s = time.perf_counter() - t_wall0
    result = {
        "scenario": scenario.source,
        "object": name,
        "grasp": "scripted top-down grasp planned from ground truth (not perception)",
        "outcome": res.outcome,
        "mode": res.mode,
        "sim_seconds": res.sim_seconds,
        "wall_seconds": wall_s,
        "realtime_factor": res.sim_seconds / res.wall_seconds if res.wall_seconds else None,
        "gripper_width_m": {"t": np.round(log.times[::5], 4).tolist(),
                            "width": np.round(log.width[::5], 5).tolist()},
        "gripper_width_closed_m": None if att is None else att.final_width,
        "object_width_m": obj_width,
        "ik_position_error_m": ik_err,
        "tracking_error_m": track_err,
        "object_lift_m": dz_obj,
        "gripper_lift_m": dz_g,
        "lifted": bool(dz_obj is not None and dz_g is not None and dz_obj > 0.8 * dz_g
                       and dz_g > 0.05),
        "judged_success": bool(att is not None and att.success),
        "files": sorted({p.name for p in out.iterdir()} | {"station.json"}),
        "meshcat_html": html,
    }
    write_json(out / "station.json", result)
    return result
