"""Saved models: one documented, versioned file format for everything oac-drake learns.

A model file is a NumPy ``.npz`` archive (``np.savez_compressed``, read with
``allow_pickle=False``: no code is ever unpickled) holding plain arrays plus one entry
``header``, a JSON text::

    {"format": "oac-drake-model", "version": 1, "kind": "primitives3d",
     "units": {"X": "m", "phase": "rad", ...}, "frames": {"X": "O", ...},
     "created_by": {"command": "oac-drake birth ...", "oac_drake": "0.1.0", "time": "..."},
     "arrays": {"X": {"shape": [N, 3], "dtype": "float64"}, ...},
     "meta": {...kind-specific parameters...}}

Kinds (docs/formats.md lists every array):

``primitives3d``
    :class:`~oac_drake.perception.types.Primitives3D` (an object model born in frame O, or a
    scene in W): ``X``, ``direction``, ``phase``, ``color`` (N, 3, 3: left, middle, right RGB),
    ``confidence``, ``length``; the frame in ``frames``.
``view_memory``
    the CCH + GNG view memory of paper D (:class:`~oac_drake.memory.view_memory.ViewMemory`):
    keyframes, edges, counts b_{i,x}, object names, the CCH quantiser.
``nim_memory``
    NIM-CLASS / NIM-CLASS^TD stored samples (:class:`~oac_drake.memory.nim_class.NimMemory`)
    with the front-end parameters needed to look at a new image and the class names.
``pose_model``
    a fitted hierarchical pose model of paper A
    (:class:`~oac_drake.pose.model.HierarchicalModel`): features with their particle densities,
    compatibility potentials, message bandwidths, the appearance codebook and the reference
    instantiation, so a loaded model gives the same estimate as the fitted one without
    re-fitting.
``object_views``
    what one object of the object memory (:mod:`oac_drake.cognition.knowledge`) learned from its
    views: ``view_images`` (its masked views, paper D), ``study_images`` (NIM study images, paper
    B), and its MVBB leaf boxes in O as ``box_centers``, ``box_rotations``, ``box_extents``
    (paper C).
``grasp_density``
    the grasp density of one object (:class:`~oac_drake.cognition.grasp_density.GraspDensity`,
    Detry et al. 2011): the tried grasps X_OG (``positions`` m, ``quaternions`` w x y z, in O),
    their ``successes``, importance ``weights``, ``ega_types``, ``openings`` (m), the hypothesis
    particles (``hyp_*``); ``meta``: kernel bandwidths, prior, sampling parameters. Written and
    read by :func:`oac_drake.cognition.grasp_density.save_grasp_density` /
    ``load_grasp_density`` (the cognition layer sits above this module).

Reading checks the archive, the format name, the version (a newer file is refused with "upgrade
oac-drake"), the kind and every array the kind needs; each error is a
:class:`~oac_drake.errors.DataError` naming the file and what was expected.
"""

from __future__ import annotations

import datetime as _dt
import json
import sys
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from oac_drake import __version__
from oac_drake.errors import DataError, InputError
from oac_drake.jsonio import dumps

__all__ = ["FORMAT", "VERSION", "KINDS", "save_model", "read_model", "read_header",
           "save_primitives", "load_primitives", "save_view_memory", "load_view_memory",
           "save_nim_memory", "load_nim_memory", "NimModel", "save_pose_model",
           "load_pose_model", "load_any"]

FORMAT = "oac-drake-model"
VERSION = 1
KINDS = ("primitives3d", "view_memory", "nim_memory", "pose_model", "object_views",
         "grasp_density")


def _command_line() -> str:
    argv = sys.argv[:]
    if argv and argv[0].endswith(("cli.py", "__main__.py", "oac-drake")):
        argv = ["oac-drake"] + argv[1:]
    return " ".join(argv)


