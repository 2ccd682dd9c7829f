"""Compiled (numba) inner loops of :mod:`oac_drake.pose.density` (paper A §III).

The same formulas as the numpy code they replace, fused into one pass over the (query, particle)
or (particle, particle) pairs, so no (N, M) temporaries are written and read a dozen times:

* :func:`pair_log_weights` — log weights of the kernel pairs of the product of two
  Gaussian × VMF kernel densities (``density._pair_weights``):
  ``-½ d²/(σ_a²+σ_b²) + const + logaddexp(-log C₄(|κ_a q_i + κ_b q_j|), -log C₄(|κ_a q_i - κ_b q_j|))
  + log w_i + log w_j``;
* :func:`log_pdf` — log-sum-exp over the particles of ``log K(x; x_j) + log w_j``
  (``SE3Density.log_pdf``);
* :func:`pair_mean` — the Rao–Blackwellised mean pose of such a product
  (``density.product_pair_mean``) with its mean-shift window; pairs below e^-40 of the largest
  weight (< 4e-18 each) are left out of its sums;
* :func:`density_mode_index` — the densest particle under a Gaussian window;
* :func:`vmf_log_normalizer` — log C₄(κ) = log κ − log 4π² − log I₁(κ): the asymptotic series of
  ``geometry.quaternion.vmf_log_normalizer`` above κ = 40, below it the power series of I₁
  (positive terms, summed to float64 precision; scipy's ``ive`` is used by the numpy code).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_LOG_4PI2 = math.log(4.0 * math.pi ** 2)
_LOG_2PI2 = math.log(2.0 * math.pi ** 2)
_LOG2 = math.log(2.0)


@nb.njit(cache=True, nogil=True, inline="always")
def _log1p_small(x):  # pragma: no cover - compiled
    """log(1 + x) for -0.0096 <= x <= 0 (the asymptotic series' range, k > 40): 12 terms of
    its Taylor series, |error| < 1e-25."""
    s = 0.0
    t = x
    for n in range(1, 13):
        s += t / n if n % 2 else -t / n
        t *= x
    return s


@nb.njit(cache=True, nogil=True, inline="always")
def _log_i1e(k):  # pragma: no cover - compiled
    """log(I₁(k) e^{-k}) for k > 0."""
    if k > 40.0:
        return -0.5 * math.log(2.0 * math.pi * k) + _log1p_small(
            -0.375 / k - 0.1171875 / (k * k) - 0.1025390625 / (k * k * k))
    h2 = 0.25 * k * k
    t = 0.5 * k
    s = t
    j = 0
    while True:
        j += 1
        t *= h2 / (j * (j + 1.0))
        s += t
        if t < 1e-17 * s:
            break
    return math.log(s) - k


@nb.njit(cache=True, nogil=True, inline="always")
def vmf_log_normalizer(k):  # pragma: no cover - compiled
    if k < 1e-8:
        return -_LOG_2PI2
    return math.log(k) - _LOG_4PI2 - (_log_i1e(k) + k)


#: -log C₄(40), the largest -log C₄(r) for r < 40 (it increases with r)
_F40 = float(-(math.log(40.0) - _LOG_4PI2 - (-0.5 * math.log(2.0 * math.pi * 40.0) + math.log1p(
    -0.375 / 40.0 - 0.1171875 / 1600.0 - 0.1025390625 / 64000.0) + 40.0)))


@nb.njit(cache=True, nogil=True)
def pair_log_weights(Pa, Qa, lwa, Pb, Qb, lwb, s2, ka, kb, const):  # pragma: no cover
    na, nb_ = Pa.shape[0], Pb.shape[0]
    out = np.empty((na, nb_))
    kk = ka * ka + kb * kb
    k2 = 2.0 * ka * kb
    h = -0.5 / s2
    for i in range(na):
        pa0, pa1, pa2 = Pa[i, 0], Pa[i, 1], Pa[i, 2]
        qa0, qa1, qa2, qa3 = Qa[i, 0], Qa[i, 1], Qa[i, 2], Qa[i, 3]
        ci = const + lwa[i]
        for j in range(nb_):
            d0 = pa0 - Pb[j, 0]
            d1 = pa1 - Pb[j, 1]
            d2 = pa2 - Pb[j, 2]
            dot = qa0 * Qb[j, 0] + qa1 * Qb[j, 1] + qa2 * Qb[j, 2] + qa3 * Qb[j, 3]
            rp = math.sqrt(max(kk + k2 * dot, 0.0))
            rm = math.sqrt(max(kk - k2 * dot, 0.0))
            if rp < rm:
                rp, rm = rm, rp
            lp = -vmf_log_normalizer(rp)  # the larger of the two terms (-log C₄ increases)
            # logaddexp(lp, lm) = lp + log1p(e^(lm - lp)): skipped (and lm not evaluated) where
            # lm - lp < -41 for sure, i.e. the correction is below 2e-18 (under half an ulp of
            # lp, which is then > 38): for rm >= 40, -log C₄(r) = r - 1.5 log r + c + O(1e-2),
            # so rp - rm > 43 suffices; for rm < 40, lm <= -log C₄(40)
            if rm >= 40.0:
                skip = rp - rm > 43.0
            else:
                skip = lp > _F40 + 41.0
            if skip:
                la = lp
            else:
                lm = -vmf_log_normalizer(rm)
                la = lp + math.log1p(math.exp(lm - lp))
            out[i, j] = h * (d0 * d0 + d1 * d1 + d2 * d2) + ci + la + lwb[j]
    return out


@nb.njit(cache=True, nogil=True)
def log_pdf(P, Q, lw, sigma, kappa, const, p, q):  # pragma: no cover - compiled
    n, m = P.shape[0], p.shape[0]
    out = np.empty(m)
    h = -0.5 / (sigma * sigma)
    row = np.empty(n)
    for i in range(m):
        p0, p1, p2 = p[i, 0], p[i, 1], p[i, 2]
        q0, q1, q2, q3 = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        mx = -np.inf
        for j in range(n):
            d0 = p0 - P[j, 0]
            d1 = p1 - P[j, 1]
            d2 = p2 - P[j, 2]
            x = abs(kappa * (q0 * Q[j, 0] + q1 * Q[j, 1] + q2 * Q[j, 2] + q3 * Q[j, 3]))
            # log cosh x = x + log1p(e^-2x) - log 2; the log1p term is < 5e-18 for x > 20
            v = h * (d0 * d0 + d1 * d1 + d2 * d2) + x - _LOG2 + lw[j]
            if x < 20.0:
                v += math.log1p(math.exp(-2.0 * x))
            row[j] = v
            if v > mx:
                mx = v
        if mx == -np.inf:
            out[i] = -np.inf
        else:
            out[i] = mx + math.log(_sum_exp(row, mx)) + const
    return out


@nb.njit(cache=True, nogil=True, inline="always")
def _sum_exp(row, mx):  # pragma: no cover - compiled
    s = 0.0
    for j in range(row.shape[0]):
        d = row[j] - mx
        if d > -40.0:  # terms below e^-40 of the largest (< 4.3e-18 each) are left out
            s += math.exp(d)
    return s


@nb.njit(cache=True, nogil=True, inline="always")
def _window(x):  # pragma: no cover - compiled
    """exp(x) for the mean-shift window, 0 below e^-40 (its terms are then < 4.3e-18 of theirs)."""
    return math.exp(x) if x > -40.0 else 0.0


@nb.njit(cache=True, nogil=True)
def pair_mean(Pa, Qa, Pb, Qb, logw, sa2, sb2, ka, kb, radius, start, use_start, use_window,
              iters):  # pragma: no cover - compiled
    """Weighted mean position and Markley matrix Σ w v vᵀ of the kernel pairs of a product of two
    densities (``density.product_pair_mean``), the weights optionally windowed by mean-shift
    (``density._mean_shift_weights``). The mean-shift stops once its centre moves by less than
    1e-9 radii; window factors below e^-40 count as 0."""
    na, nb_ = Pa.shape[0], Pb.shape[0]
    n = na * nb_
    w = np.empty(n)
    pos = np.empty((n, 3))
    mx = -np.inf
    for i in range(na):
        for j in range(nb_):
            if logw[i, j] > mx:
                mx = logw[i, j]
    tot = 0.0
    fa, fb = sb2 / (sa2 + sb2), sa2 / (sa2 + sb2)
    # pairs below e^-40 of the largest weight (< 4e-18 each) are left out of the sums
    pi = np.empty(n, np.int64)
    pj = np.empty(n, np.int64)
    k = 0
    for i in range(na):
        for j in range(nb_):
            d = logw[i, j] - mx
            if d < -40.0:
                continue
            v = math.exp(d)
            w[k] = v
            tot += v
            pi[k] = i
            pj[k] = j
            for dd in range(3):
                pos[k, dd] = fa * Pa[i, dd] + fb * Pb[j, dd]
            k += 1
    n = k
    for k in range(n):
        w[k] /= tot
    if use_window:
        c = np.empty(3)
        if use_start:
            c[:] = start
        else:
            c[:] = pos[np.argmax(w[:n])]
        h = -0.5 / (radius * radius)
        for it in range(iters + 1):
            ks = 0.0
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            for k in range(n):
                d0 = pos[k, 0] - c[0]
                d1 = pos[k, 1] - c[1]
                d2 = pos[k, 2] - c[2]
                kk = w[k] * _window(h * (d0 * d0 + d1 * d1 + d2 * d2))
                ks += kk
                s0 += kk * pos[k, 0]
                s1 += kk * pos[k, 1]
                s2 += kk * pos[k, 2]
            if it == iters:  # the final window
                if ks > 0:
                    for k in range(n):
                        d0 = pos[k, 0] - c[0]
                        d1 = pos[k, 1] - c[1]
                        d2 = pos[k, 2] - c[2]
                        w[k] = w[k] * _window(h * (d0 * d0 + d1 * d1 + d2 * d2)) / ks
                break
            if ks <= 0:
                # as the numpy loop: stop iterating, then window once more about c
                ks = 0.0
                for k in range(n):
                    d0 = pos[k, 0] - c[0]
                    d1 = pos[k, 1] - c[1]
                    d2 = pos[k, 2] - c[2]
                    ks += w[k] * _window(h * (d0 * d0 + d1 * d1 + d2 * d2))
                if ks > 0:
                    for k in range(n):
                        d0 = pos[k, 0] - c[0]
                        d1 = pos[k, 1] - c[1]
                        d2 = pos[k, 2] - c[2]
                        w[k] = w[k] * _window(h * (d0 * d0 + d1 * d1 + d2 * d2)) / ks
                break
            n0, n1, n2 = s0 / ks, s1 / ks, s2 / ks
            moved = (n0 - c[0]) ** 2 + (n1 - c[1]) ** 2 + (n2 - c[2]) ** 2
            c[0] = n0
            c[1] = n1
            c[2] = n2
            if moved < 1e-18 * radius * radius and it < iters - 1:
                # converged (moved < 1e-9 radii): the remaining steps would not move it
                # further; go to the final window about c
                ks = 0.0
                for k in range(n):
                    d0 = pos[k, 0] - c[0]
                    d1 = pos[k, 1] - c[1]
                    d2 = pos[k, 2] - c[2]
                    ks += w[k] * _window(h * (d0 * d0 + d1 * d1 + d2 * d2))
                if ks > 0:
                    for k in range(n):
                        d0 = pos[k, 0] - c[0]
                        d1 = pos[k, 1] - c[1]
                        d2 = pos[k, 2] - c[2]
                        w[k] = w[k] * _window(h * (d0 * d0 + d1 * d1 + d2 * d2)) / ks
                break
    pm = np.zeros(3)
    M = np.zeros((4, 4))
    v = np.empty(4)
    for k in range(n):
        i, j = pi[k], pj[k]
        wk = w[k]
        for d in range(3):
            pm[d] += wk * pos[k, d]
        dot = Qa[i, 0] * Qb[j, 0] + Qa[i, 1] * Qb[j, 1] + Qa[i, 2] * Qb[j, 2] \
            + Qa[i, 3] * Qb[j, 3]
        sg = 1.0 if dot >= 0.0 else -1.0
        nn = 0.0
        for d in range(4):
            v[d] = ka * Qa[i, d] + sg * kb * Qb[j, d]
            nn += v[d] * v[d]
        nn = max(math.sqrt(nn), 1e-300)
        for d in range(4):
            v[d] /= nn
        for r in range(4):
            for s in range(4):
                M[r, s] += wk * v[r] * v[s]
    return pm, M


@nb.njit(cache=True, nogil=True)
def density_mode_index(p, radius):  # pragma: no cover - compiled
    """Index of the particle with the highest Gaussian-window density (``density.density_mode``)."""
    n = p.shape[0]
    h = -0.5 / (radius * radius)
    dens = np.empty(n)
    for i in range(n):
        s = 0.0
        for j in range(n):
            d0 = p[i, 0] - p[j, 0]
            d1 = p[i, 1] - p[j, 1]
            d2 = p[i, 2] - p[j, 2]
            s += math.exp(h * (d0 * d0 + d1 * d1 + d2 * d2))
        dens[i] = s
    return np.argmax(dens)


@nb.njit(cache=True, nogil=True)
def vmf_pair_table(ka, kb, n):  # pragma: no cover - compiled
    """f(x) = −log C₄(√(κ_a² + κ_b² + 2 κ_a κ_b x)) at the ``2n + 1`` points x = k / n − 1,
    k = 0…2n. The orientation term of a kernel pair's weight is
    logaddexp(f(d), f(−d)) with d = q_i · q_j (|κ_a q_i ± κ_b q_j|² = κ_a² + κ_b² ± 2 κ_a κ_b d);
    f is smooth and increasing, so it is tabulated once per (κ_a, κ_b) and interpolated by
    :func:`pair_log_weights_table`."""
    out = np.empty(2 * n + 1)
    kk = ka * ka + kb * kb
    k2 = 2.0 * ka * kb
    for k in range(2 * n + 1):
        x = k / n - 1.0
        out[k] = -vmf_log_normalizer(math.sqrt(max(kk + k2 * x, 0.0)))
    return out


@nb.njit(cache=True, nogil=True, inline="always")
def _table_at(table, n, x):  # pragma: no cover - compiled
    y = (x + 1.0) * n
    k = min(max(int(y), 0), 2 * n - 1)
    f = y - k
    return table[k] + f * (table[k + 1] - table[k])


@nb.njit(cache=True, nogil=True)
def pair_log_weights_table(Pa, Qa, lwa, Pb, Qb, lwb, s2, const, table):  # pragma: no cover
    """:func:`pair_log_weights` with f = −log C₄ read from ``table`` (:func:`vmf_pair_table`,
    linear interpolation): lp = f(|d|), lm = f(−|d|), logaddexp(lp, lm) — the log1p term only
    where lm − lp > −41 (below, it is under 2e-18)."""
    na, nb_ = Pa.shape[0], Pb.shape[0]
    out = np.empty((na, nb_))
    h = -0.5 / s2
    n = (table.shape[0] - 1) // 2
    for i in range(na):
        pa0, pa1, pa2 = Pa[i, 0], Pa[i, 1], Pa[i, 2]
        qa0, qa1, qa2, qa3 = Qa[i, 0], Qa[i, 1], Qa[i, 2], Qa[i, 3]
        ci = const + lwa[i]
        for j in range(nb_):
            d0 = pa0 - Pb[j, 0]
            d1 = pa1 - Pb[j, 1]
            d2 = pa2 - Pb[j, 2]
            dot = min(abs(qa0 * Qb[j, 0] + qa1 * Qb[j, 1] + qa2 * Qb[j, 2] + qa3 * Qb[j, 3]),
                      1.0)
            lp = _table_at(table, n, dot)
            lm = _table_at(table, n, -dot)
            la = lp
            if lm - lp > -41.0:
                la += math.log1p(math.exp(lm - lp))
            out[i, j] = h * (d0 * d0 + d1 * d1 + d2 * d2) + ci + la + lwb[j]
    return out


@nb.njit(cache=True, nogil=True)
def systematic_pairs(logw, n, u0):  # pragma: no cover - compiled
    """Systematic resampling of ``n`` flat indices of the normalised weights exp(logw) with the
    offset ``u0`` in [0, 1) (``density.systematic_resample`` on the flattened matrix, without
    its temporaries), and the effective sample size 1 / Σ w²."""
    flat = logw.ravel()
    m = flat.shape[0]
    mx = -np.inf
    for k in range(m):
        if flat[k] > mx:
            mx = flat[k]
    w = np.empty(m)
    tot = 0.0
    tot2 = 0.0
    for k in range(m):
        d = flat[k] - mx
        e = math.exp(d) if d > -746.0 else 0.0
        w[k] = e
        tot += e
        tot2 += e * e
    idx = np.empty(n, np.int64)
    c = w[0]
    k = 0
    last = m - 1
    for s in range(n):
        u = (u0 + s) / n * tot
        while k < last and c < u:
            k += 1
            c += w[k]
        idx[s] = k
    return idx, tot * tot / tot2


@nb.njit(cache=True, nogil=True, inline="always")
def _qmul(a, b):  # pragma: no cover - compiled
    return (a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])


@nb.njit(cache=True, nogil=True)
def _quat_of_matrix(m):  # pragma: no cover - compiled
    """Unit quaternion of a rotation matrix (Shepperd's method, ``quaternion.from_matrix``)."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    q = np.empty(4)
    best = 0
    if m[0, 0] > tr:
        best = 1
    if m[1, 1] > max(tr, m[0, 0]):
        best = 2
    if m[2, 2] > max(tr, m[0, 0], m[1, 1]):
        best = 3
    if best == 0:
        s = math.sqrt(max(1.0 + tr, 1e-300)) * 2
        q[0], q[1], q[2], q[3] = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                                  (m[1, 0] - m[0, 1]) / s)
    elif best == 1:
        s = math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 1e-300)) * 2
        q[0], q[1], q[2], q[3] = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s,
                                  (m[0, 2] + m[2, 0]) / s)
    elif best == 2:
        s = math.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 1e-300)) * 2
        q[0], q[1], q[2], q[3] = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s,
                                  (m[1, 2] + m[2, 1]) / s)
    else:
        s = math.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 1e-300)) * 2
        q[0], q[1], q[2], q[3] = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s,
                                  (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    q /= math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return q


@nb.njit(cache=True, nogil=True)
def _markley(M):  # pragma: no cover - compiled
    """Principal eigenvector (w >= 0) of the 4×4 matrix Σ w q qᵀ (``quaternion.average``)."""
    _, vecs = np.linalg.eigh(M)
    v = vecs[:, 3].copy()
    if v[0] < 0:
        v = -v
    return v


@nb.njit(cache=True, nogil=True)
def refine_pose(T0, radii, cos_gate, eps, kk, SP, SQ, s_off, RP, RQ, r_off, PR, QR, COVR,
                n_scene):  # pragma: no cover - compiled
    """``HierarchicalModel.refine`` (the gated per-class re-estimate, see its docstring) in one
    compiled loop: the scene observations of class c are ``SP/SQ[s_off[c]:s_off[c+1]]``, the
    reference ones ``RP/RQ[r_off[c]:r_off[c+1]]`` with mean pose ``PR[c], QR[c]`` and centroid
    covariance ``COVR[c]``. The gate keeps a scene observation when one of its ``kk`` nearest
    reference observations (taken back into the reference frame by T⁻¹) closer than r is turned
    by less than the gate angle (|q·q'| >= ``cos_gate``) — what the k-d tree query did, by brute
    force over the few hundred reference observations. Returns (T, kept fraction)."""
    T = T0.copy()
    C = s_off.shape[0] - 1
    kept_total = 0
    bd = np.empty(kk)
    bi = np.empty(kk, np.int64)
    for r in radii:
        R = T[:3, :3].copy()
        t = T[:3, 3].copy()
        qT = _quat_of_matrix(R)
        qinv = np.array([qT[0], -qT[1], -qT[2], -qT[3]])
        per_q = np.zeros((C, 4))
        per_w = np.zeros(C)
        per_ps = np.zeros((C, 3))
        per_cov = np.zeros((C, 3, 3))
        used = np.zeros(C, np.bool_)
        kept_total = 0
        for c in range(C):
            a0, a1 = s_off[c], s_off[c + 1]
            b0, b1 = r_off[c], r_off[c + 1]
            if a1 <= a0 or b1 <= b0:
                continue
            nk = 0
            sx = np.zeros(3)
            Mq = np.zeros((4, 4))
            keepmask = np.zeros(a1 - a0, np.bool_)
            for s in range(a0, a1):
                # scene observation in the reference frame
                d0 = SP[s, 0] - t[0]
                d1 = SP[s, 1] - t[1]
                d2 = SP[s, 2] - t[2]
                x0 = R[0, 0] * d0 + R[1, 0] * d1 + R[2, 0] * d2
                x1 = R[0, 1] * d0 + R[1, 1] * d1 + R[2, 1] * d2
                x2 = R[0, 2] * d0 + R[1, 2] * d1 + R[2, 2] * d2
                yq = _qmul(qinv, SQ[s])
                m = 0
                for j in range(b0, b1):  # the kk nearest closer than r
                    e0 = RP[j, 0] - x0
                    e1 = RP[j, 1] - x1
                    e2 = RP[j, 2] - x2
                    dist = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                    if dist >= r:
                        continue
                    if m < kk:
                        pos = m
                        m += 1
                    elif dist < bd[kk - 1]:
                        pos = kk - 1
                    else:
                        continue
                    while pos > 0 and bd[pos - 1] > dist:
                        bd[pos] = bd[pos - 1]
                        bi[pos] = bi[pos - 1]
                        pos -= 1
                    bd[pos] = dist
                    bi[pos] = j
                ok = False
                for u in range(m):
                    j = bi[u]
                    al = abs(RQ[j, 0] * yq[0] + RQ[j, 1] * yq[1] + RQ[j, 2] * yq[2]
                             + RQ[j, 3] * yq[3])
                    if al >= cos_gate:
                        ok = True
                        break
                if ok:
                    keepmask[s - a0] = True
                    nk += 1
            if nk < 3:
                continue
            kept_total += nk
            for s in range(a0, a1):
                if keepmask[s - a0]:
                    for d in range(3):
                        sx[d] += SP[s, d]
                    for u in range(4):
                        for v in range(4):
                            Mq[u, v] += SQ[s, u] * SQ[s, v]
            ps = sx / nk
            cov = np.zeros((3, 3))
            for s in range(a0, a1):
                if keepmask[s - a0]:
                    for u in range(3):
                        for v in range(3):
                            cov[u, v] += (SP[s, u] - ps[u]) * (SP[s, v] - ps[v])
            for u in range(3):
                for v in range(3):
                    cov[u, v] /= (nk - 1)
                cov[u, u] += eps
            qs = _markley(Mq)
            qr = QR[c]
            rc = _qmul(qs, np.array([qr[0], -qr[1], -qr[2], -qr[3]]))
            for u in range(4):
                per_q[c, u] = rc[u]
            per_w[c] = nk
            per_ps[c] = ps
            per_cov[c] = cov / nk
            used[c] = True
        if not np.any(used):
            break
        M = np.zeros((4, 4))
        for c in range(C):
            if used[c]:
                for u in range(4):
                    for v in range(4):
                        M[u, v] += per_w[c] * per_q[c, u] * per_q[c, v]
        qm = _markley(M)
        w, x, y, z = qm[0], qm[1], qm[2], qm[3]
        Rm = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                       [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                       [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        A = np.zeros((3, 3))
        bvec = np.zeros(3)
        for c in range(C):
            if used[c]:
                Wc = np.linalg.inv(per_cov[c] + Rm @ COVR[c] @ Rm.T)
                A += Wc
                bvec += Wc @ (per_ps[c] - Rm @ PR[c])
        tr = np.linalg.solve(A, bvec)
        T = np.eye(4)
        T[:3, :3] = Rm
        T[:3, 3] = tr
    return T, kept_total / max(n_scene, 1)
