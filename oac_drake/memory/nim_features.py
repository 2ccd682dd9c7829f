"""Perceptual front-end of NIM / NIM-CLASS (paper B §2 and §5.1): fixations, features, gist.

Paper B §2: "the perceptual preprocessing stage saccadically selects image samples (i.e.
fixations) in a saliency-based manner (along the contours in the image). For each fixation,
visual input is translated into a feature vector ... a multi-scale wavelet decomposition (we use
the steerable pyramid) followed by a principal component analysis."

Here:

* **Candidate fixations** are the contour locations of the image: Canny edges of the blurred
  grey image, thinned to at most one location per ``spacing`` × ``spacing`` cell and kept
  ``border`` pixels away from the image edge (:func:`contour_locations`).
* **Local features.** The steerable pyramid (``pyrtools.SteerablePyramidFreq``, complex
  (quadrature) bands, ``n_scales`` scales × ``n_orientations`` orientations) is computed once
  for the whole image; the fixated patch of side ``patch_size`` is the window of every band
  around the fixation, and each band's local energy |b| is averaged over a ``grid`` × ``grid``
  partition of the window. That equals filtering the cropped patch except that the patch's own
  border does not create spurious responses, and it costs one pyramid per image instead of one
  per fixation. The vector (``n_scales · n_orientations · grid²`` numbers) is divided by its
  L2 norm: band-pass filtering removes additive brightness, the norm removes a contrast gain,
  so a uniform brightness/contrast change leaves the feature unchanged. PCA (fitted on the
  stored samples, :mod:`oac_drake.memory.nim_class`) reduces it to the feature vector.
* **Gist** (§5.1): the image downscaled to 8 × 8 pixels, filtered with the same oriented
  steerable filters (one scale, real part), the responses concatenated and L2-normalised; PCA to
  (at most) 50 dimensions happens in the memory.

Defaults are for 128–256 px images (the paper used 165 × 165 faces): patch 32 px, 3 scales,
4 orientations, 4 × 4 grid (192-D before PCA).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.errors import InputError


@dataclass(frozen=True)
class FeatureParams:
    """Parameters of the perceptual front-end (defaults stated in the module docstring)."""

    patch_size: int = 64        # side of the fixated patch, pixels
    n_scales: int = 4           # steerable pyramid height
    n_orientations: int = 4     # oriented bands per scale (pyramid order + 1)
    grid: int = 4               # each band's patch window pooled into grid × grid cells
    blur_sigma: float = 1.0     # Gaussian blur before Canny, pixels
    canny_low: float = 30.0     # Canny hysteresis thresholds (on 0..255 grey levels)
    canny_high: float = 80.0
    spacing: int = 2            # at most one candidate fixation per spacing × spacing cell
    border: int = 4             # candidate fixations keep this far from the image border
    gist_size: int = 8          # gist: image downscaled to gist_size × gist_size (§5.1)
    compress: float = 1.0       # pooled energies raised to this power before normalising
    color_weight: float = 0.0   # > 0: append the patch's rg-chromaticity (2 × 2 cells) × weight

    def __post_init__(self):
        for name in ("patch_size", "n_scales", "n_orientations", "grid", "spacing", "gist_size"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"FeatureParams.{name}: expected a positive integer, got {v!r}")
        if self.patch_size < self.grid:
            raise InputError(f"FeatureParams.patch_size ({self.patch_size}) must be >= grid "
                             f"({self.grid})")
        if not 0 <= self.canny_low <= self.canny_high:
            raise InputError("FeatureParams: expected 0 <= canny_low <= canny_high, got "
                             f"{self.canny_low}, {self.canny_high}")
        if self.border < 0 or self.blur_sigma < 0:
            raise InputError("FeatureParams: border and blur_sigma must be >= 0")

    @property
    def dim(self) -> int:
        """Length of the raw (pre-PCA) local feature vector."""
        return self.n_scales * self.n_orientations * self.grid ** 2 + (
            8 if self.color_weight > 0 else 0)


@dataclass(frozen=True)
class ImageFeatures:
    """Everything NIM-CLASS needs from one image, computed once and reused.

    Attributes:
        xy: (N, 2) candidate fixation locations (u, v) in pixels (contour locations).
        raw: (N, D) float32 local feature vector (pre-PCA) of each candidate.
        gist: (G,) raw global representation (pre-PCA).
        shape: (H, W) of the image.
    """

    xy: np.ndarray
    raw: np.ndarray
    gist: np.ndarray
    shape: tuple[int, int]

    def __len__(self) -> int:
        return int(self.xy.shape[0])


class _Gray(np.ndarray):
    """Marks an array already converted by :func:`to_gray` (0..255 float), to skip re-conversion."""


def to_gray(image: np.ndarray, name: str = "image") -> np.ndarray:
    """(H, W) float64 grey levels in 0..255 from a grey, RGB or RGBA array (uint8 or float)."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        rgb = img[:, :, :3].astype(np.float64)
        gray = rgb @ np.array([0.299, 0.587, 0.114])
    elif img.ndim == 2:
        gray = img.astype(np.float64)
    else:
        raise InputError(f"{name}: expected an (H, W), (H, W, 3) or (H, W, 4) image, got shape "
                         f"{img.shape}")
    if img.dtype.kind == "f" and gray.size and gray.max() <= 1.0:
        gray = gray * 255.0
    if not np.all(np.isfinite(gray)):
        raise InputError(f"{name}: contains NaN or infinite values")
    if min(gray.shape) < 16:
        raise InputError(f"{name}: image of shape {gray.shape} too small (need >= 16 px)")
    return gray


