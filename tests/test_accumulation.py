"""Accumulation core (paper E §4.1): Eq. 7, RBM prediction, gripper elimination, and the whole
loop on a synthetic rotating object with noise, spurious stereo hypotheses, background and the
gripper's own contours."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from oac_drake import gripper as pg70
from oac_drake.accumulation import accumulator as A
from oac_drake.accumulation.confidence import bayes_confidence
from oac_drake.accumulation.evaluation import estimate_rates, within_fraction
from oac_drake.accumulation.gripper_elimination import eliminate_gripper, gripper_mask_W
from oac_drake.errors import InputError
from oac_drake.perception.types import (CameraCalibration, Primitives2D, Primitives3D,
                                        StereoCalibration)


def test_eq7_hand_computed():
    # α=0.46, β=0.83, γ=0.41, n=5: m=5 → 0.1812/(0.1812+0.00626) = 0.9666
    num = 0.83 ** 5 * 0.46
    den = num + 0.41 ** 5 * 0.54
    assert bayes_confidence(5, 5) == pytest.approx(num / den, rel=1e-12)
    assert bayes_confidence(5, 5) == pytest.approx(0.9666, abs=1e-4)
    # m=3 of 5 → 0.370; n=0 → the prior α
    num3 = 0.83 ** 3 * 0.17 ** 2 * 0.46
    den3 = num3 + 0.41 ** 3 * 0.59 ** 2 * 0.54
    np.testing.assert_allclose(bayes_confidence([3, 0], [5, 0]), [num3 / den3, 0.46], rtol=1e-12)
    assert bayes_confidence(3, 5) == pytest.approx(0.370, abs=1e-3)
    # long sequences do not underflow
    assert bayes_confidence(500, 500) == pytest.approx(1.0)
    assert bayes_confidence(0, 500) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(InputError):
        bayes_confidence(3, 2)
    with pytest.raises(InputError):
        bayes_confidence(1, 1, alpha=1.0)


def test_rbm_prediction_of_a_primitive_under_known_rotation():
    # primitive at (0.1, 0, 0) along +y, rotated 90° about z and shifted by (0, 0, 0.2)
    P = Primitives3D([[0.1, 0, 0]], [[0, 1, 0]], [0.3], np.full((1, 3, 3), .2), [1], [.01], "O")
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [0, 0, 0.2]
    from oac_drake.perception.relations import rbm_predict

    Q = rbm_predict(P, T, "W")        # the prediction the accumulator uses
    np.testing.assert_allclose(Q.X, [[0, 0.1, 0.2]], atol=1e-12)
    np.testing.assert_allclose(Q.direction, [[-1, 0, 0]], atol=1e-12)
    assert Q.phase[0] == 0.3 and np.all(Q.color == P.color)   # phase and colour constant


def test_gripper_elimination_inside_boxes_only():
    X_WG = np.eye(4)
    X_WG[:3, 3] = [0.1, 0.2, 0.3]
    X_WG[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    boxes = pg70.gripper_boxes_G(0.04)
    inside_G = np.array([b.center_G for b in boxes])          # the three box centres
    outside_G = np.array([[0, 0, 0.05], [0.0, 0, 0], [0.2, 0, 0]])  # in front, between the pads
    p_G = np.concatenate([inside_G, outside_G])
    p_W = p_G @ X_WG[:3, :3].T + X_WG[:3, 3]
    P = Primitives3D(p_W, np.tile([1.0, 0, 0], (6, 1)), np.zeros(6), np.zeros((6, 3, 3)),
                     np.ones(6), np.ones(6))
    kept, removed = eliminate_gripper(P, X_WG, 0.04, margin=0.0)
    np.testing.assert_array_equal(removed, [True, True, True, False, False, False])
    np.testing.assert_allclose(kept.X, p_W[3:])
    # the finger box at opening 0.04 spans y in [0.02, 0.032]: 0.025 inside, 0.035 not
    m = gripper_mask_W(np.array([[0, 0.025, 0], [0, 0.035, 0]]), np.eye(4), 0.04, margin=0.0)
    np.testing.assert_array_equal(m, [True, False])
    with pytest.raises(InputError):
        gripper_mask_W(p_W, np.eye(3), 0.04)


# ------------------------------------------------------------------ synthetic accumulation
def look_at(p, target, name):
    z = np.asarray(target, float) - p
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], 1)
    T[:3, 3] = p
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    return CameraCalibration(K, T, 640, 480, name)


def box_edges(half=(0.03, 0.025, 0.05), center=(0, 0, 0.02), step=0.008):
    hx, hy, hz = half
    c = np.asarray(center)
    pts, dirs, cols = [], [], []
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)])
    for i in range(8):
        for j in range(i + 1, 8):
            d = corners[j] - corners[i]
            if np.count_nonzero(np.abs(d) > 1e-9) != 1:
                continue
            L = np.linalg.norm(d)
            for s in np.arange(step / 2, L, step):
                pts.append(c + corners[i] + d * s / L)
                dirs.append(d / L)
                cols.append([[0.8, 0.2, 0.1], [0.8, 0.2, 0.1], [0.1, 0.1, 0.1]])
    return np.array(pts), np.array(dirs), np.array(cols)


def rot(axis, ang):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    Kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(ang) * Kx + (1 - np.cos(ang)) * Kx @ Kx


def to2d(cam, X, d, col, rng, noise_px=0.3, p_detect=0.85):
    uv, th, z = A.project_directions(cam, X, d)
    keep = (z > 0) & (rng.random(len(X)) < p_detect)
    uv = uv[keep] + rng.normal(0, noise_px, (keep.sum(), 2))
    n = len(uv)
    return uv, th[keep], col[keep]


def synthetic_frames(frames=20, seed=0):
    """Yields (X_WO, primitives_3d_W, left 2D, right 2D, stereo, opening) per frame."""
    rng = np.random.default_rng(seed)
    target = np.array([0.0, 0.05, 0.35])
    stereo = StereoCalibration(look_at(np.array([-0.05, 0.6, 0.55]), target, "left"),
                               look_at(np.array([0.05, 0.6, 0.55]), target, "right"))
    Xo, Do, Co = box_edges()
    opening = 0.05
    # the gripper's own contours: points on the finger boxes' faces (move with the hand)
    g_pts = []
    for b in pg70.gripper_boxes_G(opening)[1:]:
        u = rng.uniform(-1, 1, (15, 3))
        u[:, 0] = np.sign(u[:, 0])                 # on the ±x faces
        g_pts.append(b.center_G + u * b.half_extents)
    Xg = np.concatenate(g_pts)
    # static background contours within the crop radius but > 10 cm from the object
    ang = rng.uniform(0, 2 * np.pi, 40)
    Xb = target + np.stack([0.14 * np.cos(ang), 0.14 * np.sin(ang), rng.uniform(-.05, .05, 40)], 1)
    for t in range(frames):
        axis = [0, 0, 1] if t < frames // 2 else [1, 0, 0]
        R = rot([0, 0, 1], np.deg2rad(5) * min(t, frames // 2)) @ rot(
            [1, 0, 0], np.deg2rad(5) * max(0, t - frames // 2))
        X_WO = np.eye(4)
        X_WO[:3, :3] = R @ rot([1, 0, 0], np.pi / 2)
        X_WO[:3, 3] = target
        Rw, tw = X_WO[:3, :3], X_WO[:3, 3]
        XoW, DoW = Xo @ Rw.T + tw, Do @ Rw.T
        XgW = Xg @ Rw.T + tw
        rdir = rng.normal(size=(len(Xg), 3))
        bdir = rng.normal(size=(len(Xb), 3))
        gcol = np.full((len(Xg), 3, 3), 0.3)
        bcol = np.full((len(Xb), 3, 3), 0.6)
        obs2 = []
        for cam in (stereo.left, stereo.right):
            parts = [to2d(cam, XoW, DoW, Co, rng), to2d(cam, XgW, rdir @ Rw.T, gcol, rng),
                     to2d(cam, Xb, bdir, bcol, rng)]
            nc = 300                                 # clutter: random 2D primitives
            parts.append((rng.uniform([0, 0], [640, 480], (nc, 2)), rng.uniform(0, np.pi, nc),
                          rng.uniform(0, 1, (nc, 3, 3))))
            uv = np.concatenate([p[0] for p in parts])
            th = np.concatenate([p[1] for p in parts])
            cc = np.concatenate([p[2] for p in parts])
            n = len(uv)
            # synthetic observations sample the same 3D points as the predictions: patch size 3 px
            obs2.append(Primitives2D(uv, th, np.zeros(n), cc, np.zeros((n, 2)), np.full(n, 3.0),
                                     np.ones(n)))
        # 3D: 70% of the true edges with 1 mm noise, wrong stereo matches (displaced along the
        # left camera's ray), gripper contours, background
        sel = rng.random(len(Xo)) < 0.7
        X3 = [XoW[sel] + rng.normal(0, 0.001, (sel.sum(), 3))]
        D3 = [DoW[sel]]
        C3 = [Co[sel]]
        wrong = rng.choice(len(Xo), 12, replace=False)
        ray = XoW[wrong] - stereo.left.X_WC[:3, 3]
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        X3.append(XoW[wrong] + ray * rng.choice([-1, 1], 12)[:, None] * rng.uniform(.01, .03, (12, 1)))
        D3.append(DoW[wrong])
        C3.append(Co[wrong])
        X3 += [XgW, Xb]
        D3 += [rdir @ Rw.T, bdir]
        C3 += [gcol, bcol]
        X3, D3, C3 = np.concatenate(X3), np.concatenate(D3), np.concatenate(C3)
        n3 = len(X3)
        P3 = Primitives3D(X3, D3, np.zeros(n3), C3, np.ones(n3), np.full(n3, .008), "W")
        yield X_WO, P3, obs2[0], obs2[1], stereo, opening


def run_synthetic(frames=20, seed=0):
    state = A.AccumulationState.empty()
    reports = []
    params = A.AccumulationParams()
    for X_WO, P3, left, right, stereo, opening in synthetic_frames(frames, seed):
        state, rep = A.accumulate_frame(state, X_WO, P3, left, right, stereo,
                                        opening=opening, params=params)
        reports.append(rep)
    return state, reports, box_edges()[0]


def test_synthetic_accumulation_keeps_the_object_and_drops_the_rest():
    state, reports, Xo = run_synthetic()
    model = state.model()
    assert len(model) >= 0.6 * len(Xo)
    tree = cKDTree(Xo)
    dist = lambda p: tree.query(p)[0]
    # the model is the object: within 3 mm of a true edge, nothing of gripper or background
    # (with the paper's α, β, γ a wrong match confirmed 4 times of 5 keeps 0.81: a few stay)
    assert within_fraction(model.X, dist, 0.005) >= 0.92
    assert within_fraction(model.X, dist, 0.003) >= 0.90
    # wrong stereo matches sliding along a contour are confirmed like true ones (γ); asking for a
    # second stereo reconstruction removes them
    strict = state.model(min_observations=2)
    assert within_fraction(strict.X, dist, 0.003) >= 0.98 and len(strict) >= 0.5 * len(Xo)
    assert not np.any(pg70.points_in_gripper_boxes(model.X, 0.05, 0.0))
    # coverage of the true edge points by the model
    assert np.mean(cKDTree(model.X).query(Xo)[0] < 0.006) >= 0.75
    # confidences of the model are fixed and high
    assert np.all(state.fixed[state.model_mask()]) and np.all(model.confidence >= 0.5)
    # measured rates: correct ones confirmed often, erroneous ones rarely
    rates = estimate_rates(reports, dist, 0.003)
    assert rates.beta > 0.6 and rates.gamma < 0.3
    # most entries are background, clutter and wrong matches (true ones enter once, then merge)
    assert 0.05 < rates.alpha < 0.6
    # the gripper's contours were eliminated every frame
    assert all(r.eliminated_gripper > 0 for r in reports)
    # bookkeeping: ids unique, counts consistent
    assert len(np.unique(state.ids)) == len(state)
    assert reports[-1].num_accumulated == len(state)


def test_accumulate_frame_input_errors():
    s = A.AccumulationState.empty()
    cam = look_at(np.array([0, 0.6, 0.5]), np.zeros(3), "c")
    st = StereoCalibration(cam, cam)
    P = Primitives3D.empty("O")
    with pytest.raises(InputError):
        A.accumulate_frame(s, np.eye(4), P, Primitives2D.empty(), Primitives2D.empty(), st)
    with pytest.raises(InputError):
        A.accumulate_frame(s, np.eye(3), Primitives3D.empty(), Primitives2D.empty(),
                           Primitives2D.empty(), st)
    with pytest.raises(InputError):
        A.AccumulationParams(beta=1.5)
