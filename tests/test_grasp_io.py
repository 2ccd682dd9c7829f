"""Grasps out: position + quaternion in a stated order, frame id, width, quality; JSON, ROS YAML
and matrices; every format reads back to the same poses, and the orders are really Drake's
(wxyz) and ROS's / scipy's (xyzw)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from oac_drake.cli import main
from oac_drake.errors import DataError
from oac_drake.grasping.grasp_io import GraspSet, read_grasps, write_grasps


def _grasps(n=5, seed=0) -> GraspSet:
    rng = np.random.default_rng(seed)
    X = np.tile(np.eye(4), (n, 1, 1))
    X[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    X[:, :3, 3] = rng.normal(0, 0.2, (n, 3))
    return GraspSet(X, rng.uniform(0.01, 0.07, n), rng.uniform(0, 0.1, n), "table",
                    "epsilon", rng.uniform(0.01, 0.05, n), [{"strategy": "pinch"}] * n)


@pytest.mark.parametrize("fmt,order", [("json", "wxyz"), ("json", "xyzw"), ("ros-yaml", None),
                                       ("matrix-json", None)])
def test_every_format_reads_back_to_the_same_grasps(tmp_path, fmt, order):
    g = _grasps()
    p = write_grasps(tmp_path / "g", g, fmt, order)
    assert p.suffix == (".yaml" if fmt == "ros-yaml" else ".json")
    back = read_grasps(p)
    np.testing.assert_allclose(back.X, g.X, atol=1e-12)
    np.testing.assert_allclose(back.width, g.width)
    np.testing.assert_allclose(back.quality, g.quality)
    np.testing.assert_allclose(back.grasp_width, g.grasp_width)
    assert back.frame_id == "table" and back.extra[0]["strategy"] == "pinch"


def test_quaternion_orders_are_drakes_and_ros(tmp_path):
    from pydrake.math import RotationMatrix

    g = _grasps()
    doc = json.loads(write_grasps(tmp_path / "d.json", g, "json").read_text())
    assert doc["quaternion_order"] == "wxyz" and doc["frame_id"] == "table"
    assert doc["child_frame_id"] == "G" and "closing axis" in doc["gripper_frame"]
    for rec, X in zip(doc["grasps"], g.X):
        q = RotationMatrix(X[:3, :3]).ToQuaternion()           # Drake: (w, x, y, z)
        d = np.array([q.w(), q.x(), q.y(), q.z()])
        assert np.allclose(rec["quaternion"], d, atol=1e-9) or \
            np.allclose(rec["quaternion"], -d, atol=1e-9)
        np.testing.assert_allclose(rec["position"], X[:3, 3])
    ros = yaml.safe_load(write_grasps(tmp_path / "r.yaml", g, "ros-yaml").read_text())
    assert ros["quaternion_order"] == "xyzw"
    for item, X in zip(ros["grasps"], g.X):
        o = item["pose"]["pose"]["orientation"]
        s = Rotation.from_matrix(X[:3, :3]).as_quat()          # scipy: (x, y, z, w), like ROS
        v = np.array([o["x"], o["y"], o["z"], o["w"]])
        assert np.allclose(v, s, atol=1e-9) or np.allclose(v, -s, atol=1e-9)
        assert item["pose"]["header"]["frame_id"] == "table"


def test_grasps_command_converts_a_grasp_boxes_report(tmp_path):
    report = tmp_path / "gb.json"
    assert main(["grasp-boxes", "--object", "box", "--json", str(report)]) == 0
    hyps = json.loads(report.read_text())["hypotheses"]
    valid = [h for h in hyps if h["valid"]]
    assert valid
    out = tmp_path / "o"
    assert main(["grasps", str(report), "--format", "ros-yaml", "--valid-only", "--out",
                 str(out), "--quiet"]) == 0
    back = read_grasps(out / "grasps.yaml")
    assert len(back) == len(valid)
    np.testing.assert_allclose(back.X, np.array([h["X_WG"] for h in valid]), atol=1e-12)
    np.testing.assert_allclose(back.quality, [h["epsilon"] for h in valid])
    # nothing left to write: "ran but did not achieve" (3); a bad file: bad input (1)
    assert main(["grasps", str(report), "--top", "0", "--out", str(out), "--quiet"]) == 3
    (tmp_path / "x.json").write_text("{\"a\": 1}")
    assert main(["grasps", str(tmp_path / "x.json"), "--out", str(out)]) == 1
    with pytest.raises(DataError, match="not an oac-drake-grasps file"):
        read_grasps(tmp_path / "x.json")
