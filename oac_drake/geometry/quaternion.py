"""Unit-quaternion helpers, vectorised over leading axes (numpy and scipy, no Drake: a pure core).

Convention: quaternions are ``(w, x, y, z)`` (scalar first), as in Drake's ``Quaternion`` and
``RotationMatrix``. The conversions (matrix, rotation vector, axis–angle, rotating vectors, the
mean rotation) are :class:`scipy.spatial.transform.Rotation`'s (``scalar_first=True``); what is
kept here is the array convention (shapes ``(..., 4)``, ``w >= 0`` where stated), the Hamilton
product on plain arrays (``oac-drake bench speed``, row ``quaternion_product``: scipy's
composition is the slower peer for particle arrays), the paper's distance and the
von Mises–Fisher kernel of paper A. ``q`` and ``-q`` are the same rotation; every function here that compares
rotations is antipodal-symmetric. Arrays of quaternions have shape ``(..., 4)``.

Paper A §V: the distance between rotations is d(q, q') = 2 arccos(|q · q'|), the angle of the
rotation taking one to the other (:func:`distance`). The von Mises–Fisher (VMF) distribution on
the 3-sphere S³ (:func:`sample_vmf`, :func:`vmf_log_normalizer`) is the orientation kernel of the
SE(3) densities (paper A §III-B, §V).
"""

from __future__ import annotations

import numpy as np
from scipy import special
from scipy.spatial.transform import Rotation

