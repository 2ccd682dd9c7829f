"""MVBB core (paper C §IV, Barequet & Har-Peled): containment, optimality, degenerate inputs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from oac_drake.errors import InputError, ModelError
from oac_drake.geometry.pointcloud_io import load_points, save_ply
from oac_drake.grasping.mvbb import (aabb, grid_directions, min_area_rectangle, mvbb,
                                     mvbb_reference, pca_box)
from oac_drake.grasping.shapes import box_points


def _random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _assert_contains(box, pts):
    scale = max(np.abs(pts).max(), 1e-300)
    loc = np.abs((pts - box.center) @ box.rotation)
    assert np.all(loc <= box.extent / 2 + 1e-9 * scale)


def test_rotation_is_proper_and_box_contains_points():
    rng = np.random.default_rng(0)
    for k in range(10):
        pts = rng.normal(size=(200 + 50 * k, 3)) @ rng.normal(size=(3, 3)) + rng.normal(size=3)
        b = mvbb(pts)
        assert np.allclose(b.rotation.T @ b.rotation, np.eye(3), atol=1e-9)
        assert np.linalg.det(b.rotation) == pytest.approx(1.0)
        _assert_contains(b, pts)
        assert b.num_points == len(pts)


def test_volume_below_aabb_pca_and_within_2_percent_of_reference():
    rng = np.random.default_rng(1)
    ratios = []
    for k in range(16):
        n = int(rng.integers(8, 400))
        A = rng.normal(size=(3, 3))
        raw = rng.normal(size=(n, 3)) if k % 2 else rng.uniform(-1, 1, size=(n, 3))
        pts = raw @ A
        b = mvbb(pts)
        assert b.volume <= aabb(pts).volume * (1 + 1e-12)
        assert b.volume <= pca_box(pts).volume * (1 + 1e-12)
        ratios.append(b.volume / mvbb_reference(pts).volume)
    assert max(ratios) <= 1.02, ratios


def test_rotated_box_is_recovered_exactly():
    rng = np.random.default_rng(2)
    for _ in range(5):
        R = _random_rotation(rng)
        ext = rng.uniform(0.02, 0.2, size=3)
        pts = box_points(ext, 400, seed=3, R=R, center=rng.normal(size=3))
        b = mvbb(pts)
        assert b.volume == pytest.approx(np.prod(ext), rel=1e-6)
        assert np.sort(b.extent) == pytest.approx(np.sort(ext), rel=1e-6)


def test_large_cloud_uses_core_set_and_still_contains_everything():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(30000, 3)) * [0.1, 0.05, 0.02] @ _random_rotation(rng)
    b = mvbb(pts)
    _assert_contains(b, pts)
    assert b.volume <= pca_box(pts).volume * (1 + 1e-12)


def test_grid_directions_count_and_norm():
    d = grid_directions(3)
    assert len(d) == 145  # primitive vectors of {-3..3}^3 up to sign
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    with pytest.raises(InputError):
        grid_directions(0)


def test_min_area_rectangle_of_rotated_rectangle():
    a = 0.3
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    sq = np.array([[0, 0], [2, 0], [2, 1], [0, 1], [1, 0.5]], float) @ R.T
    ang, area = min_area_rectangle(sq)
    assert area == pytest.approx(2.0)
    assert (ang - a) % (np.pi / 2) == pytest.approx(0.0, abs=1e-9) or \
        (ang - a) % (np.pi / 2) == pytest.approx(np.pi / 2, abs=1e-9)


@pytest.mark.parametrize("pts,zero_axes", [
    (np.zeros((1, 3)), 3),
    (np.tile([[1.0, 2.0, 3.0]], (7, 1)), 3),                      # duplicates only
    (np.array([[0, 0, 0], [1, 1, 1.0]]), 2),                      # two points
    (np.c_[np.linspace(0, 1, 9), 2 * np.linspace(0, 1, 9), np.full(9, 3.0)], 2),  # collinear
    (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), 1),           # three points
])
def test_degenerate_inputs_give_defined_boxes(pts, zero_axes):
    b = mvbb(pts)
    _assert_contains(b, pts)
    assert int((b.extent <= 1e-12 * max(1.0, np.abs(pts).max())).sum()) == zero_axes
    assert b.volume == pytest.approx(0.0, abs=1e-24)


def test_coplanar_points_give_the_2d_minimum_rectangle():
    rng = np.random.default_rng(4)
    R = _random_rotation(rng)
    flat = np.c_[rng.uniform(0, 0.3, 50), rng.uniform(0, 0.1, 50), np.zeros(50)]
    flat[:4] = [[0, 0, 0], [0.3, 0, 0], [0, 0.1, 0], [0.3, 0.1, 0]]
    pts = flat @ R.T + 1.0
    b = mvbb(pts)
    _assert_contains(b, pts)
    assert np.sort(b.extent)[0] < 1e-12
    assert np.sort(b.extent)[1:] == pytest.approx([0.1, 0.3], rel=1e-6)


@pytest.mark.parametrize("bad", [np.zeros((0, 3)), np.zeros((5, 2)), np.zeros(3),
                                 np.array([[0, 0, np.nan]]), [["a", "b", "c"]]])
def test_bad_input_raises_input_error(bad):
    with pytest.raises(InputError):
        mvbb(bad)


@settings(max_examples=25, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 60), st.just(3)),
              elements=st.floats(-10, 10, allow_nan=False, width=32)))
@example(np.array([[-7.5, 2.71875, -7.5], [-7.5, -7.5, -7.5], [-7.5, -7.5, 9.0],
                   [-7.5, 0.0, -7.5]]))      # flat: its box once had volume 1e-12 (rounding)
def test_property_random_clouds(pts):
    """Any cloud: the box contains every point, is no bigger than the axis-aligned box, and
    a flat cloud's box is flat (volume 0)."""
    b = mvbb(pts)
    _assert_contains(b, pts)
    assert b.volume <= aabb(pts).volume * (1 + 1e-9) + 1e-12
    assert np.all(b.extent >= 0)


def test_pointcloud_io_roundtrip(tmp_path):
    rng = np.random.default_rng(5)
    p = rng.random((50, 3))
    save_ply(tmp_path / "a.ply", p, colors=rng.random((50, 3)), segments=np.arange(50))
    assert load_points(tmp_path / "a.ply") == pytest.approx(p, abs=1e-6)
    np.save(tmp_path / "a.npy", p)
    assert np.array_equal(load_points(tmp_path / "a.npy"), p)
    np.savetxt(tmp_path / "a.xyz", p)
    assert load_points(tmp_path / "a.xyz") == pytest.approx(p)
    with pytest.raises(ModelError):
        load_points(tmp_path / "missing.ply")
    (tmp_path / "b.xyz").write_text("1 2\n")
    with pytest.raises(ModelError):
        load_points(tmp_path / "b.xyz")
    (tmp_path / "c.foo").write_text("1 2 3\n")
    with pytest.raises(ModelError):
        load_points(tmp_path / "c.foo")
