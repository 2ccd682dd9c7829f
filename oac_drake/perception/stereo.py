"""3D multi-modal primitives Π = (X, Θ, Ω, C) from a calibrated stereo pair (paper E §2.1, Eq. 2).

Paper E Fig. 1(d): a 3D primitive is reconstructed from a stereo correspondence of two 2D
primitives. The steps implemented here:

1. **Rectification** of the primitives' coordinates (not of the images): both cameras are
   rotated virtually to a common orientation whose x axis is the baseline, with a common
   intrinsic matrix, so epipolar lines are image rows (``v_left == v_right``).
2. **Candidate matches along the epipolar line.** A left primitive i at row v_i is compared with
   every right primitive j within ``band`` rows. Because primitives sample a contour at arbitrary
   places in each image, the match point is the intersection of the right primitive's *line*
   (its position and orientation) with the row v_i: ``u* = u_j + (v_i - v_j) cot θ_j``; the
   disparity is ``d = u_i - u*``. Edges within ``min_epipolar_angle`` of the epipolar direction
   are skipped (their disparity is undetermined).
3. **Similarity** of orientation, phase and colour: ``s = exp(-½ [(Δθ/σθ)² + (Δω/σω)² +
   (Δc/σc)²])``; the colour distance uses the middle and the better-matching side fully and the
   other side (which may be background at an occluding contour) at half weight.
4. **Uniqueness / ratio test.** Candidates whose disparity is within ``same_disparity_tol`` of
   the best one lie on the same contour; the best candidate at a *different* disparity must score
   below ``ratio`` × best. The disparity is refined by averaging the same-contour candidates
   (weights 1/(1 + |Δv|)). A left-right consistency check (the same matching run from the right
   image) removes contours matched by default.
5. **Triangulation** in the rectified frame (Z = f b / d), the 3D orientation Θ as the
   intersection of the two viewing planes (plane normal ``ray(x) × ray(x + t)`` in each camera,
   Θ = n_L × n_R), oriented so that its projection in the left image runs along the left 2D
   tangent (so the colour "left"/"right" sides keep their meaning, see :mod:`.relations`);
   then refined from the triangulated positions of good-continuation neighbours (PCA, kept in
   the left viewing plane), which is far less sensitive to image aliasing.
6. **Confidence** ``s_best · (1 - s_competitor / s_best)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from oac_drake.errors import InputError
from oac_drake.perception.primitives2d import Primitive2DParams, _as_rgb_u8, extract_primitives_2d
from oac_drake.perception.types import (CameraCalibration, Primitives2D, Primitives3D,
                                        StereoCalibration)

__all__ = ["StereoParams", "Rectification", "rectification", "match_primitives",
           "reconstruct_3d", "extract_primitives_3d"]


@dataclass(frozen=True)
class StereoParams:
    """Parameters of :func:`reconstruct_3d` (pixels/radians/metres as named).

    Attributes:
        min_depth, max_depth: accepted depth range along the rectified optical axis (m).
        band: half-height (rows) of the epipolar band searched (None: the primitives' ρ).
        max_extrapolation: max distance along a right primitive's line to the match point
            (None: the primitives' ρ).
        min_epipolar_angle_deg: edges closer than this to the epipolar direction are skipped.
        max_angle_diff_deg, sigma_angle_deg: orientation gate and similarity scale.
        max_phase_diff_deg, sigma_phase_deg: phase gate and scale.
        max_color_diff, sigma_color: colour gate and scale (mean abs RGB difference).
        ratio: uniqueness ratio (competitor score / best score must be below it).
        same_disparity_tol: candidates within this many pixels of the best disparity belong to
            the same contour (not competitors; averaged for the refined disparity).
        min_confidence: matches below are dropped.
        left_right_check: keep a match only if the reverse (right → left) match agrees.
        contour_refine_px: radius (left image) of the good-continuation neighbourhood used to
            refine Θ from the triangulated contour (0 disables; see ``_refine_directions``).
    """

    min_depth: float = 0.2
    max_depth: float = 3.0
    band: float | None = None
    max_extrapolation: float | None = None
    min_epipolar_angle_deg: float = 12.0
    max_angle_diff_deg: float = 25.0
    sigma_angle_deg: float = 10.0
    max_phase_diff_deg: float = 80.0
    sigma_phase_deg: float = 40.0
    max_color_diff: float = 0.3
    sigma_color: float = 0.12
    ratio: float = 0.8
    same_disparity_tol: float = 1.5
    min_confidence: float = 0.05
    left_right_check: bool = True
    contour_refine_px: float = 16.0

    def validate(self) -> None:
        if not (0 < self.min_depth < self.max_depth and np.isfinite(self.max_depth)):
            raise InputError(f"StereoParams: need 0 < min_depth < max_depth, got "
                             f"{self.min_depth}, {self.max_depth}")
        if not 0 < self.ratio <= 1:
            raise InputError(f"StereoParams.ratio: expected in (0, 1], got {self.ratio}")
        for name in ("sigma_angle_deg", "sigma_phase_deg", "sigma_color", "max_color_diff",
                     "max_angle_diff_deg", "max_phase_diff_deg", "same_disparity_tol"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val > 0):
                raise InputError(f"StereoParams.{name}: expected a positive number, got {val}")


@dataclass(frozen=True)
class Rectification:
    """Virtual rectified stereo pair: common rotation R_WR (columns = rectified axes in W),
    common intrinsics (f, cx, cy), left centre p_WL, baseline b (m)."""

    R_WR: np.ndarray
    f: float
    cx: float
    cy: float
    p_WL: np.ndarray
    baseline: float
    left: CameraCalibration
    right: CameraCalibration

    def rectify(self, cam: CameraCalibration, uv: np.ndarray) -> np.ndarray:
        """Map (N, 2) pixels of ``cam`` to rectified pixels."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        rays_C = np.linalg.solve(cam.K, np.vstack([uv.T, np.ones(len(uv))]))
        rays_R = self.R_WR.T @ (cam.X_WC[:3, :3] @ rays_C)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.f * rays_R[0] / rays_R[2] + self.cx
            v = self.f * rays_R[1] / rays_R[2] + self.cy
        return np.stack([u, v], axis=1)

    def rectify_primitives(self, cam: CameraCalibration, P: Primitives2D):
        """Rectified positions (N, 2) and tangent angles (N,) in [0, pi)."""
        x = self.rectify(cam, P.x)
        t = np.stack([np.cos(P.theta), np.sin(P.theta)], axis=1)
        x2 = self.rectify(cam, P.x + 2.0 * t)
        dt = x2 - x
        theta = np.mod(np.arctan2(dt[:, 1], dt[:, 0]), np.pi)
        return x, theta


def _check_calibration(stereo: StereoCalibration) -> None:
    if not isinstance(stereo, StereoCalibration):
        raise InputError(f"stereo: expected a StereoCalibration, got {type(stereo).__name__}")
    for cam in (stereo.left, stereo.right):
        if not (np.all(np.isfinite(cam.K)) and np.all(np.isfinite(cam.X_WC))):
            raise InputError(f"stereo.{cam.name}: calibration contains NaN/inf")
        if abs(np.linalg.det(cam.K)) < 1e-9:
            raise InputError(f"stereo.{cam.name}: intrinsic matrix K is singular")
        R = cam.X_WC[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
            raise InputError(f"stereo.{cam.name}: X_WC rotation is not orthonormal")
    if stereo.baseline < 1e-6:
        raise InputError("stereo: left and right camera centres coincide (zero baseline)")


def rectification(stereo: StereoCalibration) -> Rectification:
    """The rectifying rotation and intrinsics of a stereo pair (x axis along the baseline)."""
    _check_calibration(stereo)
    L, R = stereo.left, stereo.right
    pL, pR = L.X_WC[:3, 3], R.X_WC[:3, 3]
    ex = (pR - pL) / np.linalg.norm(pR - pL)
    z = L.X_WC[:3, 2] + R.X_WC[:3, 2]
    z = z - (z @ ex) * ex
    nz = np.linalg.norm(z)
    if nz < 1e-9:
        raise InputError("stereo: optical axes are parallel to the baseline; cannot rectify")
    z /= nz
    y = np.cross(z, ex)
    R_WR = np.stack([ex, y, z], axis=1)
    f = 0.25 * (L.K[0, 0] + L.K[1, 1] + R.K[0, 0] + R.K[1, 1])
    return Rectification(R_WR, float(f), float(L.K[0, 2]), float(L.K[1, 2]), pL.copy(),
                         float(np.linalg.norm(pR - pL)), L, R)


def _ang_diff_pi(a, b):
    d = np.mod(a - b, np.pi)
    return np.minimum(d, np.pi - d)


def _ang_diff_2pi(a, b):
    d = np.mod(a - b, 2 * np.pi)
    return np.minimum(d, 2 * np.pi - d)


def _band_pairs(v_left: np.ndarray, v_right: np.ndarray, band: float):
    """All (i, j) with |v_left[i] - v_right[j]| <= band, via a sorted sweep (no N×M matrix)."""
    order = np.argsort(v_right, kind="stable")
    vs = v_right[order]
    lo = np.searchsorted(vs, v_left - band, side="left")
    hi = np.searchsorted(vs, v_left + band, side="right")
    counts = hi - lo
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    i = np.repeat(np.arange(len(v_left)), counts)
    starts = np.repeat(lo - np.cumsum(counts) + counts, counts)
    j_sorted = np.arange(total) + starts
    return i, order[j_sorted]


def _one_way(xa, tha, A: Primitives2D, xb, thb, B: Primitives2D, sign: float, rect, p, rho):
    """Best match in B for every primitive of A (rectified coords). ``sign`` = +1 when A is the
    left image (d = u_A - u*_B), -1 when A is the right image (d = u*_B - u_A)."""
    band = p.band if p.band is not None else rho
    max_ext = p.max_extrapolation if p.max_extrapolation is not None else rho
    sin_min = np.sin(np.radians(p.min_epipolar_angle_deg))
    oka = np.isfinite(xa).all(1) & (np.abs(np.sin(tha)) >= sin_min)
    okb = np.isfinite(xb).all(1) & (np.abs(np.sin(thb)) >= sin_min)
    ia = np.nonzero(oka)[0]
    jb = np.nonzero(okb)[0]
    none = None
    if ia.size == 0 or jb.size == 0:
        return none
    a, b = _band_pairs(xa[ia, 1], xb[jb, 1], band)
    if a.size == 0:
        return none
    i, j = ia[a], jb[b]
    dv = xa[i, 1] - xb[j, 1]
    s_j = np.sin(thb[j])
    ext = np.abs(dv / s_j)
    u_star = xb[j, 0] + dv * np.cos(thb[j]) / s_j
    disp = sign * (xa[i, 0] - u_star)
    d_min = rect.f * rect.baseline / p.max_depth
    d_max = rect.f * rect.baseline / p.min_depth
    dth = _ang_diff_pi(tha[i], thb[j])
    dph = _ang_diff_2pi(A.phase[i], B.phase[j])
    cd = np.abs(A.color[i] - B.color[j]).mean(axis=2)   # (M, 3): left, middle, right
    side_min = np.minimum(cd[:, 0], cd[:, 2])
    side_max = np.maximum(cd[:, 0], cd[:, 2])
    dc = (cd[:, 1] + side_min + 0.5 * side_max) / 2.5
    gate = ((ext <= max_ext) & (disp >= d_min) & (disp <= d_max)
            & (dth <= np.radians(p.max_angle_diff_deg))
            & (dph <= np.radians(p.max_phase_diff_deg)) & (dc <= p.max_color_diff))
    if not np.any(gate):
        return none
    i, j, disp, dth, dph, dc, ext = (t[gate] for t in (i, j, disp, dth, dph, dc, ext))
    score = np.exp(-0.5 * ((dth / np.radians(p.sigma_angle_deg)) ** 2
                           + (dph / np.radians(p.sigma_phase_deg)) ** 2
                           + (dc / p.sigma_color) ** 2))
    # best candidate per primitive of A (sort by index, then by descending score)
    order = np.lexsort((-score, i))
    i, j, disp, score, ext = (t[order] for t in (i, j, disp, score, ext))
    first = np.ones(len(i), bool)
    first[1:] = i[1:] != i[:-1]
    group = np.cumsum(first) - 1
    best_idx = np.nonzero(first)[0]
    best_disp = disp[best_idx][group]
    same = np.abs(disp - best_disp) <= p.same_disparity_tol
    ng = len(best_idx)
    comp = np.zeros(ng)
    np.maximum.at(comp, group[~same], score[~same])
    w = np.where(same, score / (1.0 + ext), 0.0)
    wsum = np.bincount(group, weights=w, minlength=ng)
    dref = np.bincount(group, weights=w * disp, minlength=ng) / np.maximum(wsum, 1e-12)
    bscore = score[best_idx]
    ratio = comp / bscore
    conf = bscore * (1.0 - ratio)
    accept = (ratio < p.ratio) & (conf >= p.min_confidence)
    return dict(a=i[best_idx][accept], b=j[best_idx][accept], disparity=dref[accept],
                score=bscore[accept], confidence=conf[accept])


def match_primitives(left: Primitives2D, right: Primitives2D, rect: Rectification,
                     params: StereoParams | None = None):
    """Stereo correspondences of 2D primitives along epipolar lines.

    Matching runs left → right and right → left; a left match survives the **left-right
    consistency check** when its right primitive's own best match has the same disparity
    (within ``same_disparity_tol``), so that a contour matched by default (the true partner
    rejected, e.g. at an occlusion) is dropped.

    Returns a dict of arrays over the accepted left primitives: ``left`` (indices into
    ``left``), ``right`` (best right index), ``disparity`` (refined, rectified px),
    ``xl``/``thl`` (rectified left position/angle), ``xr``/``thr`` (rectified right match point
    on the right line and its angle), ``score``, ``confidence``.
    """
    p = params or StereoParams()
    p.validate()
    empty = dict(left=np.zeros(0, np.intp), right=np.zeros(0, np.intp), disparity=np.zeros(0),
                 xl=np.zeros((0, 2)), thl=np.zeros(0), xr=np.zeros((0, 2)), thr=np.zeros(0),
                 score=np.zeros(0), confidence=np.zeros(0))
    if len(left) == 0 or len(right) == 0:
        return empty
    xl, thl = rect.rectify_primitives(rect.left, left)
    xr, thr = rect.rectify_primitives(rect.right, right)
    rho = float(np.median(np.concatenate([left.size, right.size])))
    fw = _one_way(xl, thl, left, xr, thr, right, +1.0, rect, p, rho)
    if fw is None or len(fw["a"]) == 0:
        return empty
    if p.left_right_check:
        bw = _one_way(xr, thr, right, xl, thl, left, -1.0, rect, p, rho)
        if bw is None or len(bw["a"]) == 0:
            return empty
        d_back = np.full(len(right), np.nan)
        d_back[bw["a"]] = bw["disparity"]
        db = d_back[fw["b"]]
        ok = np.isfinite(db) & (np.abs(db - fw["disparity"]) <= p.same_disparity_tol)
        fw = {k: v[ok] for k, v in fw.items()}
    li, rj, dref = fw["a"], fw["b"], fw["disparity"]
    xl_a = xl[li]
    xr_a = np.stack([xl_a[:, 0] - dref, xl_a[:, 1]], axis=1)
    return dict(left=li, right=rj, disparity=dref, xl=xl_a, thl=thl[li], xr=xr_a, thr=thr[rj],
                score=fw["score"], confidence=fw["confidence"])


def _rays(rect: Rectification, x: np.ndarray) -> np.ndarray:
    return np.stack([(x[:, 0] - rect.cx) / rect.f, (x[:, 1] - rect.cy) / rect.f,
                     np.ones(len(x))], axis=1)


def _refine_directions(xl, thl, p_R, dirs, n_l, p: StereoParams) -> np.ndarray:
    """Contour refinement of Θ: the principal direction of the 3D positions of the primitive and
    its good-continuation neighbours in the left image (within ``contour_refine_px``, tangents
    within 15° of the joining line, 3D distance below 3 cm), projected into the left viewing
    plane (which the left 2D orientation fixes well). Primitives with fewer than two such
    neighbours keep the two-plane estimate. This makes Θ's depth component depend on the
    triangulated positions along the contour instead of on the small difference between the
    two images' orientations (amplified by depth/baseline, and corrupted by aliasing)."""
    n = len(xl)
    if n < 3:
        return dirs
    pairs = cKDTree(xl).query_pairs(r=float(p.contour_refine_px), output_type="ndarray")
    if len(pairs) == 0:
        return dirs
    i, j = pairs[:, 0], pairs[:, 1]
    dxy = xl[j] - xl[i]
    dn = np.linalg.norm(dxy, axis=1)
    ti = np.abs(np.cos(thl[i]) * dxy[:, 0] + np.sin(thl[i]) * dxy[:, 1]) / np.maximum(dn, 1e-9)
    tj = np.abs(np.cos(thl[j]) * dxy[:, 0] + np.sin(thl[j]) * dxy[:, 1]) / np.maximum(dn, 1e-9)
    d3 = np.linalg.norm(p_R[j] - p_R[i], axis=1)
    cmin = np.cos(np.radians(15.0))
    ok = (ti >= cmin) & (tj >= cmin) & (d3 < 0.03)
    i, j = i[ok], j[ok]
    a = np.concatenate([i, j, np.arange(n)])
    b = np.concatenate([j, i, np.arange(n)])
    cnt = np.bincount(a, minlength=n)
    mean = np.zeros((n, 3))
    np.add.at(mean, a, p_R[b])
    mean /= cnt[:, None]
    dev = p_R[b] - mean[a]
    C = np.zeros((n, 3, 3))
    np.add.at(C, a, dev[:, :, None] * dev[:, None, :])
    w, V = np.linalg.eigh(C)
    pca = V[:, :, 2]
    nl = n_l / np.linalg.norm(n_l, axis=1, keepdims=True)
    pca = pca - np.sum(pca * nl, axis=1, keepdims=True) * nl
    pn = np.linalg.norm(pca, axis=1)
    use = (cnt >= 3) & (pn > 0.5) & (w[:, 2] > 4.0 * np.maximum(w[:, 1], 1e-18))
    out = dirs.copy()
    out[use] = pca[use] / pn[use, None]
    return out


def reconstruct_3d(left: Primitives2D, right: Primitives2D, stereo: StereoCalibration,
                   params: StereoParams | None = None) -> Primitives3D:
    """3D primitives (frame "W") from the 2D primitives of the left and right image.

    Args:
        left, right: :class:`Primitives2D` of the left and right images.
        stereo: the calibrated head (poses ``X_WC`` in W, intrinsics ``K``).
        params: :class:`StereoParams`.
    """
    if not isinstance(left, Primitives2D) or not isinstance(right, Primitives2D):
        raise InputError("reconstruct_3d: left and right must be Primitives2D")
    p = params or StereoParams()
    rect = rectification(stereo)
    m = match_primitives(left, right, rect, p)
    n = len(m["left"])
    if n == 0:
        return Primitives3D.empty("W")
    d = m["disparity"]
    Z = rect.f * rect.baseline / d
    rays_l = _rays(rect, m["xl"])
    p_R = rays_l * Z[:, None]
    tl = np.stack([np.cos(m["thl"]), np.sin(m["thl"])], axis=1)
    tr = np.stack([np.cos(m["thr"]), np.sin(m["thr"])], axis=1)
    n_l = np.cross(rays_l, _rays(rect, m["xl"] + tl))
    n_r = np.cross(_rays(rect, m["xr"]), _rays(rect, m["xr"] + tr))
    dirs = np.cross(n_l, n_r)
    norm = np.linalg.norm(dirs, axis=1)
    good = norm > 1e-12 * np.linalg.norm(n_l, axis=1) * np.linalg.norm(n_r, axis=1)
    dirs[~good] = np.array([1.0, 0.0, 0.0])  # degenerate (edge in the epipolar plane): dropped
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    if p.contour_refine_px > 0:
        dirs = _refine_directions(m["xl"], m["thl"], p_R, dirs, n_l, p)
    # orient Θ so that its left-image projection runs along the left tangent
    q = p_R + 1e-3 * dirs
    proj = np.stack([q[:, 0] / q[:, 2], q[:, 1] / q[:, 2]], axis=1) * rect.f + [rect.cx, rect.cy]
    flip = np.sum((proj - m["xl"]) * tl, axis=1) < 0
    dirs[flip] *= -1.0
    p_W = p_R @ rect.R_WR.T + rect.p_WL
    dir_W = dirs @ rect.R_WR.T
    li, rj = m["left"], m["right"]
    ph = np.angle(np.exp(1j * left.phase[li]) + np.exp(1j * right.phase[rj]))
    length = left.size[li] * Z / rect.f
    keep = good & np.all(np.isfinite(p_W), axis=1)
    P = Primitives3D(p_W[keep], dir_W[keep], ph[keep], left.color[li][keep],
                     np.clip(m["confidence"][keep], 0.0, 1.0), length[keep], "W")
    return P


def extract_primitives_3d(left_rgb, right_rgb, stereo: StereoCalibration,
                          params2d: Primitive2DParams | None = None,
                          params: StereoParams | None = None,
                          previous_left_rgb=None, previous_right_rgb=None,
                          parallel: bool = False):
    """Convenience: 2D primitives of both images and their 3D reconstruction.

    ``parallel=True`` extracts the right image's primitives in a second thread (numpy, OpenCV
    and scipy.fft release the GIL): faster on idle cores, slower on a loaded machine.

    Returns ``(left: Primitives2D, right: Primitives2D, primitives_3d_W: Primitives3D)``.
    """
    _check_calibration(stereo)
    lr = _as_rgb_u8(left_rgb, "left_rgb")
    rr = _as_rgb_u8(right_rgb, "right_rgb")
    if lr.shape != rr.shape:
        raise InputError(f"extract_primitives_3d: left {lr.shape[:2]} and right {rr.shape[:2]} "
                         "images differ in size")
    for cam in (stereo.left, stereo.right):
        if (int(cam.height), int(cam.width)) != lr.shape[:2]:
            raise InputError(f"extract_primitives_3d: image size {lr.shape[1]}x{lr.shape[0]} "
                             f"differs from calibration {cam.name} {cam.width}x{cam.height}")
    if parallel:
        fut = _pool().submit(extract_primitives_2d, rr, previous_right_rgb, params2d)
        L = extract_primitives_2d(lr, previous_left_rgb, params2d)
        R = fut.result()
    else:
        L = extract_primitives_2d(lr, previous_left_rgb, params2d)
        R = extract_primitives_2d(rr, previous_right_rgb, params2d)
    return L, R, reconstruct_3d(L, R, stereo, params)


_POOL = None


def _pool():
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor
        _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="oac-stereo")
    return _POOL
