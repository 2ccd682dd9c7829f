"""2D multi-modal primitives π = (x, θ, ω, c, f, ρ) of one colour image (paper E §2.1, Eq. 1).

The *early cognitive vision* front end of paper E (Krüger et al.) describes an image by sparse,
local, multi-modal contour descriptors ("primitives"). This module extracts them:

1. **Quadrature filter (monogenic signal).** The intensity image is band-pass filtered with a
   radial log-Gabor filter ``G(q) = exp(-log²(q/q0) / (2 log² σ))``, ``q0 = 1/λ``; the even
   response ``e`` is the band-passed image and the two odd responses ``(r1, r2)`` are its Riesz
   transform (frequency response ``-i q_u/|q|``, ``-i q_v/|q|``), all via one forward real DFT
   and three inverse ones (OpenCV, CCS-packed spectra). Local energy
   ``A = sqrt(e² + r1² + r2²)``, normalised so that a unit intensity step gives ``A = 1``.
2. **Orientation θ** of the edge tangent from the orientation tensor of the odd responses
   (Gaussian-averaged ``r rᵀ``; stable on lines where ``r`` vanishes at the centre), and the
   **phase** ``ω = atan2(-r·n, e)`` with n = (-sin θ, cos θ): ω ≈ 0 bright line, |ω| ≈ π dark
   line, ω ≈ +π/2 step brighter on the *right* (x + d·n) side, ω ≈ -π/2 brighter on the left.
3. **Localisation.** Non-maximum suppression of ``A`` across the edge (along n), a contrast
   threshold, then a **winner-take-all** in decreasing energy that keeps a candidate only if no
   kept primitive lies within ``patch_size`` pixels — the generative patches do not overlap
   (paper E §2.1: "the sparseness is assured using a classical winner-take-all operation").
   The kept positions are refined to sub-pixel precision by a parabola through ``A`` at
   ``x - n, x, x + n``.
4. **Colour** sampled (bilinear) on the left ``x - d·n`` and right ``x + d·n`` of the edge
   (3×3-smoothed image) and in the middle ``x`` (raw image, so thin lines keep theirs);
   **optic flow** f by pyramidal Lucas–Kanade from the previous frame
   (``cv2.calcOpticalFlowPyrLK``, tracked backwards from the current positions), and the normal
   flow (1D search across the edge) where LK fails on a straight edge (aperture problem);
   **patch size** ρ.

Pure numpy/scipy/OpenCV; no pydrake.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from oac_drake.errors import InputError
from oac_drake.perception.types import Primitives2D

__all__ = ["Primitive2DParams", "MonogenicResponse", "monogenic", "extract_primitives_2d",
           "as_rgb_float", "bilinear"]


@dataclass(frozen=True)
class Primitive2DParams:
    """Parameters of :func:`extract_primitives_2d` (pixels unless stated).

    Attributes:
        wavelength: centre wavelength λ of the log-Gabor band-pass (one scale).
        bandwidth_sigma: σ of the log-Gabor (0.55 ≈ two octaves).
        patch_size: ρ, diameter of a primitive's patch; kept primitives are ≥ ρ apart.
        min_contrast: energy threshold as an intensity step in [0, 1] (unit step → energy 1).
        color_offset: distance d of the left/right colour samples from the edge (None: 0.6 ρ).
        border: primitives closer than this to the image border are dropped (None: ρ).
        tensor_sigma: σ of the Gaussian averaging the orientation tensor (None: λ/2).
        max_primitives: keep at most this many (strongest first); None for no limit.
        ringing_ratio: a candidate needs at least this fraction of the largest energy within λ
            (removes the filter's side lobes beside strong edges and lines; 0 disables).
        noise_factor: the threshold is at least this many times the median energy (noise
            estimate; inactive on clean images, 0 disables).
        flow_window: Lucas–Kanade window (pixels, odd), flow_levels: pyramid levels.
    """

    wavelength: float = 6.0
    bandwidth_sigma: float = 0.55
    patch_size: float = 5.0
    min_contrast: float = 0.04
    color_offset: float | None = None
    border: float | None = None
    tensor_sigma: float | None = None
    max_primitives: int | None = None
    ringing_ratio: float = 0.5
    noise_factor: float = 3.5
    flow_window: int = 21
    flow_levels: int = 3

    def validate(self) -> None:
        checks = {
            "wavelength": self.wavelength >= 2.0,
            "bandwidth_sigma": 0.0 < self.bandwidth_sigma < 1.0,
            "patch_size": self.patch_size >= 1.0,
            "min_contrast": self.min_contrast > 0.0,
            "flow_window": self.flow_window >= 3,
            "flow_levels": self.flow_levels >= 0,
        }
        for name, ok in checks.items():
            if not ok or not np.all(np.isfinite(float(getattr(self, name)))):
                raise InputError(f"Primitive2DParams.{name}: invalid value {getattr(self, name)!r}")

    @property
    def d_color(self) -> float:
        return 0.6 * self.patch_size if self.color_offset is None else float(self.color_offset)

    @property
    def border_px(self) -> float:
        return self.patch_size if self.border is None else float(self.border)


@dataclass(frozen=True)
class MonogenicResponse:
    """Dense quadrature-filter output of one image (float32 arrays of the image size)."""

    energy: np.ndarray      # A, normalised: unit step -> 1
    even: np.ndarray        # e
    odd_u: np.ndarray       # r1 (along +u)
    odd_v: np.ndarray       # r2 (along +v)
    normal_angle: np.ndarray  # angle of the edge normal from +u, from the orientation tensor


def _as_rgb_u8(image, name: str = "image") -> np.ndarray:
    """Validated (H, W, 3) uint8 RGB (float input in [0, 1] is rounded)."""
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4) and a.dtype == np.uint8 and min(a.shape[:2]) >= 16:
        return np.ascontiguousarray(a[:, :, :3])
    f = as_rgb_float(image, name)
    return np.round(f * 255.0).astype(np.uint8)


def as_rgb_float(image, name: str = "image") -> np.ndarray:
    """Validate an (H, W, 3|4) uint8 (or float in [0, 1]) image and return float32 RGB in [0, 1]."""
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise InputError(f"{name}: expected an (H, W, 3) RGB image, got shape {a.shape}")
    if a.shape[0] < 16 or a.shape[1] < 16:
        raise InputError(f"{name}: image {a.shape[1]}x{a.shape[0]} is too small (need >= 16x16)")
    a = a[:, :, :3]
    if a.dtype == np.uint8:
        return a.astype(np.float32) * np.float32(1.0 / 255.0)
    if np.issubdtype(a.dtype, np.floating):
        if not np.all(np.isfinite(a)):
            raise InputError(f"{name}: float image contains NaN/inf")
        if a.min() < -1e-6 or a.max() > 1.0 + 1e-6:
            raise InputError(f"{name}: float image must be in [0, 1], got [{a.min()}, {a.max()}]")
        return a.astype(np.float32)
    raise InputError(f"{name}: expected dtype uint8 (or float in [0, 1]), got {a.dtype}")


def _gray(rgb: np.ndarray) -> np.ndarray:
    """Luminance (0.299 R + 0.587 G + 0.114 B) as float32 in [0, 1] of a uint8 or float image."""
    if rgb.dtype == np.uint8:
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) * np.float32(1 / 255)
    return cv2.cvtColor(np.ascontiguousarray(rgb, np.float32), cv2.COLOR_RGB2GRAY)


@lru_cache(maxsize=16)
def _step_gain(wavelength: float, sigma: float) -> float:
    """Energy of the filter at a unit step (used to normalise the energy to contrast units)."""
    n = 256
    img = np.zeros((64, n), np.float32)
    img[:, n // 2:] = 1.0
    e, r1, r2 = _raw_monogenic(img, wavelength, sigma, pad=int(4 * wavelength))
    a = np.sqrt(e * e + r1 * r1 + r2 * r2)
    return float(a[32, n // 2 - 8: n // 2 + 8].max())


@lru_cache(maxsize=16)
def _filters_ccs(shape: tuple[int, int], wavelength: float, sigma: float):
    """The three filters as OpenCV CCS-packed spectra (for ``cv2.mulSpectrums``): the DFT of
    their (real) spatial kernels."""
    h, w = shape
    fu = np.fft.fftfreq(w)[None, :]
    fv = np.fft.fftfreq(h)[:, None]
    q = np.sqrt(fu * fu + fv * fv)
    q[0, 0] = 1.0
    lg = np.exp(-(np.log(q * wavelength) ** 2) / (2.0 * np.log(sigma) ** 2))
    lg[0, 0] = 0.0
    out = []
    for H in (lg, lg * (-1j * fu / q), lg * (-1j * fv / q)):
        kernel = np.fft.ifft2(H).real.astype(np.float32)
        out.append(cv2.dft(kernel))
    return tuple(out)


def _dft_len(n: int) -> int:
    """Smallest m >= n of the form 2^a · k, a >= 4, k in {1, 3, 5, 7, 9, 15, 21}: sizes on which
    OpenCV's real DFT is fastest (measured: 512×672 is ~1.6× faster than cv2's own 512×675)."""
    best = None
    for k in (1, 3, 5, 7, 9, 15, 21):
        m = 16 * k
        while m < n:
            m *= 2
        best = m if best is None else min(best, m)
    return int(best)


def _raw_monogenic(gray: np.ndarray, wavelength: float, sigma: float, pad: int):
    """Even (log-Gabor) and odd (Riesz) responses of ``gray``; OpenCV's real DFT (CCS packed)
    with reflect padding of ``pad`` pixels."""
    h, w = gray.shape
    ph = _dft_len(h + 2 * pad)
    pw = _dft_len(w + 2 * pad)
    padded = cv2.copyMakeBorder(gray, pad, ph - h - pad, pad, pw - w - pad,
                                cv2.BORDER_REFLECT_101)
    F = cv2.dft(padded)
    sl = (slice(pad, pad + h), slice(pad, pad + w))
    flags = cv2.DFT_INVERSE | cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE
    return tuple(cv2.dft(cv2.mulSpectrums(F, Hf, 0), flags=flags)[sl]
                 for Hf in _filters_ccs((ph, pw), float(wavelength), float(sigma)))


def _monogenic_parts(gray: np.ndarray, p: Primitive2DParams):
    """e, r1, r2 (normalised: unit step -> energy 1), energy A, and the Gaussian-averaged
    orientation tensor [r1², r1 r2, r2²] (three (H, W) images)."""
    g = np.ascontiguousarray(gray, np.float32)
    pad = int(np.ceil(2 * p.wavelength))
    e, r1, r2 = _raw_monogenic(g, p.wavelength, p.bandwidth_sigma, pad)
    k = np.float32(1.0 / _step_gain(p.wavelength, p.bandwidth_sigma))
    e *= k
    r1 *= k
    r2 *= k
    energy = np.sqrt(e * e + r1 * r1 + r2 * r2)
    s = p.tensor_sigma if p.tensor_sigma is not None else p.wavelength / 2.0
    ks = 2 * int(np.ceil(2.5 * s)) + 1      # ±2.5 σ (OpenCV's default for float is ±4 σ)
    tensor = [cv2.GaussianBlur(q, (ks, ks), s) for q in (r1 * r1, r1 * r2, r2 * r2)]
    return e, r1, r2, energy, tensor


def _normal_angle(txx, txy, tyy) -> np.ndarray:
    """Angle of the dominant eigenvector of the tensors (txx, txy, tyy): the edge normal."""
    return 0.5 * np.arctan2(2.0 * txy, txx - tyy)


def monogenic(gray: np.ndarray, params: Primitive2DParams | None = None) -> MonogenicResponse:
    """Monogenic signal (log-Gabor + Riesz) of a float intensity image in [0, 1]."""
    p = params or Primitive2DParams()
    e, r1, r2, energy, tensor = _monogenic_parts(gray, p)
    return MonogenicResponse(energy, e, r1, r2, _normal_angle(*tensor).astype(np.float32))


def bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear samples of a (H, W) or (H, W, C) array at float pixel coords (clamped to the image)."""
    h, w = img.shape[:2]
    u = np.clip(u, 0.0, w - 1.000001)
    v = np.clip(v, 0.0, h - 1.000001)
    u0 = np.floor(u).astype(np.intp)
    v0 = np.floor(v).astype(np.intp)
    du = (u - u0).astype(np.float32)
    dv = (v - v0).astype(np.float32)
    if img.ndim == 3:
        du = du[:, None]
        dv = dv[:, None]
    a = img[v0, u0]
    b = img[v0, u0 + 1]
    c = img[v0 + 1, u0]
    d = img[v0 + 1, u0 + 1]
    return (a * (1 - du) + b * du) * (1 - dv) + (c * (1 - du) + d * du) * dv


