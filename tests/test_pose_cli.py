"""`oac-drake pose --model M --scene S` on 3D primitives: the pose of a moved object model is
recovered (paper A's model alone, and in 6-DoF on a born model), the fitted pose model is
saved, and reloading it gives the same pose."""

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
                 "--classes", "4", "--method", "model",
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


DATA = __import__("pathlib").Path(__file__).parent / "data"


def _model_to_mesh_mm(T, model_path, X_WB):
    """Median distance (mm) of the model's primitives moved by T to the block's true surface
    at X_WB (evaluation: symmetry-free, a cube's turns all land on its surface)."""
    import trimesh

    from oac_drake.modelio import load_primitives
    from oac_drake.objects import get_object, object_mesh

    P = load_primitives(model_path)
    m = object_mesh(get_object("block"))
    m.apply_transform(X_WB)
    Y = P.X @ T[:3, :3].T + T[:3, 3]
    return float(np.median(np.abs(trimesh.proximity.signed_distance(m, Y))) * 1000)


def test_pose_on_a_born_model_finds_the_object_re_placed_in_a_scenario(tmp_path, capsys):
    """Issue 24 item 4. A born model (58 primitives of the block in frame O = G at the grasp,
    from `oac-drake birth --scenario default`): with 4 codebook classes the fit fails with a
    clear message and a hint (before: no hint); with the defaults (codebook size chosen from
    the model, 6-DoF localisation) `pose` finds the block re-placed (moved and turned) in the
    default table of four objects given as a scenario: exit 0, and the moved model lies on the
    block's true surface (median distance <= 3 mm)."""
    born = DATA / "born_block_model_O.npz"
    rc = main(["pose", "--model", str(born), "--scene", "default", "--classes", "4",
               "--out", str(tmp_path / "a"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1 and "drop --classes" in err
    scn = tmp_path / "moved.yaml"
    scn.write_text(
        "seed: 0\nobjects:\n"
        "  - {name: block, model: block, position: [0.05, 0.02, 0.0], rpy_deg: [0, 0, 65]}\n"
        "  - {name: can, model: can, position: [0.16, 0.05, 0.0]}\n"
        "  - {name: box, model: box, position: [-0.17, 0.05, 0.0], rpy_deg: [0, 0, 90]}\n"
        "  - {name: mug, model: mug, position: [0.05, 0.16, 0.0], rpy_deg: [0, 0, -30]}\n")
    js = tmp_path / "r.json"
    assert main(["pose", "--model", str(born), "--scene", str(scn), "--out",
                 str(tmp_path / "b"), "--json", str(js), "--quiet"]) == 0
    r = json.loads(js.read_text())
    assert r["method"] == "6dof" and r["frames"] == {**r["frames"], "from": "O", "to": "W"}
    assert r["classes"] < 4 and r["inlier_fraction"] >= 0.3
    c, s = np.cos(np.radians(65)), np.sin(np.radians(65))
    X_WB = np.array([[c, -s, 0, 0.05], [s, c, 0, 0.02], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    assert _model_to_mesh_mm(np.array(r["pose"]["matrix"]), born, X_WB) <= 3.0