def save_model(path, kind: str, arrays: dict, meta: dict | None = None,
               units: dict | None = None, frames: dict | None = None,
               command: str | None = None) -> Path:
    """Write a model file (see the module docstring); returns its path (``.npz`` added if the
    name has no suffix)."""
    if kind not in KINDS:
        raise InputError(f"save_model: unknown kind {kind!r}; expected one of {', '.join(KINDS)}")
    p = Path(path)
    if p.suffix == "":
        p = p.with_suffix(".npz")
    arrs = {k: np.asarray(v) for k, v in arrays.items()}
    for k, a in arrs.items():
        if a.dtype == object:
            raise InputError(f"save_model: array {k!r} has dtype object (not storable without "
                             "pickle)")
    header = {"format": FORMAT, "version": VERSION, "kind": kind, "units": units or {},
              "frames": frames or {},
              "created_by": {"command": command if command is not None else _command_line(),
                             "oac_drake": __version__,
                             "time": _dt.datetime.now(_dt.timezone.utc).isoformat(
                                 timespec="seconds")},
              "arrays": {k: {"shape": list(a.shape), "dtype": str(a.dtype)}
                         for k, a in arrs.items()},
              "meta": meta or {}}
    if "header" in arrs:
        raise InputError("save_model: 'header' is reserved")
    p.parent.mkdir(parents=True, exist_ok=True)
    # write to the final name directly: np.savez_compressed would append .npz to other suffixes
    with open(p, "wb") as fh:
        np.savez_compressed(fh, header=np.array(dumps(header, indent=None)), **arrs)
    return p


def read_header(path) -> dict:
    """The JSON header of a model file (checked: format and version)."""
    return read_model(path, arrays=False)[0]


