"""MvbbPlanner LeafSystem, the Drake physics trial and the mvbb / grasp-boxes commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oac_drake.cli import main
from oac_drake.grasping.shapes import box_points, object_surface_points, two_boxes_points


def test_mvbb_planner_from_point_cloud_port():
    from pydrake.common.value import AbstractValue
    from pydrake.perception import PointCloud

    from oac_drake.systems.mvbb_planner import MvbbPlanner

    pts = object_surface_points("block", 800, seed=1)
    table = np.c_[np.random.default_rng(0).uniform(-0.2, 0.2, (300, 2)), np.zeros(300)]
    cloud = np.vstack([pts + [0.1, 0.0, 0.0], table])  # the table points must be dropped
    pc = PointCloud(len(cloud))
    pc.mutable_xyzs()[:] = cloud.T.astype(np.float32)
    planner = MvbbPlanner()
    ctx = planner.CreateDefaultContext()
    planner.GetInputPort("point_cloud_W").FixValue(ctx, AbstractValue.Make(pc))
    tree = planner.GetOutputPort("box_tree_W").Eval(ctx)
    hyps = planner.GetOutputPort("box_grasps_W").Eval(ctx)
    assert tree.num_leaves == 1
    # the block's points within 4 mm of the table are dropped with the table
    assert np.sort(tree.root.extent) == pytest.approx([0.046, 0.05, 0.05], abs=2e-3)
    assert tree.root.center[:2] == pytest.approx([0.1, 0.0], abs=2e-3)
    assert hyps.valid.sum() > 0 and hyps.epsilon[0] > 0
    # the best grasp closes on the block: grasp centre inside the box footprint
    assert np.linalg.norm(hyps.X_WG[0][:2, 3] - [0.1, 0.0]) < 0.03
    X = planner.GetOutputPort("best_grasp_X_WG").Eval(ctx)
    assert np.allclose(X.GetAsMatrix4(), hyps.X_WG[0])
    assert planner.GetOutputPort("best_grasp_opening").Eval(ctx)[0] == pytest.approx(
        hyps.opening[0])


def test_mvbb_planner_empty_cloud_gives_empty_outputs():
    from pydrake.common.value import AbstractValue
    from pydrake.perception import PointCloud

    from oac_drake.systems.mvbb_planner import MvbbPlanner

    planner = MvbbPlanner()
    ctx = planner.CreateDefaultContext()
    planner.GetInputPort("point_cloud_W").FixValue(ctx, AbstractValue.Make(PointCloud(0)))
    assert planner.GetOutputPort("box_tree_W").Eval(ctx).num_nodes == 0
    assert len(planner.GetOutputPort("box_grasps_W").Eval(ctx)) == 0


def test_physics_top_grasp_of_block_succeeds_and_air_grasp_fails():
    from oac_drake.station.grasp_physics import simulate_grasp

    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach straight down, close along -y
    X[:3, 3] = [0.0, 0.0, 0.03]
    r = simulate_grasp("block", X, opening=0.07)
    assert r.success, r
    assert r.lift_achieved > 0.08
    assert 0.035 < r.final_width < 0.052  # the 5 cm block between the pads (compliant)
    X[:3, 3] = [0.15, 0.0, 0.03]  # next to the block
    r = simulate_grasp("block", X, opening=0.07)
    assert not r.success and r.final_width < 0.002


def test_mvbb_command_json(tmp_path):
    pts = two_boxes_points(400)
    f = tmp_path / "two.xyz"
    np.savetxt(f, pts)
    out = tmp_path / "o.json"
    assert main(["mvbb", str(f), "--gain", "0.9", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["num_points"] == 400 and d["seconds"] > 0
    assert len(d["leaves"]) == 2
    for b in [d["root"], *d["leaves"]]:
        assert set(b) >= {"center", "rotation", "extent", "num_points"}
        R = np.array(b["rotation"])
        assert R.shape == (3, 3) and np.allclose(R.T @ R, np.eye(3), atol=1e-9)
        loc = np.abs((pts - b["center"]) @ R)
        if b is d["root"]:
            assert np.all(loc <= np.array(b["extent"]) / 2 + 1e-9)
    assert sum(b["num_points"] for b in d["leaves"]) == 400
    assert main(["mvbb", str(f), "--gain", "0", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["leaves"] == [json.loads(out.read_text())["root"]]


def test_mvbb_command_errors(tmp_path, capsys):
    assert main(["mvbb", str(tmp_path / "none.ply")]) == 1
    assert "no such file" in capsys.readouterr().err
    f = tmp_path / "p.npy"
    np.save(f, box_points(n=100))
    assert main(["grasp-boxes", str(f), "--simulate"]) == 1
    assert "--object" in capsys.readouterr().err


def test_grasp_boxes_command(tmp_path):
    out = tmp_path / "g.json"
    assert main(["grasp-boxes", "--object", "block", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    h = d["hypotheses"]
    assert len(h) == 24 and any(x["valid"] for x in h)
    assert h[0]["valid"] and h[0]["epsilon"] > 0


def test_mvbb_planner_on_the_station_rgbd_cloud():
    """The station's RGBD point cloud of a can, cropped to a region of interest."""
    from pydrake.common.value import AbstractValue

    from oac_drake.grasping.mvbb_pipeline import MvbbParams
    from oac_drake.scenario import scenario_from_string
    from oac_drake.station.snapshot import station_snapshot
    from oac_drake.systems.mvbb_planner import MvbbPlanner

    sc = scenario_from_string("seed: 0\nobjects:\n"
                              "  - {name: can, model: can, position: [0.05, 0.0, 0.0]}\n")
    snap = station_snapshot(sc, settle=0.0)
    cloud = snap.station.GetOutputPort("rgbd.point_cloud_W").Eval(snap.context)
    c = snap.ground_truth().X_WO(snap.context, "can")[:3, 3]
    planner = MvbbPlanner(MvbbParams(gain=0.9, min_points=20, samples=300,
                                     roi_min=tuple(c - [0.08, 0.08, 0.01]),
                                     roi_max=tuple(c + [0.08, 0.08, 0.3])))
    ctx = planner.CreateDefaultContext()
    planner.GetInputPort("point_cloud_W").FixValue(ctx, AbstractValue.Make(cloud))
    tree = planner.GetOutputPort("box_tree_W").Eval(ctx)
    hyps = planner.GetOutputPort("box_grasps_W").Eval(ctx)
    assert max(tree.root.extent) == pytest.approx(0.10, abs=0.01)  # the can's height
    assert np.linalg.norm(tree.root.center[:2] - c[:2]) < 0.03
    assert hyps.valid.any() and hyps.epsilon[0] > 0
    assert np.linalg.norm(hyps.X_WG[0][:2, 3] - c[:2]) < 0.04


