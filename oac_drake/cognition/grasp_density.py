"""Grasp densities learned from every try (Detry et al., "Learning grasp affordance densities",
Paladyn 2011 — the continuation of paper A). No pydrake.

A **grasp density** is a continuous density over gripper poses x = X_OG (position p and unit
quaternion q of the grasp frame G in the object frame O), represented as in paper A by weighted
particles smoothed by a kernel that is a Gaussian in position times a von Mises–Fisher in
orientation (:class:`oac_drake.pose.density.SE3Density`; σ = ``sigma``, κ from
``rotation_deg``). Detry et al. distinguish

* the **hypothesis density** π(x): where grasps are proposed from what is seen (here the EGAs
  of paper E and the box grasps of paper C the object memory holds: the grasps tried during its
  birth, successes and failures, and untried hypotheses), one particle per hypothesis;
* the **empirical (success) density** g(x) ∝ π(x) · P(success | x): particles at the grasps
  that succeeded, each weighted by its importance weight w_i = π(x_i) / q_i(x_i), where q_i is
  the density the try was drawn from (Detry et al. §4: grasps drawn from anything but π would
  otherwise bias g towards where the robot happened to try). A try drawn from π itself (the
  birth's reflex, a stored grasp replayed) has w = 1; weights are clipped to
  [1/``max_weight``, ``max_weight``] so that one try cannot dominate.

What decides which grasp to try next is the **success probability** estimated from *all* tries
(failures count): a kernel-weighted Beta posterior mean

    P̂(s | x) = (a + Σ_i w_i s_i k(x, x_i)) / (a + b + Σ_i w_i k(x, x_i)),

k the kernel scaled to 1 at x = x_i (so Σ w k counts the tries "at" x), s_i ∈ {0, 1}, a, b the
prior successes and failures (``prior`` = (1, 1): 0.5 where nothing was tried; like the
object memory's ranking (successes + 1) / (tries + 2)).

:meth:`GraspDensity.best_reachable` draws ``n_samples`` grasps from the proposal q = (1 − ε) g
+ ε π (ε = ``explore``; q = π before any success), scores each by P̂, puts them at the
localised object pose (X_WG = X_WO · X_OG) and returns the best one the caller's reachability
predicate accepts (the caller brings IK; none here), with log q(x) for the importance weight of
the try. :meth:`GraspDensity.with_try` adds the try's outcome. Every later grasp thus moves
the density: where grasps fail P̂ falls, where they succeed g and P̂ grow. Ties in the score
keep the draw order; every draw comes from the caller's seeded generator.

:func:`learning_curve_figure` plots first-attempt success against the number of earlier tries
on the object; :func:`simulate_learning` runs the loop against an outcome function (a
simulation-free check of the learning, and the learning curve of a synthetic object).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

from oac_drake.errors import DataError, InputError
from oac_drake.geometry import quaternion as qt
from oac_drake.pose.density import SE3Density

FORMAT_VERSION = 1


@dataclass(frozen=True)
class GraspDensityParams:
    """Kernel bandwidths, prior, sampling and weight clipping (module docstring)."""

    sigma: float = 0.01              # m, position kernel
    rotation_deg: float = 15.0       # orientation kernel spread (κ = 4 / σ_rot²)
    prior: tuple = (1.0, 1.0)        # Beta prior (successes, failures) of P̂
    n_samples: int = 64              # grasps drawn per best_reachable
    explore: float = 0.1             # ε: share of the proposal drawn from π
    max_weight: float = 10.0         # importance weights clipped to [1/max, max]

    def __post_init__(self):
        ok = (self.sigma > 0 and 0 < self.rotation_deg < 180 and len(self.prior) == 2
              and min(self.prior) > 0 and int(self.n_samples) >= 1 and 0 <= self.explore <= 1
              and self.max_weight >= 1)
        if not ok:
            raise InputError(f"GraspDensityParams: expected sigma > 0, 0 < rotation_deg < 180, "
                             f"two positive prior counts, n_samples >= 1, 0 <= explore <= 1, "
                             f"max_weight >= 1; got {self}")

    @property
    def kappa(self) -> float:
        return float(qt.kappa_for_angle(np.deg2rad(self.rotation_deg)))


@dataclass(frozen=True)
class GraspTry:
    """One grasp that was tried on the object: X_OG, its outcome, and how it was drawn
    (``log_q``: log density of the proposal it was drawn from; None = from the hypotheses)."""

    X_OG: np.ndarray
    success: bool
    ega_type: int = 0
    opening: float = 0.0
    log_q: float | None = None


@dataclass(frozen=True)
class GraspChoice:
    """What :meth:`GraspDensity.best_reachable` chose: the grasp in O and in W, its estimated
    success probability, the proposal's log density there (pass it to :meth:`with_try`), the
    EGA type and opening of the particle it was drawn from, and how many samples the
    reachability predicate was asked about."""

    X_OG: np.ndarray
    X_WG: np.ndarray
    success_probability: float
    log_q: float
    ega_type: int
    opening: float
    checked: int


def _pq(X) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(X, float).reshape(-1, 4, 4)
    if not np.all(np.isfinite(X)):
        raise InputError("X_OG: grasp poses must be finite 4x4 transforms")
    return X[:, :3, 3].copy(), qt.from_matrix(X[:, :3, :3]).reshape(-1, 4)


def grasp_matrices(p, q) -> np.ndarray:
    """(M, 4, 4) poses X_OG from positions (M, 3) and unit quaternions (M, 4) (w, x, y, z)."""
    return _matrix(p, q)


def _matrix(p, q) -> np.ndarray:
    p, q = np.atleast_2d(p), np.atleast_2d(q)
    X = np.tile(np.eye(4), (len(p), 1, 1))
    X[:, :3, :3] = qt.to_matrix(q).reshape(-1, 3, 3)
    X[:, :3, 3] = p
    return X


@dataclass(frozen=True)
class GraspDensity:
    """The grasp density of one object (module docstring). Arrays, one row per particle:

    ``positions`` (N, 3), ``quaternions`` (N, 4) the tried grasps X_OG, ``successes`` (N,),
    ``weights`` (N,) importance weights, ``ega_types`` / ``openings`` (N,); the hypothesis
    density's particles ``hyp_positions`` (M, 3), ``hyp_quaternions`` (M, 4), ``hyp_ega_types``,
    ``hyp_openings`` (M,). Immutable: :meth:`with_try` returns a new density."""

    positions: np.ndarray
    quaternions: np.ndarray
    successes: np.ndarray
    weights: np.ndarray
    ega_types: np.ndarray
    openings: np.ndarray
    hyp_positions: np.ndarray
    hyp_quaternions: np.ndarray
    hyp_ega_types: np.ndarray
    hyp_openings: np.ndarray
    params: GraspDensityParams = field(default_factory=GraspDensityParams)

    def __deepcopy__(self, memo):
        return self

    # ------------------------------------------------------------------ building
    @staticmethod
    def seed(tries: Sequence[GraspTry], hypotheses: Sequence = (),
             params: GraspDensityParams = GraspDensityParams()) -> "GraspDensity":
        """The density at the object's birth: ``tries`` the EGAs tried on it (successes and
        failures, drawn from the hypotheses: weight 1), ``hypotheses`` further untried grasps
        as ``(X_OG, ega_type, opening)`` (e.g. its box grasps). The hypothesis density π is
        every tried and untried grasp."""
        tries = list(tries)
        hyps = [(np.asarray(h[0], float), int(h[1]), float(h[2])) for h in hypotheses]
        if not tries and not hyps:
            raise InputError("GraspDensity.seed: no grasp tried and no hypothesis given")
        P, Q = _pq([t.X_OG for t in tries]) if tries else (np.zeros((0, 3)), np.zeros((0, 4)))
        Hp, Hq = _pq([t.X_OG for t in tries] + [h[0] for h in hyps])
        return GraspDensity(
            P, Q, np.array([bool(t.success) for t in tries], bool), np.ones(len(tries)),
            np.array([int(t.ega_type) for t in tries], int),
            np.array([float(t.opening) for t in tries], float), Hp, Hq,
            np.array([int(t.ega_type) for t in tries] + [h[1] for h in hyps], int),
            np.array([float(t.opening) for t in tries] + [h[2] for h in hyps], float), params)

    def __len__(self) -> int:
        return int(len(self.positions))

    @property
    def n_successes(self) -> int:
        return int(self.successes.sum())

    def hypothesis_density(self) -> SE3Density:
        """π: the hypotheses, equally weighted."""
        return SE3Density.from_particles(self.hyp_positions, self.hyp_quaternions,
                                         self.params.sigma, self.params.kappa)

    def success_density(self) -> SE3Density | None:
        """g: the successful tries, importance-weighted (None before the first success)."""
        s = self.successes
        if not s.any():
            return None
        return SE3Density.from_particles(self.positions[s], self.quaternions[s],
                                         self.params.sigma, self.params.kappa,
                                         self.weights[s])

    def log_proposal(self, p, q) -> np.ndarray:
        """log q(x) of the proposal (1 − ε) g + ε π at poses (M, 3), (M, 4)."""
        lp = self.hypothesis_density().log_pdf(p, q)
        g = self.success_density()
        if g is None:
            return lp
        eps = self.params.explore
        lg = g.log_pdf(p, q)
        if eps <= 0:
            return lg
        if eps >= 1:
            return lp
        return np.logaddexp(np.log1p(-eps) + lg, np.log(eps) + lp)

    # ------------------------------------------------------------------ estimates
    def success_probability(self, p, q) -> np.ndarray:
        """P̂(s | x) at poses (M, 3), (M, 4) (module docstring)."""
        a, b = self.params.prior
        p = np.asarray(p, float).reshape(-1, 3)
        q = np.asarray(q, float).reshape(-1, 4)
        if len(self) == 0:
            return np.full(len(p), a / (a + b))
        d = SE3Density.from_particles(self.positions, self.quaternions, self.params.sigma,
                                      self.params.kappa)
        # log K(x; x_j) + log(1/N) − [the same at x = x_j]: the kernel scaled to 1 at its centre
        L = d.log_kernel_matrix(p, q)
        L0 = d.log_kernel_matrix(self.positions[:1], self.quaternions[:1])[0, 0]
        k = np.exp(L - L0)
        wk = k * self.weights[None, :]
        return (a + wk @ self.successes.astype(float)) / (a + b + wk.sum(axis=1))

    def sample(self, n: int, rng: np.random.Generator):
        """``n`` draws of the proposal: (positions, quaternions, ega types, openings, log q)."""
        n = int(n)
        g = self.success_density()
        eps = self.params.explore if g is not None else 1.0
        from_pi = rng.random(n) < eps
        P, Q = np.zeros((n, 3)), np.zeros((n, 4))
        ega, opening = np.zeros(n, int), np.zeros(n)
        for use_pi in (True, False):
            sel = np.flatnonzero(from_pi == use_pi)
            if not sel.size:
                continue
            if use_pi:
                d, src_e, src_o = (self.hypothesis_density(), self.hyp_ega_types,
                                   self.hyp_openings)
                pool = np.arange(len(self.hyp_positions))
            else:
                d = g
                pool = np.flatnonzero(self.successes)
                src_e, src_o = self.ega_types[pool], self.openings[pool]
            j = rng.choice(len(d), size=sel.size, p=d.weights)
            c_q = d.quaternions[j]
            P[sel] = d.positions[j] + qt.rotate(c_q, rng.normal(0.0, d.sigma, (sel.size, 3)))
            Q[sel] = qt.sample_vmf(c_q, d.kappa, rng=rng, antipodal=False)
            ega[sel], opening[sel] = src_e[j], src_o[j]
        return P, Q, ega, opening, self.log_proposal(P, Q)

    def best_reachable(self, X_WO: np.ndarray, reachable: Callable[[np.ndarray], bool],
                       rng: np.random.Generator | int | None = 0,
                       n_samples: int | None = None) -> GraspChoice | None:
        """Draw grasps, rank them by P̂ and return the best whose X_WG = X_WO · X_OG the
        predicate ``reachable(X_WG) -> bool`` accepts (asked best first, stopping at the first
        yes); None if it accepts none."""
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        X_WO = np.asarray(X_WO, float)
        if X_WO.shape != (4, 4) or not np.all(np.isfinite(X_WO)):
            raise InputError(f"X_WO: expected a finite 4x4 transform, got shape {X_WO.shape}")
        n = int(self.params.n_samples if n_samples is None else n_samples)
        if n < 1:
            raise InputError(f"n_samples: expected >= 1, got {n}")
        P, Q, ega, opening, logq = self.sample(n, rng)
        score = self.success_probability(P, Q)
        X_OG = _matrix(P, Q)
        for k, i in enumerate(np.argsort(-score, kind="stable")):
            X_WG = X_WO @ X_OG[i]
            if reachable(X_WG):
                return GraspChoice(X_OG[i], X_WG, float(score[i]), float(logq[i]),
                                   int(ega[i]), float(opening[i]), k + 1)
        return None

    # ------------------------------------------------------------------ learning
    def importance_weight(self, X_OG, log_q: float | None) -> float:
        """w = π(x) / q(x) for a try at X_OG drawn with proposal log density ``log_q``
        (None: drawn from π, w = 1), clipped to [1/max_weight, max_weight]."""
        if log_q is None:
            return 1.0
        if not np.isfinite(log_q):
            raise InputError(f"log_q: expected a finite log density, got {log_q}")
        p, q = _pq(X_OG)
        lw = float(self.hypothesis_density().log_pdf(p, q)[0]) - float(log_q)
        m = self.params.max_weight
        return float(np.clip(np.exp(np.clip(lw, -700, 700)), 1.0 / m, m))

    def with_try(self, X_OG, success: bool, log_q: float | None = None, ega_type: int = 0,
                 opening: float = 0.0) -> "GraspDensity":
        """The density after one more try at X_OG (importance-weighted, module docstring)."""
        w = self.importance_weight(X_OG, log_q)
        p, q = _pq(X_OG)
        return replace(self, positions=np.vstack([self.positions, p]),
                       quaternions=np.vstack([self.quaternions, q]),
                       successes=np.append(self.successes, bool(success)),
                       weights=np.append(self.weights, w),
                       ega_types=np.append(self.ega_types, int(ega_type)),
                       openings=np.append(self.openings, float(opening)))

    # ------------------------------------------------------------------ persistence
    _ARRAYS = ("positions", "quaternions", "successes", "weights", "ega_types", "openings",
               "hyp_positions", "hyp_quaternions", "hyp_ega_types", "hyp_openings")

    def to_arrays(self) -> tuple[dict, dict]:
        """(arrays, meta) for a model file (:func:`save_grasp_density`)."""
        p = self.params
        meta = {"format": FORMAT_VERSION, "sigma": p.sigma, "rotation_deg": p.rotation_deg,
                "prior": list(p.prior), "n_samples": int(p.n_samples), "explore": p.explore,
                "max_weight": p.max_weight}
        return {k: np.asarray(getattr(self, k)) for k in self._ARRAYS}, meta

    @staticmethod
    def from_arrays(arrays: dict, meta: dict, where: str = "grasp density") -> "GraspDensity":
        missing = [k for k in GraspDensity._ARRAYS if k not in arrays]
        if missing:
            raise DataError(f"{where}: missing arrays {', '.join(missing)}")
        try:
            params = GraspDensityParams(float(meta["sigma"]), float(meta["rotation_deg"]),
                                        tuple(float(v) for v in meta["prior"]),
                                        int(meta["n_samples"]), float(meta["explore"]),
                                        float(meta["max_weight"]))
        except (KeyError, TypeError, ValueError, InputError) as e:
            raise DataError(f"{where}: parameters not understood ({e})") from None
        a = {k: np.asarray(arrays[k]) for k in GraspDensity._ARRAYS}
        n, m = len(a["positions"]), len(a["hyp_positions"])
        shapes = {"positions": (n, 3), "quaternions": (n, 4), "successes": (n,),
                  "weights": (n,), "ega_types": (n,), "openings": (n,),
                  "hyp_positions": (m, 3), "hyp_quaternions": (m, 4), "hyp_ega_types": (m,),
                  "hyp_openings": (m,)}
        for k, shp in shapes.items():
            if a[k].shape != shp:
                raise DataError(f"{where}: array {k} has shape {a[k].shape}, expected {shp}")
        if m == 0 or not all(np.all(np.isfinite(a[k].astype(float))) for k in shapes):
            raise DataError(f"{where}: needs at least one hypothesis and finite values")
        return GraspDensity(a["positions"].astype(float), a["quaternions"].astype(float),
                            a["successes"].astype(bool), a["weights"].astype(float),
                            a["ega_types"].astype(int), a["openings"].astype(float),
                            a["hyp_positions"].astype(float), a["hyp_quaternions"].astype(float),
                            a["hyp_ega_types"].astype(int), a["hyp_openings"].astype(float),
                            params)


def save_grasp_density(path, density: GraspDensity, command: str | None = None):
    """Save ``density`` as an oac-drake model file of kind ``grasp_density``
    (:mod:`oac_drake.modelio`, docs/formats.md); returns its path."""
    from oac_drake import modelio

    if not isinstance(density, GraspDensity):
        raise InputError(f"save_grasp_density: expected a GraspDensity, got "
                         f"{type(density).__name__}")
    arrays, meta = density.to_arrays()
    return modelio.save_model(path, "grasp_density", arrays, meta,
                              units={"positions": "m", "hyp_positions": "m", "openings": "m",
                                     "quaternions": "unit quaternion (w, x, y, z)"},
                              frames={"positions": "O", "quaternions": "O"}, command=command)


def load_grasp_density(path) -> GraspDensity:
    """Load a ``grasp_density`` model file (errors name the file)."""
    from oac_drake import modelio

    header, d = modelio.read_model(path, "grasp_density")
    return GraspDensity.from_arrays(d, header.get("meta", {}), str(path))


def density_from_record(rec, params: GraspDensityParams = GraspDensityParams()) -> GraspDensity:
    """The density of an object memory record that has none yet (a memory saved before grasp
    densities): each stored grasp tried ``tries`` times becomes that many tries at its X_OG
    (``successes`` of them successful), an untried one (a box grasp) a hypothesis."""
    tries, hyps = [], []
    for g in rec.grasps:
        if g.tries > 0:
            tries += [GraspTry(np.asarray(g.X_OG, float), k < g.successes, int(g.ega_type),
                               float(g.opening)) for k in range(int(g.tries))]
        else:
            hyps.append((np.asarray(g.X_OG, float), int(g.ega_type), float(g.opening)))
    return GraspDensity.seed(tries, hyps, params)


# ---------------------------------------------------------------------------- learning curve
def simulate_learning(density: GraspDensity, outcome: Callable[[np.ndarray], bool], tries: int,
                      rng: np.random.Generator | int = 0, X_WO: np.ndarray | None = None,
                      reachable: Callable[[np.ndarray], bool] = lambda X: True,
                      learn: bool = True):
    """Try ``tries`` grasps in a row, each the :meth:`~GraspDensity.best_reachable` of the
    density so far, judged by ``outcome(X_OG) -> bool``; with ``learn`` each result updates
    the density (without, the density stays as it was: the control). Returns (outcomes (T,)
    bool, chosen grasps (T, 4, 4) in O, the final density)."""
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    X_WO = np.eye(4) if X_WO is None else np.asarray(X_WO, float)
    out, chosen = [], []
    d = density
    for _ in range(int(tries)):
        c = d.best_reachable(X_WO, reachable, rng)
        if c is None:
            break
        ok = bool(outcome(c.X_OG))
        out.append(ok)
        chosen.append(c.X_OG)
        if learn:
            d = d.with_try(c.X_OG, ok, c.log_q, c.ega_type, c.opening)
    return np.asarray(out, bool), np.asarray(chosen, float).reshape(-1, 4, 4), d


def learning_curve(first_attempts: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From ``{object: [first-attempt success of its 1st, 2nd, ... pick]}`` (the k-th entry
    after k earlier tries on that object): (k, success rate at k over the objects, count)."""
    if not first_attempts:
        raise InputError("learning_curve: no object's tries given")
    n = max(len(v) for v in first_attempts.values())
    k = np.arange(n)
    hits, cnt = np.zeros(n), np.zeros(n)
    for v in first_attempts.values():
        v = np.asarray(v, float)
        hits[:len(v)] += v
        cnt[:len(v)] += 1
    return k, np.divide(hits, cnt, out=np.full(n, np.nan), where=cnt > 0), cnt