def read_model(path, kind: str | None = None, required=(), arrays: bool = True):
    """``(header, {name: array})`` of a model file, checked against ``kind`` and the
    ``required`` array names. Raises :class:`DataError` naming the file."""
    p = Path(path)
    if not p.exists():
        raise DataError(f"{p}: model file does not exist")
    if p.is_dir():
        raise DataError(f"{p}: is a directory, expected a model file (.npz)")
    if not zipfile.is_zipfile(p):
        raise DataError(f"{p}: not an oac-drake model file (expected a .npz archive with a "
                        f"'{FORMAT}' header; this file is not a zip archive)")
    try:
        with np.load(p, allow_pickle=False) as z:
            names = list(z.files)
            if "header" not in names:
                raise DataError(f"{p}: a .npz archive without an oac-drake header (arrays: "
                                f"{', '.join(names[:8])}); expected a '{FORMAT}' file")
            try:
                header = json.loads(str(z["header"]))
            except (ValueError, TypeError) as e:
                raise DataError(f"{p}: the header is not valid JSON ({e})") from None
            data = {k: z[k] for k in names if k != "header"} if arrays else {}
    except DataError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise DataError(f"{p}: corrupt model file ({type(e).__name__}: {e})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        got = header.get("format") if isinstance(header, dict) else type(header).__name__
        raise DataError(f"{p}: format {got!r}, expected {FORMAT!r}")
    ver = header.get("version")
    if not isinstance(ver, int):
        raise DataError(f"{p}: header has no integer 'version'")
    if ver > VERSION:
        raise DataError(f"{p}: {FORMAT} version {ver}; this oac-drake ({__version__}) reads "
                        f"version {VERSION} and older (upgrade oac-drake)")
    if kind is not None and header.get("kind") != kind:
        raise DataError(f"{p}: a {header.get('kind')!r} model, expected a {kind!r} model")
    if arrays:
        missing = [r for r in required if r not in data]
        if missing:
            raise DataError(f"{p}: {header.get('kind')} model is missing arrays "
                            f"{', '.join(missing)} (corrupt or written by another program)")
    return header, data


# ------------------------------------------------------------------------------------------------
# primitives
# ------------------------------------------------------------------------------------------------

_P3 = ("X", "direction", "phase", "color", "confidence", "length")


def save_primitives(path, P, command: str | None = None, meta: dict | None = None) -> Path:
    """Save :class:`Primitives3D` (e.g. a born object model in frame O) as a ``primitives3d``
    model file."""
    from oac_drake.perception.types import Primitives3D

    if not isinstance(P, Primitives3D):
        raise InputError(f"save_primitives: expected Primitives3D, got {type(P).__name__}")
    return save_model(path, "primitives3d", {f: getattr(P, f) for f in _P3}, meta,
                      units={"X": "m", "direction": "unit vector", "phase": "rad",
                             "color": "RGB in [0, 1]; [:, 0] left, [:, 1] middle, [:, 2] right",
                             "confidence": "[0, 1]", "length": "m"},
                      frames={"X": P.frame, "direction": P.frame, "frame": P.frame},
                      command=command)


def load_primitives(path):
    """Load :class:`Primitives3D` from a ``primitives3d`` model file, a PLY written by
    :func:`oac_drake.perception.io.save_primitives_ply`, or an older bare ``.npz``
    (:func:`oac_drake.perception.io.save_primitives_npz`)."""
    from oac_drake.perception.io import load_primitives_npz, load_primitives_ply
    from oac_drake.perception.types import Primitives3D

    p = Path(path)
    if p.suffix.lower() == ".ply":
        return load_primitives_ply(p)
    if p.is_file() and zipfile.is_zipfile(p):
        with np.load(p, allow_pickle=False) as z:
            legacy = "header" not in z.files and "kind" in z.files
        if legacy:
            P = load_primitives_npz(p)
            if not isinstance(P, Primitives3D):
                raise DataError(f"{p}: holds 2D primitives, expected 3D primitives")
            return P
    header, d = read_model(p, "primitives3d", _P3)
    frame = str(header.get("frames", {}).get("frame", "W"))
    try:
        return Primitives3D(*(d[f] for f in _P3), frame=frame)
    except InputError as e:
        raise DataError(f"{p}: {e}") from None


# ------------------------------------------------------------------------------------------------
# GNG view memory (paper D)
# ------------------------------------------------------------------------------------------------

def save_view_memory(path, mem, command: str | None = None) -> Path:
    """Save a trained :class:`~oac_drake.memory.view_memory.ViewMemory` (``view_memory``)."""
    from oac_drake.memory.view_memory import ViewMemory

    if not isinstance(mem, ViewMemory):
        raise InputError(f"save_view_memory: expected a ViewMemory, got {type(mem).__name__}")
    mem._require()
    arrays = {"nodes": mem.nodes, "edges": np.asarray(mem.edges, np.int64).reshape(-1, 2),
              "counts": np.asarray(mem.counts, np.int64),
              "object_names": np.array(mem.object_names, dtype=str)}
    if mem.cch.centers_ is not None:
        arrays.update(mem.cch.to_arrays())
    meta = {"gng": mem.gng.get_params(), "prune_empty": bool(mem.prune_empty),
            "objects": list(mem.object_names),
            "unknown_threshold": (None if mem.unknown_threshold is None
                                  else float(mem.unknown_threshold)),
            "unknown_rule": mem.unknown_rule}
    return save_model(path, "view_memory", arrays, meta,
                      units={"nodes": "CCH feature units (each channel block sums to "
                                      "feature_scale)", "counts": "views"},
                      frames={}, command=command)


def load_view_memory(path):
    """Load a :class:`~oac_drake.memory.view_memory.ViewMemory` (also reads the older
    ``ViewMemory.save`` layout of format 1 without a header)."""
    from oac_drake.memory.cch import CCHExtractor
    from oac_drake.memory.gng import GrowingNeuralGas
    from oac_drake.memory.view_memory import ViewMemory

    p = Path(path)
    if p.is_file() and zipfile.is_zipfile(p):
        with np.load(p, allow_pickle=False) as z:
            legacy = "header" not in z.files and "meta" in z.files
        if legacy:
            return ViewMemory._load_legacy(p)
    header, d = read_model(p, "view_memory", ("nodes", "edges", "counts", "object_names"))
    meta = header.get("meta", {})
    try:
        cch = CCHExtractor.from_arrays(d) if "cch_lut" in d else CCHExtractor()
        mem = ViewMemory(cch, GrowingNeuralGas(**meta.get("gng", {})),
                         bool(meta.get("prune_empty", True)))
    except (TypeError, KeyError) as e:
        raise DataError(f"{p}: view_memory meta/CCH arrays not understood ({e})") from None
    mem._restore_graph(d, str(p))
    thr = meta.get("unknown_threshold")       # absent in files written before the open set
    if thr is not None:
        if not isinstance(thr, (int, float)) or not thr >= 0:
            raise DataError(f"{p}: view_memory meta 'unknown_threshold' must be a number >= 0, "
                            f"got {thr!r}")
        mem.unknown_threshold = float(thr)
        mem.unknown_rule = meta.get("unknown_rule")
    return mem


# ------------------------------------------------------------------------------------------------
# NIM memory (paper B)
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class NimModel:
    """A loaded NIM memory with what is needed to classify a new image.

    Attributes:
        memory: the :class:`~oac_drake.memory.nim_class.NimMemory`.
        feature_params: the :class:`~oac_drake.memory.nim_features.FeatureParams` the stored
            samples were computed with (a new image must use the same).
        class_names: name of each class index.
        s: storage fixations per study image.
    """

    memory: object
    feature_params: object
    class_names: tuple
    s: int


_NIM = ("vectors", "labels", "xy", "pca_mean", "pca_components", "gists", "gist_labels",
        "gist_mean", "gist_components", "contours_xy", "contours_offsets")


def save_nim_memory(path, memory, feature_params, class_names=None, s: int | None = None,
                    command: str | None = None) -> Path:
    """Save a :class:`~oac_drake.memory.nim_class.NimMemory` with its front-end parameters and
    class names (``nim_memory``)."""
    from oac_drake.memory.nim_class import NimMemory
    from oac_drake.memory.nim_features import FeatureParams

    if not isinstance(memory, NimMemory):
        raise InputError(f"save_nim_memory: expected a NimMemory, got {type(memory).__name__}")
    if not isinstance(feature_params, FeatureParams):
        raise InputError("save_nim_memory: feature_params must be the FeatureParams the memory "
                         "was built with")
    names = [str(c) for c in (class_names if class_names is not None
                              else range(memory.n_classes))]
    if len(names) != memory.n_classes:
        raise InputError(f"save_nim_memory: {len(names)} class names for "
                         f"{memory.n_classes} classes")
    lens = [len(c) for c in memory.contours]
    arrays = {"vectors": memory.vectors, "labels": memory.labels, "xy": memory.xy,
              "pca_mean": memory.pca_mean, "pca_components": memory.pca_components,
              "gists": memory.gists, "gist_labels": memory.gist_labels,
              "gist_mean": memory.gist_mean, "gist_components": memory.gist_components,
              "contours_xy": (np.concatenate([np.asarray(c, float).reshape(-1, 2)
                                              for c in memory.contours])
                              if memory.contours else np.zeros((0, 2))),
              "contours_offsets": np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)}
    meta = {"n_classes": int(memory.n_classes), "sigma": float(memory.sigma),
            "rule": memory.rule, "inhibition_radius": float(memory.inhibition_radius),
            "min_spatial_distance": float(memory.min_spatial_distance),
            "feature_params": asdict(feature_params), "class_names": names,
            "s": None if s is None else int(s),
            "unknown_threshold": (None if memory.unknown_threshold is None
                                  else float(memory.unknown_threshold))}
    return save_model(path, "nim_memory", arrays, meta,
                      units={"xy": "pixels (u, v)", "contours_xy": "pixels (u, v)"},
                      frames={"xy": "image"}, command=command)


