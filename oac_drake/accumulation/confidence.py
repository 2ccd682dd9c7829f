"""Bayesian confidence of accumulated 3D primitives (paper E §4.1, Eqs. 4–7).

A primitive Π_i that has been predicted n times since it appeared and confirmed m times (its
resilience vector μ(Π_i), Eq. 4, with independent matches, Eq. 6) is correct with posterior

    p(Π_i | μ) = β^m (1-β)^(n-m) α / (β^m (1-β)^(n-m) α + γ^m (1-γ)^(n-m) (1-α))      (Eq. 7)

with α = p(Π) the prior that a stereo hypothesis is correct, β = p(μ_t = 1 | Π) the rate at
which a correct primitive is confirmed, γ = p(μ_t = 1 | Π̄) the rate for an erroneous one. The
paper measured α = 0.46, β = 0.83, γ = 0.41 against range-scanner ground truth.
"""

from __future__ import annotations

import numpy as np

from oac_drake.errors import InputError

PAPER_ALPHA, PAPER_BETA, PAPER_GAMMA = 0.46, 0.83, 0.41


def check_rates(alpha: float, beta: float, gamma: float) -> None:
    for name, v in (("alpha", alpha), ("beta", beta), ("gamma", gamma)):
        if not (np.isfinite(v) and 0.0 < v < 1.0):
            raise InputError(f"Eq. 7: {name} must be a probability in (0, 1), got {v}")


def bayes_confidence(m, n, alpha: float = PAPER_ALPHA, beta: float = PAPER_BETA,
                     gamma: float = PAPER_GAMMA) -> np.ndarray:
    """Eq. 7, vectorised over arrays ``m`` (confirmations) and ``n`` (predictions), m <= n.

    Computed in the log domain, so long resilience vectors do not underflow.
    """
    check_rates(alpha, beta, gamma)
    m = np.asarray(m, float)
    n = np.asarray(n, float)
    if np.any(m < 0) or np.any(m > n):
        raise InputError("Eq. 7: need 0 <= m <= n for every primitive")
    la = m * np.log(beta) + (n - m) * np.log1p(-beta) + np.log(alpha)
    lb = m * np.log(gamma) + (n - m) * np.log1p(-gamma) + np.log1p(-alpha)
    return 1.0 / (1.0 + np.exp(np.clip(lb - la, -700, 700)))
