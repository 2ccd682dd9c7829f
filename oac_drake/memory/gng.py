"""Growing neural gas (GNG) with paper D's error-threshold insertion and termination criterion.

Paper D §II-C (after Fritzke's GNG), steps 1–11, implemented literally by
:meth:`GrowingNeuralGas.step`:

1. two nodes n1, n2 at random positions (here: two distinct random training features, seeded);
2. pick a training feature f at random;
3. nearest and second-nearest nodes n_a, n_b;
4. increment the age of every edge of n_a;
5. e_{n_a} += ‖w_{n_a} − f‖²;
6. w_{n_a} += sp_a (f − w_{n_a}),  w_{n_b} += sp_b (f − w_{n_b});
7. reset the age of edge (n_a, n_b) to 0, creating it if missing;
8. remove edges older than a_max;
9. if the node n_e with the largest accumulated error has e_{n_e} > e_max: take its neighbour n_m
   of largest error, insert n_c at (w_{n_e} + w_{n_m})/2 with edges to both, remove edge
   (n_e, n_m), e_{n_c} = (e_{n_e} + e_{n_m})/2, then e_{n_e} ·= α, e_{n_m} ·= α;
10. every error ·= γ;
11. termination: the overall error E(t) = Σ_n e_n (Eq. 9) is smoothed to M(t), its mean over
    the last ``window`` = 200 iterations; training stops at the first t where M stayed in a band
    [a, b) with b − a < r for the last Δt = 500 iterations (the criterion c(t) of §III).

Parameters default to the paper's: a_max = 20, sp_a = 0.16, sp_b = 0.01, α = 0.001,
γ = 0.995, e_max = 25000, r = 5000, Δt = 500.

**Scale of e_max and r.** Errors are squared feature distances, so e_max and r carry the
square of the feature unit. In steady state a node winning a fraction p of the inputs with mean
squared distance D holds e ≈ p·D/(1 − γ) = 200·p·D, and E(t) ≈ 200·(mean squared quantisation
error). Scaling the features by k therefore needs e_max·k² and r·k² for the same network. The
paper's numbers belong to its (unpublished) CCH scale; :mod:`oac_drake.memory.cch` fixes the
scale (each channel block sums to ``feature_scale``) so that the paper's e_max and r reproduce its
network size (see docs/gng.md). :meth:`GrowingNeuralGas.scaled` converts parameters for another
scale.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator, ClusterMixin

from oac_drake.errors import InputError


#: use the compiled fit loop when numba is already loaded in this process (the CCH kernel
#: loads it): "auto"; "never" / "always" for tests. Both give the same network.
COMPILED = "auto"


def _kernel():
    """The compiled GNG loop (:mod:`oac_drake.memory._gng_kernel`) or None (numpy steps): by
    :data:`COMPILED`; "auto" does not import numba for a GNG alone (its first call in a process
    costs more than the numpy loop)."""
    import sys

    from oac_drake.kernels import optional_module

    if COMPILED == "never" or (COMPILED == "auto" and "numba" not in sys.modules):
        return None
    return optional_module("oac_drake.memory._gng_kernel")


@dataclass(frozen=True)
class StepInfo:
    """What one iteration did (for tests and plots)."""

    nearest: int
    second: int
    sq_dist: float
    inserted: int  # index of the inserted node, or -1
    removed_edges: int


class GrowingNeuralGas(ClusterMixin, BaseEstimator):
    """Growing neural gas, scikit-learn style (``fit`` / ``predict`` / ``transform``).

    Attributes after ``fit``: ``nodes_`` (r, D) node positions (keyframes), ``errors_`` (r,),
    ``edges_`` (m, 2) node index pairs, ``edge_ages_`` (m,), ``n_iter_``, ``converged_``
    (termination criterion met before ``max_iter``), ``history_`` (dict of per-iteration arrays
    ``E``, ``M`` (NaN before the first full window), ``n_nodes``), ``insertions_`` (iterations at
    which nodes were inserted), ``termination_band_`` (a, b) of M over the last Δt iterations.
    """

    def __init__(self, e_max: float = 25000.0, r: float = 5000.0, a_max: int = 20,
                 sp_a: float = 0.16, sp_b: float = 0.01, alpha: float = 0.001,
                 gamma: float = 0.995, window: int = 200, delta_t: int = 500,
                 max_iter: int = 50000, max_nodes: int = 1000, random_state: int | None = 0):
        self.e_max = e_max
        self.r = r
        self.a_max = a_max
        self.sp_a = sp_a
        self.sp_b = sp_b
        self.alpha = alpha
        self.gamma = gamma
        self.window = window
        self.delta_t = delta_t
        self.max_iter = max_iter
        self.max_nodes = max_nodes
        self.random_state = random_state

    # -- parameter handling -------------------------------------------------------------------
    def _validate(self) -> None:
        checks = [
            ("e_max", self.e_max > 0, "> 0"), ("r", self.r > 0, "> 0"),
            ("a_max", self.a_max >= 0, ">= 0"), ("sp_a", 0 < self.sp_a <= 1, "in (0, 1]"),
            ("sp_b", 0 <= self.sp_b <= 1, "in [0, 1]"), ("alpha", 0 <= self.alpha < 1, "in [0, 1)"),
            ("gamma", 0 < self.gamma < 1, "in (0, 1)"), ("window", self.window >= 1, ">= 1"),
            ("delta_t", self.delta_t >= 1, ">= 1"), ("max_iter", self.max_iter >= 1, ">= 1"),
            ("max_nodes", self.max_nodes >= 2, ">= 2"),
        ]
        for name, ok, want in checks:
            if not ok:
                raise InputError(f"GrowingNeuralGas.{name}: expected {want}, got "
                                 f"{getattr(self, name)!r}")

    def scaled(self, k: float) -> "GrowingNeuralGas":
        """A copy whose e_max and r fit features multiplied by ``k`` (errors scale with k²)."""
        if not k > 0:
            raise InputError(f"scale k: expected > 0, got {k}")
        p = self.get_params()
        p["e_max"] = self.e_max * k * k
        p["r"] = self.r * k * k
        return GrowingNeuralGas(**p)

    # -- the state the steps act on --------------------------------------------------------------
    def initialize(self, w1, w2) -> "GrowingNeuralGas":
        """Step 1 with given positions (``fit`` uses two random training features)."""
        self._validate()
        w1 = np.asarray(w1, float).ravel()
        w2 = np.asarray(w2, float).ravel()
        if w1.shape != w2.shape or w1.size == 0:
            raise InputError(f"initial nodes: expected two equal-length vectors, got shapes "
                             f"{w1.shape} and {w2.shape}")
        cap = 32
        self._W = np.zeros((cap, w1.size))
        self._W[0], self._W[1] = w1, w2
        self._err = np.zeros(cap)
        self._age = np.full((cap, cap), -1, np.int64)  # -1: no edge
        self._n = 2
        self._t = 0
        self._E: list[float] = []
        self._M: list[float] = []
        self._nn: list[int] = []
        self._ins: list[int] = []
        self._Esum = 0.0
        # step 11's band over the last Δt values of M: monotone queues of (t, M) whose fronts
        # are the window's maximum and minimum (the same values as max()/min() of the window)
        self._Mmax: deque = deque()
        self._Mmin: deque = deque()
        self._buf = np.empty((cap, w1.size))
        return self

    def _grow(self) -> None:
        cap = self._W.shape[0] * 2
        W = np.zeros((cap, self._W.shape[1]))
        W[:self._n] = self._W[:self._n]
        err = np.zeros(cap)
        err[:self._n] = self._err[:self._n]
        age = np.full((cap, cap), -1, np.int64)
        age[:self._n, :self._n] = self._age[:self._n, :self._n]
        self._W, self._err, self._age = W, err, age
        self._buf = np.empty_like(W)

    def step(self, f) -> StepInfo:
        """Steps 2–10 for one input ``f`` (the caller picks it: step 2). Records E(t)."""
        return StepInfo(*self._step(np.asarray(f, float)))

    def _step(self, f: np.ndarray) -> tuple[int, int, float, int, int]:
        """:meth:`step` on a float64 vector ``f``; returns StepInfo's fields."""
        n = self._n
        W, err, age = self._W, self._err, self._age
        buf = self._buf[:n]
        np.subtract(W[:n], f, out=buf)
        np.multiply(buf, buf, out=buf)
        d2 = buf.sum(1)                                                # step 3
        if n > 2:                       # the nearest and the second-nearest node
            a = int(d2.argmin())
            da = d2[a]
            d2[a] = np.inf
            b = int(d2.argmin())
            d2[a] = da
        else:
            a, b = (0, 1) if d2[0] <= d2[1] else (1, 0)
        row = age[a, :n]
        nb = row >= 0
        row[nb] += 1                                                   # step 4
        age[:n, a][nb] += 1
        err[a] += d2[a]                                                # step 5
        W[a] += self.sp_a * (f - W[a])                                 # step 6
        W[b] += self.sp_b * (f - W[b])
        age[a, b] = age[b, a] = 0                                      # step 7
        old = np.flatnonzero(age[a, :n] > self.a_max)                  # step 8 (only n_a's
        age[a, old] = -1                                               # edges aged)
        age[old, a] = -1
        inserted = -1
        e = int(err[:n].argmax())                                      # step 9
        if err[e] > self.e_max and n < self.max_nodes:
            nbrs = np.flatnonzero(age[e, :n] >= 0)
            if nbrs.size:
                m = int(nbrs[np.argmax(err[nbrs])])
                if n == W.shape[0]:
                    self._grow()
                    W, err, age = self._W, self._err, self._age
                c = n
                W[c] = 0.5 * (W[e] + W[m])
                age[e, m] = age[m, e] = -1
                age[c, e] = age[e, c] = 0
                age[c, m] = age[m, c] = 0
                err[c] = 0.5 * (err[e] + err[m])
                err[e] *= self.alpha
                err[m] *= self.alpha
                self._n = n = n + 1
                inserted = c
                self._ins.append(self._t)
        err[:n] *= self.gamma                                          # step 10
        # bookkeeping for step 11
        E = float(err[:n].sum())
        self._E.append(E)
        self._Esum += E
        w = int(self.window)
        if len(self._E) > w:
            self._Esum -= self._E[-w - 1]
        if len(self._E) >= w:
            M = self._Esum / w
            t = len(self._M)
            for q, worse in ((self._Mmax, float.__le__), (self._Mmin, float.__ge__)):
                while q and worse(q[-1][1], M):
                    q.pop()
                q.append((t, M))
                while q[0][0] <= t - int(self.delta_t):
                    q.popleft()
        else:
            M = float("nan")
        self._M.append(M)
        self._Mq_len = len(self._M)
        self._nn.append(n)
        self._t += 1
        return a, b, float(d2[a]), inserted, int(old.size)

    def terminated(self) -> bool:
        """Step 11: c(t) = 0, i.e. M stayed within a band narrower than r for Δt iterations."""
        dt = int(self.delta_t)
        if len(self._M) < int(self.window) - 1 + dt:
            return False
        if getattr(self, "_Mq_len", -1) == len(self._M):  # the queues follow M (step() made it)
            return (self._Mmax[0][1] - self._Mmin[0][1]) < self.r
        last = self._M[-dt:]
        return (max(last) - min(last)) < self.r

    # -- sklearn API ----------------------------------------------------------------------------
    def _check_X(self, X, name="X") -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise InputError(f"{name}: expected a 2-D array (n_samples, n_features), got shape "
                             f"{X.shape}")
        if X.shape[0] == 0:
            raise InputError(f"{name}: expected at least one sample, got none")
        if not np.isfinite(X).all():
            raise InputError(f"{name}: contains NaN or infinite values")
        return X

    def fit(self, X, y=None) -> "GrowingNeuralGas":
        """Run steps 1–11 on the rows of ``X`` until the termination criterion or max_iter."""
        X = self._check_X(X)
        self._validate()
        if X.shape[0] < 2:
            raise InputError(f"X: GNG needs at least 2 training features, got {X.shape[0]}")
        rng = np.random.default_rng(self.random_state)
        i1, i2 = rng.choice(X.shape[0], 2, replace=False)
        self.initialize(X[i1], X[i2])
        converged = False
        batch = 4096
        kern = _kernel()
        if kern is not None:
            self._finish(self._fit_compiled(kern, X, rng, batch))
            return self
        while self._t < self.max_iter and not converged:
            for k in rng.integers(0, X.shape[0], size=min(batch, self.max_iter - self._t)):
                self._step(X[k])                                       # step 2 + 3–10
                if self.terminated():                                  # step 11
                    converged = True
                    break
        self._finish(converged)
        return self

    def _fit_compiled(self, kern, X: np.ndarray, rng, batch: int) -> bool:
        """fit's loop in the compiled kernel (:mod:`oac_drake.memory._gng_kernel`, the same
        arithmetic): the same inputs drawn in the same batches; the state ends as the numpy
        loop leaves it."""
        cap, D = int(self.max_nodes), X.shape[1]
        W = np.zeros((cap, D))
        W[:2] = self._W[:2]
        err = np.zeros(cap)
        age = np.full((cap, cap), -1, np.int64)
        T = int(self.max_iter)
        E, M, NN = np.empty(T), np.empty(T), np.empty(T, np.int64)
        ins = np.empty(T, np.int64)
        qmax, qmin = np.empty(T), np.empty(T)
        tmax, tmin = np.empty(T, np.int64), np.empty(T, np.int64)
        si = np.array([2, 0, 0, 0, 0, 0, 0], np.int64)
        sf = np.zeros(1)
        par = np.array([self.sp_a, self.sp_b, self.alpha, self.gamma, self.e_max, self.r,
                        self.a_max, self.window, self.delta_t, self.max_nodes], float)
        X = np.ascontiguousarray(X, dtype=np.float64)
        converged = False
        while si[1] < T and not converged:
            ks = rng.integers(0, X.shape[0], size=min(batch, T - int(si[1])))
            converged = bool(kern.run(X, ks, W, err, age, E, M, NN, ins, qmax, tmax, qmin, tmin,
                                      si, sf, par))
        n, t = int(si[0]), int(si[1])
        self._W, self._err, self._age, self._n, self._t = W, err, age, n, t
        self._buf = np.empty_like(W)
        self._E, self._M, self._nn = E[:t].tolist(), M[:t].tolist(), NN[:t].tolist()
        self._ins = ins[:int(si[2])].tolist()
        self._Esum = float(sf[0])
        self._Mq_len = -1          # terminated() recomputes the band from _M from here on
        return converged

    def _finish(self, converged: bool) -> None:
        n = self._n
        self.nodes_ = self._W[:n].copy()
        self.errors_ = self._err[:n].copy()
        iu = np.triu_indices(n, 1)
        ages = self._age[:n, :n][iu]
        has = ages >= 0
        self.edges_ = np.stack([iu[0][has], iu[1][has]], 1).astype(int)
        self.edge_ages_ = ages[has].astype(int)
        self.n_iter_ = self._t
        self.converged_ = bool(converged)
        M = np.asarray(self._M)
        self.history_ = {"E": np.asarray(self._E), "M": M, "n_nodes": np.asarray(self._nn)}
        self.insertions_ = np.asarray(self._ins, int)
        last = M[-int(self.delta_t):]
        last = last[np.isfinite(last)]
        self.termination_band_ = (float(last.min()), float(last.max())) if last.size else \
            (float("nan"), float("nan"))

    @property
    def n_nodes_(self) -> int:
        self._require_fit()
        return int(self.nodes_.shape[0])

    def _require_fit(self):
        if not hasattr(self, "nodes_"):
            raise InputError("GrowingNeuralGas: not fitted; call fit(X) first")

    def transform(self, X) -> np.ndarray:
        """(n_samples, r) squared distances to the nodes."""
        self._require_fit()
        X = self._check_X(X)
        if X.shape[1] != self.nodes_.shape[1]:
            raise InputError(f"X: expected {self.nodes_.shape[1]} features, got {X.shape[1]}")
        return (np.einsum("ij,ij->i", X, X)[:, None] - 2 * X @ self.nodes_.T
                + np.einsum("ij,ij->i", self.nodes_, self.nodes_)[None, :]).clip(min=0)

    def predict(self, X) -> np.ndarray:
        """Index of the nearest node of every row (Eq. 8)."""
        return np.argmin(self.transform(X), axis=1)

    def fit_predict(self, X, y=None, **kw) -> np.ndarray:
        return self.fit(X).predict(X)

    def neighbours(self, i: int) -> np.ndarray:
        """Nodes connected to node ``i`` by an edge."""
        self._require_fit()
        e = self.edges_
        return np.sort(np.concatenate([e[e[:, 0] == i, 1], e[e[:, 1] == i, 0]]))
