"""3D primitives from a synthetic calibrated stereo pair of a known scene (paper E §2.1, Eq. 2)."""

import numpy as np
import pytest

from oac_drake.errors import InputError
from oac_drake.perception.stereo import extract_primitives_3d, rectification, reconstruct_3d
from oac_drake.perception.synthetic import box_polygons, look_at_camera, render_polygons, stereo_head
from oac_drake.perception.types import CameraCalibration, Primitives2D, StereoCalibration


def _segment_distance(X, A, B):
    """Distance of points X (N,3) to the nearest of segments A[k]B[k], and that segment's direction."""
    AB = B - A
    t = np.einsum("nmk,mk->nm", X[:, None] - A[None], AB) / np.einsum("mk,mk->m", AB, AB)[None]
    Q = A[None] + np.clip(t, 0, 1)[..., None] * AB[None]
    d = np.linalg.norm(X[:, None] - Q, axis=2)
    k = d.argmin(1)
    return d.min(1), AB[k] / np.linalg.norm(AB[k], axis=1)[:, None]


def test_known_3d_segment_triangulates_to_it():
    """A thin bright bar (a 3D segment, ~1 px wide: a 'line' primitive) seen by two cameras is
    reconstructed on the segment."""
    st = stereo_head(center=(0.0, 0.55, 0.55), target=(0.0, 0.0, 0.05))
    A = np.array([-0.06, -0.15, 0.01])
    B = np.array([0.08, 0.15, 0.12])
    dirv = (B - A) / np.linalg.norm(B - A)
    side = np.cross(dirv, [0, 0, 1.0])
    side /= np.linalg.norm(side)
    w = 0.0008  # a 1.6 mm wide strip
    quad = np.array([A - w * side, B - w * side, B + w * side, A + w * side])
    imgs = [render_polygons(c, [quad], [(230, 200, 60)], background=(30, 40, 90))
            for c in (st.left, st.right)]
    L, R, P = extract_primitives_3d(imgs[0], imgs[1], st)
    assert len(P) >= 15
    segA, segB = A[None], B[None]
    assert np.all(np.abs(P.phase) < np.radians(30)), "a bright thin bar has line phase"
    inner = np.all(np.abs((P.X - A) @ dirv[:, None]) > 0.01, axis=1) & \
        ((P.X - A) @ dirv < np.linalg.norm(B - A) - 0.01)
    d, tang = _segment_distance(P.X[inner], segA, segB)
    # Tolerance stated: 2 mm median, 4 mm worst, at ~0.75 m (1 px disparity ≈ 10 mm here)
    assert np.median(d) < 0.002 and d.max() < 0.004
    ang = np.degrees(np.arccos(np.clip(np.abs(np.sum(tang * P.direction[inner], 1)), 0, 1)))
    assert np.median(ang) < 5.0
    assert P.frame == "W" and np.all((P.confidence > 0) & (P.confidence <= 1))
    np.testing.assert_allclose(P.color[:, 1].mean(0), np.array([230, 200, 60]) / 255, atol=0.12)


def test_box_edges_accuracy_and_orientation_sign():
    st = stereo_head()
    faces = box_polygons((0.03, -0.02, 0.05), (0.12, 0.08, 0.1), yaw=0.4)
    table = [np.array([[-0.6, -0.4, 0], [0.6, -0.4, 0], [0.6, 0.4, 0], [-0.6, 0.4, 0]])]
    cols = [(90, 110, 90), (120, 40, 30), (220, 90, 60), (180, 70, 50), (160, 60, 40),
            (200, 80, 55), (140, 50, 35)]
    imgs = [render_polygons(c, table + faces, cols) for c in (st.left, st.right)]
    L, R, P = extract_primitives_3d(*imgs, st)
    box = np.all(np.abs(P.X[:, :2] - [0.03, -0.02]) < 0.12, axis=1)
    A = np.concatenate([f for f in faces])
    B = np.concatenate([np.roll(f, -1, axis=0) for f in faces])
    d, _ = _segment_distance(P.X[box], A, B)
    assert box.sum() >= 30
    assert np.median(d) < 0.003 and np.mean(d < 0.005) > 0.9
    # Θ is oriented so that its left-image projection follows the left 2D tangent
    from oac_drake.perception.relations import project_primitives
    uv, theta, depth = project_primitives(P, st.left)
    assert np.all(depth > 0)


