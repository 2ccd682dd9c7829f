"""NIM-CLASS and NIM-CLASS^TD: saccade-based classification (paper B §2, §5).

Paper B (Lacroix, Postma, van den Herik, Murre) adapts the Natural Input Memory model (NIM) to
classification. An image is looked at through a sequence of fixations along its contours; each
fixated patch becomes a feature vector (steerable pyramid → PCA, :mod:`nim_features`).

**Storage (§2.1, §5.1).** From one study image per class, ``s`` fixations are chosen at random
among its contour locations; their feature vectors are stored with the class label and (for
NIM-CLASS^TD) the fixation coordinates. NIM-CLASS^TD also stores a labelled global
representation per study image (the *gist*: 8 × 8 image, the same oriented filters, PCA to 50
dimensions — at most ``n_study - 1`` here, since PCA is fitted on the study gists).

**NIM-CLASS classification (§2.2).** ``t`` fixations at random along the contours of the test
image; for each, the bin of the label of the nearest stored vector (Euclidean) is incremented in
an n-bin histogram of class beliefs; the decision is the largest bin. The Bayesian variant the
paper mentions (``rule="bayes"``) instead accumulates log p(x | c) = −d_c² / (2σ²) per fixation,
d_c the distance to the nearest stored vector of class c and σ the median within-class
nearest-neighbour distance of the stored vectors (a Gaussian kernel class-conditional density,
naive-Bayes over fixations), and decides by the largest posterior.

**NIM-CLASS^TD classification (§5.2).** First the gist of the test image is compared with the
stored gists and the bins of the two nearest are incremented. Then, for each saccade:

(i)   P, Q = the two classes with the largest belief;
(ii)  for every pair of stored vectors p ∈ P, q ∈ Q, the ratio d(p, q) / d((x, y)_p, (x, y)_q);
(iii) the pair with the highest ratio (a zero spatial distance counts as an infinite ratio,
      such pairs ordered by d(p, q));
(iv)  the target location = the contour location (of the stored study images of P and Q)
      closest to the midpoint of (x, y)_p and (x, y)_q;
(v)   the next fixation = the contour location of the test image closest to the target; if it
      was fixated before, go back to (iii) with the next highest ratio; if every ratio leads to a
      visited location, a random unvisited contour location.

The fixated vector then votes as in NIM-CLASS. Ties between equal bins (in the decision and in
(i)) are broken by a per-image random class priority (seeded), so no class is favoured.

**Open set (not in the paper).** The vote histogram always names a class, however unlike the
image is to every study image. The *evidence* of a classification (:class:`NimEvidence`,
:func:`fixation_evidence`) is, per class c, the mean over the t fixations of the squared
distance of the fixated vector to c's nearest stored vector (−2σ²/t × the Bayes variant's
log-likelihood). :func:`calibrate_unknown` sets the memory's ``unknown_threshold`` from the study
images alone, by this rule: every study image is perturbed ``n_aug`` times (rotated by
U(±10°), scaled by U(0.9, 1.1), shifted by U(±5 %) of its size, brightness × U(0.8, 1.2);
seeded) — a held-out view of a known object, which the stored samples never saw — and
classified like a test image (t fixations, NIM-CLASS^TD by default); the threshold is
``margin`` × the ``quantile`` of the evidence of each perturbed image's own class (defaults 0.95
and × 1.0, the margin set on the development seed of ``oac-drake bench recognition``). An image whose best
class has evidence above the threshold is **unknown** (:attr:`NimEvidence.known`).

Public API: :func:`store` → :class:`NimMemory`; :class:`NimSession` (one test image, one
fixation per :meth:`NimSession.step`); :func:`classify`; :func:`evaluate` (the s × t sweep with
features computed once per image); :func:`fixation_evidence`, :func:`calibrate_unknown` (open
set).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from oac_drake.errors import InputError
from oac_drake.memory.nim_features import ImageFeatures

RULES = ("histogram", "bayes")


@dataclass(frozen=True)
class NimParams:
    """Memory parameters: local PCA dimension (default 50), gist PCA dimension (§5.1: 50)."""

    pca_dim: int = 50
    gist_pca_dim: int = 50
    rule: str = "histogram"     # "histogram" (§2.2) or "bayes" (the Bayes-update variant)
    inhibition_radius: float = 16.0  # contour locations this close to a fixation count as visited
    min_spatial_distance: float = 0.0  # step (ii): d(xy_p, xy_q) floored at this (pixels)

    def __post_init__(self):
        if self.rule not in RULES:
            raise InputError(f"NimParams.rule: expected one of {RULES}, got {self.rule!r}")
        if self.pca_dim < 1 or self.gist_pca_dim < 1:
            raise InputError("NimParams: pca_dim and gist_pca_dim must be >= 1")


def _single_thread_blas():
    """Small matrices: one BLAS thread is faster, and much faster on a shared CPU."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _fit_pca(x: np.ndarray, dim: int) -> tuple[np.ndarray, np.ndarray]:
    mean = x.mean(axis=0)
    xc = x - mean
    with _single_thread_blas():
        _, sv, vt = np.linalg.svd(xc, full_matrices=False)
    rank = int(np.sum(sv > 1e-10 * max(sv[0], 1e-300))) if sv.size else 0
    k = max(1, min(dim, rank, x.shape[0] - 1 if x.shape[0] > 1 else 1))
    return mean, vt[:k].copy()


