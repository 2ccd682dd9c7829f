"""`oac-drake pose --model M --scene S` on 3D primitives: the pose of a moved object model is
recovered, the fitted pose model is saved, and reloading it gives the same pose."""

from __future__ import annotations

import json

import numpy as np

from oac_drake.cli import main
from oac_drake.modelio import read_header, save_primitives
from primitivekit import four_contour_object


def test_pose_command_recovers_X_WO_and_its_saved_model_gives_the_same(tmp_path):
    P = four_contour_object()
    c, s = np.cos(-1.1), np.sin(-1.1)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [0.5, 0.2, 0.1]
    save_primitives(tmp_path / "model_O.npz", P)
    save_primitives(tmp_path / "scene_W.npz", P.transformed(T, "W"))
    out, js = tmp_path / "o", tmp_path / "r.json"
    assert main(["pose", "--model", str(tmp_path / "model_O.npz"), "--scene",
                 str(tmp_path / "scene_W.npz"), "--levels", "1", "--particles", "64",
                 "--out", str(out), "--json", str(js), "--quiet"]) == 0
    r = json.loads(js.read_text())
    assert r["frames"]["from"] == "O" and r["frames"]["to"] == "W"
    M = np.array(r["pose"]["matrix"])
    assert np.linalg.norm(M[:3, 3] - T[:3, 3]) < 0.005
    ang = np.degrees(np.arccos(np.clip((np.trace(M[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1)))
    assert ang < 3.0
    w, x, y, z = r["pose"]["quaternion_wxyz"]
    assert r["pose"]["quaternion_xyzw"] == [x, y, z, w]
    assert read_header(out / "pose_model.npz")["kind"] == "pose_model"
    js2 = tmp_path / "r2.json"
    assert main(["pose", "--model", str(out / "pose_model.npz"), "--scene",
                 str(tmp_path / "scene_W.npz"), "--out", str(tmp_path / "o2"), "--json",
                 str(js2), "--quiet"]) == 0
    assert json.loads(js2.read_text())["pose"]["matrix"] == r["pose"]["matrix"]
