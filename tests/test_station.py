"""Station, scenarios, models and the station episode (issue: the simulated station)."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from oac_drake import gripper as pg70
from oac_drake.errors import IkError, ScenarioError
from oac_drake.objects import BUILTIN_OBJECTS, object_mesh
from oac_drake.scenario import list_scenarios, load_scenario, scenario_from_string

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def station():
    from oac_drake.station import Station

    return Station(load_scenario("default"))


def test_no_remote_packages_anywhere():
    remote = "package://" + "drake" + "_models"   # downloaded at run time: fails offline
    for p in (REPO / "oac_drake").rglob("*"):
        if p.is_file() and p.suffix in {".sdf", ".urdf", ".py", ".yaml", ".xml"}:
            assert remote not in p.read_text(), p


@pytest.mark.parametrize("path", list_scenarios(), ids=lambda p: p.name)
def test_every_scenario_loads_and_builds(path):
    from oac_drake.station import Station

    sc = load_scenario(path)
    st = Station(sc, cameras=False)
    assert set(st.object_names) == {o.name for o in sc.objects}
    st.advance(0.2)
    for name in st.object_names:  # nothing explodes or falls through the table
        assert -0.005 < st.X_WO(name)[2, 3] < 0.3


def test_shipped_scenarios_match_the_paper_scenes():
    assert len(load_scenario("simple_plane").objects) == 1
    assert len(load_scenario("complex_clutter").objects) >= 6
    assert 2 <= len(load_scenario("default").objects) <= 6


def test_objects_rest_stably_on_the_table():
    from oac_drake.station import Station

    y = "objects:\n" + "".join(
        f"  - {{name: {n}, model: {n}, position: [{-0.5 + 0.095 * i:.3f}, {0.1 if i % 2 else -0.1}, 0.0]}}\n"
        for i, n in enumerate(BUILTIN_OBJECTS))
    st = Station(scenario_from_string(y), cameras=False)
    X0 = {n: st.X_WO(n) for n in st.object_names}
    st.advance(1.0)
    for n in st.object_names:
        X = st.X_WO(n)
        assert np.linalg.norm(X[:3, 3] - X0[n][:3, 3]) < 0.003, n
        assert X[:3, 2] @ X0[n][:3, 2] > np.cos(np.deg2rad(2)), n


def test_built_in_catalogue():
    assert len(BUILTIN_OBJECTS) >= 10
    colors = {tuple(np.round(o.parts[0].color, 2)) for o in BUILTIN_OBJECTS.values()}
    assert len(colors) >= 9  # distinct main colours
    for o in BUILTIN_OBJECTS.values():
        m = object_mesh(o)
        assert m.area > 0 and abs(m.bounds[0][2]) < 1e-6, o.name  # bottom face at z = 0 in O


def test_cameras_render_table_and_objects(station):
    left, right = station.render_stereo()
    assert left.shape == (480, 640, 3) and left.dtype == np.uint8
    for img in (left, right):
        assert img.std() > 10
        red = (img[..., 0] > 150) & (img[..., 1] < 60) & (img[..., 2] < 60)   # the red box
        blue = (img[..., 2] > 120) & (img[..., 0] < 60)                        # the blue can
        assert red.sum() > 200 and blue.sum() > 200
    assert not np.array_equal(left, right)  # two different viewpoints
    cal = station.stereo_calibration
    assert abs(cal.baseline - 0.1) < 1e-9
    # the red box's centre projects where the red pixels are (calibration is consistent)
    p = station.X_WO("box")[:3, 3] + [0, 0, 0.07]
    uv, z = cal.left.project(p[None])
    ys, xs = np.nonzero((left[..., 0] > 150) & (left[..., 1] < 60) & (left[..., 2] < 60))
    assert abs(uv[0, 0] - xs.mean()) < 25 and abs(uv[0, 1] - ys.mean()) < 25
    assert 0.5 < z[0] < 1.1


def test_depth_of_known_object_matches_its_pose(station):
    depth = station.render_depth()
    cal = station.rgbd_calibration
    X = station.X_WO("block")
    top = X[:3, :3] @ np.array([0, 0, 0.05]) + X[:3, 3]   # centre of the block's top face
    uv, z = cal.project(top[None])
    u, v = np.round(uv[0]).astype(int)
    assert abs(float(depth[v, u]) - z[0]) < 0.005
    xyz, rgb = station.point_cloud_W()
    assert len(xyz) > 1000 and rgb.shape == xyz.shape
    near = np.linalg.norm(xyz - top, axis=1) < 0.01
    assert near.sum() > 5


def test_ik_reaches_and_refuses(station):
    from oac_drake.station import grasp_pose_top_down

    X = grasp_pose_top_down([0.05, 0.05, 0.2], [1, 0, 0])
    q = station.solve_ik(X)
    err = np.linalg.norm(station._ik.fk(q).translation() - X[:3, 3])
    assert err < 0.002
    lo, hi = np.deg2rad([-160, -127.5, -142.5, -270, -121, -270]), np.deg2rad([160, 127.5, 142.5, 270, 132, 270])
    assert np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6)
    with pytest.raises(IkError, match="out of reach"):
        station.solve_ik(grasp_pose_top_down([0.0, 1.2, 0.2], [1, 0, 0]))
    with pytest.raises(IkError):  # inside the table
        station.solve_ik(grasp_pose_top_down([0.05, 0.05, -0.05], [1, 0, 0]))


def test_grasp_box_width_and_lift():
    from oac_drake.station import Station
    from oac_drake.station_episode import top_down_grasp_for

    sc = scenario_from_string("objects:\n  - {name: block, model: block, position: [0.02, 0.0, 0.0], "
                              "rpy_deg: [0, 0, 30]}\n")
    st = Station(sc, cameras=False)
    X_pre, X_grasp, width = top_down_grasp_for(st, "block")
    assert abs(width - 0.05) < 1e-6
    st.move_to(X_pre)
    st.open_gripper()
    st.move_linear(X_grasp)
    closed = st.close_gripper()
    assert abs(closed - 0.05) < 0.003
    z0 = st.X_WO("block")[2, 3]
    st.lift(0.1)
    assert st.X_WO("block")[2, 3] - z0 > 0.085
    assert abs(st.gripper_width() - 0.05) < 0.003  # still holding


def test_closing_on_nothing_closes_fully():
    from oac_drake.station import Station

    st = Station(scenario_from_string("objects: []"), cameras=False)
    assert abs(st.open_gripper() - pg70.MAX_OPENING) < 0.002
    assert st.close_gripper() < 0.001


def test_user_mesh_relative_to_yaml(tmp_path):
    import trimesh

    from oac_drake.station import Station

    (tmp_path / "parts").mkdir()
    trimesh.creation.box(extents=[40, 40, 30]).apply_translation([0, 0, 15]).export(
        tmp_path / "parts" / "brick.obj", include_normals=True)
    f = tmp_path / "s.yaml"
    f.write_text("objects:\n  - {name: brick, mesh: parts/brick.obj, scale: 0.001, "
                 "color: [0.2, 0.4, 0.9], mass: 0.1}\n  - {name: can, model: can}\n")
    sc = load_scenario(f)
    assert Path(sc.objects[0].mesh).is_absolute()
    st = Station(sc, cameras=False)
    st.advance(0.3)
    assert abs(st.X_WO("brick")[2, 3]) < 0.003   # placed on the table at a free spot
    d = np.linalg.norm(st.X_WO("brick")[:2, 3] - st.X_WO("can")[:2, 3])
    assert d > 0.05


@pytest.mark.parametrize("text, match", [
    ("objects:\n  - {name: a, model: cup}", r"objects\[0\]\.model: unknown built-in object 'cup'"),
    ("objects:\n  - {name: a, model: box, scale: big}", r"objects\[0\]\.scale: expected a number"),
    ("objects:\n  - {name: a, mesh: missing.obj}", r"objects\[0\]\.mesh: mesh file .* does not exist"),
    ("objects:\n  - {name: a, model: box, position: [1, 2]}", r"objects\[0\]\.position: expected a list of 3"),
    ("objects:\n  - {name: a, model: box, colour: [1, 0, 0]}", r"objects\[0\]\.colour: unknown field"),
    ("objects:\n  - {name: a}", r"give exactly one of 'model'"),
    ("objects: 3", r"objects: expected a list"),
    ("time_step: fast", r"time_step: expected a number"),
    ("stereo: {camera: {width: wide}}", r"stereo\.camera\.width: expected an integer"),
    ("objects: [{name: a, model: box}, {name: a, model: can}]", r"duplicate object name"),
    ("objects: [{name: arm, model: box}]", r"reserved"),
])
def test_bad_scenarios_name_file_and_field(text, match):
    from oac_drake.station import Station

    with pytest.raises(ScenarioError, match=match) as e:
        Station(scenario_from_string(text, source="bad.yaml"), cameras=False)
    assert "bad.yaml" in str(e.value)


def test_missing_scenario_file():
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario("/nonexistent/scenario.yaml")


def test_minimal_scenario_has_defaults():
    sc = scenario_from_string("objects:\n  - {name: b, model: block}\n")
    assert sc.time_step > 0 and sc.stereo.baseline == pytest.approx(0.1)


def test_station_command_writes_outputs(tmp_path):
    from oac_drake.cli import main

    out = tmp_path / "st"
    assert main(["station", "--scenario", "default", "--out", str(out), "--quiet"]) == 0
    for f in ("left.png", "right.png", "depth.npy", "meshcat.html", "station.json"):
        assert (out / f).is_file(), f
    r = json.loads((out / "station.json").read_text())
    for k in ("sim_seconds", "wall_seconds", "realtime_factor", "gripper_width_m",
              "ik_position_error_m", "lifted"):
        assert k in r
    assert r["lifted"] is True and r["ik_position_error_m"] < 0.002
    w = np.array(r["gripper_width_m"]["width"])
    assert w.max() > 0.065 and abs(w[-1] - r["object_width_m"]) < 0.003
    depth = np.load(out / "depth.npy")
    assert depth.ndim == 2 and np.isfinite(depth).mean() > 0.5
    # the Meshcat page renders the scene in headless chromium
    from oac_drake.browser import find_chromium, screenshot

    if find_chromium() is None:
        pytest.fail("chromium is not installed (.ci/run installs it)")
    png = screenshot(out / "meshcat.html", tmp_path / "shot.png", width=800, height=600)
    import cv2

    img = cv2.imread(str(png))
    assert img is not None and img.std() > 15
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    orange = (hsv[..., 0] > 5) & (hsv[..., 0] < 25) & (hsv[..., 1] > 120) & (hsv[..., 2] > 120)
    assert orange.sum() > 500   # the orange arm is drawn


def test_bad_scenario_via_cli(tmp_path, capsys):
    from oac_drake.cli import main

    f = tmp_path / "bad.yaml"
    f.write_text("objects:\n  - {name: a, model: teapot}\n")
    assert main(["station", "--scenario", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "teapot" in err and "Traceback" not in err


def test_notebook_01_station(notebook_runner):
    notebook_runner("01_station.ipynb")


def test_station_leaf_systems_with_fixed_inputs():
    from pydrake.math import RigidTransform, RollPitchYaw

    from oac_drake.station import GripperCommandSource, GripperPose, JawWidth, look_at

    jw = JawWidth()
    ctx = jw.CreateDefaultContext()
    jw.get_input_port(0).FixValue(ctx, [0.012, 0.018, 0.0, 0.0])
    assert jw.get_output_port().Eval(ctx)[0] == pytest.approx(0.030)
    gc = GripperCommandSource(0.07)
    ctx = gc.CreateDefaultContext()
    gc.set_width(ctx, 0.1)  # clipped to the PG 70's opening
    assert np.allclose(gc.get_output_port().Eval(ctx), [0.035, 0.035, 0, 0])
    X_BG = RigidTransform([0, 0, 0.14])
    gp = GripperPose(1, X_BG)
    ctx = gp.CreateDefaultContext()
    X_WB = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.1, 0.2, 0.3])
    gp.get_input_port(0).FixValue(ctx, [RigidTransform(), X_WB])
    assert np.allclose(gp.get_output_port().Eval(ctx).GetAsMatrix4(), (X_WB @ X_BG).GetAsMatrix4())
    X = look_at([0, 1, 1], [0, 0, 0])
    assert np.allclose(X[:3, 2], np.array([0, -1, -1]) / np.sqrt(2))   # +z looks at the target
    assert X[:3, 1] @ [0, 0, 1] < 0                                      # +y points down


def test_run_command_runs_the_birth_pipeline(tmp_path, capsys):
    """The README's main job: `oac-drake run` on the default scenario, and it says what it ran."""
    from oac_drake.cli import main

    out = tmp_path / "run"
    assert main(["run", "--out", str(out), "--quiet"]) == 0
    said = capsys.readouterr().out
    assert "birth-of-the-object" in said and "default.yaml" in said
    r = json.loads((out / "birth.json").read_text())
    assert isinstance(r["born"], bool) and len(r["attempts"]) >= 1
    assert (out / "model.ply").is_file()