@dataclass(frozen=True)
class NimMemory:
    """The stored labelled samples of NIM-CLASS / NIM-CLASS^TD (sorted by label).

    Attributes:
        vectors: (M, d) PCA feature vectors of the stored fixations.
        labels: (M,) class of each stored vector (non-decreasing).
        xy: (M, 2) fixation coordinates (u, v) of each stored vector.
        pca_mean, pca_components: local PCA, (D,) and (d, D).
        gists: (S, g) PCA global representations of the study images; gist_labels (S,).
        gist_mean, gist_components: gist PCA.
        contours: per class, (N_c, 2) contour locations of its study image(s) (step (iv)).
        n_classes: number of classes; sigma: Bayes kernel width; rule: decision rule.
    """

    vectors: np.ndarray
    labels: np.ndarray
    xy: np.ndarray
    pca_mean: np.ndarray
    pca_components: np.ndarray
    gists: np.ndarray
    gist_labels: np.ndarray
    gist_mean: np.ndarray
    gist_components: np.ndarray
    contours: tuple
    n_classes: int
    sigma: float
    rule: str = "histogram"
    inhibition_radius: float = 0.0
    min_spatial_distance: float = 0.0
    unknown_threshold: float | None = None   # evidence above which an image is unknown
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def s_per_class(self) -> np.ndarray:
        return np.bincount(self.labels, minlength=self.n_classes)

    def project(self, raw: np.ndarray) -> np.ndarray:
        """PCA feature vectors of raw local features (N, D) → (N, d)."""
        raw = np.asarray(raw, dtype=np.float64)
        if raw.ndim == 1:
            raw = raw[None]
        if raw.shape[1] != self.pca_mean.shape[0]:
            raise InputError(f"raw features: expected {self.pca_mean.shape[0]} columns (the "
                             f"memory's feature length), got {raw.shape[1]}")
        return (raw - self.pca_mean) @ self.pca_components.T

    def project_gist(self, gist: np.ndarray) -> np.ndarray:
        gist = np.asarray(gist, dtype=np.float64)
        if gist.shape != self.gist_mean.shape:
            raise InputError(f"gist: expected shape {self.gist_mean.shape}, got {gist.shape}")
        return (gist - self.gist_mean) @ self.gist_components.T

    # -- nearest neighbours ------------------------------------------------------------------
    def _sq_dist(self, x: np.ndarray) -> np.ndarray:
        if "vsq" not in self._cache:
            self._cache["vsq"] = np.einsum("ij,ij->i", self.vectors, self.vectors)
            self._cache["starts"] = np.searchsorted(self.labels, np.arange(self.n_classes))
        d2 = self._cache["vsq"] - 2.0 * (self.vectors @ x) + float(x @ x)
        return np.maximum(d2, 0.0)

    def nearest_labels(self, X: np.ndarray) -> np.ndarray:
        """(t,) labels of the stored vectors nearest to the rows of ``X`` (t, d)."""
        return self.labels[np.argmin(self._sq_dists(X), axis=1)]

    def class_log_likelihoods(self, X: np.ndarray) -> np.ndarray:
        """(t, n) :meth:`class_log_likelihood` of the rows of ``X``."""
        return -self.class_sq_distances(X) / (2.0 * self.sigma ** 2)

    def class_sq_distances(self, X: np.ndarray) -> np.ndarray:
        """(t, n): squared distance of each row of ``X`` (t, d) to each class's nearest stored
        vector."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        d2 = self._sq_dists(X)
        ne = self._nonempty()
        if ne.all():
            return np.minimum.reduceat(d2, self._cache["starts"], axis=1)
        out = np.full((d2.shape[0], self.n_classes), np.inf)
        if ne.any():
            out[:, ne] = np.minimum.reduceat(d2, self._cache["starts"][ne], axis=1)
        return out

    def _nonempty(self) -> np.ndarray:
        """(n,) True for the classes that have stored vectors (a class whose study image had
        no contour location has none: it is never the nearest, its likelihood is 0)."""
        if "nonempty" not in self._cache:
            self._cache["nonempty"] = np.bincount(self.labels, minlength=self.n_classes) > 0
        return self._cache["nonempty"]

    def _sq_dists(self, X: np.ndarray) -> np.ndarray:
        self._sq_dist(X[0])  # fills the cache
        d2 = (self._cache["vsq"][None, :] - 2.0 * (X @ self.vectors.T)
              + np.einsum("ij,ij->i", X, X)[:, None])
        return np.maximum(d2, 0.0)

    def nearest_label(self, x: np.ndarray) -> int:
        """Label of the stored vector nearest to the feature vector ``x`` (d,)."""
        return int(self.labels[int(np.argmin(self._sq_dist(x)))])

    def class_log_likelihood(self, x: np.ndarray) -> np.ndarray:
        """(n,) log p(x | c) = −d_c² / (2σ²), d_c = distance to class c's nearest stored vector."""
        d2 = self._sq_dist(x)
        ne = self._nonempty()
        if ne.all():
            dmin = np.minimum.reduceat(d2, self._cache["starts"])
            return -dmin / (2.0 * self.sigma ** 2)
        out = np.full(self.n_classes, -np.inf)
        if ne.any():
            out[ne] = -np.minimum.reduceat(d2, self._cache["starts"][ne]) / (2.0 * self.sigma ** 2)
        return out

    def gist_nearest_two(self, gist_raw: np.ndarray) -> np.ndarray:
        """Labels of the two stored gists nearest to the test image's raw gist (§5.2)."""
        g = self.project_gist(gist_raw)
        d = np.linalg.norm(self.gists - g, axis=1)
        order = np.argsort(d, kind="stable")[:2]
        return self.gist_labels[order]

    # -- step (ii)-(iv): the ratio-ordered pairs of two classes ---------------------------------
    def lazy_pair_plan(self, p_class: int, q_class: int) -> "LazyPairPlan":
        """:meth:`pair_plan` ordered and targeted only as far as sessions read it (cached)."""
        a, b = sorted((int(p_class), int(q_class)))
        key = ("lazy", a, b)
        plan = self._cache.get(key)
        if plan is None:
            plan = self._cache[key] = LazyPairPlan(self, a, b)
        return plan

    def _pair_keys(self, a: int, b: int):
        """Indices of the stored vectors of classes a, b, d(p, q), and the ratio key of step (ii)
        (a zero spatial distance counts as +inf)."""
        ia = np.nonzero(self.labels == a)[0]
        ib = np.nonzero(self.labels == b)[0]
        df = np.linalg.norm(self.vectors[ia][:, None, :] - self.vectors[ib][None, :, :], axis=2)
        dxy = np.linalg.norm(self.xy[ia][:, None, :] - self.xy[ib][None, :, :], axis=2)
        if self.min_spatial_distance > 0:
            dxy = np.maximum(dxy, self.min_spatial_distance)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = df / dxy
        zero = dxy <= 1e-12
        key_main = np.where(zero.ravel(), np.inf, ratio.ravel())
        return ia, ib, df, key_main

    def _targets(self, a: int, b: int, ip: np.ndarray, iq: np.ndarray) -> np.ndarray:
        """Step (iv): the contour location of the P / Q study images nearest to each midpoint."""
        mid = 0.5 * (self.xy[ip] + self.xy[iq])
        cand = []
        for c in (a, b):
            cont = self.contours[c]
            memo = self._cache.get(("cmemo", c))    # shared by the memories of one sweep
            if memo is not None:
                dist, idx = memo.query(mid)
            else:
                tree = self._cache.get(("ctree", c))
                if tree is None:
                    tree = cKDTree(cont)
                    self._cache[("ctree", c)] = tree
                dist, idx = tree.query(mid)
            cand.append((dist, cont[idx]))
        return np.where((cand[0][0] <= cand[1][0])[:, None], cand[0][1], cand[1][1])

    def pair_plan(self, p_class: int, q_class: int) -> "PairPlan":
        """Pairs (p ∈ P, q ∈ Q) in decreasing ratio d(p,q)/d(xy_p,xy_q) with their targets."""
        a, b = sorted((int(p_class), int(q_class)))
        key = ("pair", a, b)
        plan = self._cache.get(key)
        if plan is None:
            ia = np.nonzero(self.labels == a)[0]
            ib = np.nonzero(self.labels == b)[0]
            df = np.linalg.norm(self.vectors[ia][:, None, :] - self.vectors[ib][None, :, :],
                                axis=2)
            dxy = np.linalg.norm(self.xy[ia][:, None, :] - self.xy[ib][None, :, :], axis=2)
            if self.min_spatial_distance > 0:
                dxy = np.maximum(dxy, self.min_spatial_distance)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = df / dxy
            # zero spatial distance: infinite ratio; among those, larger d(p, q) first
            zero = dxy <= 1e-12
            ratio = ratio.ravel()
            key_main = np.where(zero.ravel(), np.inf, ratio)
            order = np.lexsort((-df.ravel(), -key_main))
            ra, rb = np.unravel_index(order, df.shape)
            ip, iq = ia[ra], ib[rb]
            mid = 0.5 * (self.xy[ip] + self.xy[iq])
            # step (iv): nearest contour location of the stored P / Q study images
            cand = []
            for c in (a, b):
                cont = self.contours[c]
                tree = self._cache.get(("ctree", c))
                if tree is None:
                    tree = cKDTree(cont)
                    self._cache[("ctree", c)] = tree
                dist, idx = tree.query(mid)
                cand.append((dist, cont[idx]))
            target = np.where((cand[0][0] <= cand[1][0])[:, None], cand[0][1], cand[1][1])
            plan = PairPlan(ip=ip, iq=iq, ratio=key_main[order], target=target)
            self._cache[key] = plan
        return plan


