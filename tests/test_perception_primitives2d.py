"""2D multi-modal primitives on synthetic images with known answers (paper E §2.1)."""

import cv2
import numpy as np
import pytest

from oac_drake.errors import InputError
from oac_drake.perception.primitives2d import Primitive2DParams, extract_primitives_2d


def _slanted_step(angle_deg, size=160, s=8, dark=(200, 40, 30), bright=(40, 60, 210)):
    """Anti-aliased step edge through the image centre with tangent angle ``angle_deg``.

    Pixels with (x - c)·n > 0, n = (-sin θ, cos θ), i.e. on the *right* side, get ``bright``."""
    a = np.radians(angle_deg)
    yy, xx = np.mgrid[0:size * s, 0:size * s]
    X = (xx + 0.5) / s - 0.5
    Y = (yy + 0.5) / s - 0.5
    c = size / 2.0
    dist = -(X - c) * np.sin(a) + (Y - c) * np.cos(a)
    m = cv2.resize((dist > 0).astype(np.float32), (size, size), interpolation=cv2.INTER_AREA)
    img = (1 - m)[..., None] * np.array(dark, float) + m[..., None] * np.array(bright, float)
    return np.round(img).astype(np.uint8), c, a


@pytest.mark.parametrize("angle", [0.0, 30.0, 75.0, 120.0, 160.0])
def test_step_edge_position_orientation_phase_colours(angle):
    img, c, a = _slanted_step(angle)
    P = extract_primitives_2d(img)
    assert len(P) >= 10
    dist = -(P.x[:, 0] - c) * np.sin(a) + (P.x[:, 1] - c) * np.cos(a)
    assert np.abs(dist).max() < 0.25, "primitives must lie on the edge (sub-pixel)"
    dth = np.abs(np.angle(np.exp(2j * (P.theta - a)))) / 2
    assert np.degrees(dth).max() < 2.0
    # dark side (red) has the larger luminance here? compute: the brighter side sets the sign
    lum = lambda rgb: 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]
    right_brighter = lum((40, 60, 210)) > lum((200, 40, 30))
    expected = np.pi / 2 if right_brighter else -np.pi / 2
    assert np.degrees(np.abs(P.phase - expected)).max() < 15.0, "step phase must be ±π/2"
    # colours: left side (x - d n) is the 'dark' colour, right side the 'bright' one
    np.testing.assert_allclose(P.color[:, 0].mean(0), np.array([200, 40, 30]) / 255, atol=0.03)
    np.testing.assert_allclose(P.color[:, 2].mean(0), np.array([40, 60, 210]) / 255, atol=0.03)
    assert np.all((P.theta >= 0) & (P.theta < np.pi))


def test_sparse_winner_take_all_patches_do_not_overlap():
    rng = np.random.default_rng(3)
    img = np.full((240, 320, 3), 50, np.uint8)
    for _ in range(15):
        x, y = rng.integers(10, 300), rng.integers(10, 220)
        cv2.rectangle(img, (int(x), int(y)), (int(x + rng.integers(10, 80)), int(y + rng.integers(10, 80))),
                      tuple(int(v) for v in rng.integers(0, 255, 3)), -1)
    p = Primitive2DParams(patch_size=7.0)
    P = extract_primitives_2d(img, params=p)
    assert len(P) > 50
    from scipy.spatial import cKDTree
    d, _ = cKDTree(np.round(P.x)).query(np.round(P.x), k=2)
    assert d[:, 1].min() >= p.patch_size - 1.5   # sub-pixel refinement moves < 0.5 px each
    assert np.all(np.diff(P.energy[np.argsort(-P.energy)]) <= 0)