from oac_drake.errors import InputError

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def as_quaternions(q, name: str = "quaternions", normalize_tol: float | None = 1e-3) -> np.ndarray:
    """Validate ``(..., 4)`` quaternions and return them normalised to unit length.

    Quaternions whose norm differs from 1 by more than ``normalize_tol`` raise :class:`InputError`
    (set ``normalize_tol=None`` to normalise any non-zero finite quaternion silently).
    """
    a = np.asarray(q, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 4:
        raise InputError(f"{name}: expected shape (..., 4) quaternions (w, x, y, z), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: expected finite quaternions, got NaN/inf")
    n = np.linalg.norm(a, axis=-1)
    if np.any(n < 1e-12):
        raise InputError(f"{name}: zero quaternion found; expected unit quaternions (w, x, y, z)")
    if normalize_tol is not None and np.any(np.abs(n - 1.0) > normalize_tol):
        bad = int(np.argmax(np.abs(n - 1.0)))
        raise InputError(f"{name}: expected unit quaternions (|q| = 1 within {normalize_tol}); "
                         f"entry {bad} has norm {float(n.flat[bad]):.4g}")
    return a / n[..., None]


def normalize(q) -> np.ndarray:
    """Normalise non-zero quaternions to unit length (raises on zero / non-finite)."""
    return as_quaternions(q, "normalize", normalize_tol=None)


def multiply(q1, q2) -> np.ndarray:
    """Hamilton product ``q1 ⊗ q2`` (rotation q2 first, then q1), broadcasting."""
    a = np.asarray(q1, float)
    b = np.asarray(q2, float)
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def conjugate(q) -> np.ndarray:
    """Conjugate (= inverse for unit quaternions)."""
    a = np.array(q, float, copy=True)
    a[..., 1:] *= -1.0
    return a


inverse = conjugate


def canonical(q) -> np.ndarray:
    """Representative with ``w >= 0`` (antipodal identification q ~ -q)."""
    a = np.asarray(q, float)
    s = np.where(a[..., :1] < 0.0, -1.0, 1.0)
    return a * s


def _rotations(q) -> tuple[Rotation, tuple]:
    """scipy Rotations of ``(..., 4)`` (w, x, y, z) quaternions (flattened) and the batch shape."""
    a = np.asarray(q, float)
    return Rotation.from_quat(a.reshape(-1, 4), scalar_first=True), a.shape[:-1]


def to_matrix(q) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``(..., 4)`` (scipy)."""
    a = np.asarray(q, float)
    if a.shape[-1] != 4:
        raise InputError(f"to_matrix: expected (..., 4) quaternions (w, x, y, z), got {a.shape}")
    if a.size == 0:
        return np.zeros(a.shape[:-1] + (3, 3))
    r, shape = _rotations(a)
    return r.as_matrix().reshape(shape + (3, 3))


def from_matrix(R) -> np.ndarray:
    """Unit quaternions (w >= 0) of rotation matrices ``(..., 3, 3)`` (scipy)."""
    M = np.asarray(R, float)
    if M.shape[-2:] != (3, 3):
        raise InputError(f"from_matrix: expected (..., 3, 3) rotation matrices, got {M.shape}")
    if M.size == 0:
        return np.zeros(M.shape[:-2] + (4,))
    q = Rotation.from_matrix(M.reshape(-1, 3, 3)).as_quat(canonical=True, scalar_first=True)
    return q.reshape(M.shape[:-2] + (4,))


def rotate(q, v) -> np.ndarray:
    """Rotate vectors ``(..., 3)`` by unit quaternions ``(..., 4)`` (broadcasting; scipy)."""
    a = np.asarray(q, float)
    v = np.asarray(v, float)
    shape = np.broadcast_shapes(a.shape[:-1], v.shape[:-1])
    if int(np.prod(shape)) == 0:
        return np.zeros(shape + (3,))
    if a.ndim == 1:                       # one rotation, any number of vectors
        return Rotation.from_quat(a, scalar_first=True).apply(v.reshape(-1, 3)).reshape(
            shape + (3,))
    a = np.broadcast_to(a, shape + (4,)).reshape(-1, 4)
    v = np.broadcast_to(v, shape + (3,)).reshape(-1, 3)
    a, v = (x if x.flags.writeable else x.copy() for x in (a, v))   # scipy wants writeable
    return Rotation.from_quat(a, scalar_first=True).apply(v).reshape(shape + (3,))


def from_axis_angle(axis, angle) -> np.ndarray:
    """Quaternion ``(cos(θ/2), sin(θ/2) n)`` of a rotation by ``angle`` θ (rad) about ``axis``
    (need not be unit)."""
    ax = np.asarray(axis, float)
    n = np.linalg.norm(ax, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise InputError("from_axis_angle: axis must be non-zero")
    return exp_map(ax / n * np.asarray(angle, float)[..., None])


def exp_map(rotvec) -> np.ndarray:
    """Quaternion of rotation vectors ``(..., 3)`` (axis × angle): ``(cos(θ/2), sin(θ/2) n)``
    (scipy's ``Rotation.from_rotvec``; w < 0 for θ > π, as the formula gives)."""
    r = np.asarray(rotvec, float)
    if r.size == 0:
        return np.zeros(r.shape[:-1] + (4,))
    q = Rotation.from_rotvec(r.reshape(-1, 3)).as_quat(scalar_first=True)
    return q.reshape(r.shape[:-1] + (4,))


def log_map(q) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of unit quaternions (angle in [0, pi]; scipy)."""
    a = np.asarray(q, float)
    if a.size == 0:
        return np.zeros(a.shape[:-1] + (3,))
    r, shape = _rotations(a)
    return r.as_rotvec().reshape(shape + (3,))


def distance(q1, q2) -> np.ndarray:
    """Rotation distance d(q, q') = 2 arccos(|q · q'|) in radians, in [0, pi] (paper A §V)."""
    d = np.abs(np.sum(np.asarray(q1, float) * np.asarray(q2, float), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def distance_deg(q1, q2) -> np.ndarray:
    return np.degrees(distance(q1, q2))


def average(q, weights=None) -> np.ndarray:
    """Weighted mean rotation of ``(N, 4)`` quaternions (Markley et al. 2007, scipy's
    ``Rotation.mean``): the principal eigenvector of ``Σ w_i q_i q_iᵀ``, antipodal-symmetric,
    so the signs of the inputs do not matter. Returned with ``w >= 0``.
    """
    a = np.asarray(q, float).reshape(-1, 4)
    if a.shape[0] == 0:
        raise InputError("average: need at least one quaternion")
    w = None if weights is None else np.asarray(weights, float).reshape(-1)
    if w is not None and np.any(w < 0):
        raise InputError("average: weights must be >= 0")
    m = Rotation.from_quat(a, scalar_first=True).mean(weights=w)
    return m.as_quat(canonical=True, scalar_first=True)


def average_batched(q) -> np.ndarray:
    """Mean rotation along axis -2 of ``(..., N, 4)`` quaternions (unweighted Markley)."""
    a = np.asarray(q, float)
    M = np.einsum("...ni,...nj->...ij", a, a)
    vals, vecs = np.linalg.eigh(M)
    return canonical(vecs[..., :, -1])


def midpoint(q1, q2) -> np.ndarray:
    """Rotation halfway between q1 and q2 on the shorter arc (slerp at 1/2), broadcasting."""
    a = np.asarray(q1, float)
    b = np.asarray(q2, float)
    s = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    m = a + s * b
    n = np.linalg.norm(m, axis=-1, keepdims=True)
    # antipodal-opposite inputs (180° apart): any rotation halfway will do; fall back to a
    return np.where(n > 1e-9, m / np.where(n > 1e-9, n, 1.0), a)


def random_uniform(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` rotations uniformly distributed on SO(3) (normalised 4-D Gaussians)."""
    g = rng.standard_normal((int(n), 4))
    return canonical(g / np.linalg.norm(g, axis=1, keepdims=True))


# --- von Mises–Fisher on S^3 -----------------------------------------------------------------

def vmf_log_normalizer(kappa) -> np.ndarray:
    """log C₄(κ) of the VMF density C₄(κ) exp(κ μ·q) on S³ (w.r.t. the surface measure).

    C_p(κ) = κ^{p/2-1} / ((2π)^{p/2} I_{p/2-1}(κ)); p = 4 gives κ / (4π² I₁(κ)). The
    antipodal-symmetric kernel C₄(κ) cosh(κ μ·q) has the same normaliser. κ → 0 gives the uniform
    density 1/(2π²).
    """
    k = np.asarray(kappa, float)
    small = k < 1e-8
    ks = np.where(small, 1.0, k)
    big = ks > 40.0
    # log I1(k) = k + log(ive(1, k)); for k > 40 the asymptotic series of ive (error < 1e-8)
    # replaces the Bessel evaluation, which dominates the cost of products of densities.
    kb = np.where(big, ks, 40.0)
    log_ive_big = (-0.5 * np.log(2 * np.pi * kb)
                   + np.log1p(-0.375 / kb - 0.1171875 / kb ** 2 - 0.1025390625 / kb ** 3))
    if np.all(big):
        log_ive = log_ive_big
    else:
        log_ive = np.where(big, log_ive_big, np.log(special.ive(1, np.where(big, 1.0, ks))))
    val = np.log(ks) - np.log(4 * np.pi ** 2) - (log_ive + ks)
    return np.where(small, -np.log(2 * np.pi ** 2), val)


def vmf_mean_resultant(kappa) -> np.ndarray:
    """E[μ·q] for q ~ VMF(μ, κ) on S³: A₄(κ) = I₂(κ)/I₁(κ) (theory used by the tests)."""
    k = np.asarray(kappa, float)
    return special.ive(2, k) / special.ive(1, k)


def sample_vmf(mu, kappa, n: int | None = None, rng: np.random.Generator | None = None,
               antipodal: bool = True) -> np.ndarray:
    """Samples of the von Mises–Fisher distribution on S³ (Wood 1994).

    ``mu`` is ``(4,)`` (then ``n`` samples) or ``(M, 4)`` (one sample per row; ``n`` ignored or must
    equal M). ``kappa`` is a scalar or per-row array; κ = 0 gives uniform rotations. With
    ``antipodal=True`` each sample's sign is flipped at random, i.e. samples of the
    antipodal-symmetric kernel ½(VMF(μ) + VMF(-μ)) (the same rotations).
    """
    if rng is None:
        raise InputError("sample_vmf: pass a seeded numpy Generator as rng")
    m = np.asarray(mu, float)
    if m.ndim == 1:
        if n is None:
            raise InputError("sample_vmf: n is required when mu is a single quaternion")
        m = np.broadcast_to(m, (int(n), 4))
    M = m.shape[0]
    k = np.broadcast_to(np.asarray(kappa, float), (M,)).astype(float)
    if np.any(k < 0) or not np.all(np.isfinite(k)):
        raise InputError("sample_vmf: kappa must be finite and >= 0")
    p = 4.0
    w = np.empty(M)
    todo = np.arange(M)
    kk = np.maximum(k, 1e-12)
    b = (-2 * kk + np.sqrt(4 * kk ** 2 + (p - 1) ** 2)) / (p - 1)
    x0 = (1 - b) / (1 + b)
    c = kk * x0 + (p - 1) * np.log(1 - x0 ** 2)
    for _ in range(1000):
        if todo.size == 0:
            break
        z = rng.beta((p - 1) / 2, (p - 1) / 2, size=todo.size)
        bt = b[todo]
        ww = (1 - (1 + bt) * z) / (1 - (1 - bt) * z)
        u = rng.random(todo.size)
        ok = kk[todo] * ww + (p - 1) * np.log(1 - x0[todo] * ww) - c[todo] >= np.log(u)
        w[todo[ok]] = ww[ok]
        todo = todo[~ok]
    if todo.size:  # pragma: no cover - acceptance rate is >= ~0.5 for all kappa
        w[todo] = 1.0
    v = rng.standard_normal((M, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    s = np.concatenate([w[:, None], np.sqrt(np.clip(1 - w ** 2, 0, None))[:, None] * v], axis=1)
    out = multiply(m, s)  # left multiplication is an isometry of S^3 taking e0 to mu
    if antipodal:
        out = out * np.where(rng.random(M) < 0.5, -1.0, 1.0)[:, None]
    return out


def kappa_for_angle(sigma_rad: float) -> float:
    """κ whose VMF has a per-axis rotation-angle standard deviation ≈ ``sigma_rad`` (κ ≈ 4/σ²)."""
    s = max(float(sigma_rad), 1e-6)
    return 4.0 / s ** 2