@dataclass(frozen=True)
class PairPlan:
    """Steps (ii)–(iv) for one class pair: stored-vector indices, ratios, target locations."""

    ip: np.ndarray
    iq: np.ndarray
    ratio: np.ndarray
    target: np.ndarray


class _MemoNearest:
    """``cKDTree(points).query`` memoised on a grid: queries whose coordinates times ``scale``
    are integers (pixel locations, or midpoints of two with ``scale`` 2) are answered from the
    grid after their first evaluation — the tree's own answers, so results are unchanged."""

    def __init__(self, points: np.ndarray, shape: tuple[int, int], scale: int = 1):
        self.points = np.asarray(points, dtype=np.float64)
        self.tree = cKDTree(self.points)
        self.scale = int(scale)
        h, w = (int(shape[0]) + 1) * self.scale, (int(shape[1]) + 1) * self.scale
        self._idx = np.full((h, w), -1, np.int64)
        self._dist = np.zeros((h, w))

    def query(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=np.float64)
        qs = q * self.scale
        k = np.rint(qs).astype(np.int64)
        h, w = self._idx.shape
        if (q.size == 0 or not np.array_equal(k, qs) or k.min() < 0 or k[:, 0].max() >= w
                or k[:, 1].max() >= h):
            return self.tree.query(q)
        u, v = k[:, 0], k[:, 1]
        idx = self._idx[v, u]
        miss = idx < 0
        if miss.any():
            d, i = self.tree.query(q[miss])
            self._idx[v[miss], u[miss]] = i
            self._dist[v[miss], u[miss]] = d
            idx = self._idx[v, u]
        return self._dist[v, u], idx