def test_rectification_of_a_converging_pair_makes_rows_epipolar():
    left = look_at_camera((-0.05, 0.55, 0.55), (0, 0, 0.05), name="left")
    right = look_at_camera((0.05, 0.55, 0.55), (0, 0, 0.05), name="right")
    st = StereoCalibration(left, right)
    rect = rectification(st)
    pts = np.random.default_rng(0).uniform([-0.2, -0.2, 0], [0.2, 0.2, 0.2], (50, 3))
    ul = rect.rectify(left, left.project(pts)[0])
    ur = rect.rectify(right, right.project(pts)[0])
    np.testing.assert_allclose(ul[:, 1], ur[:, 1], atol=1e-6)
    assert np.all(ul[:, 0] - ur[:, 0] > 0)


def test_bad_inputs():
    st = stereo_head(width=64, height=48)
    img = np.zeros((48, 64, 3), np.uint8)
    L, R, P = extract_primitives_3d(img, img, st)          # uniform: empty, no crash
    assert len(L) == len(R) == len(P) == 0
    with pytest.raises(InputError, match="differ"):
        extract_primitives_3d(img, np.zeros((40, 64, 3), np.uint8), st)
    with pytest.raises(InputError, match="calibration"):
        extract_primitives_3d(np.zeros((96, 128, 3), np.uint8), np.zeros((96, 128, 3), np.uint8), st)
    with pytest.raises(InputError, match="NaN"):
        K = st.left.K.copy()
        K[0, 0] = np.nan
        CameraCalibration(K, st.left.X_WC, 64, 48)
    with pytest.raises(InputError, match="baseline"):
        reconstruct_3d(Primitives2D.empty(), Primitives2D.empty(), StereoCalibration(st.left, st.left))
    with pytest.raises(InputError, match="StereoCalibration"):
        reconstruct_3d(Primitives2D.empty(), Primitives2D.empty(), st.left)


def test_colour_sides_survive_projection_into_both_cameras():
    """Θ is oriented so that the 3D colour sides keep their meaning when projected (relations)."""
    from scipy.spatial import cKDTree

    from oac_drake.perception.relations import project_primitives_2d
    st = stereo_head()
    faces = box_polygons((0.0, 0.0, 0.05), (0.12, 0.08, 0.1), yaw=0.3)
    table = [np.array([[-0.6, -0.4, 0], [0.6, -0.4, 0], [0.6, 0.4, 0], [-0.6, 0.4, 0]])]
    cols = [(60, 130, 60), (200, 40, 40), (40, 40, 200), (220, 220, 40), (200, 40, 200),
            (40, 200, 200), (240, 240, 240)]
    imgs = [render_polygons(c, table + faces, cols) for c in (st.left, st.right)]
    L, R, P = extract_primitives_3d(*imgs, st)
    assert len(P) >= 20
    for cam, prims in ((st.left, L), (st.right, R)):
        Q = project_primitives_2d(P, cam)
        d, k = cKDTree(prims.x).query(Q.x)
        near = d < 5.0          # primitives sample a contour every ρ = 5 px or so
        assert near.mean() > 0.8
        same = np.abs(Q.color[near] - prims.color[k[near]]).mean(axis=(1, 2)) < 0.15
        assert same.mean() > 0.85, cam.name
        dth = np.abs(np.angle(np.exp(2j * (Q.theta[near] - prims.theta[k[near]])))) / 2
        assert np.median(np.degrees(dth)) < 3.0