def load_nim_memory(path) -> NimModel:
    """Load a ``nim_memory`` file as a :class:`NimModel`."""
    from oac_drake.memory.nim_class import NimMemory
    from oac_drake.memory.nim_features import FeatureParams

    p = Path(path)
    header, d = read_model(p, "nim_memory", _NIM)
    meta = header.get("meta", {})
    try:
        fp = FeatureParams(**meta["feature_params"])
        off = np.asarray(d["contours_offsets"], np.int64)
        cxy = np.asarray(d["contours_xy"], float)
        contours = tuple(cxy[off[i]:off[i + 1]] for i in range(len(off) - 1))
        mem = NimMemory(vectors=d["vectors"], labels=np.asarray(d["labels"], np.int64),
                        xy=d["xy"], pca_mean=d["pca_mean"], pca_components=d["pca_components"],
                        gists=d["gists"], gist_labels=np.asarray(d["gist_labels"], np.int64),
                        gist_mean=d["gist_mean"], gist_components=d["gist_components"],
                        contours=contours, n_classes=int(meta["n_classes"]),
                        sigma=float(meta["sigma"]), rule=str(meta["rule"]),
                        inhibition_radius=float(meta["inhibition_radius"]),
                        min_spatial_distance=float(meta["min_spatial_distance"]),
                        unknown_threshold=(None if meta.get("unknown_threshold") is None
                                           else float(meta["unknown_threshold"])))
    except (KeyError, TypeError, ValueError, InputError) as e:
        raise DataError(f"{p}: nim_memory meta not understood ({type(e).__name__}: {e})") \
            from None
    if len(contours) != mem.n_classes:
        raise DataError(f"{p}: {len(contours)} contour sets for {mem.n_classes} classes")
    names = tuple(meta.get("class_names") or [str(i) for i in range(mem.n_classes)])
    return NimModel(mem, fp, names, meta.get("s"))


