"""Ground-truth evaluation of 3D primitives and the writers (PLY, overlays)."""

import numpy as np
import pytest
import trimesh

from oac_drake.errors import InputError
from oac_drake.perception.evaluation import (FeatureEdges, SceneSurfaces,
                                             evaluate_feature_edges, evaluate_primitives_3d,
                                             true_feature_edges)
from oac_drake.perception.io import draw_primitives_2d, save_primitives_ply
from oac_drake.perception.types import Primitives2D, Primitives3D


def _p3(X, D):
    n = len(X)
    return Primitives3D(np.asarray(X, float), np.asarray(D, float), np.zeros(n),
                        np.full((n, 3, 3), 0.5), np.ones(n), np.full(n, 0.006))


def test_errors_against_a_known_box():
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))          # faces at ±0.05
    S = SceneSurfaces([box])
    # on the top front edge (y=-0.05, z=0.05) along x, 2 mm outside the top face, along z
    P = _p3([[0.0, -0.05, 0.05], [0.01, 0.0, 0.052], [0.0, 0.0, 0.07]],
            [[1, 0, 0], [0, 0, 1], [1, 0, 0]])
    ev = evaluate_primitives_3d(P, S)
    np.testing.assert_allclose(ev["position_error_m"], [0.0, 0.002, 0.02], atol=1e-9)
    a = ev["orientation_error_deg"]
    assert a[0] == pytest.approx(0.0, abs=1e-6)      # along the true edge
    assert a[1] == pytest.approx(90.0, abs=1e-6)     # across the top face's tangent plane
    assert a[2] == pytest.approx(0.0, abs=1e-6)      # in the tangent plane, no edge near
    assert ev["fraction_within_5mm"] == pytest.approx(2 / 3)
    assert ev["fraction_on_feature_edges"] == pytest.approx(1 / 3)
    empty = evaluate_primitives_3d(Primitives3D.empty(), S)
    assert empty["num"] == 0 and empty["fraction_within_5mm"] == 0.0
    with pytest.raises(InputError):
        SceneSurfaces([])
    with pytest.raises(InputError, match="W"):
        evaluate_primitives_3d(P.transformed(np.eye(4), "O"), S)


def _camera(p_W, look_at=(0.0, 0.0, 0.0)):
    """A 640x480 pinhole camera at p_W looking at look_at (x right, y down, z forward)."""
    from oac_drake.perception.types import CameraCalibration

    p = np.asarray(p_W, float)
    z = np.asarray(look_at, float) - p
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x, y, z])
    X[:3, 3] = p
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    return CameraCalibration(K=K, X_WC=X, width=640, height=480)


def test_true_feature_edges_are_creases_and_silhouettes():
    """A box's true edges are its 12 creases (no silhouette beyond them); a smooth cylinder
    seen from +x has no crease on its side but silhouettes where its side turns away from the
    camera (y = ±r), and its rims as creases."""
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    fe = true_feature_edges([box], camera_W=(1.0, 0.2, 0.3))
    assert np.allclose(np.sort(np.abs(fe.points), axis=1)[:, 1:], 0.05, atol=1e-9)
    cyl = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=64)
    fe = true_feature_edges([cyl], camera_W=(2.0, 0.0, 0.0))
    sil = fe.points[fe.kinds == FeatureEdges.SILHOUETTE]
    side = sil[np.abs(sil[:, 2]) < 0.09]
    assert len(side) > 100
    assert np.allclose(np.abs(side[:, 1]), 0.05, atol=0.003) and np.abs(side[:, 0]).max() < 0.006
    side_dirs = fe.dirs[fe.kinds == FeatureEdges.SILHOUETTE][np.abs(sil[:, 2]) < 0.09]
    assert np.allclose(np.abs(side_dirs[:, 2]), 1.0, atol=1e-6)     # along the axis
    crease = fe.points[fe.kinds == FeatureEdges.CREASE]
    assert np.allclose(np.abs(crease[:, 2]), 0.1, atol=1e-9)      # only the two rims


def test_true_edge_figures_tell_edges_from_faces():
    """Primitives on a box's front edges are within 5 mm of a true edge with 0° orientation
    error; primitives in the middle of a face are on the surface (0 mm to the nearest surface)
    but not on an edge — the nearest-surface figure cannot see the difference. Recall counts
    only edges the camera sees: the box's hidden back edges are not visible."""
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    cam = _camera((0.0, -0.6, 0.3))
    on_edge = _p3([[0.0, -0.05, 0.05], [0.02, -0.05, 0.05]], [[1, 0, 0], [-1, 0, 0]])
    on_face = _p3([[0.0, -0.05, 0.0], [0.01, 0.0, 0.05]], [[1, 0, 0], [1, 0, 0]])
    a = evaluate_feature_edges(on_edge, [box], cam)
    b = evaluate_feature_edges(on_face, [box], cam)
    assert a["fraction_within_5mm_of_true_edge"] == 1.0
    assert a["median_true_edge_orientation_error_deg"] == pytest.approx(0.0, abs=1e-6)
    assert b["fraction_within_5mm_of_true_edge"] == 0.0
    assert evaluate_primitives_3d(on_face, SceneSurfaces([box]))["fraction_within_5mm"] == 1.0
    assert 0 < a["visible_edge_recall"] < 0.2          # two points cover little of the edges
    assert a["num_visible_edge_samples"] > 0
    from oac_drake.perception.evaluation import _visible

    vis = _visible([box], cam.X_WC[:3, 3], np.array([[0.0, -0.05, 0.05], [0.0, 0.05, -0.05]]))
    assert vis.tolist() == [True, False]               # front top edge seen, back bottom hidden
    with pytest.raises(InputError, match="W"):
        evaluate_feature_edges(on_edge.transformed(np.eye(4), "O"), [box], cam)


def test_ply_and_overlay(tmp_path):
    P = _p3([[0, 0, 0], [0.1, 0, 0]], [[1, 0, 0], [0, 1, 0]])
    path = save_primitives_ply(tmp_path / "p.ply", P, segments=True)
    text = path.read_text().splitlines()
    assert "element vertex 4" in text and "element edge 2" in text
    assert text[-1] == "2 3"
    first = [float(v) for v in text[text.index("end_header") + 1].split()[:3]]
    np.testing.assert_allclose(first, [-0.003, 0, 0], atol=1e-6)
    img = np.zeros((40, 50, 3), np.uint8)
    P2 = Primitives2D(np.array([[10.0, 10.0]]), np.array([0.3]), np.zeros(1),
                      np.ones((1, 3, 3)), np.zeros((1, 2)), np.array([5.0]), np.ones(1))
    ov = draw_primitives_2d(img, P2, scale=2, highlight=np.array([True]))
    assert ov.shape == (80, 100, 3) and ov.max() > 0
    with pytest.raises(InputError):
        save_primitives_ply(tmp_path / "x.ply", P2)


def test_npz_roundtrip(tmp_path):
    from oac_drake.errors import DataError
    from oac_drake.perception.io import load_primitives_npz, save_primitives_npz
    P = _p3([[0, 0, 0], [0.1, 0, 0]], [[1, 0, 0], [0, 1, 0]]).transformed(np.eye(4), "O")
    Q = load_primitives_npz(save_primitives_npz(tmp_path / "p.npz", P))
    assert Q.frame == "O"
    np.testing.assert_array_equal(Q.X, P.X)
    P2 = Primitives2D(np.array([[10.0, 10.0]]), np.array([0.3]), np.zeros(1),
                      np.ones((1, 3, 3)), np.zeros((1, 2)), np.array([5.0]), np.ones(1))
    Q2 = load_primitives_npz(save_primitives_npz(tmp_path / "q.npz", P2))
    np.testing.assert_array_equal(Q2.theta, P2.theta)
    with pytest.raises(DataError):
        load_primitives_npz(tmp_path / "missing.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(DataError):
        load_primitives_npz(tmp_path / "bad.npz")