def _winner_take_all(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int],
                     radius: float) -> np.ndarray:
    """Greedy non-overlap selection over candidates sorted by decreasing energy.

    Returns the indices of the kept candidates. A kept candidate blocks a disc of the given
    radius in an occupancy bitmap; later (weaker) candidates inside a blocked disc are dropped.
    The check is a bytearray look-up per candidate, the marking one numpy slice per kept one
    (the bitmap is padded by the disc radius, so no clipping is needed).
    """
    h, w = shape
    r = max(int(np.ceil(radius)) - 1, 0)
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    disc = ((yy * yy + xx * xx) < radius * radius).astype(np.uint8)
    W = w + 2 * r
    buf = bytearray((h + 2 * r) * W)
    occ = np.frombuffer(buf, dtype=np.uint8).reshape(h + 2 * r, W)
    flat = ((rows + r) * W + (cols + r)).tolist()
    rl = rows.tolist()
    cl = cols.tolist()
    d = 2 * r + 1
    keep = []
    for k, f in enumerate(flat):
        if buf[f]:
            continue
        keep.append(k)
        y, x = rl[k], cl[k]
        occ[y:y + d, x:x + d] |= disc
    return np.asarray(keep, dtype=np.intp)


def _normal_flow(g0: np.ndarray, g1: np.ndarray, x: np.ndarray, theta: np.ndarray,
                 half: int, max_shift: float, step: float = 0.25) -> np.ndarray:
    """Normal flow (the component along the edge normal, all an edge can tell: the aperture
    problem) by a 1D SSD search of the intensity profile across the edge in the previous frame,
    refined by a parabola through the SSD minimum."""
    n = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    t = np.arange(-half, half + 1, dtype=float)
    shifts = np.arange(-max_shift, max_shift + 1e-9, step)
    cur = bilinear(g1, x[:, None, 0] + t[None] * n[:, None, 0], x[:, None, 1] + t[None] * n[:, None, 1])
    off = t[None, None, :] - shifts[None, :, None]                       # (1, S, T)
    pu = x[:, None, None, 0] + off * n[:, None, None, 0]
    pv = x[:, None, None, 1] + off * n[:, None, None, 1]
    prev = bilinear(g0, pu.ravel(), pv.ravel()).reshape(len(x), len(shifts), len(t))
    ssd = np.sum((prev - cur[:, None, :]) ** 2, axis=2)
    k = np.clip(np.argmin(ssd, axis=1), 1, len(shifts) - 2)
    r = np.arange(len(x))
    a, b, c = ssd[r, k - 1], ssd[r, k], ssd[r, k + 1]
    den = a - 2 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(den > 1e-12, 0.5 * (a - c) / den, 0.0)
    sh = shifts[k] + np.clip(d, -1, 1) * step
    return sh[:, None] * n


