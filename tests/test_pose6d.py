"""6-DoF localisation (issue 21): symmetries in 3D, stable faces, the 6-DoF refinement, the
localiser on an object turned onto a side, and the PoseEstimator's 6-DoF mode."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.perception.types import Primitives3D
from oac_drake.pose.symmetry import (Symmetry, _rot, canonical_pose, symmetric_pose_error,
                                     symmetry_rotations)

SIZE = np.array([0.05, 0.08, 0.12])


def box_points(size=SIZE, n=4000, seed=0, banded=True):
    """Surface samples of a box standing on z = 0, labelled 1 on a band at its top when
    ``banded`` (so it is not symmetric upside down)."""
    rng = np.random.default_rng(seed)
    P = rng.uniform(-0.5, 0.5, (n, 3)) * size
    ax = rng.integers(0, 3, n)
    P[np.arange(n), ax] = np.sign(rng.uniform(-1, 1, n)) * size[ax] / 2
    P[:, 2] += size[2] / 2
    lab = (P[:, 2] > 0.8 * size[2]).astype(int) if banded else np.zeros(n, int)
    return P, lab


def box_edges(size=SIZE, step=0.004, seed=0, noise=0.0005) -> Primitives3D:
    """Edge primitives of a box standing on z = 0 (frame "W"): red vertical edges, white top
    edges, black bottom edges (appearance that tells top from bottom)."""
    rng = np.random.default_rng(seed)
    h = size / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    X, D, C = [], [], []
    for i in range(8):
        for j in range(i + 1, 8):
            diff = corners[j] - corners[i]
            if np.count_nonzero(np.abs(diff) > 1e-9) != 1:
                continue
            L = np.linalg.norm(diff)
            t = np.arange(step / 2, L, step) / L
            X.append(corners[i] + t[:, None] * diff)
            D.append(np.tile(diff / L, (len(t), 1)))
            z = corners[i][2] + corners[j][2]
            col = (0.8, 0.1, 0.1) if abs(diff[2]) > 0 else ((0.95, 0.95, 0.9) if z > 0
                                                               else (0.1, 0.1, 0.1))
            C.append(np.tile([[0.05, 0.05, 0.05], col, col], (len(t), 1, 1)))
    X = np.concatenate(X) + np.array([0, 0, h[2]])
    X = X + rng.normal(0, noise, X.shape)
    n = len(X)
    return Primitives3D(X, np.concatenate(D), np.full(n, np.pi / 2), np.concatenate(C),
                        np.ones(n), np.full(n, step), "W")


# ------------------------------------------------------------------------------ symmetries
def test_symmetries_of_a_banded_box_a_plain_box_a_cube_and_a_cylinder():
    """A box with a top band maps onto itself only by the half turn about its vertical axis
    (order 2); without the band also upside down (order 4); a cube has the 24 rotations of the
    cube group; a cylinder is continuous about its axis."""
    P, lab = box_points()
    assert symmetry_rotations(P, lab).order == 2
    assert symmetry_rotations(P).order == 4
    C, _ = box_points(size=np.array([0.05, 0.05, 0.05]), banded=False)
    assert symmetry_rotations(C).order == 24
    rng = np.random.default_rng(1)
    th, z = rng.uniform(0, 2 * np.pi, 3000), rng.uniform(0, 0.1, 3000)
    cyl = np.c_[0.03 * np.cos(th), 0.03 * np.sin(th), z]
    s = symmetry_rotations(cyl, (z > 0.09).astype(int))
    assert len(s.continuous_axes) == 1 and abs(s.continuous_axes[0][2]) > 0.99


def test_symmetric_pose_error_is_zero_on_equivalent_poses_and_the_angle_otherwise():
    """The error against X_true · S is 0 for every symmetry S; a 30° turn about a horizontal
    axis of a 2-fold box shows as 30°, whichever equivalent it is compared with; the
    translation is measured at the symmetry centre."""
    P, lab = box_points()
    sym = symmetry_rotations(P, lab)
    X = np.eye(4)
    X[:3, :3] = _rot([0.3, 0.2, 0.9], 1.1)
    X[:3, 3] = [0.1, -0.2, 0.05]
    for G in sym.transforms():
        t, r = symmetric_pose_error(X @ G, X, sym)
        assert t < 1e-12 and r < 1e-5
    Y = X.copy()
    Y[:3, :3] = X[:3, :3] @ _rot([1, 0, 0], np.radians(30))
    assert symmetric_pose_error(Y, X, sym)[1] == pytest.approx(30.0, abs=1e-6)
    assert symmetric_pose_error(Y @ sym.transforms()[1], X, sym)[1] == pytest.approx(30.0,
                                                                                     abs=1e-6)
    # canonical_pose picks the equivalent nearest the preferred orientation
    Z = canonical_pose(X @ sym.transforms()[1], sym, X)
    assert np.allclose(Z, X, atol=1e-9)
    assert Symmetry.none().order == 1
    # the same symmetry expressed in another frame B of the object gives the same errors
    X_AB = np.eye(4)
    X_AB[:3, :3] = _rot([0.5, -0.2, 0.4], 0.8)
    X_AB[:3, 3] = [0.01, 0.02, -0.03]
    sym_B = sym.expressed_in(X_AB)
    for Y_ in (Y, X @ sym.transforms()[1]):
        a = symmetric_pose_error(Y_, X, sym)
        b = symmetric_pose_error(Y_ @ X_AB, X @ X_AB, sym_B)
        assert np.allclose(a, b, atol=1e-6)


# ------------------------------------------------------------------------------ localiser
def _turned(P: Primitives3D, R, xy, yaw_deg, keep=None, seed=0):
    """P turned by R about its centre, put on z = 0, turned by yaw and moved to xy; returns
    the primitives (a subset ``keep`` of them) and the motion."""
    c = (P.X.max(0) + P.X.min(0)) / 2
    A = np.eye(4)
    A[:3, :3] = R
    A[:3, 3] = c - R @ c
    z = (P.X @ A[:3, :3].T + A[:3, 3])[:, 2].min()
    Y = np.eye(4)
    Y[:3, :3] = _rot([0, 0, 1], np.radians(yaw_deg))
    Y[:3, 3] = [xy[0], xy[1], -z]
    T = Y @ A
    Q = P.transformed(T, "W")
    if keep is not None:
        Q = Q.subset(np.flatnonzero(keep(Q)))
    return Q, T


def test_stable_faces_of_a_box_are_its_six_sides_the_reference_first():
    """The six faces of a box's hull, the reference pose (standing, R = I) first, each down
    direction a different ±axis."""
    from oac_drake.pose.localise import stable_faces

    faces = stable_faces(box_edges().X)
    assert len(faces) == 6 and np.allclose(faces[0].R, np.eye(3))
    downs = np.round(np.array([f.down_ref for f in faces]), 1)
    assert len({tuple(d) for d in downs}) == 6
    assert all(np.count_nonzero(np.abs(d) > 0.9) == 1 for d in downs)


def test_refine_rigid_converges_from_2cm_15deg_and_the_score_prefers_the_truth():
    """From 2 cm and 15° off, the 6-DoF refinement lands within 1 mm and 1° of the truth on a
    partial, noisy view of the box lying on its side; the score of the truth beats that of
    the start."""
    from oac_drake.pose.localise import _Model, refine_rigid, score_pose

    P = box_edges()
    S, T = _turned(P, _rot([1, 0, 0], np.pi / 2), (0.05, 0.1), 40.0,
                   keep=lambda Q: Q.X[:, 2] > 0.02, seed=1)
    G = _Model.of(P.X, P.direction)
    D = np.eye(4)
    D[:3, :3] = _rot([0.2, 1, 0.3], np.radians(15))
    D[:3, 3] = [0.012, -0.01, 0.012]
    T0 = D @ T
    T1 = refine_rigid(G, T0, S.X, S.direction)
    t, r = symmetric_pose_error(T1, T, Symmetry.none((P.X.max(0) + P.X.min(0)) / 2))
    assert t < 0.001 and r < 1.0
    assert score_pose(G, T, S.X, S.direction).score > score_pose(G, T0, S.X,
                                                                 S.direction).score + 0.3


@pytest.mark.parametrize("R,yaw", [(_rot([1, 0, 0], np.pi / 2), 30.0),
                                   (_rot([0, 1, 0], np.pi), 200.0)])
def test_localiser_finds_the_box_on_its_side_and_upside_down(R, yaw):
    """Learned standing, the box is found lying on a side and upside down (the top band's
    colour tells which way up: order-2 symmetry) within 2 mm and 2°, from the upper part of
    its edges only, with and without a few clutter primitives; without the refinement the
    paper-A models still give an answer (the test states no accuracy for it)."""
    from oac_drake.pose.localise import PoseLocaliser

    P = box_edges()
    loc = PoseLocaliser(P, seed=0)
    S, T = _turned(P, R, (0.0, 0.05), yaw, keep=lambda Q: Q.X[:, 2] > 0.015)
    rng = np.random.default_rng(3)
    k = 15
    clutter = Primitives3D(rng.uniform([-0.2, -0.2, 0.0], [0.2, 0.2, 0.15], (k, 3)),
                           rng.normal(size=(k, 3)), np.full(k, np.pi / 2),
                           np.tile([[0.05, 0.05, 0.05], [0.8, 0.1, 0.1], [0.8, 0.1, 0.1]],
                                   (k, 1, 1)), np.ones(k), np.full(k, 0.004), "W")
    Pg, Lg = box_points()
    sym = symmetry_rotations(Pg, Lg)
    for scene in (S, Primitives3D.concatenate([S, clutter])):
        res = loc.localise(scene)
        t, r = symmetric_pose_error(res.T, T, sym)
        assert t < 0.002 and r < 2.0, (t, r, res.face, res.source)
    assert loc.localise(S, refine=False).T.shape == (4, 4)


# ------------------------------------------------------------------------------ estimator
def test_pose_estimator_6dof_mode_localises_a_turned_object_and_reports_its_symmetry():
    """refine="6dof" with the reference primitives in the PoseModelRef: X_WO of a box laid on
    its side is within 2 mm / 2° (modulo its symmetry); the symmetry_O output holds the
    model's own symmetry; today's refine_planar=True wiring is unchanged (symmetry_O None)."""
    from pydrake.math import RigidTransform

    from oac_drake.pose.primitives import fit_primitive_model
    from oac_drake.systems.pose_estimator import PoseEstimator, PoseModelRef

    P = box_edges()
    X_ref = np.eye(4)
    model = fit_primitive_model(P, n_classes=3, levels=1, n_particles=64)
    S, T = _turned(P, _rot([1, 0, 0], np.pi / 2), (0.02, 0.04), 75.0,
                   keep=lambda Q: Q.X[:, 2] > 0.015)
    est = PoseEstimator(None, refine="6dof")
    ctx = est.CreateDefaultContext()
    est.GetInputPort("primitives_3d_W").FixValue(ctx, S)
    est.GetInputPort("pose_model").FixValue(ctx, PoseModelRef(model, X_ref, "box", P.X, P))
    X = est.GetOutputPort("X_WO").Eval(ctx)
    assert isinstance(X, RigidTransform)
    Pg, Lg = box_points()
    t, r = symmetric_pose_error(X.GetAsMatrix4(), T @ X_ref, symmetry_rotations(Pg, Lg))
    assert t < 0.002 and r < 2.0
    sym = est.GetOutputPort("symmetry_O").Eval(ctx)
    assert sym is not None and sym.order >= 1
    assert est.GetOutputPort("spread").Eval(ctx)[2] > 0.5
    planar = PoseEstimator(None, refine_planar=True)
    c2 = planar.CreateDefaultContext()
    planar.GetInputPort("primitives_3d_W").FixValue(c2, S)
    planar.GetInputPort("pose_model").FixValue(c2, PoseModelRef(model, X_ref, "box", P.X))
    assert planar.GetOutputPort("symmetry_O").Eval(c2) is None
    with pytest.raises(Exception, match="refine must be one of"):
        PoseEstimator(None, refine="7dof")


def test_auto_classes_never_leaves_a_class_of_stray_primitives():
    """The block's born model (58 primitives, tests/data): k-means with the former fixed 4
    classes leaves a class of fewer than 3 primitives (what made `pose` fail on it);
    auto_classes picks fewer, and every class then holds >= 3 and >= a quarter of its share;
    a model of 10 primitives gets 1 class."""
    from pathlib import Path

    from oac_drake.modelio import load_primitives
    from oac_drake.pose.codebook import AppearanceCodebook, primitive_appearance
    from oac_drake.pose.primitives import auto_classes

    A = primitive_appearance(load_primitives(Path(__file__).parent / "data"
                                             / "born_block_model_O.npz"))
    counts4 = np.bincount(AppearanceCodebook.fit(A, 4, 0).predict(A), minlength=4)
    assert counts4.min() < 3
    n = auto_classes(A)
    counts = np.bincount(AppearanceCodebook.fit(A, n, 0).predict(A), minlength=n)
    assert 2 <= n < 4 and counts.min() >= max(3, 0.25 * len(A) / n)
    assert auto_classes(A[:10]) == 1


def test_clusters_split_objects_and_drop_specks():
    """Two groups 10 cm apart and a lone speck: two clusters, the larger first."""
    from oac_drake.pose.localise import clusters

    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal(0, 0.005, (30, 3)), rng.normal([0.1, 0, 0], 0.005, (20, 3)),
                        [[0.3, 0.3, 0.3]]])
    out = clusters(X, link=0.02, min_size=6)
    assert [len(c) for c in out] == [30, 20] and set(out[0]) == set(range(30))


def test_object_symmetry_of_built_ins_keeps_colour_caps_and_bands():
    """The evaluation's symmetries of built-ins: the block is a cube (24), the box's white band
    leaves only the half turn about its vertical (2), the ball's white cap leaves only the turns
    about its vertical (continuous, no flip)."""
    from oac_drake.pose.symmetry import object_symmetry

    assert object_symmetry("block").order == 24
    assert object_symmetry("box").order == 2
    ball = object_symmetry("ball")
    assert len(ball.continuous_axes) == 1 and abs(ball.continuous_axes[0][2]) > 0.99
    assert ball.order == 180      # 2° turns about z only
