"""Real stereo input: OpenCV calibration files, ROS camera_info, distortion, and the round trip
scenario → stereo files → `oac-drake primitives --stereo` giving the same primitives."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from oac_drake.cli import main
from oac_drake.errors import DataError, InputError
from oac_drake.modelio import load_primitives
from oac_drake.perception.io import load_primitives_npz
from oac_drake.perception.stereo import extract_primitives_3d
from oac_drake.perception.stereo_files import (extract_primitives_from_files,
                                               load_stereo_calibration, read_depth,
                                               write_stereo_files)
from oac_drake.perception.synthetic import box_polygons, look_at_camera, render_polygons
from oac_drake.perception.types import StereoCalibration

BOXES = [((0.0, 0.0, 0.04), (0.08, 0.06, 0.08), 0.3, (200, 60, 60)),
         ((0.12, 0.05, 0.03), (0.05, 0.10, 0.06), -0.5, (60, 180, 80)),
         ((-0.10, -0.05, 0.05), (0.06, 0.06, 0.10), 0.9, (70, 90, 220))]
TABLE = np.array([[-0.4, -0.4, 0], [0.4, -0.4, 0], [0.4, 0.4, 0], [-0.4, 0.4, 0]], float)


def _scene():
    polys, cols, edges = [TABLE], [(120, 110, 100)], []
    for c, s, yaw, col in BOXES:
        faces = box_polygons(c, s, yaw)
        polys += faces
        cols += [tuple(int(v * f) for v in col) for f in (0.6, 1, 0.8, 0.9, 0.7, 0.75)]
        for f in faces:
            edges += [(f[i], f[(i + 1) % 4]) for i in range(4)]
    edges += [(TABLE[i], TABLE[(i + 1) % 4]) for i in range(4)]
    A = np.array([e[0] for e in edges])
    B = np.array([e[1] for e in edges])
    return polys, cols, A, B


def _seg_dist(X, A, B):
    """Distance of each point of X (N, d) to the nearest segment (A[k], B[k])."""
    AB = B - A
    t = np.clip(np.einsum("nkd,kd->nk", X[:, None] - A[None], AB) / np.sum(AB * AB, 1), 0, 1)
    return np.linalg.norm(X[:, None] - (A[None] + t[..., None] * AB[None]), axis=2).min(1)


def _distort(img, K, D):
    """The image a camera with distortion D would see: each distorted pixel samples the ideal
    (pinhole) image at its undistorted position."""
    h, w = img.shape[:2]
    uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    pts = np.stack([uu.ravel(), vv.ravel()], 1).reshape(-1, 1, 2)
    und = cv2.undistortPoints(pts, K, D, P=K).reshape(h, w, 2).astype(np.float32)
    return cv2.remap(img, und[..., 0], und[..., 1], cv2.INTER_LINEAR)


@pytest.fixture(scope="module")
def verged_rig():
    """A verged (toed-in) pair: R is not the identity, so R/T conventions are exercised."""
    target = (0.0, 0.0, 0.05)
    st = StereoCalibration(look_at_camera((-0.05, 0.55, 0.55), target, name="left"),
                           look_at_camera((0.05, 0.55, 0.55), target, name="right"))
    polys, cols, A, B = _scene()
    L = render_polygons(st.left, polys, cols)
    R = render_polygons(st.right, polys, cols)
    return st, L, R, A, B


def _quality(P, L2, cam, A, B):
    d3 = _seg_dist(P.X, A, B)
    ua, _ = cam.project(A)
    ub, _ = cam.project(B)
    d2 = _seg_dist(L2.x, ua, ub)
    return float(np.median(d3)), float(np.mean(d3 < 0.003)), float(np.median(d2))


def test_distorted_pair_is_undistorted_to_the_pinhole_truth(verged_rig, tmp_path):
    """With the distortion in stereo.yaml honoured, 3D primitives lie on the true box/table
    edges as well as those of the ideal pinhole pair; ignoring it (rectify none) they do not."""
    st, L, R, A, B = verged_rig
    D1 = np.array([-0.28, 0.09, 0.0008, -0.0006, 0.0])
    D2 = np.array([-0.22, 0.05, -0.0005, 0.0004, 0.0])
    write_stereo_files(tmp_path, _distort(L, st.left.K, D1), _distort(R, st.right.K, D2), st,
                       distortion=(D1, D2))
    rig = load_stereo_calibration(tmp_path / "stereo.yaml")
    np.testing.assert_allclose(rig.D1, D1)
    assert rig.distorted and rig.frame == "W"
    L0, _, P0 = extract_primitives_3d(L, R, st)
    med0, frac0, px0 = _quality(P0, L0, st.left, A, B)
    for mode in ("auto", "stereo"):
        L2, _, P2, pair = extract_primitives_from_files(tmp_path, rectify=mode)
        assert pair.mode == ("undistort" if mode == "auto" else "stereo")
        assert P2.frame == "W" and len(P2) > 0.6 * len(P0)
        med, frac, px = _quality(P2, L2, pair.stereo.left, A, B)
        assert med < 2.0e-3, (mode, med)
        assert frac > frac0 - 0.15, (mode, frac, frac0)
        if mode == "auto":   # 2D primitives on the true (undistorted) contours
            assert px < 0.5, px
    L3, _, P3, _ = extract_primitives_from_files(tmp_path, rectify="none")
    med_bad, frac_bad, _ = _quality(P3, L3, st.left, A, B)
    assert med_bad > 10e-3 and frac_bad < 0.5, (med_bad, frac_bad)


def test_scenario_round_trip_through_stereo_files_gives_the_same_primitives(tmp_path):
    """`primitives --scenario --save-stereo` then `--stereo DIR` (and --left/--right/--calib,
    and the ROS camera_info pair): the same 2D primitives (0.5 px) and 3D primitives (1 mm)."""
    a = tmp_path / "a"
    assert main(["primitives", "--scenario", "default", "--save-stereo", "--out", str(a),
                 "--repeat", "1", "--no-html", "--quiet"]) == 0
    s = a / "stereo"
    for f in ("left.png", "right.png", "stereo.yaml", "left.yaml", "right.yaml", "depth.png",
              "depth.npy", "depth.yaml"):
        assert (s / f).is_file(), f
    P0 = load_primitives(a / "primitives_3d_W.npz")
    L0 = load_primitives_npz(a / "primitives_2d_left.npz")
    runs = {"dir": ["--stereo", str(s)],
            "files": ["--left", str(s / "left.png"), "--right", str(s / "right.png"),
                      "--calib", str(s / "stereo.yaml")]}
    for name, src in runs.items():
        b = tmp_path / name
        js = tmp_path / f"{name}.json"
        assert main(["primitives", *src, "--out", str(b), "--repeat", "1", "--no-html",
                     "--json", str(js), "--quiet"]) == 0
        P1 = load_primitives(b / "primitives_3d_W.npz")
        L1 = load_primitives_npz(b / "primitives_2d_left.npz")
        assert len(P1) == len(P0) and len(L1) == len(L0)
        assert np.abs(L1.x - L0.x).max() <= 0.5
        assert np.abs(P1.X - P0.X).max() <= 1e-3
        rep = json.loads(js.read_text())
        assert rep["ok"] and rep["input"]["rectify"] == "none" and rep["input"]["frame"] == "W"
    # the ROS camera_info pair carries no world pose: same primitives, in the left camera frame
    L4, _, P4, pair = extract_primitives_from_files(s / "left.png", s / "right.png",
                                                    [s / "left.yaml", s / "right.yaml"])
    assert P4.frame == "L" and len(P4) == len(P0)
    X_WL = load_stereo_calibration(s / "stereo.yaml").X_WL
    np.testing.assert_allclose(P4.transformed(X_WL, "W").X, P0.X, atol=1e-6)
    # depth: 16-bit millimetres beside float metres
    d_png, d_npy = read_depth(s / "depth.png"), read_depth(s / "depth.npy")
    ok = np.isfinite(d_npy)
    assert ok.mean() > 0.5 and np.array_equal(ok, np.isfinite(d_png))
    assert np.abs(d_png[ok] - d_npy[ok]).max() <= 0.0005 + 1e-6


def test_opencv_sample_layout_two_files_and_rotation_vector(tmp_path):
    """OpenCV's stereo_calib sample writes intrinsics.yml (M1 D1 M2 D2) and extrinsics.yml
    (R T) with an OpenCV-4 header; both load, merged, with R as a matrix or a Rodrigues vector."""
    K = [[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]

    def mat(name, a):
        a = np.atleast_2d(np.asarray(a, float))
        return (f"{name}: !!opencv-matrix\n   rows: {a.shape[0]}\n   cols: {a.shape[1]}\n"
                f"   dt: d\n   data: [ {', '.join(repr(float(v)) for v in a.ravel())} ]\n")

    (tmp_path / "intrinsics.yml").write_text(
        "%YAML:1.0\n---\n" + mat("M1", K) + mat("D1", [[0.1, -0.05, 0, 0, 0]]) + mat("M2", K)
        + mat("D2", [[0.08, -0.02, 0, 0, 0]]) + "imageSize: [ 640, 480 ]\n")
    rvec = np.array([[0.0], [0.05], [0.0]])
    (tmp_path / "extrinsics.yml").write_text(
        "%YAML:1.0\n---\n" + mat("R", rvec) + mat("T", [[-0.12], [0.0], [0.001]]))
    rig = load_stereo_calibration(tmp_path / "intrinsics.yml", tmp_path / "extrinsics.yml")
    assert (rig.width, rig.height) == (640, 480) and rig.frame == "L"
    np.testing.assert_allclose(rig.R, cv2.Rodrigues(rvec)[0])
    np.testing.assert_allclose(rig.T, [-0.12, 0, 0.001])
    np.testing.assert_allclose(rig.D2[:2], [0.08, -0.02])
    # X_R = R X_L + T: the right camera centre in L is -Rᵀ T
    np.testing.assert_allclose(rig.X_LR[:3, 3], -rig.R.T @ rig.T)


def test_calibration_errors_name_the_file_and_the_entry(tmp_path):
    p = tmp_path / "stereo.yaml"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    fs.write("K1", np.eye(3))
    fs.write("K2", np.eye(3))
    fs.write("R", np.eye(3))
    fs.release()
    with pytest.raises(DataError, match=r"stereo\.yaml: missing T"):
        load_stereo_calibration(p)
    with pytest.raises(DataError, match=r"nope\.yaml: no such calibration file"):
        load_stereo_calibration(tmp_path / "nope.yaml")
    (tmp_path / "junk.yaml").write_text("this: [is not: closed\n")
    with pytest.raises(DataError, match=r"junk\.yaml"):
        load_stereo_calibration(tmp_path / "junk.yaml")
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    for k in ("K1", "K2", "R"):
        fs.write(k, np.eye(3))
    fs.write("T", np.array([[-0.1], [0.0], [0.0]]))
    fs.write("image_width", 64)
    fs.write("image_height", 48)
    fs.release()
    rig = load_stereo_calibration(p)
    with pytest.raises(InputError, match="for 64x48 images, the image is 32x32"):
        rig.size((32, 32, 3))


def test_primitives_command_bad_inputs_exit_1_with_the_input_named(tmp_path, capsys):
    assert main(["primitives", "--left", str(tmp_path / "l.png"), "--out", str(tmp_path)]) == 1
    assert "--right, --calib" in capsys.readouterr().err
    cv2.imwrite(str(tmp_path / "l.png"), np.zeros((48, 64, 3), np.uint8))
    assert main(["primitives", "--left", str(tmp_path / "l.png"), "--right",
                 str(tmp_path / "missing.png"), "--calib", str(tmp_path / "c.yaml"),
                 "--out", str(tmp_path / "o")]) == 1
    assert "c.yaml: no such calibration file" in capsys.readouterr().err
    assert main(["primitives", "--stereo", str(tmp_path / "nodir")]) == 1
    assert "nodir" in capsys.readouterr().err
    # a usage error (two sources) is argparse's exit code 2
    assert main(["primitives", "--scenario", "default", "--stereo", str(tmp_path)]) == 2


def _opencv_stereo_calibrate_file(path, st, D1=None, D2=None):
    """stereo.yaml as a user's script writes it after ``cv2.stereoCalibrate``: K1 D1 K2 D2 R T
    E F and ``imageSize`` written as ``np.array([w, h])`` (an ``!!opencv-nd-matrix``), no
    world pose."""
    from oac_drake.perception.stereo_files import rig_from_calibration

    rig = rig_from_calibration(st, D1, D2)
    T = rig.T.reshape(3, 1)
    tx = np.array([[0, -T[2, 0], T[1, 0]], [T[2, 0], 0, -T[0, 0]], [-T[1, 0], T[0, 0], 0]])
    E = tx @ rig.R
    F = np.linalg.inv(rig.K2).T @ E @ np.linalg.inv(rig.K1)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, v in (("K1", rig.K1), ("D1", rig.D1.reshape(1, -1)), ("K2", rig.K2),
                 ("D2", rig.D2.reshape(1, -1)), ("R", rig.R), ("T", T), ("E", E), ("F", F)):
        fs.write(k, v)
    fs.write("imageSize", np.array([st.left.width, st.left.height]))
    fs.release()
    assert "opencv-nd-matrix" in path.read_text()
    return rig


def test_image_size_written_as_a_numpy_array_is_read(verged_rig, tmp_path):
    """`fs.write("imageSize", np.array([w, h]))` (an nd-matrix node) is read with OpenCV's
    FileNode.mat(): the rig has the image size, no internal error."""
    st, *_ = verged_rig
    _opencv_stereo_calibrate_file(tmp_path / "stereo.yaml", st)
    rig = load_stereo_calibration(tmp_path / "stereo.yaml")
    assert (rig.width, rig.height) == (st.left.width, st.left.height)
    assert rig.frame == "L"
    assert isinstance(rig.extra["E"], np.ndarray) and rig.extra["E"].shape == (3, 3)


def test_own_pair_without_world_pose_writes_ply_and_html_in_the_left_camera_frame(verged_rig,
                                                                                   tmp_path):
    """README "your stereo head": `primitives --left --right --calib stereo.yaml` with an OpenCV
    stereoCalibrate file (no X_WL), with `--calib left.yaml --calib right.yaml` (ROS) and with
    `--stereo DIR` holding only ROS files: exit 0 with the Meshcat page (no --no-html),
    primitives_3d_L.ply/.npz in the left camera frame L, lying on the true edges."""
    from oac_drake.perception.io import load_primitives_ply
    from oac_drake.perception.stereo_files import write_camera_info_yaml, _rectified_pair

    st, L, R, A, B = verged_rig
    d = tmp_path / "pair"
    d.mkdir()
    cv2.imwrite(str(d / "L.png"), L[:, :, ::-1])
    cv2.imwrite(str(d / "R.png"), R[:, :, ::-1])
    rig = _opencv_stereo_calibrate_file(d / "stereo.yaml", st)
    w, h = st.left.width, st.left.height
    R1, R2, P1, P2 = _rectified_pair(rig, (w, h))
    ros = tmp_path / "ros"
    ros.mkdir()
    write_camera_info_yaml(ros / "left.yaml", rig.K1, rig.D1, w, h, R1, P1, "left")
    write_camera_info_yaml(ros / "right.yaml", rig.K2, rig.D2, w, h, R2, P2, "right")
    for f in ("L.png", "R.png"):
        (ros / ("left.png" if f == "L.png" else "right.png")).write_bytes((d / f).read_bytes())
    X_WL = st.left.X_WC
    A_L = (A - X_WL[:3, 3]) @ X_WL[:3, :3]
    B_L = (B - X_WL[:3, 3]) @ X_WL[:3, :3]
    runs = {"opencv": ["--left", str(d / "L.png"), "--right", str(d / "R.png"), "--calib",
                       str(d / "stereo.yaml")],
            "ros": ["--left", str(d / "L.png"), "--right", str(d / "R.png"), "--calib",
                    str(ros / "left.yaml"), "--calib", str(ros / "right.yaml")],
            "ros dir": ["--stereo", str(ros)]}
    for name, src in runs.items():
        out = tmp_path / name.replace(" ", "_")
        js = tmp_path / f"{name}.json"
        rc = main(["primitives", *src, "--out", str(out), "--repeat", "1", "--json", str(js),
                   "--quiet"])
        assert rc == 0, name
        rep = json.loads(js.read_text())
        assert rep["input"]["frame"] == "L", name
        assert {"primitives_3d_L.ply", "primitives_3d_L.npz", "primitives_3d.html"} <= \
            set(rep["files"]), (name, rep["files"])
        html = (out / "primitives_3d.html").read_text()
        assert len(html) > 10_000 and "primitives" in html
        P = load_primitives_ply(out / "primitives_3d_L.ply")
        assert P.frame == "L" and len(P) == rep["num_primitives_3d"] > 50, name
        assert float(np.median(_seg_dist(P.X, A_L, B_L))) < 2.0e-3, name


def test_draw_primitives_3d_in_a_camera_frame_needs_its_pose():
    """Meshcat drawing of primitives not in W: refused without the frame's pose (a clear
    error), drawn with it."""
    from pydrake.geometry import Meshcat

    from oac_drake.perception.types import Primitives3D
    from oac_drake.systems.stereo_primitives import draw_primitives_3d

    rng = np.random.default_rng(0)
    n = 20
    P = Primitives3D(rng.normal(0, 0.1, (n, 3)) + [0, 0, 0.8], rng.normal(size=(n, 3)),
                     np.zeros(n), rng.uniform(0, 1, (n, 3, 3)), np.ones(n), np.full(n, 0.01),
                     "L")
    mc = Meshcat()
    with pytest.raises(InputError, match="X_WF"):
        draw_primitives_3d(mc, P)
    assert draw_primitives_3d(mc, P, X_WF=np.eye(4)) >= 1
