"""Perceptual relations on constructed primitives (paper E §2.2)."""

import numpy as np
import pytest

from oac_drake.errors import InputError
from oac_drake.perception.relations import (cocolor_distance, cocolority, collinear_groups,
                                            collinear_pairs_2d, collinearity, coplanar_pairs,
                                            project_primitives, project_primitives_2d, rbm_predict)
from oac_drake.perception.synthetic import stereo_head
from oac_drake.perception.types import Primitives2D, Primitives3D


def _p3(X, D, colors=None):
    X = np.asarray(X, float)
    n = len(X)
    C = np.full((n, 3, 3), 0.5) if colors is None else np.asarray(colors, float)
    return Primitives3D(X, np.asarray(D, float), np.zeros(n), C, np.ones(n), np.full(n, 0.005))


def _rot(axis, ang):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K


def test_coplanar_vs_not():
    # 0,1: two crossing edges on the plane z = 0.05; 2: sticks out of that plane; 3: parallel to 0
    P = _p3([[0, 0, 0.05], [0.05, 0.02, 0.05], [0.02, 0.05, 0.08], [0.0, 0.04, 0.05]],
            [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0.0, 0]])
    pairs, normals, scores = coplanar_pairs(P, max_distance=0.2, min_distance=0.0)
    got = {tuple(p) for p in pairs}
    assert (0, 1) in got and (0, 3) in got and (1, 3) in got
    k = [tuple(p) for p in pairs].index((0, 1))
    np.testing.assert_allclose(normals[k], [0, 0, 1], atol=1e-9)   # oriented up
    assert scores[k] == pytest.approx(1.0)
    # 2 is vertical at (0.02, 0.05): with 0 (x-dir at origin) the joining line has a z part and
    # Θ_0 × Θ_2 = -y: the joining line (0.02, 0.05, 0.03) is off that plane -> not co-planar
    assert (0, 2) not in got
    # collinear primitives define no plane
    Q = _p3([[0, 0, 0], [0.03, 0, 0]], [[1, 0, 0], [1, 0, 0]])
    assert len(coplanar_pairs(Q, min_distance=0.0)[0]) == 0
    # random rotation / translation leaves the relation unchanged
    R = _rot([1, 2, 3], 0.7)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [0.1, -0.2, 0.3]
    pairs2, normals2, _ = coplanar_pairs(P.transformed(T, "W"), max_distance=0.2, min_distance=0.0)
    assert {tuple(p) for p in pairs2} == got
    assert abs(abs(normals2[[tuple(p) for p in pairs2].index((0, 1))] @ R[:, 2]) - 1) < 1e-9


def test_coplanar_pairs_on_a_box_top_find_the_top_plane():
    rng = np.random.default_rng(1)
    # primitives on the 4 top edges of a 10 cm box (z = 0.1) and on 4 vertical edges
    t = rng.uniform(-0.05, 0.05, 40)
    top = np.concatenate([np.stack([t[:10], np.full(10, -0.05)], 1), np.stack([t[10:20], np.full(10, 0.05)], 1),
                          np.stack([np.full(10, -0.05), t[20:30]], 1), np.stack([np.full(10, 0.05), t[30:]], 1)])
    Xt = np.c_[top, np.full(40, 0.1)]
    Dt = np.repeat([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0]], 10, axis=0)
    Xv = np.c_[np.repeat([[-0.05, -0.05], [0.05, 0.05]], 5, axis=0), rng.uniform(0.01, 0.09, 10)]
    P = _p3(np.r_[Xt, Xv], np.r_[Dt, np.repeat([[0, 0, 1]], 10, axis=0)])
    pairs, normals, scores = coplanar_pairs(P, max_distance=0.2)
    both_top = np.all(pairs < 40, axis=1)
    assert both_top.sum() > 300
    assert np.all(np.abs(normals[both_top] @ [0, 0, 1]) > 0.99)
    assert np.all((scores > 0) & (scores <= 1))