# ------------------------------------------------------------------------------------------------
# hierarchical pose model (paper A)
# ------------------------------------------------------------------------------------------------

_POSE_PARAMS = ("levels", "k", "n_particles", "n_relations", "bandwidth", "min_sigma",
                "min_rotation_deg", "n_iterations", "min_observations", "mode_radius",
                "refine_iterations", "final_down", "n_restarts", "seed")
_POSE = ("feat_level", "feat_label", "feat_children", "feat_sigma", "feat_kappa",
         "feat_strength", "feat_offsets", "feat_positions", "feat_quaternions",
         "pot_keys", "pot_sigma", "pot_kappa", "pot_offsets", "pot_rel_p", "pot_rel_q",
         "eb_keys", "eb_values", "refpose_keys", "refpose_values", "ref_p", "ref_q", "ref_c",
         "refmean_feature", "refmean_p", "refmean_q", "evmean_feature", "evmean_p",
         "evmean_q", "center")


def _ragged(items):
    offs = np.concatenate([[0], np.cumsum([len(a) for a in items])]).astype(np.int64)
    return offs


def _modes_arrays(mean_lists):
    """[(feature index, [(p, q), ...]) ...] → (feature (M,), p (M, 3), q (M, 4))."""
    f, ps, qs = [], [], []
    for i, modes in mean_lists:
        for pm, qm in modes:
            f.append(i)
            ps.append(np.asarray(pm, float))
            qs.append(np.asarray(qm, float))
    return (np.asarray(f, np.int64), np.asarray(ps, float).reshape(-1, 3),
            np.asarray(qs, float).reshape(-1, 4))