@pytest.mark.parametrize("bright", [True, False])
def test_thin_line_has_line_phase(bright):
    bg, fg = (30, 220) if bright else (220, 30)
    img = np.full((120, 120, 3), bg, np.uint8)
    img[:, 60] = fg
    P = extract_primitives_2d(img)
    assert len(P) >= 8
    np.testing.assert_allclose(P.x[:, 0], 60.0, atol=0.3)
    expected = 0.0 if bright else np.pi
    err = np.abs(np.angle(np.exp(1j * (P.phase - expected))))
    assert np.degrees(err).max() < 20.0
    assert np.allclose(np.degrees(P.theta), 90.0, atol=2.0)
    # middle colour is the line colour, both sides the background
    assert abs(P.color[:, 1, 0].mean() * 255 - fg) < 0.5 * abs(fg - bg)
    np.testing.assert_allclose(P.color[:, [0, 2], 0] * 255, bg, atol=12)


def test_shifted_image_gives_the_shift_as_flow():
    rng = np.random.default_rng(0)
    base = np.full((200, 240, 3), 90, np.uint8)
    for _ in range(25):
        x, y = rng.integers(0, 220), rng.integers(0, 180)
        cv2.circle(base, (int(x), int(y)), int(rng.integers(5, 25)),
                   tuple(int(v) for v in rng.integers(0, 255, 3)), -1)
    shift = np.array([3.0, -2.0])
    M = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    cur = cv2.warpAffine(base, M, (240, 200), borderMode=cv2.BORDER_REFLECT)
    P = extract_primitives_2d(cur, previous_rgb=base)
    inner = np.all((P.x > 20) & (P.x < [220, 180]), axis=1)
    assert inner.sum() > 30
    med = np.median(P.flow[inner], axis=0)
    np.testing.assert_allclose(med, shift, atol=0.2)
    assert np.mean(np.linalg.norm(P.flow[inner] - shift, axis=1) < 0.5) > 0.8
    assert np.all(extract_primitives_2d(cur).flow == 0)


def test_uniform_and_bad_images():
    assert len(extract_primitives_2d(np.full((64, 64, 3), 128, np.uint8))) == 0
    assert len(extract_primitives_2d(np.zeros((64, 64, 3), np.uint8))) == 0
    with pytest.raises(InputError, match="image_rgb"):
        extract_primitives_2d(np.zeros((64, 64), np.uint8))
    with pytest.raises(InputError, match="too small"):
        extract_primitives_2d(np.zeros((0, 0, 3), np.uint8))
    with pytest.raises(InputError, match="NaN"):
        extract_primitives_2d(np.full((32, 32, 3), np.nan, np.float32))
    with pytest.raises(InputError, match="previous_rgb"):
        extract_primitives_2d(np.zeros((64, 64, 3), np.uint8), np.zeros((32, 64, 3), np.uint8))
    with pytest.raises(InputError, match="wavelength"):
        extract_primitives_2d(np.zeros((64, 64, 3), np.uint8), params=Primitive2DParams(wavelength=0))
    # RGBA accepted (alpha ignored)
    img, _, _ = _slanted_step(30.0, size=64)
    rgba = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
    assert len(extract_primitives_2d(rgba)) == len(extract_primitives_2d(img))


def test_noise_adaptive_threshold_keeps_primitives_on_the_edge():
    img, c, a = _slanted_step(30.0, size=200, dark=(40, 40, 40), bright=(200, 200, 200))
    rng = np.random.default_rng(0)
    noisy = np.clip(img + rng.normal(0, 10, img.shape), 0, 255).astype(np.uint8)
    P = extract_primitives_2d(noisy)
    dist = -(P.x[:, 0] - c) * np.sin(a) + (P.x[:, 1] - c) * np.cos(a)
    assert len(P) >= 20
    assert np.mean(np.abs(dist) < 1.0) > 0.9, "noise must not create primitives off the edge"
    # without the noise estimate the fixed threshold lets the noise through
    P0 = extract_primitives_2d(noisy, params=Primitive2DParams(noise_factor=0.0))
    assert len(P0) > 3 * len(P)