def test_collinearity_and_groups():
    s, amax = collinearity([[0, 0], [0, 0], [0, 0]], [0, 0, 0], [[10, 0], [0, 10], [10, 0]],
                           [0, 0, np.pi / 2])
    assert s[0] == pytest.approx(1.0)            # on one line
    assert s[1] < 1e-3                            # parallel, offset
    assert s[2] < 1e-3                            # crossing
    st = stereo_head()
    # two straight 3D contours on the table, 1 cm apart in height, and a lone primitive
    x = np.linspace(-0.1, 0.1, 21)
    c1 = np.c_[x, np.zeros(21), np.full(21, 0.02)]
    c2 = np.c_[np.full(15, 0.08), np.linspace(-0.1, 0.05, 15), np.full(15, 0.02)]
    lone = np.array([[-0.15, 0.1, 0.0]])
    P = _p3(np.r_[c1, c2, lone], np.r_[np.repeat([[1, 0, 0]], 21, 0), np.repeat([[0, 1, 0]], 15, 0),
                                        [[0, 1, 0]]])
    labels = collinear_groups(P, st, max_gap_px=20)
    assert len(set(labels[:21])) == 1 and len(set(labels[21:36])) == 1
    assert labels[0] != labels[21] and labels[0] >= 0 and labels[21] >= 0
    assert labels[36] == -1
    # 2D pairs
    P2 = project_primitives_2d(P, st.left)
    pr, sc = collinear_pairs_2d(P2, max_gap_px=20)
    assert len(pr) > 30 and np.all(sc > 0.5)


def test_cocolority():
    # three vertical 2D edges at u = 0, 20, 40. π_i: red on its right (facing j), π_j: red on its
    # left (facing i) -> co-colour; π_k: the side facing i is green -> not co-colour with i.
    red, green, blue = [1, 0, 0], [0, 1, 0], [0, 0, 1]
    th = np.full(3, np.pi / 2)          # tangent +v, n = (-1, 0): 'right' is at -u
    # with n = (-1, 0), left colour (x - d n) is at +u, right colour at -u
    C = np.array([[red, red, blue],      # i at u=0: +u side (towards j) = left = red
                  [blue, red, red],      # j at u=20: -u side (towards i) = right = red
                  [blue, green, green]]) # k at u=40: -u side (towards i) = right = green
    P2 = Primitives2D(np.array([[0, 0], [20, 0], [40, 0.0]]), th, np.zeros(3), C, np.zeros((3, 2)),
                      np.full(3, 7.0), np.ones(3))
    cc = cocolority(P2, np.array([[0, 1], [0, 2], [1, 2]]))
    assert cc.tolist() == [True, False, False]
    assert cocolor_distance(P2, np.array([[0, 1]]))[0] == pytest.approx(0.0)
    with pytest.raises(InputError):
        cocolority(P2, np.array([[0, 5]]))


def test_rbm_prediction_equals_transformed_truth_and_projects():
    st = stereo_head()
    rng = np.random.default_rng(5)
    X = rng.uniform([-0.1, -0.1, 0.0], [0.1, 0.1, 0.15], (30, 3))
    D = rng.normal(size=(30, 3))
    C = rng.uniform(0, 1, (30, 3, 3))
    P = Primitives3D(X, D, rng.uniform(-np.pi, np.pi, 30), C, np.ones(30), np.full(30, 0.005))
    R = _rot([0, 0, 1], np.radians(5.0))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [0.01, 0.0, 0.02]
    Q = rbm_predict(P, T)
    np.testing.assert_allclose(Q.X, X @ R.T + T[:3, 3])
    np.testing.assert_allclose(Q.direction, P.direction @ R.T)
    np.testing.assert_array_equal(Q.color, P.color)
    np.testing.assert_array_equal(Q.phase, P.phase)
    uv, theta, depth = project_primitives(Q, st.left)
    uv_true, z_true = st.left.project(X @ R.T + T[:3, 3])
    np.testing.assert_allclose(uv, uv_true)
    np.testing.assert_allclose(depth, z_true)
    assert np.all((theta >= 0) & (theta < np.pi))
    # a projected primitive's 2D direction is the image of its 3D direction
    uv2, _ = st.left.project(Q.X + 1e-4 * Q.direction)
    dd = uv2 - uv
    np.testing.assert_allclose(np.abs(np.sin(np.arctan2(dd[:, 1], dd[:, 0]) - theta)), 0, atol=1e-6)
    with pytest.raises(InputError):
        rbm_predict(P, np.eye(3))
    with pytest.raises(InputError):
        rbm_predict(P, np.diag([1.0, 1, -1, 1]))
