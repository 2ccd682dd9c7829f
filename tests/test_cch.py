"""Colour co-occurrence histograms (paper D §II-B)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from oac_drake.errors import InputError
from oac_drake.memory.cch import CCHExtractor


def _draw(size, hue_shift, deg=0.0):
    """A shaded multi-coloured object on black, drawn at ``size`` and turned by ``deg``."""
    img = np.zeros((size, size, 3), np.uint8)
    c, s = size // 2, size / 160
    cv2.ellipse(img, (c, c), (int(45 * s), int(30 * s)), 20, 0, 360, (200, 60 + hue_shift, 30),
                -1, cv2.LINE_AA)
    cv2.rectangle(img, (c - int(20 * s), c - int(10 * s)), (c + int(15 * s), c + int(25 * s)),
                  (40, 180, 90 + hue_shift), -1, cv2.LINE_AA)
    cv2.circle(img, (c + int(25 * s), c - int(15 * s)), int(12 * s), (230, 220, 40), -1,
               cv2.LINE_AA)
    yy, xx = np.mgrid[:size, :size]
    shade = 1 - 0.35 * ((xx - c) ** 2 + (yy - c) ** 2) / (c * c)   # lit-surface falloff
    img = np.clip(img * shade[..., None], 0, 255).astype(np.uint8)
    if deg:
        M = cv2.getRotationMatrix2D((size / 2 - 0.5, size / 2 - 0.5), deg, 1.0)
        img = cv2.warpAffine(img, M, (size, size), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0))
    return img


def _object_image(hue_shift=0, deg=0.0, size=160):
    """Like a render: drawn (and turned) at 4× and area-downsampled, so turning the object
    in the image plane is like rolling the camera, not resampling the final pixels."""
    return cv2.resize(_draw(4 * size, hue_shift, deg), (size, size), interpolation=cv2.INTER_AREA)


def _rel(a, b):
    return np.abs(a - b).sum() / np.abs(a).sum()


@pytest.fixture(scope="module")
def fitted():
    imgs = [_object_image(hue_shift=10 * s) for s in range(3)]
    return CCHExtractor(seed=0).fit(imgs), imgs


def test_shape_and_normalisation(fitted):
    ex, imgs = fitted
    F = ex.transform(imgs)
    assert F.shape == (3, 320) and ex.n_features == 320
    np.testing.assert_allclose(F.reshape(3, 4, 80).sum(-1), ex.feature_scale)
    assert (F >= 0).all()


def test_rotation_invariance_in_image_plane(fitted):
    ex, imgs = fitted
    img = imgs[0]
    f0 = ex.transform_one(img)
    # Quarter turns map the 8-neighbourhood onto itself: exactly invariant.
    np.testing.assert_allclose(ex.transform_one(np.ascontiguousarray(np.rot90(img))), f0,
                               atol=1e-9)
    np.testing.assert_allclose(ex.transform_one(np.ascontiguousarray(img[::-1, ::-1])), f0,
                               atol=1e-9)
    # Arbitrary angles: within 20% relative L1 (measured ≈ 14%), while a differently
    # coloured variant of the same shape is more than twice as far.
    other = ex.transform_one(_object_image(hue_shift=60))
    for deg in (15, 30, 45, 70):
        d = _rel(f0, ex.transform_one(_object_image(deg=deg)))
        assert d < 0.20, (deg, d)
        assert d < 0.5 * _rel(f0, other)


def test_background_pairs_ignored(fitted):
    ex, imgs = fitted
    big = np.zeros((240, 240, 3), np.uint8)
    big[40:200, 40:200] = imgs[0]
    np.testing.assert_allclose(ex.transform_one(big), ex.transform_one(imgs[0]), atol=1e-9)


def test_cch_round_trip_arrays(fitted):
    ex, imgs = fitted
    back = CCHExtractor.from_arrays(ex.to_arrays())
    np.testing.assert_array_equal(back.transform(imgs), ex.transform(imgs))


def test_cch_bad_input():
    with pytest.raises(InputError, match="empty"):
        CCHExtractor().fit([])
    with pytest.raises(InputError, match="different sizes"):
        CCHExtractor().fit([np.zeros((8, 8, 3), np.uint8), np.zeros((9, 8, 3), np.uint8)])
    with pytest.raises(InputError, match="no foreground"):
        CCHExtractor().fit([np.zeros((8, 8, 3), np.uint8)])
    with pytest.raises(InputError, match="not fitted"):
        CCHExtractor().transform_one(np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(InputError, match="RGB"):
        CCHExtractor().fit(np.zeros((2, 8, 8)))
