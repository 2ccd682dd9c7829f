"""Compiled (numba) loop of :meth:`oac_drake.memory.gng.GrowingNeuralGas.fit` (paper D §II-C,
steps 2-11), the same arithmetic as the numpy step in the same order:

* squared distances: per node the element-wise (w - f)² summed with numpy's pairwise summation
  (:func:`_pairwise_sum`, a transcription of numpy's ``DOUBLE_pairwise_sum``: 8 accumulators up
  to 128 elements, halves above) -- so they are the bits ``((W - f) ** 2).sum(1)`` gives (tested
  bit for bit, tests/test_speed.py);
* argmin/argmax take the first extreme, as numpy's do; no fused multiply-adds (numba does not
  contract without fastmath);
* E(t) = Σ e with the same pairwise sum, M(t) and the termination band as in ``fit``.

:func:`run` consumes one batch of input indices and stops early at termination; the caller
keeps the state arrays between batches.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def _block_sum(a, s, n):  # pragma: no cover - compiled
    """numpy's pairwise sum of ``a[s:s+n]`` for n <= 128 (the leaf case)."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[s + i]
        return res
    r0, r1, r2, r3 = a[s], a[s + 1], a[s + 2], a[s + 3]
    r4, r5, r6, r7 = a[s + 4], a[s + 5], a[s + 6], a[s + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[s + i]
        r1 += a[s + i + 1]
        r2 += a[s + i + 2]
        r3 += a[s + i + 3]
        r4 += a[s + i + 4]
        r5 += a[s + i + 5]
        r6 += a[s + i + 6]
        r7 += a[s + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[s + i]
        i += 1
    return res


@nb.njit(cache=True, nogil=True)
def _pairwise_sum(a, s, n):  # pragma: no cover - compiled
    """numpy's pairwise sum of ``a[s:s+n]``: leaves of <= 128 by :func:`_block_sum`, larger
    ranges split at n2 = n // 2 - (n // 2) % 8 and the two sums added (left + right), evaluated
    with an explicit stack (numba's cache mishandles recursive functions)."""
    if n <= 128:
        return _block_sum(a, s, n)
    # post-order walk of the split tree: (start, length, state) frames and a value stack
    fs = np.empty(64, np.int64)
    fn = np.empty(64, np.int64)
    st = np.zeros(64, np.int64)
    vals = np.empty(64)
    top, nv = 0, 0
    fs[0], fn[0], st[0] = s, n, 0
    while top >= 0:
        m = fn[top]
        if m <= 128:
            vals[nv] = _block_sum(a, fs[top], m)
            nv += 1
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        if st[top] == 0:              # push the left part
            st[top] = 1
            top += 1
            fs[top], fn[top], st[top] = fs[top - 1], half, 0
        elif st[top] == 1:            # then the right part
            st[top] = 2
            top += 1
            fs[top], fn[top], st[top] = fs[top - 1] + half, m - half, 0
        else:                         # both done: left + right
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
            top -= 1
    return vals[0]


@nb.njit(cache=True, nogil=True)
def run(X, ks, W, err, age, E, M, NN, ins, qmax, tmax, qmin, tmin, si, sf,
        par):  # pragma: no cover
    """Steps for the inputs ``X[ks]`` until termination. State: ``si`` = [n, t, n_ins,
    max-queue head, tail, min-queue head, tail], ``sf`` = [E sum over the window];
    ``par`` = [sp_a, sp_b, alpha, gamma, e_max, r, a_max, window, delta_t, max_nodes].
    ``qmax``/``tmax`` and ``qmin``/``tmin``: the two monotone queues (values, iterations).
    Returns 1 if the termination criterion was met, else 0."""
    sp_a, sp_b, alpha, gamma, e_max, r = par[0], par[1], par[2], par[3], par[4], par[5]
    a_max, w, dt, max_nodes = int(par[6]), int(par[7]), int(par[8]), int(par[9])
    D = X.shape[1]
    d2 = np.empty(W.shape[0])
    tmp = np.empty(D)
    n, t, n_ins = si[0], si[1], si[2]
    hx, tx, hn, tn = si[3], si[4], si[5], si[6]
    esum = sf[0]
    done = 0
    for kk in range(ks.shape[0]):
        f = X[ks[kk]]
        for i in range(n):                                   # step 3
            for j in range(D):
                v = W[i, j] - f[j]
                tmp[j] = v * v
            d2[i] = _pairwise_sum(tmp, 0, D)
        if n > 2:
            a = 0
            for i in range(1, n):
                if d2[i] < d2[a]:
                    a = i
            b = 1 if a == 0 else 0
            for i in range(n):
                if i != a and d2[i] < d2[b]:
                    b = i
        else:
            a, b = (0, 1) if d2[0] <= d2[1] else (1, 0)
        for j in range(n):                                   # step 4
            if age[a, j] >= 0:
                age[a, j] += 1
                age[j, a] += 1
        err[a] += d2[a]                                      # step 5
        for j in range(D):                                   # step 6
            W[a, j] += sp_a * (f[j] - W[a, j])
        for j in range(D):
            W[b, j] += sp_b * (f[j] - W[b, j])
        age[a, b] = 0                                        # step 7
        age[b, a] = 0
        for j in range(n):                                   # step 8
            if age[a, j] > a_max:
                age[a, j] = -1
                age[j, a] = -1
        e = 0                                                # step 9
        for i in range(1, n):
            if err[i] > err[e]:
                e = i
        if err[e] > e_max and n < max_nodes:
            m = -1
            for j in range(n):
                if age[e, j] >= 0 and (m < 0 or err[j] > err[m]):
                    m = j
            if m >= 0:
                c = n
                for j in range(D):
                    W[c, j] = 0.5 * (W[e, j] + W[m, j])
                age[e, m] = -1
                age[m, e] = -1
                age[c, e] = 0
                age[e, c] = 0
                age[c, m] = 0
                age[m, c] = 0
                err[c] = 0.5 * (err[e] + err[m])
                err[e] *= alpha
                err[m] *= alpha
                n += 1
                ins[n_ins] = t
                n_ins += 1
        for i in range(n):                                   # step 10
            err[i] *= gamma
        en = _pairwise_sum(err, 0, n)                        # E(t), Eq. 9
        E[t] = en
        esum += en
        if t + 1 > w:
            esum -= E[t - w]
        if t + 1 >= w:                                       # M(t) and the band of step 11
            mv = esum / w
            while tx > hx and qmax[tx - 1] <= mv:            # monotone queues of the last
                tx -= 1                                      # Δt values of M: their fronts
            qmax[tx] = mv                                    # are the band's max and min
            tmax[tx] = t
            tx += 1
            while tn > hn and qmin[tn - 1] >= mv:
                tn -= 1
            qmin[tn] = mv
            tmin[tn] = t
            tn += 1
            while tmax[hx] <= t - dt:
                hx += 1
            while tmin[hn] <= t - dt:
                hn += 1
        else:
            mv = np.nan
        M[t] = mv
        NN[t] = n
        t += 1
        if t >= w - 1 + dt and (qmax[hx] - qmin[hn]) < r:
            done = 1
            break
    si[0], si[1], si[2] = n, t, n_ins
    si[3], si[4], si[5], si[6] = hx, tx, hn, tn
    sf[0] = esum
    return done