class LazyPairPlan:
    """:class:`PairPlan` of one class pair, ordered and targeted on demand.

    Steps (ii)–(iii) order all s_P · s_Q pairs by decreasing ratio (ties: larger d(p, q), then
    pair index — a stable lexicographic sort); a session reads the order from the top and
    usually stops after a few hundred entries. :meth:`ensure` sorts only the first ``n`` (all
    pairs whose ratio reaches the n-th largest, so ties at the cut are complete) and computes
    their step (iv) targets; the entries are those of :meth:`NimMemory.pair_plan`.
    """

    def __init__(self, memory: "NimMemory", a: int, b: int):
        self._memory, self._a, self._b = memory, a, b
        self._ia, self._ib, self._df, self._key = memory._pair_keys(a, b)
        self.n_pairs = int(self._key.size)
        self.ip = self.iq = np.zeros(0, np.intp)
        self.ratio = np.zeros(0)
        self.target = np.zeros((0, 2))

    def ensure(self, n: int) -> None:
        """Make the first ``n`` entries (at least) available."""
        if n <= self.ip.size or self.ip.size >= self.n_pairs:
            return
        n = min(self.n_pairs, max(int(n), 2 * self.ip.size, 256))
        neg = -self._key
        dfr = self._df.ravel()
        if n >= self.n_pairs:
            sel = np.arange(self.n_pairs)
        else:
            kth = np.partition(neg, n - 1)[n - 1]
            sel = np.flatnonzero(neg <= kth)          # ascending pair index: a stable subset
        order = sel[np.lexsort((-dfr[sel], neg[sel]))]
        ra, rb = np.unravel_index(order, self._df.shape)
        ip, iq = self._ia[ra], self._ib[rb]
        old = self.ip.size          # a longer prefix starts with the shorter one
        new_t = self._memory._targets(self._a, self._b, ip[old:], iq[old:])
        self.ip, self.iq, self.ratio = ip, iq, self._key[order]
        self.target = np.concatenate([self.target, new_t])


class ImageGeometry:
    """The test image's contour locations as a KD-tree with memoised inhibition balls (the
    locations within a radius of a fixation), shared by every session on that image."""

    def __init__(self, xy: np.ndarray, shape: tuple[int, int] | None = None):
        self.xy = np.asarray(xy, dtype=np.float64)
        self._shape = shape
        self._tree = None
        self._nearest = None
        self._balls: dict = {}

    @property
    def tree(self):
        """Nearest-location queries (``.query``): a KD-tree, memoised on the pixel grid when
        the image shape is known."""
        if self._tree is None:
            if self._shape is not None:
                self._tree = _MemoNearest(self.xy, self._shape)
            else:
                self._tree = cKDTree(self.xy)
        return self._tree

    @property
    def kdtree(self) -> cKDTree:
        t = self.tree
        return t.tree if isinstance(t, _MemoNearest) else t

    def ball(self, idx: int, r: float) -> np.ndarray:
        key = (int(idx), float(r))
        b = self._balls.get(key)
        if b is None:
            b = np.asarray(self.kdtree.query_ball_point(self.xy[idx], r), np.intp)
            self._balls[key] = b
        return b


_IMAGE_CACHES: dict = {}


def _image_cache(f: ImageFeatures) -> dict:
    """A dict living as long as the feature object ``f`` (memos shared by every sweep over the
    same features: test-image geometry, study-contour nearest-location tables)."""
    key = id(f)
    hit = _IMAGE_CACHES.get(key)
    if hit is not None and hit[0]() is f:
        return hit[1]
    for k in [k for k, (ref, _) in _IMAGE_CACHES.items() if ref() is None]:
        del _IMAGE_CACHES[k]
    d: dict = {}
    _IMAGE_CACHES[key] = (weakref.ref(f), d)
    return d


def _geometry(f: ImageFeatures) -> "ImageGeometry":
    c = _image_cache(f)
    g = c.get("geometry")
    if g is None:
        g = c["geometry"] = ImageGeometry(f.xy, f.shape)
    return g


def _check_labels(labels, n: int, name: str) -> np.ndarray:
    lab = np.asarray(labels)
    if lab.shape != (n,) or lab.dtype.kind not in "iu":
        raise InputError(f"{name}: expected {n} integer class labels, got {lab.shape} "
                         f"{lab.dtype}")
    if n and lab.min() < 0:
        raise InputError(f"{name}: class labels must be >= 0, got {lab.min()}")
    return lab.astype(np.int64)


