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
        if d > -746.0:  # exp underflows to 0 below
            s += math.exp(d)
    return s


@nb.njit(cache=True, nogil=True)
def pair_mean(Pa, Qa, Pb, Qb, logw, sa2, sb2, ka, kb, radius, start, use_start, use_window,
              iters):  # pragma: no cover - compiled
    """Weighted mean position and Markley matrix Σ w v vᵀ of the kernel pairs of a product of two
    densities (``density.product_pair_mean``), the weights optionally windowed by mean-shift
    (``density._mean_shift_weights``)."""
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
                kk = w[k] * math.exp(h * (d0 * d0 + d1 * d1 + d2 * d2))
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
                        w[k] = w[k] * math.exp(h * (d0 * d0 + d1 * d1 + d2 * d2)) / ks
                break
            if ks <= 0:
                # as the numpy loop: stop iterating, then window once more about c
                ks = 0.0
                for k in range(n):
                    d0 = pos[k, 0] - c[0]
                    d1 = pos[k, 1] - c[1]
                    d2 = pos[k, 2] - c[2]
                    ks += w[k] * math.exp(h * (d0 * d0 + d1 * d1 + d2 * d2))
                if ks > 0:
                    for k in range(n):
                        d0 = pos[k, 0] - c[0]
                        d1 = pos[k, 1] - c[1]
                        d2 = pos[k, 2] - c[2]
                        w[k] = w[k] * math.exp(h * (d0 * d0 + d1 * d1 + d2 * d2)) / ks
                break
            c[0] = s0 / ks
            c[1] = s1 / ks
            c[2] = s2 / ks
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
