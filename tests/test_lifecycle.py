"""The OAC life cycle: the object memory round trip, grasp transfer through a known pose, the
PDDL hand-off, the recognise-and-regrasp phase on a small scene, and the whole cycle through
``oac-drake run`` with its report opened in a browser."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from oac_drake.jsonio import strict_loads
from oac_drake.scenario import scenario_from_string

BLOCK_SCENE = """seed: 0
objects:
  - {name: block, model: block, position: [0.0, -0.05, 0.0], rpy_deg: [0, 0, 20]}
recognise:
  seed: 7
  goal: all-in:bin
  objects:
    - {name: duck, model: duck}
"""


@pytest.fixture(scope="module")
def explored():
    """One explore episode on a table with a block: the block is born and learned."""
    from oac_drake.oac.episode import run_episode
    from oac_drake.oac.lifecycle import explore_config

    sc = scenario_from_string(BLOCK_SCENE, "<block scene>")
    run = run_episode(sc, explore_config(max_objects=1), t_max=200.0)
    return sc, run, run.oac.knowledge(run.context)


def test_explore_births_learns_and_places_the_block(explored):
    """Exploring: the block is born (object_1), its memory holds a model, views, a pose model,
    boxes and the reflex grasp that worked (1 try, 1 success), and it was put down in the
    known-objects area (ground truth, evaluation only)."""
    sc, run, kb = explored
    assert run.result.mode == "explored" and kb.ids == ["object_1"]
    rec = kb.get("object_1")
    assert len(rec.model_O) >= 20 and len(rec.view_images) >= 20
    assert rec.pose_model is not None and len(rec.boxes["extents"]) >= 1
    g0 = rec.grasps[0]
    assert g0.source == "reflex" and (g0.tries, g0.successes) == (1, 1)
    np.testing.assert_allclose(g0.X_OG, np.eye(4))
    assert 0.045 < rec.height < 0.06                       # the 5 cm block, as it stood
    p = run.oac.ground_truth().X_WO(run.context, "block")[:3, 3]
    assert p[0] > 0.25 and abs(p[2]) < 0.01                # standing in the known-objects area


def test_memory_save_load_round_trip(explored, tmp_path):
    """A saved memory loads back with the same records, and its relearned view memory gives
    the same answers (same data, same seed)."""
    from oac_drake.cognition.knowledge import load_knowledge, save_knowledge

    _, _, kb = explored
    d = save_knowledge(kb, tmp_path / "memory")
    assert (d / "index.json").is_file() and (d / "object_1" / "model_O.npz").is_file()
    strict_loads((d / "index.json").read_text())
    kb2 = load_knowledge(d)
    a, b = kb.get("object_1"), kb2.get("object_1")
    np.testing.assert_allclose(a.model_O.X, b.model_O.X)
    np.testing.assert_array_equal(a.view_images, b.view_images)
    np.testing.assert_allclose(a.X_WO_ref, b.X_WO_ref)
    assert [g.as_dict() for g in a.grasps] == [g.as_dict() for g in b.grasps]
    for img in a.view_images[::7]:
        ca, cb = kb.view_memory.classify(img), kb2.view_memory.classify(img)
        assert ca.node == cb.node and ca.sq_distance == pytest.approx(cb.sq_distance)
    assert kb2.view_threshold == pytest.approx(kb.view_threshold)


def test_memory_load_errors_name_the_file(tmp_path):
    from oac_drake.errors import OacError
    from oac_drake.cognition.knowledge import load_knowledge

    with pytest.raises(OacError, match="no index.json"):
        load_knowledge(tmp_path)
    (tmp_path / "index.json").write_text('{"format": "something-else"}')
    with pytest.raises(OacError, match="index.json: format"):
        load_knowledge(tmp_path)


def test_grasp_transfer_through_a_known_pose_lands_on_the_object():
    """X_WG = X_WO · X_OG: a grasp planned on the block at one pose, carried through the block's
    motion to another pose, closes on the block there at its width and lifts it."""
    from stationkit import driven

    from oac_drake.oac.station_episode import scripted_grasp
    from oac_drake.station.builder import build_station
    from oac_drake.station.planning import grasp_and_lift_plan

    a = scenario_from_string("objects:\n  - {name: block, model: block, position: [0.0, 0.0, 0],"
                             " rpy_deg: [0, 0, 0]}\n")
    egas, _ = scripted_grasp(a, "block")
    X_WO_a = np.eye(4)
    X_OG = np.linalg.inv(X_WO_a) @ egas.X_WG[0]
    yaw = np.deg2rad(35.0)
    X_WO_b = np.eye(4)
    X_WO_b[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    X_WO_b[:3, 3] = [0.08, 0.06, 0.0]
    b = scenario_from_string("objects:\n  - {name: block, model: block, position: [0.08, 0.06, "
                             "0], rpy_deg: [0, 0, 35]}\n")
    _, info = build_station(b, cameras=False)
    arm, w = grasp_and_lift_plan(info.ik, info.q_home, X_WO_b @ X_OG)
    run = driven(b, arm, w)
    z = np.array(run.logger.positions)[:, 0, 2]
    assert z[-1] - z[0] > 0.08 and abs(run.logger.width[-1] - 0.05) < 0.003


def test_recognise_and_regrasp_on_a_small_scene(explored):
    """A new scene: the known block re-placed at random plus a duck never seen. The robot
    recognises the block and calls the duck unknown, localises the block within 1 cm, plans
    "all in the bin" and picks the block on the first attempt with a grasp drawn from its grasp
    density; the memory adds the try to the density (the stored grasp's own record is left
    as it was). Ground truth for the checks only."""
    from oac_drake.oac.episode import run_episode
    from oac_drake.oac.lifecycle import recognise_config, recognise_scene

    sc, _, kb = explored
    scene = recognise_scene(sc, seed=7)
    run = run_episode(scene, recognise_config(), knowledge=kb, t_max=200.0)
    s = run.oac.episode(run.context)
    assert run.result.mode == "done", run.result.outcome
    said = {r.object_id for r in s.recognitions}
    assert "object_1" in said and None in said               # the block, and an unknown
    (oid, X, _), = s.poses
    log = run.oac.logger()
    true = log.poses_at(s.observations[0].time)["block"]
    assert np.linalg.norm(X[:2, 3] - true[:2, 3]) < 0.01
    assert str(s.plan_steps[0]).startswith("pick object_1") and s.plans[0]["validated"]
    assert s.checks and all(c["ok"] for c in s.checks)        # it looked: the block is there
    assert s.step_results[0][1] and s.step_results[0][2] == 1   # picked, first attempt
    before = kb.get("object_1").density()
    after = run.oac.knowledge(run.context).get("object_1")
    assert len(after.grasp_density) == len(before) + 1 and after.grasp_density.successes[-1]
    assert (after.grasps[0].tries, after.grasps[0].successes) == (
        kb.get("object_1").grasps[0].tries, kb.get("object_1").grasps[0].successes)
    end = run.oac.ground_truth().X_WO(run.context, "block")[:3, 3]
    assert end[0] > 0.25                                       # in the bin


@pytest.mark.browser
def test_run_cycle_writes_every_output_and_the_report_opens(tmp_path):
    """`oac-drake run` on a small scenario runs the whole cycle, writes the outputs, strict
    lifecycle.json with the promised keys, and a report page chromium loads with every
    section."""
    from oac_drake.browser import dump_dom
    from oac_drake.cli import main

    scen = tmp_path / "small.yaml"
    scen.write_text(BLOCK_SCENE)
    out = tmp_path / "cycle"
    rc = main(["run", "--scenario", str(scen), "--out", str(out), "--quiet", "--max-objects",
               "1"])
    m = strict_loads((out / "lifecycle.json").read_text())
    for k in ("objects_on_table", "objects_born", "false_successes", "recognition_accuracy",
              "pose_translation_error_m", "pose_rotation_error_deg",
              "regrasp_first_attempt_success", "reflex_first_attempt_success", "plan_length",
              "plan_success", "phase_wall_seconds"):
        assert k in m, k
    assert m["objects_born"] == 1 and m["plan_length"] == 2 and m["plan_success"] is True
    assert rc == 0
    for f in ("memory/index.json", "domain.pddl", "problem.pddl", "plan.txt", "episode.html",
              "report.html", "birth.json", "model.ply"):
        assert (out / f).is_file(), f
    plan = (out / "plan.txt").read_text()          # every planner call: why, the steps, valid
    assert plan.startswith("plan 1 (") and "1. pick object_1" in plan and "validation: valid" \
        in plan
    dom = dump_dom(out / "report.html")
    for sec in ("figures", "reduction", "models", "recognition", "plan"):
        assert f'id="{sec}"' in dom, sec
    assert dom.count("data:image/png;base64") >= 3


def _record(points_W, X_WO_ref, grasps=()):
    from oac_drake.cognition.knowledge import ObjectRecord
    from oac_drake.perception.types import Primitives3D

    n = len(points_W)
    P_O = (np.asarray(points_W) - X_WO_ref[:3, 3]) @ X_WO_ref[:3, :3]
    model = Primitives3D(P_O, np.tile([1.0, 0, 0], (n, 1)), np.zeros(n), np.zeros((n, 3, 3)),
                         np.ones(n), np.full(n, 0.01), "O")
    return ObjectRecord("object_1", model, X_WO_ref, np.zeros((0, 8, 8, 3), np.uint8),
                        grasps=tuple(grasps))


def _box_edges(center, size, step=0.004):
    """Points along the 12 edges of an axis-aligned box standing on z = 0."""
    hx, hy, h = size[0] / 2, size[1] / 2, size[2]
    pts = []
    for z in (0.0, h):
        for x in np.arange(-hx, hx, step):
            pts += [(x, -hy, z), (x, hy, z)]
        for y in np.arange(-hy, hy, step):
            pts += [(-hx, y, z), (hx, y, z)]
    for x in (-hx, hx):
        for y in (-hy, hy):
            pts += [(x, y, z) for z in np.arange(0, h, step)]
    return np.asarray(pts) + np.r_[center[:2], 0.0]


def test_yaw_symmetry_comes_from_the_model_alone():
    """A can's rims map onto themselves under any turn about the vertical axis; a 6×3 cm box's
    edges only under 180°; a 4×4 cm square block's under every 90°: yaw_symmetry says so from
    the model points (O anywhere, here a tilted gripper frame beside the object)."""
    X = np.eye(4)
    X[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]        # a side grasp frame: z horizontal
    X[:3, 3] = [0.2, 0.1, 0.04]
    a = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    rims = np.concatenate([np.c_[0.2 + 0.033 * np.cos(a), 0.1 + 0.033 * np.sin(a),
                                 np.full(120, z)] for z in (0.0, 0.09)])
    assert _record(rims, X).yaw_symmetry() == (True, ())
    assert _record(_box_edges((0.2, 0.1), (0.06, 0.03, 0.08)), X).yaw_symmetry() == \
        (False, (0.0, 180.0))
    assert _record(_box_edges((0.2, 0.1), (0.04, 0.04, 0.04)), X).yaw_symmetry() == \
        (False, (0.0, 90.0, 180.0, 270.0))


def test_transfer_grasp_meets_a_symmetric_object_from_the_side_that_worked():
    """A side grasp learned on a can standing at (0.2, 0.1), approaching it away from the base:
    after the can was put at (−0.1, 0.0) with an estimated yaw of 130° (any yaw fits a can), the
    transferred grasp still grips the can's axis at the same height and again approaches it away
    from the base; a box's grasp may only turn by 180°, and an object with no symmetry keeps
    X_WO · X_OG."""
    from oac_drake.cognition.knowledge import GraspRecord

    base = np.array([0.0, -0.45])
    X_WO_ref = np.eye(4)                                   # O = G at the grasp: approach +y
    X_WO_ref[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    X_WO_ref[:3, 3] = [0.2, 0.1, 0.045]
    a = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    rims = np.concatenate([np.c_[0.2 + 0.033 * np.cos(a), 0.1 + 0.033 * np.sin(a),
                                 np.full(120, z)] for z in (0.0, 0.09)])
    g = GraspRecord(np.eye(4), 4, 0.07, "reflex", 1, 1)
    can = _record(rims, X_WO_ref, [g])
    yaw = np.deg2rad(130.0)
    M = np.eye(4)                                          # the motion reference → new scene
    M[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    M[:3, 3] = np.r_[-0.1, 0.0, 0.0] - M[:3, :3] @ np.r_[0.2, 0.1, 0.0]
    X_WO = M @ X_WO_ref
    X = can.transfer_grasp(g, X_WO, base_xy=base)
    assert np.allclose(X[:3, 3], [-0.1, 0.0, 0.045], atol=1e-6)      # on the axis, same height
    radial = np.r_[-0.1, 0.0] - base
    cos_then = (X_WO_ref[:2, 2] @ (np.r_[0.2, 0.1] - base)) / np.linalg.norm(np.r_[0.2, 0.1]
                                                                              - base)
    cos_now = (X[:2, 2] @ radial) / np.linalg.norm(radial)
    assert abs(cos_now - cos_then) < 1e-6 and abs(X[2, 2]) < 1e-9       # same side, horizontal
    plain = X_WO @ g.X_OG
    assert not np.allclose(X, plain)                  # the plain transfer approaches elsewhere
    box = _record(_box_edges((0.2, 0.1), (0.06, 0.03, 0.08)), X_WO_ref, [g])
    Xb = box.transfer_grasp(g, X_WO, base_xy=base)
    d = plain[:3, :3] @ Xb[:3, :3].T                  # the turn (about W's z) between them
    turn = abs(np.degrees(np.arctan2(d[1, 0], d[0, 0])))
    assert min(turn, abs(turn - 180.0)) < 1e-6                          # 0° or 180° only
    none = can.transfer_grasp(g, X_WO, base_xy=base, symmetry=(False, (0.0,)))
    assert np.allclose(none, plain)


