"""Writing and reading primitives: 2D overlays on images (PNG-ready arrays), 3D primitives as
PLY (every attribute, loads back; or segments for viewing) and as ``.npz``.

The documented, versioned model format (npz + JSON header) is :mod:`oac_drake.modelio`
(``save_primitives``/``load_primitives``); :func:`save_primitives_npz` is the older bare layout,
still read by :func:`oac_drake.modelio.load_primitives`.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from oac_drake.errors import InputError
from oac_drake.perception.types import Primitives2D, Primitives3D

__all__ = ["draw_primitives_2d", "save_primitives_ply", "load_primitives_ply",
           "save_primitives_npz", "load_primitives_npz", "PLY_PROPERTIES"]


def draw_primitives_2d(image_rgb: np.ndarray, P: Primitives2D, scale: int = 2,
                       highlight=None) -> np.ndarray:
    """Overlay of 2D primitives (like paper E Fig. 1b–c) on an upscaled copy of the image.

    Each primitive is a segment of length ρ along θ drawn as two thin strokes in its left and
    right colours (offset along the normal n), with a centre dot: white, or green/red where
    ``highlight`` (N,) bool is True/False (e.g. "matched in 3D").
    """
    img = np.asarray(image_rgb)
    if img.ndim != 3 or img.shape[2] < 3:
        raise InputError(f"draw_primitives_2d: expected an (H, W, 3) image, got {img.shape}")
    s = int(scale)
    out = cv2.resize(np.ascontiguousarray(img[:, :, :3]), None, fx=s, fy=s,
                     interpolation=cv2.INTER_NEAREST)
    out = (0.6 * out).astype(np.uint8)     # dim the image so the primitives stand out
    if len(P) == 0:
        return out
    c = (P.x + 0.5) * s - 0.5
    t = np.stack([np.cos(P.theta), np.sin(P.theta)], axis=1)
    n = np.stack([-np.sin(P.theta), np.cos(P.theta)], axis=1)
    h = 0.5 * P.size[:, None] * s
    col = np.clip(np.round(P.color * 255), 0, 255).astype(int)
    sh = 1 << 4
    for k in range(len(P)):
        for side, sign in ((0, -1.0), (2, 1.0)):
            a = c[k] - h[k] * t[k] + sign * 0.9 * s * n[k]
            b = c[k] + h[k] * t[k] + sign * 0.9 * s * n[k]
            cv2.line(out, tuple(np.round(a * sh).astype(int)), tuple(np.round(b * sh).astype(int)),
                     tuple(int(v) for v in col[k, side]), max(1, s), cv2.LINE_AA, shift=4)
        dot = (255, 255, 255)
        if highlight is not None:
            dot = (60, 255, 60) if highlight[k] else (255, 60, 60)
        cv2.circle(out, tuple(np.round(c[k] * sh).astype(int)), int(0.5 * s * sh), dot, -1,
                   cv2.LINE_AA, shift=4)
    return out


#: vertex properties of a primitives PLY, in file order, with their PLY types; the contour
#: direction Θ (the edge tangent) is stored as the custom properties ``tx ty tz``, not as
#: ``nx ny nz``: viewers (Open3D, MeshLab, CloudCompare) take ``n*`` for surface normals
PLY_PROPERTIES = (
    ("x", "double"), ("y", "double"), ("z", "double"),
    ("tx", "double"), ("ty", "double"), ("tz", "double"),
    ("red", "uchar"), ("green", "uchar"), ("blue", "uchar"),
    ("left_r", "float"), ("left_g", "float"), ("left_b", "float"),
    ("middle_r", "float"), ("middle_g", "float"), ("middle_b", "float"),
    ("right_r", "float"), ("right_g", "float"), ("right_b", "float"),
    ("phase", "float"), ("confidence", "float"), ("length", "float"),
)
_PLY_NP = {"uchar": "u1", "float": "f4", "double": "f8", "int": "i4"}
#: format comment of a primitives PLY: version 2 stores the direction in ``tx ty tz``; files of
#: version 1 (``oac-drake primitives3d 1``) had it in ``nx ny nz`` and still load
PLY_COMMENT = "oac-drake primitives3d 2"
_PLY_COMMENT_V1 = "oac-drake primitives3d 1"


def save_primitives_ply(path, P: Primitives3D, binary: bool = True, segments: bool = False,
                        half_length: float | None = None) -> Path:
    """Write 3D primitives as a PLY file that keeps every attribute and loads back.

    One vertex per primitive with the properties :data:`PLY_PROPERTIES`: position ``x y z`` (m),
    the contour direction Θ (the edge tangent, a unit vector) as the custom properties
    ``tx ty tz`` — there are no ``nx ny nz``: a primitive has no surface normal, and viewers
    would shade it with a fake one —, the middle colour as ``red green blue`` (uchar, what
    viewers show), the left/middle/right colours as floats in [0, 1], the phase Ω (rad), the
    confidence and the length (m). Header comments give the format (``oac-drake primitives3d
    2``), the frame and the units. ``binary=False`` writes ASCII (17 significant digits, so it
    also loads back exactly). Written with :mod:`plyfile` (:mod:`oac_drake.plyio`); read it
    with :func:`load_primitives_ply`.

    ``segments=True`` instead writes the viewing layout: two vertices per primitive (the ends of
    a segment along Θ of the primitive's length, at least ``half_length``/2 mm) joined by an
    ``edge`` element, coloured by the middle colour, with ``confidence`` and ``phase`` — for
    looking at contours; it does not load back.
    """
    from oac_drake.plyio import write_ply

    if not isinstance(P, Primitives3D):
        raise InputError(f"save_primitives_ply: expected Primitives3D, got {type(P).__name__}")
    if segments:
        return _save_segments_ply(path, P, half_length)
    rgb8 = np.clip(np.round(P.color[:, 1] * 255), 0, 255).astype(np.uint8)
    cols = [P.X[:, 0], P.X[:, 1], P.X[:, 2], P.direction[:, 0], P.direction[:, 1],
            P.direction[:, 2], rgb8[:, 0], rgb8[:, 1], rgb8[:, 2],
            *[P.color[:, side, c] for side in range(3) for c in range(3)],
            P.phase, P.confidence, P.length]
    comments = [PLY_COMMENT, f"frame {P.frame}",
                "units: metres (x y z length), radians (phase); colours in [0, 1]",
                "tx ty tz: contour direction (edge tangent, unit vector); no surface normal"]
    return write_ply(path, [(name, _PLY_NP[t], col) for (name, t), col in
                            zip(PLY_PROPERTIES, cols)], comments=comments, binary=binary)


def _save_segments_ply(path, P: Primitives3D, half_length: float | None) -> Path:
    from oac_drake.plyio import write_ply

    n = len(P)
    h = (np.maximum(0.5 * P.length, 0.002) if half_length is None
         else np.full(n, float(half_length)))
    ends = np.empty((2 * n, 3))
    ends[0::2] = P.X - h[:, None] * P.direction
    ends[1::2] = P.X + h[:, None] * P.direction
    col = np.repeat(np.clip(np.round(P.color[:, 1] * 255), 0, 255).astype(np.uint8), 2, axis=0)
    verts = [("x", "f4", ends[:, 0]), ("y", "f4", ends[:, 1]), ("z", "f4", ends[:, 2]),
             ("red", "u1", col[:, 0]), ("green", "u1", col[:, 1]), ("blue", "u1", col[:, 2]),
             ("confidence", "f4", np.repeat(P.confidence, 2)),
             ("phase", "f4", np.repeat(P.phase, 2))]
    return write_ply(path, verts, comments=[f"oac-drake 3D primitives, frame {P.frame}",
                                            "segments: two vertices and an edge per primitive"],
                     binary=False, edges=np.arange(2 * n).reshape(-1, 2))


def load_primitives_ply(path) -> Primitives3D:
    """Read a PLY written by :func:`save_primitives_ply` (ASCII or binary; version 2 with the
    direction in ``tx ty tz``, or version 1 with it in ``nx ny nz``) back into
    :class:`Primitives3D` (frame from the ``comment frame`` line, "W" if absent).

    A plain point PLY (``x y z``, maybe ``red green blue``) loads too: missing attributes get
    neutral values (direction +x, colours from red/green/blue or grey, phase 0, confidence 1,
    length 0); its ``nx ny nz``, if any, are surface normals and are not taken for directions.
    """
    from oac_drake.errors import DataError
    from oac_drake.plyio import read_ply

    p = Path(path)
    ply = read_ply(p)
    comments = ply.comments
    if "vertex" not in ply.elements:
        raise DataError(f"{p}: no 'vertex' element (expected x y z positions)")
    v = ply.vertex()
    names = set(v.dtype.names or ())
    for c in ("x", "y", "z"):
        if c not in names:
            raise DataError(f"{p}: vertex property {c!r} missing (expected x y z positions)")
    if ply.has("edge") or any("3D primitives, frame" in c for c in comments):
        raise DataError(f"{p}: a segment PLY (two vertices per primitive, for viewing) does "
                        "not load back; save with save_primitives_ply(..., segments=False)")
    d = {k: np.asarray(v[k], float) for k in names if v.dtype[k].shape == ()}
    frame = next((c.split()[1] for c in comments if c.startswith("frame ") and
                  len(c.split()) > 1), "W")
    n = len(v)
    X = np.stack([d["x"], d["y"], d["z"]], axis=1)
    if all(k in d for k in ("tx", "ty", "tz")):
        D = np.stack([d["tx"], d["ty"], d["tz"]], axis=1)
    elif _PLY_COMMENT_V1 in comments and all(k in d for k in ("nx", "ny", "nz")):
        D = np.stack([d["nx"], d["ny"], d["nz"]], axis=1)      # version 1: Θ in nx ny nz
    else:
        D = np.tile([1.0, 0.0, 0.0], (n, 1))
    col = np.empty((n, 3, 3))
    if all(f"{s}_{c}" in d for s in ("left", "middle", "right") for c in "rgb"):
        for i, s in enumerate(("left", "middle", "right")):
            for j, c in enumerate("rgb"):
                col[:, i, j] = d[f"{s}_{c}"]
    elif all(k in d for k in ("red", "green", "blue")):
        col[:] = (np.stack([d["red"], d["green"], d["blue"]], axis=1) / 255.0)[:, None, :]
    else:
        col[:] = 0.5
    try:
        return Primitives3D(X, D, d.get("phase", np.zeros(n)), col,
                            d.get("confidence", np.ones(n)), d.get("length", np.zeros(n)), frame)
    except InputError as e:
        raise DataError(f"{p}: {e}") from None


_FIELDS_2D = ("x", "theta", "phase", "color", "flow", "size", "energy")
_FIELDS_3D = ("X", "direction", "phase", "color", "confidence", "length")


def save_primitives_npz(path, P) -> Path:
    """Save :class:`Primitives2D` or :class:`Primitives3D` (with its frame) as a compressed .npz."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(P, Primitives3D):
        np.savez_compressed(p, kind="3d", frame=P.frame, **{f: getattr(P, f) for f in _FIELDS_3D})
    elif isinstance(P, Primitives2D):
        np.savez_compressed(p, kind="2d", **{f: getattr(P, f) for f in _FIELDS_2D})
    else:
        raise InputError(f"save_primitives_npz: expected Primitives2D/3D, got {type(P).__name__}")
    return p


def load_primitives_npz(path):
    """Load primitives written by :func:`save_primitives_npz`."""
    from oac_drake.errors import DataError
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: no such primitives file")
    try:
        with np.load(p, allow_pickle=False) as z:
            kind = str(z["kind"])
            if kind == "3d":
                return Primitives3D(*(z[f] for f in _FIELDS_3D), frame=str(z["frame"]))
            if kind == "2d":
                return Primitives2D(*(z[f] for f in _FIELDS_2D))
    except (KeyError, ValueError, OSError) as e:
        raise DataError(f"{p}: not a primitives file ({e})") from None
    raise DataError(f"{p}: unknown primitives kind {kind!r}")