def store(study: Sequence[ImageFeatures], labels: Sequence[int], s: int,
          rng: np.random.Generator | int | None = 0, picks: Sequence[np.ndarray] | None = None,
          params: NimParams = NimParams(), allow_short: bool = False) -> NimMemory:
    """The storage process: ``s`` random contour fixations per study image, PCA, labels, gists.

    Args:
        study: one :class:`ImageFeatures` per study image.
        labels: class of each study image (0..n-1; at least 2 distinct classes).
        s: number of stored fixations per study image.
        rng: seed or generator for the fixation choice (ignored when ``picks`` is given).
        picks: optional candidate-index order per study image; the first ``s`` are stored
            (lets a sweep nest s = 10 ⊂ 20 ⊂ ...).
        allow_short: a study image with fewer than ``s`` contour locations (a hard case: an
            object with no edges, e.g. near black on the black background) stores all it has
            (none at all if Canny found no edge) instead of raising; its class may then have no
            stored vector (it is never the nearest; see :func:`hard_cases`).
    Raises InputError when ``s`` exceeds the contour locations of a study image (the message
    names it; not with ``allow_short``), when fewer than 2 classes are given, when no study
    image has a contour location, or on mismatched inputs.
    """
    n_img = len(study)
    lab = _check_labels(labels, n_img, "labels")
    if n_img == 0:
        raise InputError("study: no study images given")
    classes = np.unique(lab)
    if classes.size < 2:
        raise InputError(f"labels: only class {classes.tolist()} given; classification needs at "
                         "least 2 classes")
    n_classes = int(lab.max()) + 1
    missing = sorted(set(range(n_classes)) - set(classes.tolist()))
    if missing:
        raise InputError(f"labels: classes {missing} have no study image (labels must cover "
                         f"0..{n_classes - 1})")
    if not isinstance(s, (int, np.integer)) or s < 1:
        raise InputError(f"s: expected a positive number of storage fixations, got {s!r}")
    if isinstance(rng, (int, np.integer)) or rng is None:
        rng = np.random.default_rng(rng)
    if picks is not None and len(picks) != n_img:
        raise InputError(f"picks: expected one index array per study image ({n_img}), "
                         f"got {len(picks)}")
    raws, xys, labs = [], [], []
    for i, f in enumerate(study):
        k = s
        if len(f) < s:
            if not allow_short:
                raise InputError(f"s={s}: study image {i} (class {lab[i]}) has only {len(f)} "
                                 f"contour locations; choose s <= {len(f)}")
            k = len(f)
            if k == 0:
                continue
        sel = (np.asarray(picks[i])[:k] if picks is not None
               else rng.choice(len(f), size=k, replace=False))
        if sel.shape != (k,) or sel.min() < 0 or sel.max() >= len(f):
            raise InputError(f"picks[{i}]: expected >= {k} candidate indices in 0..{len(f) - 1}")
        raws.append(f.raw[sel])
        xys.append(f.xy[sel])
        labs.append(np.full(k, lab[i]))
    if not raws:
        raise InputError("study: no study image has a contour location (Canny found no edges "
                         "in any); nothing to store")
    raw = np.concatenate(raws).astype(np.float64)
    xy = np.concatenate(xys)
    labels_all = np.concatenate(labs)
    order = np.argsort(labels_all, kind="stable")
    raw, xy, labels_all = raw[order], xy[order], labels_all[order]
    mean, comps = _fit_pca(raw, params.pca_dim)
    vectors = (raw - mean) @ comps.T
    # Bayes kernel width: median within-class nearest-neighbour distance of the stored vectors
    nn = []
    for c in range(n_classes):
        v = vectors[labels_all == c]
        if v.shape[0] > 1:
            d, _ = cKDTree(v).query(v, k=2)
            nn.append(d[:, 1])
    nn_all = np.concatenate(nn) if nn else np.zeros(0)
    pos = nn_all[nn_all > 0]
    sigma = float(np.median(pos)) if pos.size else 1.0
    gist_raw = np.stack([np.asarray(f.gist, dtype=np.float64) for f in study])
    gmean, gcomps = _fit_pca(gist_raw, params.gist_pca_dim)
    contours = []
    for c in range(n_classes):
        pts = np.concatenate([np.asarray(study[i].xy, float).reshape(-1, 2)
                              for i in range(n_img) if lab[i] == c])
        contours.append(pts)
    return NimMemory(vectors=vectors, labels=labels_all, xy=xy, pca_mean=mean,
                     pca_components=comps, gists=(gist_raw - gmean) @ gcomps.T,
                     gist_labels=lab.copy(), gist_mean=gmean, gist_components=gcomps,
                     contours=tuple(contours), n_classes=n_classes, sigma=sigma,
                     rule=params.rule, inhibition_radius=float(params.inhibition_radius),
                     min_spatial_distance=float(params.min_spatial_distance))