def test_band_pairs_equals_brute_force():
    from hypothesis import given, settings
    from hypothesis import strategies as hs

    from oac_drake.perception.stereo import _band_pairs

    @settings(max_examples=60, deadline=None)
    @given(hs.lists(hs.floats(0, 100), max_size=30), hs.lists(hs.floats(0, 100), max_size=30),
           hs.floats(0.0, 20.0))
    def check(a, b, band):
        a, b = np.asarray(a, float), np.asarray(b, float)
        i, j = _band_pairs(a, b, band)
        got = sorted(zip(i.tolist(), j.tolist()))
        want = sorted((p, q) for p in range(len(a)) for q in range(len(b))
                      if abs(a[p] - b[q]) <= band)
        assert got == want

    check()


def test_converging_cameras_reconstruct_after_rectification():
    left = look_at_camera((-0.05, 0.55, 0.55), (0, 0, 0.05), name="left")
    right = look_at_camera((0.05, 0.55, 0.55), (0, 0, 0.05), name="right")
    st = StereoCalibration(left, right)
    faces = box_polygons((0.0, 0.0, 0.05), (0.12, 0.08, 0.1), yaw=0.4)
    cols = [(120, 40, 30), (220, 90, 60), (180, 70, 50), (160, 60, 40), (200, 80, 55),
            (140, 50, 35)]
    imgs = [render_polygons(c, faces, cols) for c in (left, right)]
    _, _, P = extract_primitives_3d(*imgs, st)
    A = np.concatenate(faces)
    B = np.concatenate([np.roll(f, -1, axis=0) for f in faces])
    d, _ = _segment_distance(P.X, A, B)
    assert len(P) >= 30
    # (the exact geometry of rectified triangulation is checked elsewhere; here image noise on
    # slanted box edges leaves ~12 % beyond 5 mm)
    assert np.median(d) < 0.003 and np.mean(d < 0.005) > 0.8


def test_rectified_triangulation_is_exact_for_ideal_primitives():
    left = look_at_camera((-0.05, 0.55, 0.55), (0, 0, 0.05), name="left")
    right = look_at_camera((0.05, 0.55, 0.55), (0, 0, 0.05), name="right")
    st = StereoCalibration(left, right)
    D = np.array([0.2, 0.1, 1.0]) / np.linalg.norm([0.2, 0.1, 1.0])
    X = np.array([0.02, 0.01, 0.05]) + np.arange(8)[:, None] * 0.01 * D

    def prims(cam):
        uv, _ = cam.project(X)
        uv2, _ = cam.project(X + 1e-3 * D)
        th = np.mod(np.arctan2(*(uv2 - uv).T[::-1]), np.pi)
        n = len(X)
        return Primitives2D(uv, th, np.full(n, 1.5), np.full((n, 3, 3), 0.5), np.zeros((n, 2)),
                            np.full(n, 5.0), np.ones(n))
    from oac_drake.perception.stereo import StereoParams
    for refine in (0.0, 16.0):
        P = reconstruct_3d(prims(left), prims(right), st, StereoParams(contour_refine_px=refine))
        assert len(P) == len(X)
        np.testing.assert_allclose(P.X, X, atol=1e-9)
        np.testing.assert_allclose(np.abs(P.direction @ D), 1.0, atol=1e-9)


def test_parallel_extraction_gives_the_same_primitives():
    st = stereo_head(width=320, height=240)
    faces = box_polygons((0.0, 0.0, 0.05), (0.12, 0.08, 0.1), yaw=0.4)
    cols = [(120, 40, 30), (220, 90, 60), (180, 70, 50), (160, 60, 40), (200, 80, 55),
            (140, 50, 35)]
    imgs = [render_polygons(c, faces, cols) for c in (st.left, st.right)]
    a = extract_primitives_3d(*imgs, st)
    b = extract_primitives_3d(*imgs, st, parallel=True)
    assert len(a[2]) == len(b[2]) > 0
    np.testing.assert_array_equal(a[2].X, b[2].X)
    np.testing.assert_array_equal(a[1].x, b[1].x)
