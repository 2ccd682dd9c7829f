"""Fit-and-split (paper C §IV-B/C): best split, Eq. 2 gain, box tree."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.errors import InputError
from oac_drake.grasping.fit_split import best_split, fit_and_split, gain_eq2
from oac_drake.grasping.mvbb import mvbb
from oac_drake.grasping.shapes import (box_points, bunny_like_points, object_surface_points,
                                       two_boxes_points)


def _check_tree(tree, pts, min_points):
    leaves = tree.leaves
    assert np.array_equal(np.sort(np.unique(tree.point_leaf)), np.sort(leaves))
    assert tree.num_points[leaves].sum() == len(pts)
    for i in leaves:
        b = tree.box(int(i))
        mine = pts[tree.point_leaf == i]
        assert len(mine) == tree.num_points[i] >= min_points
        assert b.contains(mine, tol=1e-9).all()
    # children partition their parent
    for i in range(tree.num_nodes):
        c = tree.children[i]
        if c[0] >= 0:
            assert tree.num_points[c].sum() == tree.num_points[i]
            assert tree.parent[c[0]] == tree.parent[c[1]] == i


def test_gain_eq2():
    assert gain_eq2(1.0, 2.0, 4.0, 6.0) == pytest.approx((1 + 2 + 6) / (4 + 6))
    assert gain_eq2(0.0, 0.0, 0.0, 0.0) == 1.0


def test_box_of_points_gives_one_box():
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    pts = box_points((0.1, 0.06, 0.04), 1500, seed=1, R=q)
    tree = fit_and_split(pts, gain=0.98)
    assert tree.num_leaves == 1
    assert tree.gain[0] >= 0.98  # the split was tried and rejected by Theta*


def test_two_separated_boxes_give_two_leaves_split_in_the_gap():
    pts = two_boxes_points(800, gap=0.1)
    cand = best_split(pts, mvbb(pts))
    left = pts[cand.lower]
    assert len(left) == 400 and np.ptp(left[:, 0]) < 0.07  # exactly one box on each side
    tree = fit_and_split(pts, gain=0.90)
    assert tree.num_leaves == 2
    _check_tree(tree, pts, 5)
    vol = tree.volumes()[tree.leaves]
    assert sorted(vol) == pytest.approx(sorted([0.06 * 0.05 * 0.04, 0.04 * 0.05 * 0.07]), rel=1e-3)


def test_gain_zero_returns_the_root_alone(monkeypatch):
    """t = 0 accepts no split (Theta* >= 0), so none is tried and the point spacing (only used
    by Eq. 2) is not measured: `oac-drake mvbb FILE --gain 0` times the root box alone."""
    import oac_drake.grasping.fit_split as FS

    pts = two_boxes_points(400)
    calls = []
    monkeypatch.setattr(FS, "best_split", lambda *a, **k: calls.append("split"))
    monkeypatch.setattr(FS, "point_spacing", lambda *a, **k: calls.append("spacing") or 1.0)
    tree = fit_and_split(pts, gain=0.0)
    assert tree.num_nodes == 1 and tree.num_leaves == 1 and np.isnan(tree.gain[0])
    assert calls == []
    assert tree.root.volume == pytest.approx(mvbb(pts).volume)
    fit_and_split(pts, gain=0.9)
    assert calls == ["spacing", "split"]  # with t > 0 both run (the patches are in effect)


@pytest.mark.parametrize("name,t", [("two_boxes", 0.9), ("bunny", 0.98), ("mug", 0.94),
                                    ("duck", 0.98), ("bunny", 0.9)])
def test_hull_bound_rejection_gives_the_tree_of_the_full_computation(monkeypatch, name, t):
    """A split rejected by the convex-hull lower bound of Theta* (no box search) is one the full
    computation rejects too: the same boxes, point assignment and accepted gains as with the
    bound switched off; a rejected node's recorded gain is >= t and <= its full Theta*."""
    import oac_drake.grasping.fit_split as FS

    pts = _shape(name)
    fast = fit_and_split(pts, gain=t)

    def both_boxes(p1, p2, v_parent, v_rest, gain, vol, grid, samples, seed):
        c1, c2 = (mvbb(p, grid=grid, samples=samples, seed=seed, exact_polish=False)
                  for p in (p1, p2))
        return gain_eq2(vol(c1), vol(c2), v_parent, v_rest), c1, c2

    monkeypatch.setattr(FS, "_try_split", both_boxes)
    full = fit_and_split(pts, gain=t)
    assert np.array_equal(fast.point_leaf, full.point_leaf)
    assert np.array_equal(fast.children, full.children)
    np.testing.assert_array_equal(fast.extents, full.extents)
    np.testing.assert_array_equal(fast.rotations, full.rotations)
    split = fast.children[:, 0] >= 0
    np.testing.assert_array_equal(fast.gain[split], full.gain[split])
    tried = ~split & np.isfinite(full.gain)
    assert np.array_equal(tried, ~split & np.isfinite(fast.gain))
    assert (fast.gain[tried] >= t).all() and (fast.gain[tried] <= full.gain[tried]).all()
    if name != "two_boxes":
        assert (fast.gain[tried] < full.gain[tried]).any()  # the bound did reject something


