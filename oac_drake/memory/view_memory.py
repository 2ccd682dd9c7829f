"""The view memory of paper D: CCH features → GNG keyframes → labels and activations.

* Labelling (§II-D). With r nodes (keyframes) w_1..w_r and s objects with views f_{x,v}:
  b_{i,x} = |{f_{x,v} : i = argmin_u ‖w_u − f_{x,v}‖²}|  (Eq. 3) — how many views of object x
  have node i as nearest node; the label list L_i holds every x with b_{i,x} > 0 (Eq. 4) and the
  activations are a_{i,x} = b_{i,x} / Σ_x b_{i,x} (Eq. 5), appended to A_i for b_{i,x} > 0
  (Eq. 6), so Σ_x a_{i,x} = 1 (Eq. 7). Nodes that are nearest to no training view carry no
  label; they are dropped from the stored memory (``prune_empty``), so every stored keyframe
  has activations summing to 1.
* Classification (§II-E). A perceived view f goes to its nearest keyframe i (Eq. 8); the
  candidates are L_i with their activations A_i (one label: the object is identified uniquely).
* **Open set (not in the paper).** Eq. 8 always names some object, however far the view is from
  every keyframe (a whole table scene was "duck 1.00" at a squared distance of 13738 where real
  views lie at ~5). :meth:`ViewMemory.calibrate_unknown` sets ``unknown_threshold`` from the
  memory's own training views, by this rule: the views of every object, in their given order
  (for a turning object: by angle), are cut into ``folds`` contiguous runs; for fold j a GNG with
  the same parameters is trained and labelled on the other runs, and each held-out view's
  squared distance to the nearest keyframe carrying *its own* object's label is measured
  (a held-out view has no copy of itself in the network); the threshold is ``margin`` × the
  ``quantile`` of these distances (defaults: 5 folds, 0.95, × 4.5: the margin set on the
  development seed of ``oac-drake bench recognition``, where a rendered table view of a known
  object lies up to ~3 × farther from its in-hand keyframes than a held-out in-hand view, since
  the CCH of a flat-shaded face changes abruptly with the viewpoint; so the GNG rejects what is
  far from everything — a whole scene, another colour — and NIM-CLASS^TD the finer
  differences). A view farther than the threshold from every
  keyframe is **unknown** (:attr:`Candidates.known` is False). Objects with a single view give
  no held-out distance; with no held-out distance at all, the training views' own distances
  are used. :meth:`fit` and :meth:`fit_features` calibrate unless told not to.
  :attr:`Candidates.object_sq_distances` holds, per object, the squared distance to its nearest
  labelled keyframe (what :func:`oac_drake.cognition.recognition.decide` weighs).

The memory is saved as an oac-drake model file (:mod:`oac_drake.modelio`, kind ``view_memory``:
``.npz`` of plain arrays + a JSON header, loaded with ``allow_pickle=False``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.errors import DataError, InputError
from oac_drake.memory.cch import CCHExtractor
from oac_drake.memory.gng import GrowingNeuralGas

FORMAT_VERSION = 1


@dataclass(frozen=True)
class Candidates:
    """Result of classifying one view: the nearest keyframe and its labels/activations."""

    node: int
    labels: np.ndarray        # (k,) object indices, by decreasing activation
    objects: tuple            # (k,) object names
    activations: np.ndarray   # (k,) a_{i,x}, summing to 1
    sq_distance: float        # ‖w_i − f‖²
    #: (s,) per object of the memory: squared distance to its nearest labelled keyframe
    object_sq_distances: np.ndarray | None = None
    object_names: tuple = ()  # (s,) the memory's objects, aligned with object_sq_distances
    threshold: float | None = None   # the memory's unknown threshold (None: not calibrated)

    @property
    def unique(self) -> bool:
        return len(self.labels) == 1

    @property
    def known(self) -> bool | None:
        """True when the view lies within the memory's unknown threshold of a keyframe, False
        when it is farther (unknown), None when the memory has no calibrated threshold."""
        if self.threshold is None or not np.isfinite(self.sq_distance):
            return None if self.threshold is None else False
        return bool(self.sq_distance <= self.threshold)

    def object_sq_distance(self, name: str) -> float:
        """Squared distance of the view to the nearest keyframe labelled ``name`` (inf if the
        memory has no such object or no per-object distances)."""
        if self.object_sq_distances is None or name not in self.object_names:
            return float("inf")
        return float(self.object_sq_distances[self.object_names.index(name)])

    @property
    def best(self) -> str:
        return self.objects[0]


class ViewMemory:
    """Appearance memory of keyframes shared between objects (paper D).

    Args:
        cch: the feature extractor (default: 80 clusters per channel, paper scale).
        gng: the growing neural gas (default: the paper's parameters).
        prune_empty: drop nodes that are nearest to no training view.
    """

    #: defaults of the unknown rule (module docstring)
    UNKNOWN_FOLDS, UNKNOWN_QUANTILE, UNKNOWN_MARGIN = 5, 0.95, 4.5

    def __init__(self, cch: CCHExtractor | None = None, gng: GrowingNeuralGas | None = None,
                 prune_empty: bool = True):
        self.cch = cch if cch is not None else CCHExtractor()
        self.gng = gng if gng is not None else GrowingNeuralGas()
        self.prune_empty = prune_empty
        self.nodes: np.ndarray | None = None     # (r, D) keyframes
        self.edges: np.ndarray | None = None     # (m, 2)
        self.counts: np.ndarray | None = None    # (r, s) b_{i,x}
        self.object_names: list[str] = []
        self.unknown_threshold: float | None = None   # squared distance (module docstring)
        self.unknown_rule: dict | None = None         # how it was set

    # -- training -----------------------------------------------------------------------------
    @staticmethod
    def _check_labels(labels, n: int, object_names) -> tuple[np.ndarray, list[str]]:
        y = np.asarray(labels)
        if y.shape != (n,):
            raise InputError(f"labels: expected {n} labels (one per view), got shape {y.shape}")
        if object_names is None:
            if y.dtype.kind in "US" or y.dtype == object:
                names = sorted({str(v) for v in y})
                lookup = {nm: k for k, nm in enumerate(names)}
                return np.array([lookup[str(v)] for v in y], int), names
            if not np.issubdtype(y.dtype, np.integer):
                raise InputError(f"labels: expected integer class indices or names, got "
                                 f"dtype {y.dtype}")
            names = [str(k) for k in range(int(y.max()) + 1)]
            return y.astype(int), names
        names = [str(v) for v in object_names]
        if y.dtype.kind in "US" or y.dtype == object:
            lookup = {nm: k for k, nm in enumerate(names)}
            bad = sorted({str(v) for v in y} - set(lookup))
            if bad:
                raise InputError(f"labels: {bad} not in object_names {names}")
            return np.array([lookup[str(v)] for v in y], int), names
        y = y.astype(int)
        if y.min() < 0 or y.max() >= len(names):
            raise InputError(f"labels: class indices must lie in 0..{len(names) - 1}")
        return y, names

    def fit(self, images, labels, object_names=None, calibrate: bool = True) -> "ViewMemory":
        """Learn the CCH quantisation, train the GNG on the CCHs and label its nodes; with
        ``calibrate`` also set the unknown threshold (:meth:`calibrate_unknown`)."""
        F = self.cch.fit_transform(images)
        return self.fit_features(F, labels, object_names, calibrate=calibrate)

    def fit_features(self, features, labels, object_names=None,
                     calibrate: bool = True) -> "ViewMemory":
        """Train the GNG on given feature vectors (rows) and label the nodes (Eqs. 3–7); with
        ``calibrate`` also set the unknown threshold (:meth:`calibrate_unknown`, defaults)."""
        F = np.asarray(features, float)
        if F.ndim != 2 or F.shape[0] == 0:
            raise InputError(f"features: expected a non-empty (n_views, n_features) array, got "
                             f"shape {F.shape}")
        y, names = self._check_labels(labels, F.shape[0], object_names)
        self.gng.fit(F)
        self.nodes = self.gng.nodes_.copy()
        self.edges = self.gng.edges_.copy()
        self.object_names = names
        self.label(F, y)
        self.unknown_threshold, self.unknown_rule = None, None
        if calibrate:
            self.calibrate_unknown(F, y)
        return self

    def calibrate_unknown(self, features, labels, folds: int | None = None,
                          quantile: float | None = None, margin: float | None = None) -> float:
        """Set (and return) ``unknown_threshold`` from held-out views of the training set (the
        rule of the module docstring: ``folds`` contiguous runs per object, a GNG trained on
        the other runs, ``margin`` × the ``quantile`` of the held-out squared distances to
        the nearest keyframe of the view's own object)."""
        self._require()
        folds = self.UNKNOWN_FOLDS if folds is None else int(folds)
        quantile = self.UNKNOWN_QUANTILE if quantile is None else float(quantile)
        margin = self.UNKNOWN_MARGIN if margin is None else float(margin)
        if folds < 2:
            raise InputError(f"folds: expected >= 2, got {folds}")
        if not 0.0 < quantile <= 1.0:
            raise InputError(f"quantile: expected in (0, 1], got {quantile}")
        if not margin > 0:
            raise InputError(f"margin: expected > 0, got {margin}")
        F = np.asarray(features, float)
        y, _ = self._check_labels(labels, F.shape[0], self.object_names)
        fold_of = np.full(len(y), -1)
        for c in np.unique(y):
            idx = np.flatnonzero(y == c)
            if len(idx) < 2:
                continue                          # one view: nothing to hold out
            for j, part in enumerate(np.array_split(idx, min(folds, len(idx)))):
                fold_of[part] = j
        held = []
        for j in range(folds):
            te = fold_of == j
            if not te.any() or te.all():
                continue
            m = ViewMemory(self.cch, GrowingNeuralGas(**self.gng.get_params()), True)
            try:
                m.fit_features(F[~te], y[~te], self.object_names, calibrate=False)
            except InputError:
                continue                          # too few training views in this fold
            d = m.object_sq_distances(F[te])
            held.append(d[np.arange(te.sum()), y[te]])
        d_held = np.concatenate(held) if held else np.zeros(0)
        d_held = d_held[np.isfinite(d_held)]
        source = "held-out"
        if d_held.size == 0:                      # no held-out view: the training views' own
            d_held = self.object_sq_distances(F)[np.arange(len(y)), y]
            source = "training"
        self.unknown_threshold = float(margin * np.quantile(d_held, quantile))
        self.unknown_rule = {"folds": folds, "quantile": quantile, "margin": margin,
                             "distances": source, "n": int(d_held.size)}
        return self.unknown_threshold

    def label(self, features, y) -> None:
        """Eq. 3: b_{i,x} counts; prunes unlabelled nodes if ``prune_empty``."""
        F = np.asarray(features, float)
        y = np.asarray(y, int)
        near = self._nearest(F)[0]
        B = np.zeros((self.nodes.shape[0], len(self.object_names)), np.int64)
        np.add.at(B, (near, y), 1)
        if self.prune_empty:
            keep = B.sum(1) > 0
            remap = -np.ones(len(keep), int)
            remap[keep] = np.arange(keep.sum())
            e = remap[self.edges] if len(self.edges) else self.edges.reshape(0, 2)
            self.edges = e[(e >= 0).all(1)] if len(e) else e
            self.nodes = self.nodes[keep]
            B = B[keep]
        self.counts = B

    # -- queries ------------------------------------------------------------------------------
    def _require(self):
        if self.nodes is None:
            raise InputError("ViewMemory: empty; fit it or load one first")

    def _nearest(self, F: np.ndarray):
        F = np.atleast_2d(np.asarray(F, float))
        if F.shape[1] != self.nodes.shape[1]:
            raise InputError(f"features: expected {self.nodes.shape[1]} dimensions, got "
                             f"{F.shape[1]}")
        if not np.isfinite(F).all():
            raise InputError("features: contain NaN or infinite values")
        d2 = (np.einsum("ij,ij->i", F, F)[:, None] - 2 * F @ self.nodes.T
              + np.einsum("ij,ij->i", self.nodes, self.nodes)[None, :]).clip(min=0)
        i = np.argmin(d2, 1)
        return i, d2[np.arange(len(i)), i]

    def object_sq_distances(self, features) -> np.ndarray:
        """(n, s): for each feature row and each object x, the squared distance to the nearest
        keyframe carrying x's label (b_{i,x} > 0); inf for an object with no keyframe."""
        self._require()
        F = np.atleast_2d(np.asarray(features, float))
        if F.shape[1] != self.nodes.shape[1]:
            raise InputError(f"features: expected {self.nodes.shape[1]} dimensions, got "
                             f"{F.shape[1]}")
        d2 = (np.einsum("ij,ij->i", F, F)[:, None] - 2 * F @ self.nodes.T
              + np.einsum("ij,ij->i", self.nodes, self.nodes)[None, :]).clip(min=0)
        has = (self.counts > 0).T                                  # (s, r)
        out = np.where(has[None, :, :], d2[:, None, :], np.inf).min(axis=2)
        return out

    @property
    def n_nodes(self) -> int:
        self._require()
        return int(self.nodes.shape[0])

    @property
    def activations(self) -> np.ndarray:
        """(r, s) a_{i,x} (Eq. 5); each row sums to 1 (Eq. 7) for a labelled node."""
        self._require()
        tot = self.counts.sum(1, keepdims=True)
        return np.divide(self.counts, tot, out=np.zeros(self.counts.shape), where=tot > 0)

    def label_list(self, i: int) -> list[str]:
        """L_i: names of the objects with views at node ``i`` (Eq. 4), in class order."""
        self._require()
        return [self.object_names[x] for x in np.flatnonzero(self.counts[i])]

    def activation_list(self, i: int) -> np.ndarray:
        """A_i: activations of the labels of node ``i`` (Eq. 6), aligned with label_list(i)."""
        a = self.activations[i]
        return a[a > 0]

    def _candidates(self, i: int, d2: float, per_object: np.ndarray | None = None
                    ) -> Candidates:
        a = self.activations[i]
        lab = np.flatnonzero(a > 0)
        lab = lab[np.argsort(-a[lab], kind="stable")]
        return Candidates(int(i), lab, tuple(self.object_names[x] for x in lab), a[lab],
                          float(d2), per_object, tuple(self.object_names),
                          self.unknown_threshold)

    def classify_features(self, f) -> Candidates:
        """Eq. 8 for one feature vector (with the per-object distances and the threshold)."""
        self._require()
        i, d2 = self._nearest(f)
        return self._candidates(int(i[0]), float(d2[0]), self.object_sq_distances(f)[0])

    def classify(self, image) -> Candidates:
        """Candidates for one RGB view (CCH → nearest keyframe)."""
        self._require()
        return self.classify_features(self.cch.transform_one(np.asarray(image)))

    def classify_many(self, features) -> list[Candidates]:
        self._require()
        i, d2 = self._nearest(features)
        per = self.object_sq_distances(features)
        return [self._candidates(int(a), float(b), p) for a, b, p in zip(i, d2, per)]

    def statistics(self, features, labels) -> dict:
        """The paper's measures over a set of views (usually the training views).

        nodes, mean_labels_per_node (L̄), mean_nodes_per_object (Ī), mean_labels_per_view
        (candidates per view), unique_fraction, candidates_histogram (fraction of views with
        k = 1, 2, ... candidates: Fig. 6), fraction_2_3, and accuracy = fraction of views whose
        true object is among the candidates.
        """
        self._require()
        F = np.asarray(features, float)
        y, _ = self._check_labels(labels, F.shape[0], self.object_names)
        near, _ = self._nearest(F)
        L = (self.counts > 0).sum(1)
        per_view = L[near]
        hist = np.bincount(per_view, minlength=len(self.object_names) + 1)[1:] / len(per_view)
        present = self.counts > 0
        objs = np.unique(y)
        return {
            "nodes": self.n_nodes,
            "mean_labels_per_node": float(L.mean()),
            "mean_nodes_per_object": float(present[:, objs].sum(0).mean()),
            "mean_labels_per_view": float(per_view.mean()),
            "unique_fraction": float((per_view == 1).mean()),
            "fraction_2_3": float(((per_view == 2) | (per_view == 3)).mean()),
            "candidates_histogram": [float(v) for v in hist],
            "accuracy": float(present[near, y].mean()),
        }

    def keyframe_views(self, features, labels, threshold: float = 0.2) -> list[tuple]:
        """Fig. 4: for each node i and object x in L_i with a_{i,x} > threshold, the index of
        x's training view nearest to w_i. Returns [(node, object index, view index, a_{i,x})]."""
        self._require()
        F = np.asarray(features, float)
        y, _ = self._check_labels(labels, F.shape[0], self.object_names)
        A = self.activations
        out = []
        for i in range(self.n_nodes):
            for x in np.flatnonzero(A[i] > threshold):
                idx = np.flatnonzero(y == x)
                if idx.size:
                    d = ((F[idx] - self.nodes[i]) ** 2).sum(1)
                    out.append((i, int(x), int(idx[np.argmin(d)]), float(A[i, x])))
        return out

    # -- persistence --------------------------------------------------------------------------
    def _save_legacy(self, path: str | Path) -> Path:
        """The headerless format-1 layout (kept so tests can check old files still load)."""
        self._require()
        p = Path(path)
        if p.suffix != ".npz":
            p = p.with_suffix(p.suffix + ".npz") if p.suffix else p.with_suffix(".npz")
        meta = {"format": FORMAT_VERSION, "gng": self.gng.get_params(),
                "prune_empty": self.prune_empty}
        arrays = {"nodes": self.nodes, "edges": np.asarray(self.edges, np.int64).reshape(-1, 2),
                  "counts": self.counts, "object_names": np.array(self.object_names, dtype=str),
                  "meta": np.array(json.dumps(meta))}
        if self.cch.centers_ is not None:
            arrays.update(self.cch.to_arrays())
        p.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(p, **arrays)
        return p

    @classmethod
    def _load_legacy(cls, path: str | Path) -> "ViewMemory":
        p = Path(path)
        if not p.is_file():
            raise DataError(f"view memory '{p}' does not exist")
        try:
            with np.load(p, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            raise DataError(f"view memory '{p}': not a readable .npz ({e})") from None
        need = {"nodes", "edges", "counts", "object_names", "meta"}
        if not need <= set(data):
            raise DataError(f"view memory '{p}': missing arrays {sorted(need - set(data))}")
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT_VERSION:
            raise DataError(f"view memory '{p}': format {meta.get('format')}, expected "
                            f"{FORMAT_VERSION}")
        cch = CCHExtractor.from_arrays(data) if "cch_lut" in data else CCHExtractor()
        mem = cls(cch, GrowingNeuralGas(**meta["gng"]), bool(meta["prune_empty"]))
        return mem._restore_graph(data, f"view memory '{p}'")

    def _restore_graph(self, data, where: str) -> "ViewMemory":
        """Set the learned graph (nodes, edges, per-node object counts, object names) from the
        arrays of a saved memory, checking that they fit together (``where`` names the file in
        the error)."""
        self.nodes = np.asarray(data["nodes"], float)
        self.edges = np.asarray(data["edges"], int).reshape(-1, 2)
        self.counts = np.asarray(data["counts"], np.int64)
        self.object_names = [str(s) for s in data["object_names"]]
        if self.counts.shape != (self.nodes.shape[0], len(self.object_names)):
            raise DataError(f"{where}: counts shape {self.counts.shape} does not match "
                            f"{self.nodes.shape[0]} nodes × {len(self.object_names)} objects")
        return self