def test_grasp_boxes_simulate_and_mvbb_html(tmp_path):
    out = tmp_path / "g.json"
    assert main(["grasp-boxes", "--object", "block", "--simulate", "--max-sim", "1",
                 "--json", str(out)]) == 0
    h = json.loads(out.read_text())["hypotheses"]
    assert h[0]["physics"]["success"] is True
    assert "physics" not in h[1]
    f = tmp_path / "b.npy"
    np.save(f, box_points(n=200))
    html = tmp_path / "b.html"
    assert main(["mvbb", str(f), "--html", str(html)]) == 0
    assert html.stat().st_size > 10000 and "meshcat" in html.read_text()[:5000].lower()


def test_mvbb_planner_from_primitives():
    from pydrake.common.value import AbstractValue

    from oac_drake.perception.types import Primitives3D
    from oac_drake.systems.mvbb_planner import MvbbPlanner

    X = two_boxes_points(400) + [0.0, 0.0, 0.05]
    n = len(X)
    P = Primitives3D(X=X, direction=np.tile([1.0, 0, 0], (n, 1)), phase=np.zeros(n),
                     color=np.zeros((n, 3, 3)), confidence=np.ones(n), length=np.full(n, 0.005))
    planner = MvbbPlanner(source="primitives")
    ctx = planner.CreateDefaultContext()
    planner.GetInputPort("primitives_3d_W").FixValue(ctx, AbstractValue.Make(P))
    assert planner.GetOutputPort("box_tree_W").Eval(ctx).num_leaves == 2
    with pytest.raises(ValueError):
        MvbbPlanner(source="stereo")
