"""Hierarchical feature models and nonparametric belief propagation (paper A, Detry & Piater 2007).

An object is a hierarchy of *features* whose poses are densities on SE(3) (§II). Primitive features
(level 0) are bound to observations through a codebook of appearance classes; each meta-feature
(level ≥ 1) joins two features of the level below. The hierarchy is a pairwise Markov random field:
hidden node i ↔ feature i with pose x_i, edges parent–child with a *compatibility potential*
ψ_ij(x_i, x_j) stored as samples of the relative pose x_i⁻¹ ∘ x_j, and *evidence* φ_i(x_i) for
primitive features (the kernel density of the observations of class i; uniform for meta-features).

Model construction (§II-C, :meth:`HierarchicalModel.fit`)
    1. one primitive feature per class; its density is the set of its observations;
    2. level by level: *co-occurrence statistics* of every pair of top-level features (how
       concentrated their relative pose is over random sample pairs, :func:`pair_strength`); the
       ``k`` most strongly correlated pairs become the ``k`` meta-features of the next level, each
       placed in the middle of its children (mean position, halfway rotation of sample pairs);
    3. ψ between a meta-feature and each child: relative poses of random (parent, child) sample
       pairs.

Inference (§III-A, :meth:`HierarchicalModel.instantiate`): nonparametric belief propagation
(Sudderth et al.). The message of Eq. (2)::

    m_ij(x_j) = ∫ ψ_ij(x_i, x_j) φ_i(x_i) Π_{k ∈ N(i)\\j} m_ki(x_i) dx_i

is sampled by drawing x_i from the product φ_i Π m_ki (mixture importance sampling,
:func:`oac_drake.pose.density.sample_product`) and moving each sample by a relative pose drawn from
ψ_ij. Messages sweep up the hierarchy, then down, then up again (``n_iterations`` up/down sweeps
before the final upward sweep); beliefs are Eq. (1): b_i ∝ φ_i Π_j m_ji.

Pose estimation (§IV, :meth:`HierarchicalModel.estimate_pose`): the model is instantiated in the
reference scene (at fit) and in the new scene; each top feature i gives an aggregate pose π¹_i,
π²_i (mean of its belief) and a transform t_i = π²_i ∘ (π¹_i)⁻¹; the estimate is the mean t and the
spread δt of the t_i about it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from oac_drake.errors import InputError
from oac_drake.geometry import quaternion as qt
from oac_drake.geometry import se3
from oac_drake.pose.codebook import AppearanceCodebook
from oac_drake.pose.density import (SE3Density, density_mode, mode_mean, product_pair_mean,
                                    sample_product)


# --------------------------------------------------------------------------------------------
# data classes
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PoseEstimate:
    """Result of :meth:`HierarchicalModel.estimate_pose`.

    Attributes:
        transform: (4, 4) estimated rigid motion t of the object from the reference scene to the
            new scene (X_new = t · X_ref), the mean of the per-top-feature transforms.
        translation_spread: δt, translation part: RMS distance of the t_i about t, measured at the
            reference object centre (same unit as the positions).
        rotation_spread_deg: δt, rotation part: RMS rotation distance of the t_i to t, degrees.
        feature_transforms: (T, 4, 4) the per-top-feature transforms t_i.
        top_features: indices of the top features used.
        levels: number of meta-feature levels of the model.
        coarse_transform: the paper's §IV estimate (mean of the t_i) before refinement; equal to
            ``transform`` when the model has ``refine_iterations=0``.
        inlier_fraction: fraction of the scene observations that the refinement kept as the
            object's (1.0 without refinement).
    """

    transform: np.ndarray
    translation_spread: float
    rotation_spread_deg: float
    feature_transforms: np.ndarray
    top_features: tuple
    levels: int
    coarse_transform: np.ndarray | None = None
    inlier_fraction: float = 1.0


@dataclass
class Feature:
    """A node of the hierarchy. Level 0: primitive feature of class ``label``."""

    index: int
    level: int
    children: tuple = ()
    parents: list = field(default_factory=list)
    label: int | None = None
    positions: np.ndarray | None = None  # reference (construction) density particles
    quaternions: np.ndarray | None = None
    sigma: float = 0.0  # kernel bandwidth of densities on this feature
    kappa: float = 0.0
    strength: float = 0.0  # co-occurrence strength of the pair it was made of


@dataclass
class Potential:
    """ψ between ``parent`` and ``child``: samples of r = x_parent⁻¹ ∘ x_child, kernel jitter."""

    parent: int
    child: int
    rel_p: np.ndarray
    rel_q: np.ndarray
    sigma: float
    kappa: float

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        idx = rng.integers(0, self.rel_p.shape[0], int(n))
        p = self.rel_p[idx] + rng.normal(0.0, self.sigma, (int(n), 3))
        q = qt.sample_vmf(self.rel_q[idx], self.kappa, rng=rng, antipodal=False)
        return p, q


@dataclass
class Instantiation:
    """Posterior beliefs of every feature in one scene (None: no information reached it)."""

    beliefs: list
    means: list  # aggregate poses of each belief: [(p, q) of the main mode, 2nd mode...] or None
    evidence: dict
    evidence_means: dict  # the same for the evidence φ_i of each primitive feature
    messages: dict
    min_ess: float


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

def check_observations(positions, quaternions, classes, name: str = "observations"):
    """Validate (N,3) positions, (N,4) unit quaternions and (N,) integer classes."""
    p = np.asarray(positions, float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{name}: positions must have shape (N, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{name}: positions contain NaN/inf")
    qa = np.asarray(quaternions, float)
    if qa.shape != (p.shape[0], 4):
        raise InputError(f"{name}: quaternions must have shape ({p.shape[0]}, 4) like the "
                         f"positions, got {qa.shape}")
    q = qt.as_quaternions(qa, f"{name}: quaternions")
    c = np.asarray(classes)
    if c.shape != (p.shape[0],):
        raise InputError(f"{name}: classes must have shape ({p.shape[0]},), got {c.shape}")
    if c.size and not np.issubdtype(c.dtype, np.integer):
        cf = c.astype(float)
        if not np.all(np.isfinite(cf)) or np.any(cf != np.round(cf)):
            raise InputError(f"{name}: classes must be integer labels")
    return p, q, c.astype(int)


def pair_strength(pa, qa, pb, qb, size: float, n: int, rng) -> float:
    """Co-occurrence strength of two features: 1 / (σ_t/size + σ_r) of their relative pose.

    ``σ_t`` is the RMS spread of the relative position x_a⁻¹∘x_b and ``σ_r`` the RMS rotation
    spread (rad) over ``n`` random sample pairs: features that appear at non-accidental relative
    poses have a concentrated relative-pose distribution and a high strength.
    """
    ia = rng.integers(0, pa.shape[0], n)
    ib = rng.integers(0, pb.shape[0], n)
    rp, rq = se3.relative(pa[ia], qa[ia], pb[ib], qb[ib])
    ts = np.sqrt(np.mean(np.sum((rp - rp.mean(0)) ** 2, 1)))
    rs = np.sqrt(np.mean(qt.distance(rq, qt.average(rq)) ** 2))
    return float(1.0 / (ts / size + rs + 1e-9))


def _consistent_midpoint(qa, qb) -> np.ndarray:
    """Halfway rotations of sample pairs with one sign convention for the whole pair of features.

    Choosing the shorter arc per sample pair (:func:`qt.midpoint`) flips discontinuously when the
    two features' orientations are about 180° apart; here every sample is first put on the
    hemisphere of its feature's mean rotation and one sign s = sign(q̄_a · q̄_b) is used for all:
    q = (q_a + s q_b) / |q_a + s q_b|, a smooth function of the samples near the means.
    """
    ma, mb = qt.average(qa), qt.average(qb)
    a = qa * np.where(qa @ ma < 0, -1.0, 1.0)[:, None]
    b = qb * np.where(qb @ mb < 0, -1.0, 1.0)[:, None]
    s = -1.0 if float(ma @ mb) < 0 else 1.0
    m = a + s * b
    n = np.linalg.norm(m, axis=1, keepdims=True)
    return np.where(n > 1e-9, m / np.maximum(n, 1e-12), a)


def _kernels():
    """The compiled kernels (:mod:`oac_drake.pose._kernels`), or None without numba."""
    from oac_drake.kernels import optional_module

    return optional_module("oac_drake.pose._kernels")


def _close(A, B, c, dt: float, dr_deg: float) -> bool:
    """Whether two 4×4 motions agree within ``dt`` at the point ``c`` and ``dr_deg`` degrees
    (:func:`se3.pose_error` without its quaternion conversions)."""
    d = A[:3, :3] @ c + A[:3, 3] - B[:3, :3] @ c - B[:3, 3]
    if float(d @ d) >= dt * dt:
        return False
    cos = (float(np.sum(A[:3, :3] * B[:3, :3])) - 1.0) / 2.0
    return float(np.degrees(np.arccos(min(1.0, max(-1.0, cos))))) < dr_deg


def _spread(p, q) -> tuple[float, float]:
    ts = float(np.sqrt(np.mean(np.sum((p - p.mean(0)) ** 2, 1))))
    rs = float(np.sqrt(np.mean(qt.distance(q, qt.average(q)) ** 2)))
    return ts, rs


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------

class HierarchicalModel:
    """Hierarchical SE(3) feature model of one object (paper A).

    Args:
        levels: number of meta-feature levels built above the primitive features (§V: 0…20).
        k: meta-features per level (default: the number of classes, as the paper does).
        n_particles: particles per message / belief density.
        n_relations: samples stored per compatibility potential ψ and per construction density.
        bandwidth: kernel bandwidth as a fraction of the per-axis spread of the density it smooths
            in the reference scene (≈ Scott's rule n^(-1/10) for 100 particles in 6-D).
        min_sigma: lower bound of the position bandwidth, as a fraction of the object size.
        min_rotation_deg: lower bound of the orientation bandwidth (degrees).
        n_iterations: up/down sweeps before the final upward sweep of BP (0: one upward pass).
        min_observations: fewest observations a class may have in the reference scene.
        mode_radius: aggregate a belief by the mean of its main mode (mean-shift window of this
            many object sizes) rather than the plain mean; None: plain mean (the paper's, fine
            when beliefs are unimodal).
        refine_iterations: rounds of :meth:`refine` after the §IV estimate (0: the paper's
            estimate only).
        final_down: end BP with a downward sweep after the last upward one (top beliefs are
            unchanged; lower beliefs then include the top's knowledge).
        n_restarts: independent BP runs (random streams) whose top-feature aggregate poses are
            averaged, in the reference and in the scene (Monte-Carlo variance ÷ n_restarts).
        coarse_particles: the coarse-to-fine schedule: particles of the messages of the
            ``n_iterations`` up/down sweeps before the final upward one, and of the beliefs below
            the top level (which only seed the verification's hypotheses); the final upward
            sweep and the top beliefs (the §IV estimate) use ``n_particles``. None: all
            ``n_particles`` (no schedule).
        seed: seed of every random draw (construction and instantiation): reproducible.

    Observations are positions (N, 3) in metres, unit quaternions (N, 4) in (w, x, y, z) order and
    integer class labels (N,) — or, instead of labels, appearance vectors (N, D) clustered into
    ``n_classes`` by an :class:`AppearanceCodebook` (§II-C).
    """

    def __init__(self, levels: int = 2, k: int | None = None, n_particles: int = 300,
                 n_relations: int = 400, bandwidth: float = 0.6, min_sigma: float = 0.02,
                 min_rotation_deg: float = 2.0, n_iterations: int = 1,
                 min_observations: int = 3, mode_radius: float | None = 0.5,
                 refine_iterations: int = 4, final_down: bool = False, n_restarts: int = 1,
                 coarse_particles: int | None = None, seed: int = 0):
        if int(levels) < 0:
            raise InputError(f"HierarchicalModel: levels must be >= 0, got {levels}")
        if k is not None and int(k) < 1:
            raise InputError(f"HierarchicalModel: k must be >= 1, got {k}")
        if int(n_particles) < 8 or int(n_relations) < 8:
            raise InputError("HierarchicalModel: n_particles and n_relations must be >= 8")
        if not (0 < bandwidth <= 2):
            raise InputError(f"HierarchicalModel: bandwidth must be in (0, 2], got {bandwidth}")
        self.levels = int(levels)
        self.k = None if k is None else int(k)
        self.n_particles = int(n_particles)
        self.n_relations = int(n_relations)
        self.bandwidth = float(bandwidth)
        self.min_sigma = float(min_sigma)
        self.min_rotation_deg = float(min_rotation_deg)
        self.n_iterations = int(n_iterations)
        self.min_observations = max(2, int(min_observations))
        self.mode_radius = None if mode_radius is None else float(mode_radius)
        self.refine_iterations = int(refine_iterations)
        self.final_down = bool(final_down)
        if int(n_restarts) < 1:
            raise InputError(f"HierarchicalModel: n_restarts must be >= 1, got {n_restarts}")
        self.n_restarts = int(n_restarts)
        if coarse_particles is not None and int(coarse_particles) < 8:
            raise InputError(f"HierarchicalModel: coarse_particles must be >= 8 (or None), got "
                             f"{coarse_particles}")
        self.coarse_particles = self.n_particles if coarse_particles is None else \
            int(coarse_particles)
        self.seed = int(seed)
        self.features: list[Feature] = []
        self.potentials: dict[tuple[int, int], Potential] = {}
        self.edge_bandwidth: dict[tuple[int, int], tuple[float, float]] = {}
        self.codebook: AppearanceCodebook | None = None
        self.size = 0.0
        self.center = np.zeros(3)
        self.reference: Instantiation | None = None
        self.reference_poses: dict[int, np.ndarray] = {}
        self.built_levels = 0

    # -- public API ---------------------------------------------------------------------------
    @property
    def labels(self) -> list[int]:
        return [f.label for f in self.features if f.level == 0]

    @property
    def top_features(self) -> list[int]:
        return [f.index for f in self.features if f.level == self.built_levels]

    def fit(self, positions, quaternions, classes=None, *, appearance=None,
            n_classes: int | None = None) -> "HierarchicalModel":
        """Learn the model from the reference scene and instantiate it there (π¹ of §IV)."""
        classes = self._classes_for_fit(positions, classes, appearance, n_classes)
        p, q, c = check_observations(positions, quaternions, classes, "fit")
        if p.shape[0] == 0:
            raise InputError("fit: no observations")
        self.center = p.mean(0)
        self.size = float(np.sqrt(np.mean(np.sum((p - self.center) ** 2, 1))))
        if self.size <= 0:
            raise InputError("fit: all observations at one point; the object has no extent")
        labels, counts = np.unique(c, return_counts=True)
        few = [(int(l), int(n)) for l, n in zip(labels, counts) if n < self.min_observations]
        if few:
            raise InputError(f"fit: class {few[0][0]} has {few[0][1]} observation(s) in the "
                             f"reference scene; need at least {self.min_observations} per class")
        if self.levels > 0 and len(labels) < 2:
            raise InputError("fit: meta-features join two features; need observations of at "
                             "least 2 classes (or levels=0)")
        self.features, self.potentials, self.edge_bandwidth = [], {}, {}
        for lab in labels:
            m = c == lab
            self._add_feature(0, (), int(lab), p[m], q[m], 0.0)
        k = self.k or len(labels)
        self.built_levels = 0
        for level in range(1, self.levels + 1):
            self._build_level(level, k)
        self._fit_reference(p, q, c)
        return self

    def truncated(self, levels: int) -> "HierarchicalModel":
        """A copy keeping levels 0…``levels`` (the model ``fit`` would build with that height,
        since construction draws per-level random streams), re-instantiated in the reference."""
        if not (0 <= int(levels) <= self.built_levels):
            raise InputError(f"truncated: levels must be in [0, {self.built_levels}], got {levels}")
        m = copy.copy(self)
        keep = [f for f in self.features if f.level <= levels]
        m.features = [copy.copy(f) for f in keep]
        for f in m.features:
            f.parents = [j for j in f.parents if self.features[j].level <= levels]
        m.potentials = {key: v for key, v in self.potentials.items()
                        if self.features[key[0]].level <= levels}
        m.edge_bandwidth = {key: v for key, v in self.edge_bandwidth.items()
                            if max(self.features[key[0]].level,
                                   self.features[key[1]].level) <= levels}
        m.levels = m.built_levels = int(levels)
        m._fit_reference(*self._ref_obs)
        return m

    def instantiate(self, positions, quaternions, classes=None, *, appearance=None,
                    rng: np.random.Generator | None = None, restart: int = 0) -> Instantiation:
        """Beliefs of every feature in a scene: NBP up, down, …, up (Eqs. 1–2).

        The random stream is ``default_rng([seed, 1])`` for ``restart=0`` (the same in the
        reference and in every scene: common random numbers) and ``[seed, 1, restart]`` else."""
        self._check_fitted()
        classes = self._classes_for_scene(classes, appearance)
        p, q, c = check_observations(positions, quaternions, classes, "scene")
        if rng is None:
            rng = np.random.default_rng([self.seed, 1] if restart == 0 else
                                        [self.seed, 1, int(restart)])
        evidence = {}
        for f in self.features:
            if f.level:
                continue
            m = c == f.label
            if np.any(m):
                evidence[f.index] = SE3Density.from_particles(p[m], q[m], f.sigma, f.kappa)
        if not evidence:
            raise InputError(f"scene: no observation has a class of the model "
                             f"(model classes {self.labels}, scene classes "
                             f"{sorted(set(c.tolist()))})")
        msgs: dict[tuple[int, int], SE3Density] = {}
        stats = {"min_ess": np.inf}
        by_level = [[f.index for f in self.features if f.level == lv]
                    for lv in range(self.built_levels + 1)]
        coarse = self.coarse_particles
        for _ in range(self.n_iterations):  # coarse-to-fine: these sweeps with fewer particles
            self._sweep_up(by_level, evidence, msgs, rng, stats, coarse)
            self._sweep_down(by_level, evidence, msgs, rng, stats, coarse)
        self._sweep_up(by_level, evidence, msgs, rng, stats)
        if self.final_down:  # back down: lower beliefs get the top's global knowledge
            self._sweep_down(by_level, evidence, msgs, rng, stats)
        beliefs, means = [], []
        for f in self.features:
            fac = self._factors(f.index, None, evidence, msgs)
            if not fac:
                beliefs.append(None)
                means.append(None)
                continue
            # the top features' beliefs give the §IV estimate (n_particles); the others only
            # hypotheses for the verification (coarse_particles)
            nb_ = self.n_particles if f.level == self.built_levels else coarse
            ps = sample_product(fac, nb_, rng)
            stats["min_ess"] = min(stats["min_ess"], ps.ess)
            b = SE3Density.from_particles(ps.positions, ps.quaternions, f.sigma, f.kappa)
            beliefs.append(b)
            # aggregate pose: exact mean of a two-factor product (no sampling noise), else the
            # mean of the belief particles
            means.append(self._aggregate(fac, b, 2))
        ev_means = {i: self._aggregate([d], d, 2) for i, d in evidence.items()}
        return Instantiation(beliefs, means, evidence, ev_means, msgs, float(stats["min_ess"]))

    def estimate_pose(self, positions, quaternions, classes=None, *, appearance=None) -> PoseEstimate:
        """Rigid motion of the object from the reference scene to this scene (§IV).

        The §IV estimate (mean transform of the top features) is then verified and refined unless
        ``refine_iterations`` is 0 (an extension, not in the paper): the §IV transform and the
        transforms given by each of the two main modes of every feature's belief (top features
        first), then of the two main modes of each primitive feature's evidence (which keeps every
        candidate object when the loopy BP has let the beliefs collapse onto the wrong one) are
        hypotheses; each is refined by :meth:`refine` and the one
        explaining the most scene observations wins.
        """
        classes = self._classes_for_scene(classes, appearance)
        insts = [self.instantiate(positions, quaternions, classes, restart=r)
                 for r in range(self.n_restarts)]
        inst = insts[0]
        est = self._pose_from_top_poses(self._top_poses(insts))
        if self.refine_iterations <= 0:
            return est
        # hypotheses: the §IV mean transform, then the transform of each of the two main modes
        # of every feature's belief (top features first), near-duplicates dropped
        hyps = [est.transform]
        order = sorted(range(len(self.features)), key=lambda i: -self.features[i].level)
        for i in order:
            ref = self.reference.means[i]
            if inst.means[i] is None or ref is None:
                continue
            Ti = se3.invert_matrix(se3.to_matrix(*ref[0]))
            for pm, qm in inst.means[i]:
                H = se3.to_matrix(pm, qm) @ Ti
                if not any(_close(H, G, self.center, 0.1 * self.size, 5.0) for G in hyps):
                    hyps.append(H)
        for i, modes in inst.evidence_means.items():  # and of the evidence's modes
            ref = self.reference.evidence_means.get(i)
            if ref is None:
                continue
            Ti = se3.invert_matrix(se3.to_matrix(*ref[0]))
            for pm, qm in modes:
                H = se3.to_matrix(pm, qm) @ Ti
                if not any(_close(H, G, self.center, 0.1 * self.size, 5.0) for G in hyps):
                    hyps.append(H)
        best = None
        scene = self._scene_prep(*check_observations(positions, quaternions, classes, "scene"))
        for H in hyps:
            T, frac = self._refine_scene(H, scene)
            if best is None or frac > best[1] + 1e-9:
                best = (T, frac)
        return PoseEstimate(best[0], est.translation_spread, est.rotation_spread_deg,
                            est.feature_transforms, est.top_features, est.levels,
                            est.transform, best[1])

    def refine(self, T, positions, quaternions, classes) -> tuple[np.ndarray, float]:
        """Refine a pose by re-weighting the scene evidence with the model's prediction.

        Not in paper A: an extension in its spirit ("reinforcing globally consistent evidence").
        The reference observations of each class, moved by the current estimate ``T``, predict
        where the scene's evidence of that class should be; scene observations farther than a
        gate radius r from every predicted observation (position) or turned by more than 30° are
        discarded, and the pose is recomputed as in §IV from the primitive features (one per
        class): per class the transform between the reference and the kept scene observations'
        mean poses, averaged over classes (weighted by the number kept). r shrinks from 0.6 to
        0.2 object sizes over the iterations. Returns (T, fraction of scene observations kept).

        The gate is evaluated in the reference frame (the scene observations moved by T⁻¹
        against the reference observations: the same distances and angles), so the per-class
        search trees and reference statistics are built once per model (:meth:`_refine_prep`).
        """
        p, q, c = check_observations(positions, quaternions, classes, "scene")
        return self._refine_scene(T, self._scene_prep(p, q, c))

    def _refine_prep(self) -> dict:
        """Per class of the reference: search tree, mean pose, centroid covariance (cached)."""
        prep = getattr(self, "_refine_cache", None)
        if prep is not None and prep[0] is self._ref_obs:
            return prep[1]
        from scipy.spatial import cKDTree

        rp, rq, rc = self._ref_obs
        eps = (0.01 * self.size) ** 2 * np.eye(3)
        out = {}
        for lab in self.labels:
            mr = rc == lab
            if not np.any(mr):
                continue
            P, Q = rp[mr], rq[mr]
            out[lab] = (cKDTree(P), Q, P.mean(0), qt.average(Q),
                        (np.cov(P.T) + eps) / int(mr.sum()))
        self._refine_cache = (self._ref_obs, out)
        return out

    def _scene_prep(self, p, q, c) -> dict:
        out = {"n": len(p), "classes": [(lab, p[c == lab], q[c == lab]) for lab in self.labels
                                        if np.any(c == lab)]}
        k = _kernels()
        if k is not None:  # the arrays of the compiled refinement, classes in model order
            ref = self._refine_prep()
            labs = [lab for lab in self.labels if lab in ref]
            rp, rq, rc = self._ref_obs
            order_s = [np.flatnonzero(c == lab) for lab in labs]
            order_r = [np.flatnonzero(rc == lab) for lab in labs]
            cs = np.concatenate([[0], np.cumsum([len(o) for o in order_s])]).astype(np.int64)
            cr = np.concatenate([[0], np.cumsum([len(o) for o in order_r])]).astype(np.int64)
            js = np.concatenate(order_s) if labs else np.zeros(0, int)
            jr = np.concatenate(order_r) if labs else np.zeros(0, int)
            out["compiled"] = (
                np.ascontiguousarray(p[js]), np.ascontiguousarray(q[js]), cs,
                np.ascontiguousarray(rp[jr]), np.ascontiguousarray(rq[jr]), cr,
                np.array([ref[lab][2] for lab in labs]).reshape(-1, 3),
                np.array([ref[lab][3] for lab in labs]).reshape(-1, 4),
                np.array([ref[lab][4] for lab in labs]).reshape(-1, 3, 3))
        return out

    def _refine_scene(self, T, scene: dict) -> tuple[np.ndarray, float]:
        if "compiled" in scene:
            radii = np.geomspace(0.6, 0.2, max(self.refine_iterations, 1)) * self.size
            Tn, frac = _kernels().refine_pose(
                np.asarray(T, float), radii, float(np.cos(np.radians(30.0) / 2)),
                float((0.01 * self.size) ** 2), 8, *scene["compiled"], int(scene["n"]))
            return Tn, float(frac)
        return self._refine_scene_numpy(T, scene)

    def _refine_scene_numpy(self, T, scene: dict) -> tuple[np.ndarray, float]:
        """:meth:`_refine_scene` in numpy (k-d trees; the reference of the compiled kernel)."""
        ref = self._refine_prep()
        T = np.asarray(T, float).copy()
        radii = np.geomspace(0.6, 0.2, max(self.refine_iterations, 1)) * self.size
        cos_gate = np.cos(np.radians(30.0) / 2)
        eps = (0.01 * self.size) ** 2 * np.eye(3)
        kept_total = 0
        for r in radii:
            Rt, pt = T[:3, :3], T[:3, 3]
            qinv = qt.conjugate(qt.from_matrix(Rt))
            per_q, per_c, wts = [], [], []
            kept_total = 0
            for lab, ys, yq in scene["classes"]:
                if lab not in ref:
                    continue
                tree, RQ, pr_, qr_, cov_r = ref[lab]
                kk = min(8, RQ.shape[0])
                # scene observations taken back into the reference frame (distances and angles
                # are those between the scene and the moved reference)
                dist, idx = tree.query((ys - pt) @ Rt, k=kk, distance_upper_bound=r)
                dist, idx = dist.reshape(len(ys), kk), idx.reshape(len(ys), kk)
                ok = np.isfinite(dist)
                idx = np.where(ok, idx, 0)
                yq_ref = qt.multiply(qinv, yq)
                align = np.abs(np.einsum("nkj,nj->nk", RQ[idx], yq_ref))
                keep = np.any(ok & (align >= cos_gate), axis=1)
                if keep.sum() < 3:
                    continue
                kept_total += int(keep.sum())
                ys_k = ys[keep]
                ps_, qs_ = ys_k.mean(0), qt.average(yq[keep])
                per_q.append(qt.multiply(qs_, qt.conjugate(qr_)))
                # covariance of the centroid difference (a line's centroid is uncertain along it)
                cov_s = (np.cov(ys_k.T) + eps) / ys_k.shape[0]
                per_c.append((ps_, pr_, cov_s, cov_r))
                wts.append(float(keep.sum()))
            if not per_q:
                break
            qm = qt.average(np.asarray(per_q), np.asarray(wts))
            Rm = qt.to_matrix(qm)
            # translation: generalised least squares over the class centroids,
            # t = (Σ W_c)⁻¹ Σ W_c (m_scene,c - R m_ref,c) with W_c = Cov_c⁻¹ (rotated into scene)
            A = np.zeros((3, 3))
            bvec = np.zeros(3)
            for ps_, pr_, cov_s, cov_r in per_c:
                Wc = np.linalg.inv(cov_s + Rm @ cov_r @ Rm.T)
                A += Wc
                bvec += Wc @ (ps_ - Rm @ pr_)
            tr = np.linalg.solve(A, bvec)
            T = se3.make_transform(Rm, tr)
        return T, float(kept_total / max(scene["n"], 1))

    def pose_from_instantiation(self, inst: Instantiation) -> PoseEstimate:
        """§IV estimate from one instantiation (the aggregate poses of its top features)."""
        return self._pose_from_top_poses(self._top_poses([inst]))

    def _top_poses(self, insts) -> dict:
        """Aggregate pose (4×4) of each top feature, averaged over the instantiations given."""
        out = {}
        for i in self.top_features:
            ms = [inst.means[i][0] for inst in insts if inst.means[i] is not None]
            if ms:
                p = np.mean([m[0] for m in ms], axis=0)
                q = qt.average(np.array([m[1] for m in ms]))
                out[i] = se3.to_matrix(p, q)
        return out

    def _pose_from_top_poses(self, poses: dict) -> PoseEstimate:
        Ts, tops = [], []
        for i in self.top_features:
            if i not in poses or i not in self.reference_poses:
                continue
            Ts.append(poses[i] @ se3.invert_matrix(self.reference_poses[i]))
            tops.append(i)
        if not Ts:
            raise InputError("estimate_pose: no top-level feature received any evidence; the "
                             "scene contains none of the model's classes near each other")
        Ts = np.stack(Ts)
        c = self.center
        pc = Ts[:, :3, :3] @ c + Ts[:, :3, 3]  # where each t_i takes the reference centre
        qs = qt.from_matrix(Ts[:, :3, :3])
        qm = qt.average(qs)
        Rm = qt.to_matrix(qm)
        pm = pc.mean(0)
        T = se3.make_transform(Rm, pm - Rm @ c)
        tsp = float(np.sqrt(np.mean(np.sum((pc - pm) ** 2, 1))))
        rsp = float(np.degrees(np.sqrt(np.mean(qt.distance(qs, qm) ** 2))))
        return PoseEstimate(T, tsp, rsp, Ts, tuple(tops), self.built_levels)

    def _aggregate(self, fac, b: SE3Density, n_modes: int = 1) -> list:
        """Aggregate pose(s) of a belief (§IV): its mean, restricted to the main mode when
        ``mode_radius`` is set (a fraction of the object size); computed exactly from the kernel
        pairs when the belief is a product of two densities. With ``n_modes`` > 1 the means of
        further modes (started at the densest particle outside the previous windows) follow."""
        if self.mode_radius is None:
            return [product_pair_mean(*fac) if len(fac) == 2 else b.mean()]
        r = self.mode_radius * self.size
        out, pos = [], b.positions
        for _ in range(n_modes):
            if pos.shape[0] == 0:
                break
            start = density_mode(pos, r)
            if len(fac) == 2:
                out.append(product_pair_mean(fac[0], fac[1], r, start))
            else:
                out.append(mode_mean(b, r))
            pos = pos[np.linalg.norm(pos - out[-1][0], axis=1) > 3 * r]
        return out

    # -- construction -------------------------------------------------------------------------
    def _bandwidth(self, p, q) -> tuple[float, float]:
        """Kernel bandwidth of a density like (p, q): ``bandwidth`` × its per-axis spread."""
        ts, rs = _spread(p, q)
        sigma = max(self.bandwidth * ts / np.sqrt(3), self.min_sigma * self.size)
        rot = max(self.bandwidth * rs / np.sqrt(3), np.radians(self.min_rotation_deg))
        return float(sigma), float(qt.kappa_for_angle(rot))

    def _add_feature(self, level, children, label, p, q, strength) -> Feature:
        sigma, kappa = self._bandwidth(p, q)
        f = Feature(len(self.features), level, tuple(children), [], label, p, q, sigma, kappa,
                    strength)
        self.features.append(f)
        for ch in children:
            self.features[ch].parents.append(f.index)
        return f

    def _build_level(self, level: int, k: int) -> None:
        rng = np.random.default_rng([self.seed, 0, level])
        top = [f for f in self.features if f.level == level - 1]
        if len(top) < 2:
            return
        S = self.n_relations
        pairs = []
        for a in range(len(top)):
            for b in range(a + 1, len(top)):
                fa, fb = top[a], top[b]
                s = pair_strength(fa.positions, fa.quaternions, fb.positions, fb.quaternions,
                                  self.size, S, rng)
                pairs.append((s, fa.index, fb.index))
        pairs.sort(key=lambda t: -t[0])
        for s, ia, ib in pairs[:k]:
            fa, fb = self.features[ia], self.features[ib]
            # meta-feature density: the middle of sample pairs of its children
            xa = rng.integers(0, fa.positions.shape[0], S)
            xb = rng.integers(0, fb.positions.shape[0], S)
            pp = 0.5 * (fa.positions[xa] + fb.positions[xb])
            qp = _consistent_midpoint(fa.quaternions[xa], fb.quaternions[xb])
            parent = self._add_feature(level, (ia, ib), None, pp, qp, s)
            for ch in (fa, fb):  # ψ: relations of independent (parent, child) sample pairs
                ip = rng.integers(0, S, S)
                ic = rng.integers(0, ch.positions.shape[0], S)
                rp, rq = se3.relative(pp[ip], qp[ip], ch.positions[ic], ch.quaternions[ic])
                sig, kap = self._bandwidth(rp, rq)
                pot = Potential(parent.index, ch.index, rp, rq, sig, kap)
                self.potentials[(parent.index, ch.index)] = pot
                # message bandwidths: from the spread of the messages the reference scene's
                # construction densities would send along this edge (upward and downward)
                r_p, r_q = pot.sample(S, rng)
                ic = rng.integers(0, ch.positions.shape[0], S)
                up = se3.compose(ch.positions[ic], ch.quaternions[ic], *se3.invert(r_p, r_q))
                self.edge_bandwidth[(ch.index, parent.index)] = self._bandwidth(*up)
                ip = rng.integers(0, S, S)
                down = se3.compose(pp[ip], qp[ip], r_p, r_q)
                self.edge_bandwidth[(parent.index, ch.index)] = self._bandwidth(*down)
        self.built_levels = level

    def _fit_reference(self, p, q, c) -> None:
        self._ref_obs = (p, q, c)
        insts = [self.instantiate(p, q, c, restart=r) for r in range(self.n_restarts)]
        self.reference = insts[0]
        self.reference_poses = self._top_poses(insts)

    # -- belief propagation -------------------------------------------------------------------
    def _neighbors(self, i: int) -> list[int]:
        f = self.features[i]
        return list(f.children) + list(f.parents)

    def _factors(self, i, exclude, evidence, msgs) -> list[SE3Density]:
        fac = []
        if i in evidence:
            fac.append(evidence[i])
        for k in self._neighbors(i):
            if k != exclude and (k, i) in msgs:
                fac.append(msgs[(k, i)])
        return fac

    def _send(self, i, j, evidence, msgs, rng, stats, n=None) -> None:
        """m_ij (Eq. 2): sample x_i from φ_i Π_{k≠j} m_ki, move by ψ to x_j (``n`` particles,
        default ``n_particles``)."""
        fac = self._factors(i, j, evidence, msgs)
        if not fac:
            msgs.pop((i, j), None)
            return
        n = self.n_particles if n is None else int(n)
        ps = sample_product(fac, n, rng)
        stats["min_ess"] = min(stats["min_ess"], ps.ess)
        if self.features[j].level > self.features[i].level:  # upward: x_j = x_i ∘ r⁻¹
            pot = self.potentials[(j, i)]
            rp, rq = pot.sample(n, rng)
            ip, iq = se3.invert(rp, rq)
            pj, qj = se3.compose(ps.positions, ps.quaternions, ip, iq)
        else:  # downward: x_j = x_i ∘ r
            pot = self.potentials[(i, j)]
            rp, rq = pot.sample(n, rng)
            pj, qj = se3.compose(ps.positions, ps.quaternions, rp, rq)
        sig, kap = self.edge_bandwidth[(i, j)]
        msgs[(i, j)] = SE3Density.from_particles(pj, qj, sig, kap)

    def _sweep_up(self, by_level, evidence, msgs, rng, stats, n=None) -> None:
        for lv in range(self.built_levels):
            for i in by_level[lv]:
                for j in self.features[i].parents:
                    self._send(i, j, evidence, msgs, rng, stats, n)

    def _sweep_down(self, by_level, evidence, msgs, rng, stats, n=None) -> None:
        for lv in range(self.built_levels, 0, -1):
            for j in by_level[lv]:
                for i in self.features[j].children:
                    self._send(j, i, evidence, msgs, rng, stats, n)

    # -- classes / codebook -------------------------------------------------------------------
    def _classes_for_fit(self, positions, classes, appearance, n_classes):
        if classes is not None:
            self.codebook = None
            return classes
        if appearance is None:
            raise InputError("fit: give class labels (classes=...) or appearance vectors "
                             "(appearance=..., n_classes=...) for the codebook")
        if n_classes is None:
            raise InputError("fit: n_classes is required to build the appearance codebook")
        self.codebook = AppearanceCodebook.fit(appearance, n_classes, self.seed)
        return self.codebook.predict(appearance)

    def _classes_for_scene(self, classes, appearance):
        if classes is not None:
            return classes
        if appearance is None or self.codebook is None:
            raise InputError("scene: give class labels, or appearance vectors for a model fitted "
                             "with an appearance codebook")
        return self.codebook.predict(appearance)

    def _check_fitted(self):
        if not self.features:
            raise InputError("HierarchicalModel: call fit(...) on the reference scene first")

    def summary(self) -> str:
        lines = [f"HierarchicalModel: {len(self.features)} features, {self.built_levels} levels, "
                 f"object size {self.size:.3g}"]
        for lv in range(self.built_levels + 1):
            fs = [f for f in self.features if f.level == lv]
            desc = ", ".join(f"{f.index}" + (f"<{f.children[0]},{f.children[1]}>" if f.children
                                              else f"[class {f.label}]") for f in fs)
            lines.append(f"  level {lv}: {desc}")
        return "\n".join(lines)
