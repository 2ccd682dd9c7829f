"""Ground-truth evaluation of 3D primitives and the writers (PLY, overlays)."""

import numpy as np
import pytest
import trimesh

from oac_drake.errors import InputError
from oac_drake.perception.evaluation import SceneSurfaces, evaluate_primitives_3d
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
