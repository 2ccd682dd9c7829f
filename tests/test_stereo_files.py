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