def save_pose_model(path, model, input_kind: str = "poses", command: str | None = None,
                    meta: dict | None = None) -> Path:
    """Save a fitted :class:`~oac_drake.pose.model.HierarchicalModel` (``pose_model``).

    ``input_kind`` says what a scene must be: ``"primitives3d"`` (3D primitives, turned into
    poses by :func:`oac_drake.pose.primitives.primitive_poses` and classed by the model's
    appearance codebook) or ``"poses"`` (positions, quaternions and class labels).
    """
    from oac_drake.pose.model import HierarchicalModel

    if not isinstance(model, HierarchicalModel):
        raise InputError(f"save_pose_model: expected a HierarchicalModel, got "
                         f"{type(model).__name__}")
    model._check_fitted()
    if input_kind not in ("primitives3d", "poses"):
        raise InputError("save_pose_model: input_kind must be 'primitives3d' or 'poses'")
    F = model.features
    ch = np.full((len(F), 2), -1, np.int64)
    for f in F:
        if f.children:
            ch[f.index] = f.children
    pkeys = sorted(model.potentials)
    pots = [model.potentials[k] for k in pkeys]
    ekeys = sorted(model.edge_bandwidth)
    rkeys = sorted(model.reference_poses)
    ref = model.reference
    rm = _modes_arrays([(i, m) for i, m in enumerate(ref.means) if m is not None])
    em = _modes_arrays(sorted(ref.evidence_means.items()))
    rp, rq, rc = model._ref_obs
    arrays = {
        "feat_level": np.array([f.level for f in F], np.int64),
        "feat_label": np.array([-1 if f.label is None else f.label for f in F], np.int64),
        "feat_children": ch,
        "feat_sigma": np.array([f.sigma for f in F]), "feat_kappa": np.array([f.kappa for f in F]),
        "feat_strength": np.array([f.strength for f in F]),
        "feat_offsets": _ragged([f.positions for f in F]),
        "feat_positions": np.concatenate([f.positions for f in F]),
        "feat_quaternions": np.concatenate([f.quaternions for f in F]),
        "pot_keys": np.array(pkeys, np.int64).reshape(-1, 2),
        "pot_sigma": np.array([q.sigma for q in pots]),
        "pot_kappa": np.array([q.kappa for q in pots]),
        "pot_offsets": _ragged([q.rel_p for q in pots]),
        "pot_rel_p": (np.concatenate([q.rel_p for q in pots]) if pots else np.zeros((0, 3))),
        "pot_rel_q": (np.concatenate([q.rel_q for q in pots]) if pots else np.zeros((0, 4))),
        "eb_keys": np.array(ekeys, np.int64).reshape(-1, 2),
        "eb_values": np.array([model.edge_bandwidth[k] for k in ekeys], float).reshape(-1, 2),
        "refpose_keys": np.array(rkeys, np.int64),
        "refpose_values": np.array([model.reference_poses[k] for k in rkeys]).reshape(-1, 4, 4),
        "ref_p": rp, "ref_q": rq, "ref_c": np.asarray(rc, np.int64),
        "refmean_feature": rm[0], "refmean_p": rm[1], "refmean_q": rm[2],
        "evmean_feature": em[0], "evmean_p": em[1], "evmean_q": em[2],
        "center": np.asarray(model.center, float),
    }
    if model.codebook is not None:
        arrays.update({"codebook_centers": model.codebook.centers,
                       "codebook_mean": model.codebook.mean,
                       "codebook_scale": model.codebook.scale})
    m = {"params": {k: getattr(model, k) for k in _POSE_PARAMS}, "size": float(model.size),
         "built_levels": int(model.built_levels), "input": input_kind,
         "ref_min_ess": float(ref.min_ess) if np.isfinite(ref.min_ess) else None}
    m.update(meta or {})
    return save_model(path, "pose_model", arrays, m,
                      units={"feat_positions": "m (or the reference scene's unit)",
                             "feat_quaternions": "unit quaternion (w, x, y, z)"},
                      frames={"reference": (meta or {}).get("frame", "reference scene")},
                      command=command)