def _shape(name):
    from oac_drake.geometry.pointcloud_io import load_points
    from oac_drake.grasping.shapes import shape_points
    from oac_drake.resources import model_path

    if name == "two_boxes":
        return two_boxes_points(400)
    return (shape_points(name) if name == "bunny"
            else load_points(model_path("shapes", f"{name}.ply")))


@pytest.mark.parametrize("name", ["two_boxes", "mug", "duck", "bunny"])
def test_gain_threshold_is_monotone(name):
    if name == "two_boxes":
        pts = two_boxes_points(600)
    elif name == "bunny":
        pts = bunny_like_points(4000, seed=1)
    else:
        pts = object_surface_points(name, 800, seed=2)
    counts = []
    for t in (0.0, 0.85, 0.90, 0.94, 0.98):
        tree = fit_and_split(pts, gain=t)
        _check_tree(tree, pts, 5)
        counts.append(tree.num_leaves)
    assert counts == sorted(counts), counts
    assert counts[0] == 1


def test_min_points_is_respected_and_validated():
    pts = bunny_like_points(1500, seed=3)
    tree = fit_and_split(pts, gain=0.99, min_points=40)
    _check_tree(tree, pts, 40)
    with pytest.raises(InputError):
        fit_and_split(pts, min_points=0)
    with pytest.raises(InputError):
        fit_and_split(pts, gain=float("nan"))


def test_transformed_tree_moves_boxes():
    pts = two_boxes_points(400)
    tree = fit_and_split(pts, gain=0.9)
    X = np.eye(4)
    X[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    X[:3, 3] = [1, 2, 3]
    t2 = tree.transformed(X)
    moved = pts @ X[:3, :3].T + X[:3, 3]
    for i in t2.leaves:
        assert t2.box(int(i)).contains(moved[tree.point_leaf == i]).all()


def test_vertices_of_a_coarse_box_mesh_give_one_box():
    """Slices of a regular vertex grid have zero volume; they must not count as a free split."""
    import trimesh

    m = trimesh.creation.box(extents=(0.04, 0.05, 0.08)).subdivide().subdivide()
    pts = np.asarray(m.vertices)
    assert fit_and_split(pts, gain=0.98).num_leaves == 1
    # with no thickness floor the zero-volume slices are (wrongly) accepted
    assert fit_and_split(pts, gain=0.98, min_thickness=0.0).num_leaves > 1


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=12, deadline=None)
@given(n=st.integers(1, 300), seed=st.integers(0, 10_000),
       t=st.sampled_from([0.0, 0.9, 0.98]), m=st.integers(1, 20))
def test_property_tree_partitions_random_clouds(n, seed, t, m):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * rng.uniform(0.01, 1.0, size=3)
    if n > 10:
        pts[: n // 2] += rng.normal(size=3) * 3  # two clusters now and then
    tree = fit_and_split(pts, gain=t, min_points=m)
    assert tree.num_points[tree.leaves].sum() == n
    for i in tree.leaves:
        assert tree.box(int(i)).contains(pts[tree.point_leaf == i]).all()
        assert tree.num_points[i] >= min(m, n)