class NimSession:
    """Classification of one test image, one fixation per :meth:`step` (§2.2 / §5.2).

    ``beliefs`` are the histogram bins (``rule="histogram"``) or log-posteriors (``"bayes"``).
    ``priority`` (a random permutation score per class, from ``rng``) breaks ties.
    """

    def __init__(self, memory: NimMemory, test: ImageFeatures, top_down: bool,
                 rng: np.random.Generator | int | None = 0, bu_order: np.ndarray | None = None,
                 geometry: "ImageGeometry | None" = None):
        if len(test) == 0:
            raise InputError("test image: no contour locations (Canny found no edges); cannot "
                             "fixate along contours")
        if test.raw.shape[1] != memory.pca_mean.shape[0]:
            raise InputError(f"test features: {test.raw.shape[1]} columns, the memory expects "
                             f"{memory.pca_mean.shape[0]} (same FeatureParams needed)")
        if isinstance(rng, (int, np.integer)) or rng is None:
            rng = np.random.default_rng(rng)
        self.memory = memory
        self.test = test
        self.top_down = bool(top_down)
        self.rng = rng
        n = memory.n_classes
        self.priority = rng.permutation(n).astype(np.float64)
        self.visited = np.zeros(len(test), bool)
        self.blocked = np.zeros(len(test), bool)    # visited or inside the inhibition radius
        self._bu_pos = 0
        self.fixations: list[int] = []
        # stored-vector indices (of the lower, the higher class of P, Q) behind each TD fixation;
        # None where the random fallback chose
        self.pairs: list[tuple[int, int] | None] = []
        self._bu_order = (np.asarray(bu_order) if bu_order is not None
                          else rng.permutation(len(test)))
        self._cursor: dict = {}
        self._mapped: dict = {}
        self._geometry = geometry if geometry is not None else ImageGeometry(test.xy)
        self._tree = None
        self.beliefs = np.zeros(n)
        self.gist_classes = None
        if self.top_down:
            two = memory.gist_nearest_two(test.gist)
            self.gist_classes = two
            if memory.rule == "bayes":
                counts = np.bincount(two, minlength=n).astype(np.float64)
                self.beliefs = np.log((1.0 + counts) / (n + counts.sum()))
            else:
                np.add.at(self.beliefs, two, 1.0)

    # -- helpers -----------------------------------------------------------------------------
    def _ranked(self) -> np.ndarray:
        return np.lexsort((-self.priority, -self.beliefs))

    @property
    def decision(self) -> int:
        """The class with the largest bin / posterior (ties by the random class priority)."""
        return int(self._ranked()[0])

    @property
    def probabilities(self) -> np.ndarray:
        """Beliefs normalised to a distribution over the classes."""
        if self.memory.rule == "bayes":
            z = self.beliefs - self.beliefs.max()
            p = np.exp(z)
            return p / p.sum()
        tot = self.beliefs.sum()
        n = self.memory.n_classes
        return self.beliefs / tot if tot > 0 else np.full(n, 1.0 / n)

    def _random_unvisited(self) -> int:
        free = np.nonzero(~self.blocked)[0]
        if free.size == 0:
            free = np.nonzero(~self.visited)[0]
        return int(free[self.rng.integers(free.size)])

    def next_top_down(self) -> int:
        """Steps (i)–(v) of §5.2: the next fixation (index into the test contour locations)."""
        if self._tree is None:
            self._tree = self._geometry.tree
        ranked = self._ranked()
        p_cls, q_cls = int(ranked[0]), int(ranked[1])                   # (i)
        plan = self.memory.lazy_pair_plan(p_cls, q_cls)                  # (ii), (iii), (iv)
        key = (min(p_cls, q_cls), max(p_cls, q_cls))
        pos = self._cursor.get(key, 0)
        mapped = self._mapped.get(key, np.zeros(0, np.intp))
        n_pairs = plan.n_pairs
        while pos < n_pairs:
            if pos >= mapped.size:                                       # (v): map lazily
                end = min(n_pairs, max(64, 2 * mapped.size))
                plan.ensure(end)
                _, idx = self._tree.query(plan.target[mapped.size:end])
                mapped = np.concatenate([mapped, np.asarray(idx, np.intp)])
                self._mapped[key] = mapped
            stop = min(mapped.size, pos + 64)   # the first free entry from pos, 64 at a time
            free = np.nonzero(~self.blocked[mapped[pos:stop]])[0]
            if free.size:
                pos += int(free[0])
                self._cursor[key] = pos      # every earlier entry leads to a visited location
                self.pairs.append((int(plan.ip[pos]), int(plan.iq[pos])))
                return int(mapped[pos])
            pos = stop
        self._cursor[key] = pos
        self.pairs.append(None)
        return self._random_unvisited()                                 # random fallback

    def next_bottom_up(self) -> int:
        """NIM-CLASS: the next random (unvisited) contour location."""
        k = len(self.fixations)
        if self.memory.inhibition_radius <= 0:
            if k < self._bu_order.size and not self.visited[self._bu_order[k]]:
                return int(self._bu_order[k])
            return self._random_unvisited()
        while self._bu_pos < self._bu_order.size:
            idx = int(self._bu_order[self._bu_pos])
            self._bu_pos += 1
            if not self.blocked[idx]:
                return idx
        return self._random_unvisited()

    def step(self) -> int:
        """Fixate once: choose the location, vote with its nearest stored vector; its index."""
        if self.visited.all():
            raise InputError(f"t: all {len(self.test)} contour locations of the test image were "
                             "fixated; no location is left")
        idx = self.next_top_down() if self.top_down else self.next_bottom_up()
        self._mark(idx)
        self.fixations.append(idx)
        x = self.memory.project(self.test.raw[idx])[0]
        if self.memory.rule == "bayes":
            self.beliefs = self.beliefs + self.memory.class_log_likelihood(x)
        else:
            self.beliefs[self.memory.nearest_label(x)] += 1.0
        return idx

    def _mark(self, idx: int) -> None:
        self.visited[idx] = True
        self.blocked[idx] = True
        r = self.memory.inhibition_radius
        if r > 0:
            self.blocked[self._geometry.ball(idx, r)] = True
            if self.blocked.all():          # inhibition exhausted: only exact visits remain
                self.blocked[:] = self.visited
                self._cursor.clear()
                self._bu_pos = 0

    @classmethod
    def restore(cls, memory: NimMemory, test: ImageFeatures, top_down: bool,
                rng: np.random.Generator | int | None, beliefs: np.ndarray,
                fixations: Sequence[int]) -> "NimSession":
        """A session continued from saved beliefs and fixations (e.g. a Drake abstract state).

        ``rng`` must be seeded like the original session's so the tie-break priority and the
        bottom-up order are the same; the result's next :meth:`step` is what the original's
        would have been (up to the random fallback).
        """
        sess = cls(memory, test, top_down, rng)
        b = np.asarray(beliefs, dtype=np.float64)
        if b.shape != (memory.n_classes,):
            raise InputError(f"beliefs: expected shape ({memory.n_classes},), got {b.shape}")
        sess.beliefs = b.copy()
        for idx in fixations:
            idx = int(idx)
            if not 0 <= idx < len(test):
                raise InputError(f"fixations: index {idx} outside 0..{len(test) - 1}")
            sess._mark(idx)
            sess.fixations.append(idx)
        return sess

    def run(self, t: int) -> np.ndarray:
        """Make ``t`` fixations; returns the (t,) decisions after each fixation."""
        check_t(t, len(self.test))
        if not self.top_down:
            return self._run_bottom_up(t)
        out = np.empty(t, np.int64)
        for k in range(t):
            self.step()
            out[k] = self.decision
        return out

    def _run_bottom_up(self, t: int) -> np.ndarray:
        """:meth:`run` for NIM-CLASS, batched: bottom-up fixations do not depend on the votes
        (only on the random order, the inhibition and the random fallback), so the ``t``
        locations are chosen first, then projected and matched in one matrix product each, and
        the beliefs after every fixation are cumulative sums; the same decisions as ``t``
        :meth:`step` calls."""
        start = len(self.fixations)
        for _ in range(t):
            if self.visited.all():
                raise InputError(f"t: all {len(self.test)} contour locations of the test image "
                                 "were fixated; no location is left")
            idx = self.next_bottom_up()
            self._mark(idx)
            self.fixations.append(idx)
        fix = np.asarray(self.fixations[start:], np.intp)
        X = self.memory.project(self.test.raw[fix])
        n = self.memory.n_classes
        if self.memory.rule == "bayes":
            inc = self.memory.class_log_likelihoods(X)                  # (t, n)
        else:
            inc = np.zeros((t, n))
            inc[np.arange(t), self.memory.nearest_labels(X)] = 1.0
        B = np.cumsum(np.vstack([self.beliefs[None], inc]), axis=0)[1:]
        self.beliefs = B[-1].copy()
        # decision: the largest belief, ties by the larger priority (as _ranked)
        top = B == B.max(axis=1, keepdims=True)
        return np.argmax(np.where(top, self.priority[None], -np.inf), axis=1).astype(np.int64)

    @property
    def fixation_xy(self) -> np.ndarray:
        return self.test.xy[np.asarray(self.fixations, np.intp)]