def load_pose_model(path):
    """Load a ``pose_model`` file as a ready :class:`~oac_drake.pose.model.HierarchicalModel`
    (``model.input_kind`` tells whether scenes are 3D primitives or poses + classes)."""
    from oac_drake.pose.codebook import AppearanceCodebook
    from oac_drake.pose.model import Feature, HierarchicalModel, Instantiation, Potential

    p = Path(path)
    header, d = read_model(p, "pose_model", _POSE)
    meta = header.get("meta", {})
    try:
        model = HierarchicalModel(**meta["params"])
        model.size = float(meta["size"])
        model.built_levels = int(meta["built_levels"])
        model.center = np.asarray(d["center"], float)
        off = d["feat_offsets"]
        feats = []
        for i in range(len(d["feat_level"])):
            ch = tuple(int(c) for c in d["feat_children"][i] if c >= 0)
            lab = int(d["feat_label"][i])
            feats.append(Feature(i, int(d["feat_level"][i]), ch, [], None if lab < 0 else lab,
                                 d["feat_positions"][off[i]:off[i + 1]],
                                 d["feat_quaternions"][off[i]:off[i + 1]],
                                 float(d["feat_sigma"][i]), float(d["feat_kappa"][i]),
                                 float(d["feat_strength"][i])))
        for f in feats:
            for c in f.children:
                feats[c].parents.append(f.index)
        model.features = feats
        po = d["pot_offsets"]
        model.potentials = {}
        for k, (a, b) in enumerate(d["pot_keys"]):
            model.potentials[(int(a), int(b))] = Potential(
                int(a), int(b), d["pot_rel_p"][po[k]:po[k + 1]], d["pot_rel_q"][po[k]:po[k + 1]],
                float(d["pot_sigma"][k]), float(d["pot_kappa"][k]))
        model.edge_bandwidth = {(int(a), int(b)): (float(v[0]), float(v[1]))
                                for (a, b), v in zip(d["eb_keys"], d["eb_values"])}
        model.reference_poses = {int(k): np.asarray(v, float)
                                 for k, v in zip(d["refpose_keys"], d["refpose_values"])}
        model._ref_obs = (np.asarray(d["ref_p"], float), np.asarray(d["ref_q"], float),
                          np.asarray(d["ref_c"], int))
        means = [None] * len(feats)
        for i, pm, qm in zip(d["refmean_feature"], d["refmean_p"], d["refmean_q"]):
            means[int(i)] = (means[int(i)] or []) + [(pm, qm)]
        ev_means: dict = {}
        for i, pm, qm in zip(d["evmean_feature"], d["evmean_p"], d["evmean_q"]):
            ev_means.setdefault(int(i), []).append((pm, qm))
        ess = meta.get("ref_min_ess")
        model.reference = Instantiation([None] * len(feats), means, {}, ev_means, {},
                                        float("nan") if ess is None else float(ess))
        if "codebook_centers" in d:
            model.codebook = AppearanceCodebook(d["codebook_centers"], d["codebook_mean"],
                                                d["codebook_scale"])
        else:
            model.codebook = None
    except (KeyError, TypeError, ValueError, IndexError, InputError) as e:
        raise DataError(f"{p}: pose_model arrays/meta not understood ({type(e).__name__}: "
                        f"{e})") from None
    model.input_kind = str(meta.get("input", "poses"))
    model.reference_frame = str(meta.get("frame", "reference scene"))
    return model


def load_any(path):
    """Load whatever model ``path`` holds: returns ``(kind, object)``."""
    p = Path(path)
    if p.suffix.lower() == ".ply":
        return "primitives3d", load_primitives(p)
    kind = read_header(p).get("kind")
    loader = {"primitives3d": load_primitives, "view_memory": load_view_memory,
              "nim_memory": load_nim_memory, "pose_model": load_pose_model}.get(kind)
    if loader is None:
        raise DataError(f"{p}: unknown model kind {kind!r}; expected one of {', '.join(KINDS)}")
    return kind, loader(p)
