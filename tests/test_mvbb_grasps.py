"""Box grasp hypotheses and grasp quality (paper C §VI-A, Table III)."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake import gripper as pg70
from oac_drake.errors import InputError
from oac_drake.grasping.box_grasps import (BLOCKED_BY_BOX, BLOCKED_BY_TABLE, OK, PINCH, TOO_WIDE,
                                           box_grasp_hypotheses, obb_overlap)
from oac_drake.grasping.fit_split import fit_and_split
from oac_drake.grasping.grasp_quality import (contact_wrenches, estimate_normals, grasp_quality,
                                              l1_gws_quality)
from oac_drake.grasping.shapes import box_points


def _block(ext=(0.05, 0.05, 0.05), n=1500):
    return box_points(ext, n, seed=0, center=(0, 0, ext[2] / 2))


def test_twelve_hypotheses_per_box_and_strategy():
    pts = _block()
    tree = fit_and_split(pts, gain=0.9)
    H = box_grasp_hypotheses(pts, tree, table_z=None, strategies=("backup",))
    assert len(H) == 12 * tree.num_leaves
    H2 = box_grasp_hypotheses(pts, tree, table_z=None)
    assert len(H2) == 24 * tree.num_leaves
    assert H2.valid.sum() == 24  # a 5 cm cube in free space: every hypothesis works
    assert (H2.epsilon[H2.valid] > 0).all()
    # ranked: epsilon non-increasing among force-closure grasps
    e = H2.epsilon[H2.force_closure]
    assert np.all(np.diff(e) <= 1e-12)


def test_table_blocks_the_bottom_face_and_low_side_grasps():
    pts = _block()
    tree = fit_and_split(pts, gain=0.9)
    H = box_grasp_hypotheses(pts, tree, table_z=0.0)
    down = H.X_WG[:, 2, 2] > 0.7  # approach pointing up = from below the table
    assert np.all(H.reason[down] == BLOCKED_BY_TABLE)
    assert H.valid.sum() > 0
    # every valid grasp keeps the gripper above the table
    for i in np.flatnonzero(H.valid):
        X = H.X_WG[i]
        for b in pg70.gripper_boxes_G(H.opening[i]):
            signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            corners = (b.center_G + signs * b.half_extents) @ X[:3, :3].T + X[:3, 3]
            assert corners[:, 2].min() >= -1e-9


def test_too_wide_boxes_are_removed():
    pts = _block((0.10, 0.10, 0.10))
    tree = fit_and_split(pts, gain=0.9)
    H = box_grasp_hypotheses(pts, tree, table_z=None)
    assert np.all(H.reason == TOO_WIDE)
    H = box_grasp_hypotheses(_block((0.10, 0.03, 0.10)), fit_and_split(_block((0.10, 0.03, 0.10))),
                             table_z=None)
    assert np.all(H.width[H.valid] < pg70.MAX_OPENING)
    assert H.valid.sum() > 0


def test_faces_between_touching_boxes_are_blocked():
    a = box_points((0.04, 0.04, 0.04), 600, seed=1, center=(0, 0, 0))
    b = box_points((0.04, 0.03, 0.03), 600, seed=2, center=(0.0405, 0, 0))
    pts = np.vstack([a, b])
    tree = fit_and_split(pts, gain=0.95)
    assert tree.num_leaves == 2
    H = box_grasp_hypotheses(pts, tree, table_z=None)
    blocked = H.reason == BLOCKED_BY_BOX
    assert blocked.sum() == 2 * 2 * 2  # one face per box x 2 closing dirs x 2 strategies
    # the blocked approaches point along +-x (the faces facing each other)
    assert np.allclose(np.abs(H.X_WG[blocked][:, 0, 2]), 1.0, atol=1e-6)


def test_pinch_goes_to_the_box_centre_backup_stops_at_first_contact():
    pts = _block((0.04, 0.04, 0.02))
    tree = fit_and_split(pts, gain=0.9)
    H = box_grasp_hypotheses(pts, tree, table_z=None)
    top = (H.X_WG[:, 2, 2] < -0.99) & H.valid  # approach straight down
    pinch = top & (H.strategy == PINCH)
    backup = top & (H.strategy != PINCH)
    assert np.allclose(H.X_WG[pinch][:, 2, 3], 0.01, atol=1e-6)  # box centre height
    # backup: fingertips (pad depth/2 beyond G) stop just before the palm... must be deeper or
    # equal to first contact minus the 5 mm backup, and never inside the object's points
    for i in np.flatnonzero(backup):
        p_G = (pts - H.X_WG[i][:3, 3]) @ H.X_WG[i][:3, :3]
        assert not pg70.points_in_gripper_boxes(p_G, H.opening[i]).any()


def test_obb_overlap():
    I = np.eye(3)
    h = np.array([0.5, 0.5, 0.5])
    assert obb_overlap(np.zeros(3), I, h, np.array([0.9, 0, 0]), I, h)
    assert not obb_overlap(np.zeros(3), I, h, np.array([1.1, 0, 0]), I, h)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    # rotated cube reaches 0.707 along x
    assert obb_overlap(np.zeros(3), I, h, np.array([1.15, 0, 0]), R, h)
    assert not obb_overlap(np.zeros(3), I, h, np.array([1.25, 0, 0]), R, h)


def test_l1_gws_quality_force_closure_and_degenerate():
    # two opposing 2D patches: force closure
    p = np.array([[x, y, z] for y in (-0.02, 0.02) for x in (-0.01, 0.01) for z in (-0.01, 0.01)])
    n = np.array([[0, 1.0, 0] if q[1] < 0 else [0, -1.0, 0] for q in p])
    eps, vol = l1_gws_quality(contact_wrenches(p, n, np.zeros(3), 0.05))
    assert eps > 0 and vol > 0
    # two point contacts: no resistance about the contact line -> epsilon 0
    eps2, _ = l1_gws_quality(contact_wrenches(p[[0, 4]], n[[0, 4]], np.zeros(3), 0.05))
    assert eps2 == 0.0
    # more friction never lowers epsilon
    eps3, _ = l1_gws_quality(contact_wrenches(p, n, np.zeros(3), 0.05, mu=1.0))
    assert eps3 >= eps
    with pytest.raises(InputError):
        contact_wrenches(p, n[:3], np.zeros(3), 0.05)


def test_grasp_quality_on_a_cube_and_in_empty_space():
    pts = _block()
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X[:3, 3] = [0, 0, 0.025]
    q = grasp_quality(pts, X, 0.07, 0.01, 0.015, normals_W=estimate_normals(pts))
    assert q.force_closure and q.epsilon > 0 and q.num_contacts >= 6
    X[:3, 3] = [0.3, 0, 0.025]
    q = grasp_quality(pts, X, 0.07, 0.01, 0.015)
    assert not q.force_closure and q.num_contacts == 0


def test_bad_strategy():
    pts = _block()
    with pytest.raises(InputError):
        box_grasp_hypotheses(pts, fit_and_split(pts), strategies=("grab",))
    assert OK == 0


def test_best_box_grasp_over_box_sets():
    from oac_drake.grasping.mvbb_pipeline import best_box_grasp
    from oac_drake.grasping.shapes import object_surface_points

    pts = object_surface_points("mug", 800, seed=0, physical=True)
    best = best_box_grasp(pts)
    assert best is not None and best.epsilon > 0 and best.gain > 0  # the mug root is too wide
    assert best.opening <= pg70.MAX_OPENING
    assert best_box_grasp(_block((0.12, 0.12, 0.12))) is None  # too wide at every level