def check_t(t: int, n_locations: int) -> None:
    if not isinstance(t, (int, np.integer)) or t < 1:
        raise InputError(f"t: expected a positive number of test fixations, got {t!r}")
    if t > n_locations:
        raise InputError(f"t={t}: the test image has only {n_locations} contour locations; "
                         f"choose t <= {n_locations}")


@dataclass(frozen=True)
class NimEvidence:
    """How close an image's fixations came to each class's stored samples (module docstring,
    open set).

    Attributes:
        class_mean_sq_distance: (n,) per class, the mean over the fixations of the squared
            distance of the fixated vector to the class's nearest stored vector.
        fixations: number of fixations it is taken over.
        threshold: the memory's unknown threshold (None: not calibrated).
    """

    class_mean_sq_distance: np.ndarray
    fixations: int
    threshold: float | None = None

    @property
    def best_class(self) -> int:
        """The class the fixations came closest to."""
        return int(np.argmin(self.class_mean_sq_distance))

    @property
    def min_sq_distance(self) -> float:
        return float(np.min(self.class_mean_sq_distance))

    @property
    def known(self) -> bool | None:
        """False when even the closest class is farther than the threshold (unknown); None
        without a calibrated threshold."""
        if self.threshold is None:
            return None
        return bool(self.min_sq_distance <= self.threshold)


def fixation_evidence(memory: NimMemory, test: ImageFeatures, fixations) -> NimEvidence:
    """:class:`NimEvidence` of the fixations ``fixations`` (indices into the contour locations
    of ``test``, e.g. a session's :attr:`NimSession.fixations`)."""
    idx = np.asarray(fixations, np.intp).reshape(-1)
    if idx.size == 0:
        raise InputError("fixations: no fixation given; the evidence needs at least one")
    if idx.min() < 0 or idx.max() >= len(test):
        raise InputError(f"fixations: indices must lie in 0..{len(test) - 1}")
    X = memory.project(test.raw[idx])
    d = memory.class_sq_distances(X).mean(axis=0)
    return NimEvidence(d, int(idx.size), memory.unknown_threshold)


@dataclass(frozen=True)
class Classification:
    label: int
    beliefs: np.ndarray          # final bins / log-posteriors
    fixations_xy: np.ndarray     # (t, 2)
    decisions: np.ndarray        # (t,) decision after each fixation
    evidence: NimEvidence | None = None   # open set: distances of the fixations to each class

    @property
    def known(self) -> bool | None:
        """The evidence's verdict (None without a calibrated memory)."""
        return None if self.evidence is None else self.evidence.known


def classify(memory: NimMemory, test: ImageFeatures, t: int, top_down: bool = False,
             rng: np.random.Generator | int | None = 0) -> Classification:
    """Classify one test image from ``t`` fixations (NIM-CLASS, or NIM-CLASS^TD if top_down),
    with the evidence of those fixations (:func:`fixation_evidence`)."""
    sess = NimSession(memory, test, top_down, rng)
    dec = sess.run(t)
    return Classification(label=int(dec[-1]), beliefs=sess.beliefs.copy(),
                          fixations_xy=sess.fixation_xy, decisions=dec,
                          evidence=fixation_evidence(memory, test, sess.fixations))


#: defaults of the unknown rule (module docstring)
UNKNOWN_QUANTILE, UNKNOWN_MARGIN, UNKNOWN_AUGMENTATIONS = 0.95, 1.0, 4


def perturbed_views(image: np.ndarray, n: int, rng: np.random.Generator | int) -> list:
    """``n`` perturbed copies of ``image`` (module docstring: rotation U(±10°), scale
    U(0.9, 1.1), shift U(±5 %), brightness × U(0.8, 1.2); black outside), seeded."""
    import cv2

    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    img = np.asarray(image)
    h, w = img.shape[:2]
    out = []
    for _ in range(int(n)):
        ang = float(rng.uniform(-10.0, 10.0))
        sc = float(rng.uniform(0.9, 1.1))
        dx, dy = (float(v) for v in rng.uniform(-0.05, 0.05, 2) * (w, h))
        gain = float(rng.uniform(0.8, 1.2))
        M = cv2.getRotationMatrix2D((w / 2.0, h / 2.0), ang, sc)
        M[:, 2] += (dx, dy)
        warped = cv2.warpAffine(img, M, (w, h), flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        out.append(np.clip(warped.astype(np.float64) * gain, 0, 255).astype(np.uint8))
    return out


def calibrate_unknown(memory: NimMemory, study_images, study_labels, feature_params,
                      t: int = 30, top_down: bool = True,
                      n_aug: int = UNKNOWN_AUGMENTATIONS, quantile: float = UNKNOWN_QUANTILE,
                      margin: float = UNKNOWN_MARGIN, seed: int = 0) -> NimMemory:
    """``memory`` with its ``unknown_threshold`` set by the rule of the module docstring from
    its own study images (``study_images`` RGB, ``study_labels`` their classes, the front end
    ``feature_params`` the memory was stored with). Perturbed copies with fewer contour
    locations than ``t`` use all of theirs; copies with none are skipped."""
    from dataclasses import replace

    from oac_drake.memory.nim_features import extract_image_features

    lab = _check_labels(study_labels, len(study_images), "study_labels")
    if not 0.0 < quantile <= 1.0 or not margin > 0 or int(n_aug) < 1 or int(t) < 1:
        raise InputError(f"calibrate_unknown: expected 0 < quantile <= 1, margin > 0, n_aug "
                         f">= 1, t >= 1; got {quantile}, {margin}, {n_aug}, {t}")
    ev = []
    for i, img in enumerate(study_images):
        for k, view in enumerate(perturbed_views(img, n_aug, np.random.default_rng(
                [int(seed), 7, i]))):
            f = extract_image_features(view, feature_params)
            if len(f) == 0:
                continue
            c = classify(memory, f, min(int(t), len(f)), top_down=top_down,
                         rng=np.random.default_rng([int(seed), 8, i, k]))
            d = float(c.evidence.class_mean_sq_distance[lab[i]])
            if np.isfinite(d):      # a class with no stored vector (a hard study view) has none
                ev.append(d)
    if not ev:
        raise InputError("calibrate_unknown: no perturbed study image has a contour location")
    return replace(memory, unknown_threshold=float(margin * np.quantile(ev, quantile)))


def hard_cases(study: Sequence[ImageFeatures], test: Sequence[ImageFeatures], s: int,
               t: int) -> dict:
    """The hard images of an experiment (indices): study images with fewer than ``s`` contour
    locations (``study_short``; ``study_empty``: none), test images with none
    (``test_empty``: no fixation is possible, counted as not correct) and with fewer than
    ``t`` (``test_short``: fixated at every location, the decision then kept)."""
    return dict(study_empty=[i for i, f in enumerate(study) if len(f) == 0],
                study_short=[i for i, f in enumerate(study) if 0 < len(f) < int(s)],
                test_empty=[j for j, f in enumerate(test) if len(f) == 0],
                test_short=[j for j, f in enumerate(test) if 0 < len(f) < int(t)])


def evaluate(study: Sequence[ImageFeatures], study_labels: Sequence[int],
             test: Sequence[ImageFeatures], test_labels: Sequence[int],
             s_values: Sequence[int], t_max: int, top_down: bool, seed: int = 0,
             repeat: int = 0, params: NimParams = NimParams(), progress=None,
             hard: str = "raise") -> np.ndarray:
    """The s × t experiment of §3.3: (len(s_values), n_test, t_max) bool, correct or not.

    Features are computed by the caller once per image; the stored fixations are nested over s
    (the first s of one random order per study image) and NIM-CLASS's test fixations are the
    first t of one random order per test image, so one pass per s gives every t. NIM-CLASS^TD
    makes t_max saccades per (s, test image) and reads the decision after each.

    ``hard="raise"`` (default): an image with too few contour locations raises InputError;
    ``hard="count"``: it is a hard case (but an ``s`` or ``t_max`` larger than *every* image
    allows is still an InputError) (:func:`hard_cases`), never an abort — a study image
    stores what it has (``store(allow_short=True)``), a test image with no contour location
    is counted not correct at every t, one with fewer than ``t_max`` is fixated at each of
    its locations and its last decision kept for the larger t.
    """
    if hard not in ("raise", "count"):
        raise InputError(f"hard: expected 'raise' or 'count', got {hard!r}")
    tl = _check_labels(test_labels, len(test), "test_labels")
    s_values = [int(s) for s in s_values]
    base = [int(seed), int(repeat)]
    picks = [np.random.default_rng(base + [0, i]).permutation(len(f))
             for i, f in enumerate(study)]
    out = np.zeros((len(s_values), len(test), t_max), bool)
    if hard == "raise":
        for j, f in enumerate(test):
            check_t(t_max, len(f))
    else:     # a hard case is an image below the others, not a t or s no image allows
        n_test = max([len(f) for f in test] + [0])
        if t_max > n_test:
            check_t(t_max, n_test)
        n_study = max([len(f) for f in study] + [0])
        if s_values and max(s_values) > n_study:
            raise InputError(f"s={max(s_values)}: every study image has fewer contour locations "
                             f"(at most {n_study}); choose s <= {n_study}")
    with _single_thread_blas():
        _evaluate_into(out, study, study_labels, test, tl, s_values, t_max, top_down, base,
                       picks, params, progress, allow_short=hard == "count")
    return out


def _evaluate_into(out, study, study_labels, test, tl, s_values, t_max, top_down, base, picks,
                   params, progress, allow_short: bool = False) -> None:
    geometry = [_geometry(f) for f in test]
    lab = np.asarray(study_labels)
    shape = max((f.shape for f in study), key=lambda sh: sh[0] * sh[1])
    for si, s in enumerate(s_values):
        mem = store(study, study_labels, s, picks=picks, params=params, allow_short=allow_short)
        for c, cont in enumerate(mem.contours):  # step (iv) memo, shared by every s and sweep
            if len(cont) == 0:                   # a study image without edges: no targets
                continue
            imgs = [study[i] for i in np.flatnonzero(lab == c)]
            cache = _image_cache(imgs[0])
            key = ("cmemo", tuple(id(f) for f in imgs))
            if key not in cache:
                cache[key] = _MemoNearest(cont, shape, scale=2)
            mem._cache[("cmemo", c)] = cache[key]
        for j, f in enumerate(test):
            # one random fixation order per test image (shared by every s: nested over t), and
            # a generator per (s, image) for tie-breaks and random fallbacks — keyed by the s
            # value, so a cell does not depend on which other s values are evaluated
            bu_order = np.random.default_rng(base + [1, j]).permutation(len(f))
            rng = np.random.default_rng(base + [2, s, j])
            n = len(f)
            if n == 0:                    # hard case: nothing to fixate, no decision
                out[si, j] = False
            elif n < t_max:               # hard case: every location, then the last decision
                sess = NimSession(mem, f, top_down, rng, bu_order=bu_order,
                                  geometry=geometry[j])
                dec = sess.run(n)
                out[si, j] = np.r_[dec, np.full(t_max - n, dec[-1])] == tl[j]
            else:
                sess = NimSession(mem, f, top_down, rng, bu_order=bu_order,
                                  geometry=geometry[j])
                out[si, j] = sess.run(t_max) == tl[j]
            if progress is not None:
                progress.update(1)