def contour_locations(image: np.ndarray, params: FeatureParams = FeatureParams()) -> np.ndarray:
    """Candidate fixations of §2: (N, 2) contour locations (u, v), float, row-major order.

    Canny edges of the Gaussian-blurred grey image, at most one per ``spacing`` cell (the first
    in raster order), at least ``border`` pixels from the image edge. May be empty.
    """
    import cv2

    gray = image if isinstance(image, _Gray) else to_gray(image)
    g8 = np.clip(gray, 0, 255).astype(np.uint8)
    if params.blur_sigma > 0:
        g8 = cv2.GaussianBlur(g8, (0, 0), params.blur_sigma)
    edges = cv2.Canny(g8, params.canny_low, params.canny_high, L2gradient=True)
    b = params.border
    if b > 0:
        edges[:b, :] = 0
        edges[-b:, :] = 0
        edges[:, :b] = 0
        edges[:, -b:] = 0
    v, u = np.nonzero(edges)
    if params.spacing > 1 and u.size:
        w_cells = gray.shape[1] // params.spacing + 1
        cell = (v // params.spacing) * w_cells + (u // params.spacing)
        _, first = np.unique(cell, return_index=True)
        first.sort()
        u, v = u[first], v[first]
    return np.stack([u, v], axis=1).astype(np.float64)


def _pyramid_bands(gray: np.ndarray, params: FeatureParams) -> list[np.ndarray]:
    import pyrtools as pt

    h, w = gray.shape
    max_h = int(np.floor(np.log2(min(h, w)))) - 2
    if params.n_scales > max_h:
        raise InputError(f"FeatureParams.n_scales={params.n_scales}: an image of {h}x{w} allows "
                         f"at most {max_h} pyramid scales")
    pyr = pt.pyramids.SteerablePyramidFreq(np.asarray(gray) / 255.0, height=params.n_scales,
                                           order=params.n_orientations - 1, is_complex=True)
    return [np.abs(pyr.pyr_coeffs[(k, o)]).astype(np.float32)
            for k in range(params.n_scales) for o in range(params.n_orientations)]


def local_features(image: np.ndarray, xy: np.ndarray,
                   params: FeatureParams = FeatureParams(),
                   rgb: np.ndarray | None = None) -> np.ndarray:
    """(N, D) float32 raw local features of the patches centred at ``xy`` (module docstring)."""
    import cv2

    if rgb is None and np.ndim(image) == 3:
        rgb = np.asarray(image)
    gray = image if isinstance(image, _Gray) else to_gray(image)
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise InputError(f"xy: expected shape (N, 2), got {xy.shape}")
    n = xy.shape[0]
    if n == 0:
        return np.zeros((0, params.dim), np.float32)
    if rgb is not None and rgb.dtype.kind == "f" and rgb.max() <= 1.0:
        rgb = rgb * 255.0
    bands = _pyramid_bands(gray, params)
    g = params.grid
    # centres of the grid cells relative to the fixation, base-resolution pixels
    offs = (np.arange(g) + 0.5) * params.patch_size / g - params.patch_size / 2.0
    oy, ox = np.meshgrid(offs, offs, indexing="ij")
    out = np.empty((n, len(bands), g * g), np.float32)
    for bi, band in enumerate(bands):
        k = bi // params.n_orientations
        f = 2.0 ** k
        cell = max(1, int(round(params.patch_size / (g * f))))
        pooled = cv2.blur(band, (cell, cell), borderType=cv2.BORDER_REFLECT)
        hb, wb = pooled.shape
        # sample positions in band pixels (band pixel i covers base pixels [i f, (i+1) f))
        su = (xy[:, 0:1] + ox.reshape(1, -1) + 0.5) / f - 0.5
        sv = (xy[:, 1:2] + oy.reshape(1, -1) + 0.5) / f - 0.5
        iu = np.clip(np.rint(su), 0, wb - 1).astype(np.intp)
        iv = np.clip(np.rint(sv), 0, hb - 1).astype(np.intp)
        out[:, bi, :] = pooled[iv, iu]
    out = out.reshape(n, -1)
    if params.compress != 1.0:
        out = out ** np.float32(params.compress)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    out /= np.maximum(norm, 1e-12)
    if params.color_weight > 0:
        if rgb is None:
            raise InputError("local_features: color_weight > 0 needs an RGB image")
        out = np.concatenate([out, params.color_weight * _chroma_cells(rgb, xy, params)], axis=1)
    return out


def _chroma_cells(rgb: np.ndarray, xy: np.ndarray, params: FeatureParams) -> np.ndarray:
    """(N, 8) rg chromaticity R/(R+G+B), G/(R+G+B) averaged over 2 × 2 cells of the patch.

    Chromaticity does not change with the intensity of the light, so shading and brightness
    changes leave it alone; dark pixels (sum < 30 of 765) count as grey (1/3, 1/3).
    """
    import cv2

    rgb = np.asarray(rgb, dtype=np.float32)[:, :, :3]
    tot = rgb.sum(axis=2)
    dark = tot < 30.0
    chrom = rgb[:, :, :2] / np.maximum(tot, 1e-6)[:, :, None]
    chrom[dark] = 1.0 / 3.0
    chrom -= 1.0 / 3.0
    cell = max(1, params.patch_size // 2)
    pooled = cv2.blur(chrom, (cell, cell), borderType=cv2.BORDER_REFLECT)
    h, w = tot.shape
    offs = np.array([-0.25, 0.25]) * params.patch_size
    oy, ox = np.meshgrid(offs, offs, indexing="ij")
    iu = np.clip(np.rint(xy[:, 0:1] + ox.reshape(1, -1)), 0, w - 1).astype(np.intp)
    iv = np.clip(np.rint(xy[:, 1:2] + oy.reshape(1, -1)), 0, h - 1).astype(np.intp)
    return pooled[iv, iu].reshape(xy.shape[0], -1).astype(np.float32)


def gist_features(image: np.ndarray, params: FeatureParams = FeatureParams()) -> np.ndarray:
    """Raw global representation of §5.1: 8×8 image → oriented steerable filters → vector."""
    import cv2
    import pyrtools as pt

    gray = image if isinstance(image, _Gray) else to_gray(image)
    s = params.gist_size
    small = cv2.resize(np.asarray(gray), (s, s), interpolation=cv2.INTER_AREA) / 255.0
    pyr = pt.pyramids.SteerablePyramidFreq(small, height=1, order=params.n_orientations - 1,
                                           is_complex=False)
    vec = np.concatenate([np.asarray(pyr.pyr_coeffs[(0, o)]).ravel()
                          for o in range(params.n_orientations)])
    norm = np.linalg.norm(vec)
    return vec / norm if norm > 1e-12 else vec


def extract_image_features(image: np.ndarray,
                           params: FeatureParams = FeatureParams()) -> ImageFeatures:
    """Contour locations, their raw local features and the gist of one image (computed once)."""
    gray = to_gray(image).view(_Gray)
    xy = contour_locations(gray, params)
    raw = local_features(gray, xy, params, rgb=image if np.ndim(image) == 3 else None)
    return ImageFeatures(xy=xy, raw=raw, gist=gist_features(gray, params),
                         shape=(int(gray.shape[0]), int(gray.shape[1])))