def _flow(prev_rgb: np.ndarray, rgb: np.ndarray, x: np.ndarray, theta: np.ndarray,
          p: Primitive2DParams) -> np.ndarray:
    """Optic flow (pixels/frame, previous → current) at positions x of the current image.

    Pyramidal Lucas–Kanade (tracked backwards from the current positions) where the window holds
    2D structure; where LK reports failure (a straight edge: the aperture problem) the normal
    flow from :func:`_normal_flow` is used instead.
    """
    if len(x) == 0:
        return np.zeros((0, 2))
    g1 = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)          # both uint8 RGB (validated)
    g0 = cv2.cvtColor(prev_rgb, cv2.COLOR_RGB2GRAY)
    pts = x.astype(np.float32).reshape(-1, 1, 2)
    win = int(p.flow_window) | 1
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    back, status, _ = cv2.calcOpticalFlowPyrLK(g1, g0, pts, None, winSize=(win, win),
                                               maxLevel=int(p.flow_levels), criteria=crit,
                                               minEigThreshold=1e-3)
    flow = (pts - back).reshape(-1, 2).astype(float)
    ok = (status.reshape(-1) == 1) & np.all(np.isfinite(flow), axis=1)
    if not np.all(ok):
        s0 = cv2.GaussianBlur(g0.astype(np.float32) / 255.0, (0, 0), 1.0)
        s1 = cv2.GaussianBlur(g1.astype(np.float32) / 255.0, (0, 0), 1.0)
        flow[~ok] = _normal_flow(s0, s1, x[~ok], theta[~ok], half=int(np.ceil(p.wavelength)),
                                 max_shift=float(win // 2))
    return flow


def extract_primitives_2d(image_rgb, previous_rgb=None,
                          params: Primitive2DParams | None = None) -> Primitives2D:
    """Extract sparse 2D multi-modal primitives π = (x, θ, ω, c, f, ρ) (paper E §2.1, Eq. 1).

    Args:
        image_rgb: (H, W, 3) uint8 colour image (RGBA accepted, alpha ignored).
        previous_rgb: optional previous frame of the same size; gives the optic flow f.
        params: :class:`Primitive2DParams`.

    Returns:
        :class:`Primitives2D`, strongest first. A uniform image gives an empty set.
    """
    p = params or Primitive2DParams()
    p.validate()
    rgb = _as_rgb_u8(image_rgb, "image_rgb")
    prev = None
    if previous_rgb is not None:
        prev = _as_rgb_u8(previous_rgb, "previous_rgb")
        if prev.shape != rgb.shape:
            raise InputError(f"previous_rgb: shape {prev.shape} differs from image_rgb {rgb.shape}")
    h, w = rgb.shape[:2]
    gray = _gray(rgb)
    even, odd_u, odd_v, A, tensor = _monogenic_parts(gray, p)
    b = int(np.ceil(p.border_px))
    thr = p.min_contrast
    if p.noise_factor > 0:
        # image noise: the energy of pure noise is Rayleigh-like; its median over the image
        # (mostly edge-free) estimates its scale (cf. Kovesi's noise compensation)
        thr = max(thr, p.noise_factor * float(np.median(A[::2, ::2])))
    cand = A >= thr
    if p.ringing_ratio > 0:
        # suppress the side lobes (ringing) of the band-pass next to a strong edge or line
        r = max(1, int(round(p.wavelength)))
        ker = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))
        cand &= A >= p.ringing_ratio * cv2.dilate(A, ker)
    cand[:b, :] = False
    cand[h - b:, :] = False
    cand[:, :b] = False
    cand[:, w - b:] = False
    rows, cols = np.nonzero(cand)
    if rows.size == 0:
        return Primitives2D.empty()
    phi = _normal_angle(*(t[rows, cols].astype(float) for t in tensor))
    nu, nv = np.cos(phi), np.sin(phi)
    a0 = A[rows, cols]
    am = bilinear(A, cols - nu, rows - nv)
    ap = bilinear(A, cols + nu, rows + nv)
    ridge = (a0 >= am) & (a0 > ap)
    rows, cols, phi, nu, nv, a0, am, ap = (t[ridge] for t in (rows, cols, phi, nu, nv, a0, am, ap))
    if rows.size == 0:
        return Primitives2D.empty()
    order = np.argsort(-a0, kind="stable")
    rows, cols, phi, nu, nv, a0, am, ap = (t[order] for t in (rows, cols, phi, nu, nv, a0, am, ap))
    keep = _winner_take_all(rows, cols, (h, w), p.patch_size)
    if p.max_primitives is not None:
        keep = keep[: int(p.max_primitives)]
    rows, cols, phi, nu, nv, a0, am, ap = (t[keep] for t in (rows, cols, phi, nu, nv, a0, am, ap))
    # sub-pixel refinement across the edge: vertex of the parabola through (am, a0, ap)
    denom = am - 2.0 * a0 + ap
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(denom < -1e-12, 0.5 * (am - ap) / denom, 0.0)
    off = np.clip(off, -0.5, 0.5)
    u = cols + off * nu
    v = rows + off * nv
    # tangent angle in [0, pi) and the normal n = (-sin θ, cos θ) the conventions use
    theta = np.mod(phi + 0.5 * np.pi, np.pi)
    n_u, n_v = -np.sin(theta), np.cos(theta)
    e = bilinear(even, u, v).astype(float)
    o = (bilinear(odd_u, u, v) * n_u + bilinear(odd_v, u, v) * n_v).astype(float)
    # Riesz response of a step brighter on +n is negative along n with this sign convention
    phase = np.arctan2(-o, e)
    energy = bilinear(A, u, v).astype(float)
    smooth = cv2.blur(rgb, (3, 3))        # uint8; bilinear() promotes to float
    raw = rgb
    d = p.d_color
    color = np.stack([bilinear(smooth, u - d * n_u, v - d * n_v),
                      bilinear(raw, u, v),
                      bilinear(smooth, u + d * n_u, v + d * n_v)], axis=1).astype(float)
    color = np.clip(color / 255.0, 0.0, 1.0)
    x = np.stack([u, v], axis=1)
    flow = _flow(prev, rgb, x, theta, p) if prev is not None else np.zeros_like(x)
    size = np.full(len(x), float(p.patch_size))
    return Primitives2D(x, theta, phase, color, flow, size, energy)