def learning_curve_figure(first_attempts: dict, title: str = "grasp densities: learning curve",
                          window: int = 5):
    """Figure: first-attempt success against the number of earlier tries on that object — one
    thin line per object (running mean over ``window`` tries), the mean over the objects with
    its Wilson 95 % band. Returns a :class:`matplotlib.figure.Figure` (no pyplot)."""
    import textwrap

    from matplotlib.figure import Figure

    k, rate, cnt = learning_curve(first_attempts)
    fig = Figure(figsize=(6.4, 4.0))
    ax = fig.subplots()
    for name, v in sorted(first_attempts.items()):
        v = np.asarray(v, float)
        if len(v):
            run = np.convolve(v, np.ones(window), "full")[:len(v)] / np.minimum(
                np.arange(1, len(v) + 1), window)
            ax.plot(np.arange(len(v)), run, lw=0.8, alpha=0.6, label=f"{name} (running mean)")
    z = 1.96
    ok = cnt > 0
    c, r = cnt[ok], rate[ok]
    centre = (r + z * z / (2 * c)) / (1 + z * z / c)
    half = z * np.sqrt(r * (1 - r) / c + z * z / (4 * c * c)) / (1 + z * z / c)
    ax.fill_between(k[ok], centre - half, centre + half, color="C0", alpha=0.15,
                    label="Wilson 95 % band")
    ax.plot(k[ok], r, "o-", color="C0", lw=2, ms=3,
            label=f"mean over {len(first_attempts)} object(s)")
    ax.set_xlabel("earlier tries on that object")
    ax.set_ylabel("first-attempt success")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(textwrap.fill(title, 60), fontsize=10)    # long titles wrap, never cut
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig
