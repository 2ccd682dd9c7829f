"""Colour co-occurrence histograms (CCH) — paper D, §II-B.

A CCH counts pairs of *neighbouring* pixels by their (quantised) values. Following Chang et al.
(Eq. 1) with only the absolute distance kept (Eq. 2), and paper D's choices:

* pairs of pixels at distance d < 1.5, i.e. the 8-neighbourhood (d = 1 and d = √2); each
  unordered pair is counted once and stored as (min, max), so the histogram does not depend on
  the order of the pair — with Eq. 2 this makes it invariant to rotations in the image plane;
* four channels, treated separately: the red and green channels I_r, I_g and their gradient
  magnitudes |∇I_r|, |∇I_g| (the descriptors of Ekvall et al.);
* each channel's co-occurrence space (value at p, value at q) is quantised to 80 clusters
  learned by k-means on the training views (sklearn ``KMeans``, seeded), so a view is described
  by 4 × 80 = 320 numbers: the fraction of its neighbouring pairs falling in each cluster.
  k-means runs on the occupied cells of the 256 × 256 pair grid, weighted by log(1 + count)
  (``weighting="log"``; ``"counts"`` weights every pair equally, i.e. plain k-means on all
  pairs). With plain counts the large uniformly shaded faces of rendered objects pull many
  centres onto their exact values, so a one-level change of shading as the object turns moves a
  whole face to another cluster; the log weights spread the centres over the occurring pairs
  (held-out recognition on the 10 × 72 set rendered with a single frontal light: 94% with
  counts, 97% with log; with the renderer's ALOI-like fill lights both reach 99%).

Views are objects on a black background; pairs whose *both* pixels are background
(max(R, G, B) ≤ ``background_threshold``) are ignored, so the histogram describes the object
(and its outline against black), not the amount of background in the crop.

Scale. Each channel block sums to ``feature_scale`` (default :data:`DEFAULT_FEATURE_SCALE`), so a
histogram is independent of the image size (CCHs are "robust towards scaling", §II-B) and squared
distances between views — the errors the growing neural gas accumulates — are in units of
``feature_scale²``. Multiplying the scale by k multiplies every GNG error by k², so ``e_max`` and
the termination range ``r`` must be multiplied by k² too (see :mod:`oac_drake.memory.gng`).
"""

from __future__ import annotations

import os
import threading
import warnings
from dataclasses import dataclass

import numpy as np

from oac_drake.kernels import optional_module

from oac_drake.errors import InputError

#: Neighbour offsets (row, col) with distance < 1.5; each unordered pair appears once.
OFFSETS = ((0, 1), (1, 0), (1, 1), (1, -1))
CHANNELS = ("red", "green", "grad_red", "grad_green")
#: Sum of each channel block of a histogram. With it the paper's e_max = 25000 and r = 5000
#: reproduce the paper's network size on the rendered 10-object × 72-view set
#: (``oac-drake bench gng``); see docs/gng.md.
DEFAULT_FEATURE_SCALE = 110.0


def _check_images(images, name: str = "images") -> np.ndarray:
    if isinstance(images, np.ndarray) and images.ndim == 3:
        images = images[None]
    if isinstance(images, (list, tuple)):
        if not images:
            raise InputError(f"{name}: expected at least one image, got an empty list")
        shapes = {np.shape(im) for im in images}
        if len(shapes) > 1:
            raise InputError(f"{name}: images have different sizes {sorted(shapes)}; expected "
                             f"one size (render the view set with a fixed --size)")
        images = np.stack([np.asarray(im) for im in images])
    a = np.asarray(images)
    if a.ndim != 4 or a.shape[-1] not in (3, 4):
        raise InputError(f"{name}: expected (N, H, W, 3) RGB images, got shape {a.shape}")
    if a.shape[0] == 0:
        raise InputError(f"{name}: expected at least one image, got none")
    if a.shape[1] < 2 or a.shape[2] < 2:
        raise InputError(f"{name}: images must be at least 2×2 pixels, got {a.shape[1:3]}")
    if a.dtype != np.uint8:
        if not np.issubdtype(a.dtype, np.number) or not np.isfinite(a).all():
            raise InputError(f"{name}: expected uint8 RGB values, got dtype {a.dtype} "
                             f"(or non-finite values)")
        a = np.clip(np.rint(a), 0, 255).astype(np.uint8)
    return a[..., :3]


def channel_images(rgb: np.ndarray, background_threshold: int = 10):
    """The four CCH channels of one RGB image as uint8 (H, W) arrays + the foreground mask.

    Gradient magnitudes use 3×3 Sobel derivatives divided by 4 (so a step of height h gives a
    magnitude ≈ h), clipped to 255.
    """
    r = rgb[..., 0]
    g = rgb[..., 1]
    out = [r, g]
    for ch in (r, g):
        # 3×3 Sobel in numpy (exact integer sums; OpenCV's SIMD path was not bit-reproducible).
        p = np.pad(ch.astype(np.int32), 1, mode="reflect")
        sx = p[:-2] + 2 * p[1:-1] + p[2:]
        gx = sx[:, 2:] - sx[:, :-2]
        sy = p[:, :-2] + 2 * p[:, 1:-1] + p[:, 2:]
        gy = sy[2:] - sy[:-2]
        mag = np.sqrt((gx * gx + gy * gy).astype(np.float64)) * 0.25
        out.append(np.minimum(np.rint(mag), 255).astype(np.uint8))
    fg = np.maximum(np.maximum(rgb[..., 0], rgb[..., 1]), rgb[..., 2]) > background_threshold
    return out, fg


def _pairs(ch: np.ndarray, fg: np.ndarray):
    """(lo, hi) uint8 value pairs of every neighbouring pixel pair with a foreground pixel."""
    H, W = ch.shape
    los, his = [], []
    for dr, dc in OFFSETS:
        r0, r1 = 0, H - dr
        c0, c1 = max(0, -dc), W - max(0, dc)
        a = ch[r0:r1, c0:c1]
        b = ch[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        keep = fg[r0:r1, c0:c1] | fg[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        a, b = a[keep], b[keep]
        los.append(np.minimum(a, b))
        his.append(np.maximum(a, b))
    return np.concatenate(los), np.concatenate(his)


_GRID = None


def _pair_grid() -> np.ndarray:
    """(65536, 2) float (lo, hi) of every cell of the pair grid, in code order."""
    global _GRID
    if _GRID is None:
        g = np.stack(np.meshgrid(np.arange(256), np.arange(256), indexing="ij"), -1)
        _GRID = g.reshape(-1, 2).astype(float)
        _GRID.flags.writeable = False
    return _GRID


def _weights(counts: np.ndarray, weighting: str) -> np.ndarray:
    if weighting == "counts":
        return counts.astype(float)
    if weighting == "log":
        return np.log1p(counts.astype(float))
    if weighting == "occupied":
        return np.ones(len(counts))
    raise InputError(f"weighting: expected 'counts', 'log' or 'occupied', got {weighting!r}")


def pair_code_counts_reference(rgb: np.ndarray, background_threshold: int = 10) -> list:
    """Plain-numpy :func:`pair_code_counts` (the reference the compiled kernel is tested
    against, and the fallback without numba)."""
    chans, fg = channel_images(rgb, background_threshold)
    out = []
    for ch in chans:
        lo, hi = _pairs(ch, fg)
        h = np.bincount(lo.astype(np.int32) * 256 + hi, minlength=256 * 256)
        nz = np.flatnonzero(h)
        out.append((nz, h[nz]))
    return out


def pair_code_counts(rgb: np.ndarray, background_threshold: int = 10) -> list:
    """Per channel, the occupied cells (lo·256 + hi) of the pair grid and their counts.

    The four channels (red, green and their Sobel gradient magnitudes, :func:`channel_images`)
    and the counts over the 8-neighbourhood pairs (:data:`OFFSETS`) with at least one
    foreground pixel are computed in one compiled pass over the image (numba; the result is
    exactly :func:`pair_code_counts_reference`'s, integer arithmetic throughout)."""
    kern = _kernel()
    rgb = np.ascontiguousarray(rgb[..., :3], dtype=np.uint8)
    if kern is None:
        return pair_code_counts_reference(rgb, background_threshold)
    bufs = _scratch()
    n = kern(rgb, int(background_threshold), bufs)
    codes, counts = bufs[1][:n], bufs[2][:n]  # sorted by code (channel, lo, hi)
    cut = np.searchsorted(codes, np.arange(1, len(CHANNELS)) << 16)
    bounds = np.concatenate([[0], cut, [n]])
    return [(codes[bounds[c]:bounds[c + 1]] - (c << 16), counts[bounds[c]:bounds[c + 1]].copy())
            for c in range(len(CHANNELS))]


# -- the compiled kernel (numba, compiled on first use and cached on disk) -------------------
_LOCAL = threading.local()


def _scratch():
    """Per-thread buffers: the (4·65536) count grid (all-zero between calls), the occupied cells
    and their counts."""
    bufs = getattr(_LOCAL, "bufs", None)
    if bufs is None:
        size = len(CHANNELS) * 256 * 256
        bufs = _LOCAL.bufs = (np.zeros(size, np.int32), np.zeros(size, np.int64),
                              np.zeros(size, np.int64))
    return bufs


def _workers() -> int:
    """Threads for per-image and per-channel work: the cores this process may use, at most 4
    (the channels); the compiled kernel and sklearn's k-means release the GIL."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(4, n))


def _map(fn, items, min_items: int = 8):
    """``[fn(x) for x in items]``, in a thread pool when there are enough items."""
    items = list(items)
    n = _workers()
    if n == 1 or len(items) < min_items:
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="oac-cch") as ex:
        return list(ex.map(fn, items))


def _kernel():
    """The compiled pair counter (:mod:`oac_drake.memory._cch_kernel`), or None without numba."""
    k = optional_module("oac_drake.memory._cch_kernel")
    return None if k is None else k.count_pairs


@dataclass
class CCHExtractor:
    """Learns the 80-cluster quantisation per channel (``fit``) and maps views to 320-D CCHs.

    Args:
        n_clusters: clusters per channel (paper: 80).
        background_threshold: max(R, G, B) at or below this is background (black).
        feature_scale: sum of each channel block of a histogram (see module docstring).
        seed: seeds k-means.
        weighting: k-means weight of each occupied (lo, hi) cell: "log" (default), "counts"
            or "occupied" (see the module docstring).
    """

    n_clusters: int = 80
    background_threshold: int = 10
    feature_scale: float = DEFAULT_FEATURE_SCALE
    seed: int = 0
    weighting: str = "log"

    def __post_init__(self):
        if int(self.n_clusters) < 1:
            raise InputError(f"n_clusters: expected >= 1, got {self.n_clusters}")
        if not self.feature_scale > 0:
            raise InputError(f"feature_scale: expected > 0, got {self.feature_scale}")
        _weights(np.ones(1), self.weighting)  # validates the name
        self.centers_: np.ndarray | None = None  # (4, n_clusters, 2) in (lo, hi) value space
        self._lut: np.ndarray | None = None  # (4, 256, 256) cluster of each (lo, hi)

    @property
    def n_features(self) -> int:
        return len(CHANNELS) * int(self.n_clusters)

    def fit(self, images) -> "CCHExtractor":
        """k-means (seeded) of each channel's (lo, hi) neighbour pairs over the training views."""
        imgs = _check_images(images)
        return self._fit_codes(self._codes(imgs))

    def _codes(self, imgs: np.ndarray) -> list:
        thr = self.background_threshold
        return _map(lambda im: pair_code_counts(im, thr), imgs)

    def _fit_codes(self, codes: list, transform: bool = False):
        """Fit the four channels' clusters from the views' pair counts; with ``transform`` also
        return the views' (N, 320) CCHs, each channel's 80 columns computed by the worker that
        fitted it (the same numbers as :meth:`_transform_codes`, in parallel with the other
        channels' fits)."""
        # All neighbouring pairs of all training views, as counts over the 256×256 (lo, hi)
        # grid: weighted k-means on the occupied cells equals k-means on every pair.
        counts = np.zeros((len(CHANNELS), 256 * 256), np.int64)
        for per_image in codes:
            for c, (nz, h) in enumerate(per_image):
                counts[c][nz] += h
        for c in range(len(CHANNELS)):
            if not counts[c].any():
                raise InputError("images: no foreground pixels in any training view (all "
                                 f"pixels ≤ background_threshold={self.background_threshold})")
        k = int(self.n_clusters)
        out = np.zeros((len(codes), len(CHANNELS) * k)) if transform else None

        def channel(c):
            cc, lut = self._fit_channel(counts[c])
            if out is not None:
                flat = lut.ravel()
                for i, per_image in enumerate(codes):
                    out[i, c * k:(c + 1) * k] = self._channel_histogram(flat, *per_image[c])
            return cc, lut

        # the four channels' k-means are independent: one (single-threaded) fit per worker
        fits = _map(channel, range(len(CHANNELS)), min_items=2)
        self.centers_ = np.stack([f[0] for f in fits])
        self._lut = np.stack([f[1] for f in fits])
        return out if transform else self

    def _fit_channel(self, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """k-means centres (k, 2) of one channel's occupied (lo, hi) cells and its lookup table
        (256, 256) of the nearest centre of every cell."""
        from scipy.spatial import cKDTree
        from sklearn.cluster import KMeans
        from sklearn.exceptions import ConvergenceWarning
        from threadpoolctl import threadpool_limits

        k = int(self.n_clusters)
        grid = _pair_grid()
        occupied = np.flatnonzero(counts)
        pts, w = grid[occupied], _weights(counts[occupied], self.weighting)
        with warnings.catch_warnings(), threadpool_limits(limits=1):
            warnings.simplefilter("ignore", ConvergenceWarning)
            km = KMeans(n_clusters=min(k, occupied.size), n_init=1,
                        random_state=self.seed, max_iter=300)
            km.fit(pts, sample_weight=w)
        cc = km.cluster_centers_
        if len(cc) < k:  # fewer distinct pairs than clusters: unused clusters stay empty
            cc = np.concatenate([cc, np.full((k - len(cc), 2), 1e6)])
        lut = cKDTree(cc).query(grid)[1].reshape(256, 256).astype(np.int16)
        return cc, lut

    def _require_fit(self):
        if self._lut is None:
            raise InputError("CCHExtractor: not fitted; call fit(training_images) first")

    def transform_one(self, image: np.ndarray) -> np.ndarray:
        """320-D CCH of one (H, W, 3) image (zeros if it has no foreground pixel)."""
        self._require_fit()
        im = _check_images(image, "image")[0]
        return self._transform_codes(pair_code_counts(im, self.background_threshold))

    def _transform_codes(self, per_image: list) -> np.ndarray:
        k = int(self.n_clusters)
        out = np.zeros(len(CHANNELS) * k)
        for c, (nz, h) in enumerate(per_image):
            out[c * k:(c + 1) * k] = self._channel_histogram(self._lut[c].ravel(), nz, h)
        return out

    def _channel_histogram(self, lut_flat: np.ndarray, nz: np.ndarray, h: np.ndarray
                           ) -> np.ndarray:
        """One channel block of a CCH: the pair counts ``h`` of cells ``nz`` summed per cluster
        and scaled to ``feature_scale`` (zeros without foreground pairs)."""
        k = int(self.n_clusters)
        tot = h.sum()
        if tot == 0:
            return np.zeros(k)
        return np.bincount(lut_flat[nz], weights=h, minlength=k) * (self.feature_scale / tot)

    def transform(self, images) -> np.ndarray:
        """(N, 320) CCHs of (N, H, W, 3) images (or a list of same-size images)."""
        self._require_fit()
        imgs = _check_images(images)
        return np.stack([self._transform_codes(c) for c in self._codes(imgs)])

    def fit_transform(self, images) -> np.ndarray:
        """fit + transform, extracting every image's neighbour pairs once."""
        imgs = _check_images(images)
        return self._fit_codes(self._codes(imgs), transform=True)

    # -- persistence (plain arrays, no pickle) ---------------------------------------------------
    def to_arrays(self, prefix: str = "cch_") -> dict:
        self._require_fit()
        return {prefix + "centers": self.centers_, prefix + "lut": self._lut,
                prefix + "params": np.array([self.n_clusters, self.background_threshold,
                                             self.feature_scale, self.seed],
                                            float),
                prefix + "weighting": np.array(self.weighting)}

    @classmethod
    def from_arrays(cls, arrays, prefix: str = "cch_") -> "CCHExtractor":
        p = np.asarray(arrays[prefix + "params"], float)
        w = str(arrays[prefix + "weighting"]) if prefix + "weighting" in arrays else "log"
        ex = cls(int(p[0]), int(p[1]), float(p[2]), int(p[3]), w)
        ex.centers_ = np.asarray(arrays[prefix + "centers"], float)
        ex._lut = np.asarray(arrays[prefix + "lut"], np.int16)
        if ex._lut.shape != (len(CHANNELS), 256, 256):
            from oac_drake.errors import DataError

            raise DataError(f"CCH lookup table has shape {ex._lut.shape}, expected "
                            f"({len(CHANNELS)}, 256, 256)")
        return ex


def views_without_foreground(images, labels, object_names, threshold: int = 10) -> dict:
    """Hard cases of a view set: views with no pixel brighter than ``threshold`` in any channel
    (an object as dark as the black background; its CCH is all zeros, it can only be told
    apart as "nothing"). Returns ``{"count": n, "objects": {name: n_views}}`` (objects with at
    least one such view)."""
    imgs = np.asarray(images)
    lab = np.asarray(labels).reshape(-1)
    if imgs.ndim != 4 or len(imgs) != len(lab):
        raise InputError(f"images: expected (N, H, W, 3) with N = {len(lab)} labels, got "
                         f"{imgs.shape}")
    empty = ~(imgs.reshape(len(imgs), -1, imgs.shape[-1]).max(axis=1) > threshold).any(axis=1)
    per = {}
    for i in np.flatnonzero(empty):
        name = object_names[int(lab[i])]
        per[name] = per.get(name, 0) + 1
    return {"count": int(empty.sum()), "objects": per}

