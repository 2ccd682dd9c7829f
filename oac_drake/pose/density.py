"""Nonparametric densities on SE(3) (paper A §III-B) and the product sampler of NBP (§III-A).

A density is a set of weighted particles ``x_j = (p_j, q_j)`` smoothed by a kernel that is a
Gaussian in position times an antipodal-symmetric von Mises–Fisher (VMF) in orientation::

    K(x; x_j) = N(p; p_j, σ² I₃) · C₄(κ) cosh(κ q · q_j)

(cosh makes the kernel invariant to q → -q: ½[VMF(q_j) + VMF(-q_j)], which is the VMF of the
rotation). ``σ`` and ``κ`` are the bandwidths of the density. Densities are evaluated in the log
domain (log-sum-exp over particles) and everything is vectorised over particles.

Products of densities — the heart of the nonparametric belief propagation (NBP) message update,
Eq. (2) of paper A, after Sudderth et al. — are sampled exactly for two factors (the product of two
Gaussian × VMF mixtures is again such a mixture over kernel pairs, :func:`sample_product_pair`) and
by importance sampling (exact samples of the first two factors weighted by the others, then
systematic resampling) for more (:func:`sample_product`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.kernels import optional_module
from scipy.special import logsumexp

from oac_drake.errors import InputError
from oac_drake.geometry import quaternion as qt
from oac_drake.geometry import se3

_LOG2 = np.log(2.0)


def _log_cosh(x: np.ndarray) -> np.ndarray:
    a = np.abs(x)
    return a + np.log1p(np.exp(-2.0 * a)) - _LOG2


@dataclass(frozen=True)
class SE3Density:
    """Weighted particles in SE(3) with a Gaussian × VMF kernel.

    Attributes:
        positions: (N, 3) particle positions.
        quaternions: (N, 4) unit quaternions (w, x, y, z).
        weights: (N,) non-negative weights, normalised to sum 1.
        sigma: kernel standard deviation in position (same unit as positions).
        kappa: VMF concentration of the orientation kernel (κ ≈ 4/σ_rot² for σ_rot in rad).
    """

    positions: np.ndarray
    quaternions: np.ndarray
    weights: np.ndarray
    sigma: float
    kappa: float

    @staticmethod
    def from_particles(positions, quaternions, sigma: float, kappa: float,
                       weights=None) -> "SE3Density":
        p = np.asarray(positions, float).reshape(-1, 3)
        q = np.asarray(quaternions, float).reshape(-1, 4)
        if p.shape[0] != q.shape[0]:
            raise InputError(f"SE3Density: {p.shape[0]} positions but {q.shape[0]} quaternions")
        if p.shape[0] == 0:
            raise InputError("SE3Density: a density needs at least one particle")
        if not (sigma > 0 and kappa >= 0):
            raise InputError(f"SE3Density: need sigma > 0 and kappa >= 0, got {sigma}, {kappa}")
        w = np.full(p.shape[0], 1.0 / p.shape[0]) if weights is None else \
            np.asarray(weights, float).reshape(-1)
        if w.shape[0] != p.shape[0] or np.any(w < 0) or not np.isfinite(w.sum()) or w.sum() <= 0:
            raise InputError("SE3Density: weights must be N non-negative numbers with a positive sum")
        return SE3Density(p, q / np.linalg.norm(q, axis=1, keepdims=True), w / w.sum(),
                          float(sigma), float(kappa))

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    # -- evaluation ---------------------------------------------------------------------------
    def log_kernel_matrix(self, p, q) -> np.ndarray:
        """(M, N) log K(x_m; x_j) + log w_j for query poses ``(p, q)`` of shape (M, 3), (M, 4)."""
        p = np.asarray(p, float).reshape(-1, 3)
        q = np.asarray(q, float).reshape(-1, 4)
        P = self.positions
        d2 = (np.sum(p * p, 1)[:, None] + np.sum(P * P, 1)[None, :] - 2.0 * p @ P.T)
        np.maximum(d2, 0.0, out=d2)
        s2 = self.sigma ** 2
        out = d2 * (-0.5 / s2)
        out += -1.5 * np.log(2 * np.pi * s2) + float(qt.vmf_log_normalizer(self.kappa))
        out += _log_cosh(self.kappa * (q @ self.quaternions.T))
        out += np.log(np.maximum(self.weights, 1e-300))[None, :]
        return out

    def log_pdf(self, p, q) -> np.ndarray:
        """log density at query poses (M,), w.r.t. Lebesgue × surface measure on S³.

        Computed by the compiled kernel (:func:`oac_drake.pose._kernels.log_pdf`, the same sum
        without the (M, N) matrix) when numba is available; :meth:`log_pdf_reference` is the
        numpy version."""
        k = _kernels()
        if k is None:
            return self.log_pdf_reference(p, q)
        p = np.ascontiguousarray(np.asarray(p, float).reshape(-1, 3))
        q = np.ascontiguousarray(np.asarray(q, float).reshape(-1, 4))
        s2 = self.sigma ** 2
        const = -1.5 * np.log(2 * np.pi * s2) + float(qt.vmf_log_normalizer(self.kappa))
        lw = np.log(np.maximum(self.weights, 1e-300))
        return k.log_pdf(np.ascontiguousarray(self.positions),
                         np.ascontiguousarray(self.quaternions), lw, self.sigma, self.kappa,
                         const, p, q)

    def log_pdf_reference(self, p, q) -> np.ndarray:
        """:meth:`log_pdf` in numpy (log-sum-exp of :meth:`log_kernel_matrix`)."""
        return logsumexp(self.log_kernel_matrix(p, q), axis=1)

    def pdf(self, p, q) -> np.ndarray:
        return np.exp(self.log_pdf(p, q))

    # -- sampling -----------------------------------------------------------------------------
    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` draws from the kernel density: pick particles by weight, then jitter by the kernel.

        The Gaussian jitter is drawn in each particle's own frame (p_j + R(q_j) ε, the same
        isotropic kernel), so that the sampler is equivariant under rigid motions: the same random
        stream applied to a rigidly moved density gives the rigidly moved samples.
        """
        idx = rng.choice(len(self), size=int(n), p=self.weights)
        q0 = self.quaternions[idx]
        p = self.positions[idx] + qt.rotate(q0, rng.normal(0.0, self.sigma, (int(n), 3)))
        q = qt.sample_vmf(q0, self.kappa, rng=rng, antipodal=False)
        return p, q

    def mean(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean pose (weighted mean position, Markley mean rotation)."""
        return se3.mean_pose(self.positions, self.quaternions, self.weights)

    def spread(self) -> tuple[float, float]:
        """(RMS distance of positions from their mean, RMS rotation distance to the mean in rad)."""
        pm, qm = self.mean()
        w = self.weights
        ts = float(np.sqrt(np.sum(w * np.sum((self.positions - pm) ** 2, 1))))
        rs = float(np.sqrt(np.sum(w * qt.distance(self.quaternions, qm) ** 2)))
        return ts, rs

    def with_bandwidth(self, sigma: float, kappa: float) -> "SE3Density":
        return SE3Density(self.positions, self.quaternions, self.weights, float(sigma), float(kappa))

    def transformed(self, p, q) -> "SE3Density":
        """The density of ``x ∘ y`` for y ~ self, x = (p, q) a fixed pose (left action)."""
        pp, qq = se3.compose(p, q, self.positions, self.quaternions)
        return SE3Density(pp, qq, self.weights, self.sigma, self.kappa)


def systematic_resample(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of a systematic resampling of normalised ``weights`` to ``n`` particles."""
    c = np.cumsum(weights)
    c[-1] = 1.0
    u = (rng.random() + np.arange(int(n))) / int(n)
    return np.searchsorted(c, u, side="left").clip(0, len(weights) - 1)


@dataclass(frozen=True)
class ProductSample:
    positions: np.ndarray
    quaternions: np.ndarray
    ess: float  # effective sample size of the importance weights before resampling


def _pair_weights(a: SE3Density, b: SE3Density):
    """Log weights (Na, Nb) of the kernel pairs of the exact product of two kernel densities.

    ∫ K_a(x; x_i) K_b(x; x_j) dx = N(p_i - p_j; 0, (σ_a² + σ_b²) I) ·
        C(κ_a) C(κ_b) / 2 · [1/C(|κ_a q_i + κ_b q_j|) + 1/C(|κ_a q_i - κ_b q_j|)]

    (the cosh kernels expand into exponentials; ∫_{S³} exp(v·q) dq = 1/C₄(|v|)). Also returns the
    two candidate VMF parameter norms for the sign choice.
    """
    s2 = a.sigma ** 2 + b.sigma ** 2
    P, Q = a.positions, b.positions
    d2 = np.sum(P * P, 1)[:, None] + np.sum(Q * Q, 1)[None] - 2 * P @ Q.T
    np.maximum(d2, 0.0, out=d2)
    dot = a.quaternions @ b.quaternions.T
    ka, kb = a.kappa, b.kappa
    r_plus = np.sqrt(np.maximum(ka * ka + kb * kb + 2 * ka * kb * dot, 0.0))
    r_minus = np.sqrt(np.maximum(ka * ka + kb * kb - 2 * ka * kb * dot, 0.0))
    lp = -qt.vmf_log_normalizer(r_plus)
    lm = -qt.vmf_log_normalizer(r_minus)
    logw = (-0.5 * d2 / s2 - 1.5 * np.log(2 * np.pi * s2)
            + float(qt.vmf_log_normalizer(ka) + qt.vmf_log_normalizer(kb)) - _LOG2
            + np.logaddexp(lp, lm))
    logw += np.log(np.maximum(a.weights, 1e-300))[:, None]
    logw += np.log(np.maximum(b.weights, 1e-300))[None, :]
    return logw, lp, lm


_PAIR_MEMO: list = []  # [(a, b, logw)]: the last few products (a belief is sampled, then its
#                         mean taken for two modes: the same pair weights three times)


def _pair_log_weights(a: SE3Density, b: SE3Density) -> np.ndarray:
    """The log weights of :func:`_pair_weights` only (compiled kernel when available; the last
    few results are remembered by the identity of the two densities, which are frozen)."""
    for ma, mb, lw in _PAIR_MEMO:
        if ma is a and mb is b:
            return lw
    lw = _pair_log_weights_uncached(a, b)
    lw.flags.writeable = False
    _PAIR_MEMO.insert(0, (a, b, lw))
    del _PAIR_MEMO[4:]
    return lw


#: points of the tabulated orientation term of a kernel pair (:func:`_vmf_pair_table`)
VMF_TABLE_POINTS = 8192
_VMF_TABLES: dict = {}


def _vmf_pair_table(ka: float, kb: float) -> np.ndarray:
    """−log C₄(|κ_a q_i ± κ_b q_j|) of the pair weights of :func:`_pair_weights` as a function
    of x = ±q_i · q_j (``_kernels.vmf_pair_table``: 2 :data:`VMF_TABLE_POINTS` + 1 points on
    [−1, 1]), remembered per (κ_a, κ_b) — a model's bandwidths are fixed, so a handful of tables
    serve every product of every scene. Interpolated, the pair weights are within 1e-5 of the
    formula (tested) for κ up to 10⁴."""
    key = (float(ka), float(kb))
    t = _VMF_TABLES.get(key)
    if t is None:
        if len(_VMF_TABLES) > 512:
            _VMF_TABLES.clear()
        t = _kernels().vmf_pair_table(key[0], key[1], VMF_TABLE_POINTS)
        t.flags.writeable = False
        _VMF_TABLES[key] = t
    return t


def _pair_log_weights_uncached(a: SE3Density, b: SE3Density) -> np.ndarray:
    k = _kernels()
    if k is None:
        return _pair_weights(a, b)[0]
    s2 = a.sigma ** 2 + b.sigma ** 2
    const = (-1.5 * np.log(2 * np.pi * s2)
             + float(qt.vmf_log_normalizer(a.kappa) + qt.vmf_log_normalizer(b.kappa)) - _LOG2)
    return k.pair_log_weights_table(
        np.ascontiguousarray(a.positions), np.ascontiguousarray(a.quaternions),
        np.log(np.maximum(a.weights, 1e-300)), np.ascontiguousarray(b.positions),
        np.ascontiguousarray(b.quaternions), np.log(np.maximum(b.weights, 1e-300)),
        float(s2), float(const), _vmf_pair_table(a.kappa, b.kappa))


def _pair_sign_logs(a: SE3Density, b: SE3Density, i: np.ndarray, j: np.ndarray):
    """lp, lm of :func:`_pair_weights` for the kernel pairs (i, j) only."""
    dot = np.einsum("nk,nk->n", a.quaternions[i], b.quaternions[j])
    ka, kb = a.kappa, b.kappa
    r_plus = np.sqrt(np.maximum(ka * ka + kb * kb + 2 * ka * kb * dot, 0.0))
    r_minus = np.sqrt(np.maximum(ka * ka + kb * kb - 2 * ka * kb * dot, 0.0))
    return -qt.vmf_log_normalizer(r_plus), -qt.vmf_log_normalizer(r_minus)


def _kernels():
    """The compiled kernels (:mod:`oac_drake.pose._kernels`), or None without numba."""
    return optional_module("oac_drake.pose._kernels")


def sample_product_pair(a: SE3Density, b: SE3Density, n: int,
                        rng: np.random.Generator) -> ProductSample:
    """``n`` exact i.i.d. samples of the normalised product of two kernel densities.

    The product of two Gaussian × VMF kernel mixtures is a mixture over kernel pairs (i, j) of
    Gaussian × VMF kernels (the VMF family is closed under products): a pair is drawn with the
    weight of :func:`_pair_weights`, then the position from the product Gaussian and the rotation
    from VMF((κ_a q_i ± κ_b q_j)/|…|, |…|) — the exact sampler of Sudderth et al.'s NBP for two
    factors (cost Na·Nb).
    """
    logw = _pair_log_weights(a, b)
    k = _kernels()
    if k is not None:
        idx, ess = k.systematic_pairs(logw, int(n), float(rng.random()))
    else:
        flat = logw.ravel()
        w = np.exp(flat - flat.max())
        w /= w.sum()
        idx = systematic_resample(w, n, rng)
        ess = float(1.0 / np.sum(w * w))
    idx = idx[rng.permutation(idx.size)]
    i, j = np.unravel_index(idx, logw.shape)
    sa2, sb2 = a.sigma ** 2, b.sigma ** 2
    mean = (sb2 * a.positions[i] + sa2 * b.positions[j]) / (sa2 + sb2)
    sd = np.sqrt(sa2 * sb2 / (sa2 + sb2))
    p = mean + rng.normal(0.0, sd, (int(n), 3))
    # sign: + with probability e^lp / (e^lp + e^lm)
    lp, lm = _pair_sign_logs(a, b, i, j)
    prob_plus = 1.0 / (1.0 + np.exp(np.clip(lm - lp, -700, 700)))
    sgn = np.where(rng.random(int(n)) < prob_plus, 1.0, -1.0)
    v = a.kappa * a.quaternions[i] + sgn[:, None] * b.kappa * b.quaternions[j]
    r = np.linalg.norm(v, axis=1)
    mu = v / np.maximum(r, 1e-300)[:, None]
    q = qt.sample_vmf(mu, r, rng=rng, antipodal=False)
    return ProductSample(p, q, float(ess))


def product_pair_mean(a: SE3Density, b: SE3Density, mode_radius: float | None = None,
                      start=None) -> tuple[np.ndarray, np.ndarray]:
    """Mean pose of the product of two kernel densities, without sampling (Rao–Blackwellised).

    Mean position Σ_ij w_ij μ_ij of the pair means, and the Markley mean of the pair VMF modes
    weighted by w_ij. With ``mode_radius`` the mean is restricted to the main mode: mean-shift
    of the pair means with a Gaussian window of that radius, started at ``start``.
    """
    logw = _pair_log_weights(a, b)
    k = _kernels()
    if k is not None:
        use_start = mode_radius is not None and start is not None
        pm, M = k.pair_mean(
            np.ascontiguousarray(a.positions), np.ascontiguousarray(a.quaternions),
            np.ascontiguousarray(b.positions), np.ascontiguousarray(b.quaternions), logw,
            float(a.sigma ** 2), float(b.sigma ** 2), float(a.kappa), float(b.kappa),
            float(mode_radius or 1.0), np.asarray(start if use_start else np.zeros(3), float),
            use_start, mode_radius is not None, 8)
        _, vecs = np.linalg.eigh(M)
        return pm, qt.canonical(vecs[:, -1])
    w = np.exp(logw - logw.max())
    w /= w.sum()
    sa2, sb2 = a.sigma ** 2, b.sigma ** 2
    pos = (sb2 * a.positions[:, None, :] + sa2 * b.positions[None]) / (sa2 + sb2)
    pos = pos.reshape(-1, 3)
    w = w.reshape(-1)
    if mode_radius is not None:
        w = _mean_shift_weights(pos, w, mode_radius, start)
    pm = w @ pos
    # the pair's VMF sign: + where lp >= lm, i.e. where |κ_a q_i + κ_b q_j| >= |κ_a q_i - κ_b q_j|
    # (-log C₄ increases with its argument): where q_i · q_j >= 0
    sign = np.where(a.quaternions @ b.quaternions.T >= 0.0, 1.0, -1.0)
    v = (a.kappa * a.quaternions[:, None, :] + sign[..., None] * b.kappa * b.quaternions[None])
    v /= np.maximum(np.linalg.norm(v, axis=2, keepdims=True), 1e-300)
    v = v.reshape(-1, 4)
    M = (v * w[:, None]).T @ v
    _, vecs = np.linalg.eigh(M)
    return pm, qt.canonical(vecs[:, -1])


def _mean_shift_weights(pos, w, radius, start=None, iters: int = 8) -> np.ndarray:
    """Weights ``w`` windowed by a Gaussian of ``radius`` about the mode found by mean-shift."""
    c = pos[np.argmax(w)] if start is None else np.asarray(start, float)
    for _ in range(iters):
        k = w * np.exp(-0.5 * np.sum((pos - c) ** 2, 1) / radius ** 2)
        if k.sum() <= 0:
            break
        c = (k @ pos) / k.sum()
    k = w * np.exp(-0.5 * np.sum((pos - c) ** 2, 1) / radius ** 2)
    return k / k.sum() if k.sum() > 0 else w


def density_mode(p: np.ndarray, radius: float) -> np.ndarray:
    """Position of the particle with the highest Gaussian-window density (radius ``radius``)."""
    k = _kernels()
    if k is not None:
        p = np.ascontiguousarray(p, dtype=float)
        return p[k.density_mode_index(p, float(radius))]
    d2 = np.sum(p * p, 1)[:, None] + np.sum(p * p, 1)[None] - 2 * p @ p.T
    return p[np.argmax(np.exp(-0.5 * np.maximum(d2, 0) / radius ** 2).sum(1))]


def mode_mean(d: SE3Density, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean pose of the main mode of a particle density (mean-shift window ``radius``)."""
    start = density_mode(d.positions, radius)
    w = _mean_shift_weights(d.positions, d.weights, radius, start)
    return w @ d.positions, qt.average(d.quaternions, w)


def sample_product(factors: list[SE3Density], n: int, rng: np.random.Generator,
                   n_candidates: int | None = None) -> ProductSample:
    """Sample ``n`` equally weighted particles from the normalised product Π_f p_f (NBP, Eq. 2).

    One factor is sampled directly; two factors exactly (:func:`sample_product_pair`); with more,
    ``n_candidates`` (default ``2n``) exact samples of the product of the first two factors are
    importance-weighted by the remaining factors and resampled (systematic resampling).
    """
    if not factors:
        raise InputError("sample_product: need at least one factor")
    if len(factors) == 1:
        p, q = factors[0].sample(n, rng)
        return ProductSample(p, q, float(n))
    if len(factors) == 2:
        return sample_product_pair(factors[0], factors[1], n, rng)
    M = int(n_candidates or 2 * n)
    cand = sample_product_pair(factors[0], factors[1], M, rng)
    p, q = cand.positions, cand.quaternions
    logw = np.sum([f.log_pdf(p, q) for f in factors[2:]], axis=0)
    logw -= logw.max()
    w = np.exp(logw)
    w /= w.sum()
    ess = float(1.0 / np.sum(w * w))
    idx = systematic_resample(w, n, rng)
    return ProductSample(p[idx], q[idx], min(ess, cand.ess))
