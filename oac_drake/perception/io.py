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


#: vertex properties of a primitives PLY, in file order, with their PLY types
PLY_PROPERTIES = (
    ("x", "double"), ("y", "double"), ("z", "double"),
    ("nx", "double"), ("ny", "double"), ("nz", "double"),
    ("red", "uchar"), ("green", "uchar"), ("blue", "uchar"),
    ("left_r", "float"), ("left_g", "float"), ("left_b", "float"),
    ("middle_r", "float"), ("middle_g", "float"), ("middle_b", "float"),
    ("right_r", "float"), ("right_g", "float"), ("right_b", "float"),
    ("phase", "float"), ("confidence", "float"), ("length", "float"),
)
_PLY_NP = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
           "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
           "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
           "float64": "f8"}
PLY_COMMENT = "oac-drake primitives3d 1"


def save_primitives_ply(path, P: Primitives3D, binary: bool = True, segments: bool = False,
                        half_length: float | None = None) -> Path:
    """Write 3D primitives as a PLY file that keeps every attribute and loads back.

    One vertex per primitive with the properties :data:`PLY_PROPERTIES`: position ``x y z`` (m),
    the contour direction Θ as ``nx ny nz`` (so MeshLab, CloudCompare and Open3D draw it as a
    "normal"; it is the edge tangent, *not* a surface normal), the middle colour as ``red green
    blue`` (uchar, what viewers show), the left/middle/right colours as floats in [0, 1], the phase
    Ω (rad), the confidence and the length (m). Header comments give the format
    (``oac-drake primitives3d 1``), the frame and the units. ``binary=False`` writes ASCII
    (17 significant digits, so it also loads back exactly). Read it with
    :func:`load_primitives_ply`.

    ``segments=True`` instead writes the viewing layout: two vertices per primitive (the ends of
    a segment along Θ of the primitive's length, at least ``half_length``/2 mm) joined by an
    ``edge`` element, coloured by the middle colour, with ``confidence`` and ``phase`` — for
    looking at contours; it does not load back.
    """
    if not isinstance(P, Primitives3D):
        raise InputError(f"save_primitives_ply: expected Primitives3D, got {type(P).__name__}")
    if segments:
        return _save_segments_ply(path, P, half_length)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    n = len(P)
    rgb8 = np.clip(np.round(P.color[:, 1] * 255), 0, 255).astype(np.uint8)
    cols = [P.X[:, 0], P.X[:, 1], P.X[:, 2], P.direction[:, 0], P.direction[:, 1],
            P.direction[:, 2], rgb8[:, 0], rgb8[:, 1], rgb8[:, 2],
            *[P.color[:, side, c] for side in range(3) for c in range(3)],
            P.phase, P.confidence, P.length]
    header = ["ply", "format " + ("binary_little_endian 1.0" if binary else "ascii 1.0"),
              f"comment {PLY_COMMENT}", f"comment frame {P.frame}",
              "comment units: metres (x y z length), radians (phase); colours in [0, 1]",
              "comment nx ny nz: contour direction (edge tangent), not a surface normal",
              f"element vertex {n}"]
    header += [f"property {t} {name}" for name, t in PLY_PROPERTIES]
    header.append("end_header")
    head = ("\n".join(header) + "\n").encode("ascii")
    if binary:
        dt = np.dtype([(name, "<" + _PLY_NP[t]) for name, t in PLY_PROPERTIES])
        rec = np.empty(n, dt)
        for (name, _), col in zip(PLY_PROPERTIES, cols):
            rec[name] = col
        p.write_bytes(head + rec.tobytes())
    else:
        rows = []
        for k in range(n):
            vals = []
            for (name, t), col in zip(PLY_PROPERTIES, cols):
                vals.append(str(int(col[k])) if t == "uchar" else repr(float(col[k])))
            rows.append(" ".join(vals))
        p.write_bytes(head + ("\n".join(rows) + ("\n" if rows else "")).encode("ascii"))
    return p


def _save_segments_ply(path, P: Primitives3D, half_length: float | None) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    n = len(P)
    h = (np.maximum(0.5 * P.length, 0.002) if half_length is None
         else np.full(n, float(half_length)))
    ends = np.empty((2 * n, 3))
    ends[0::2] = P.X - h[:, None] * P.direction
    ends[1::2] = P.X + h[:, None] * P.direction
    col = np.repeat(np.clip(np.round(P.color[:, 1] * 255), 0, 255).astype(int), 2, axis=0)
    conf = np.repeat(P.confidence, 2)
    ph = np.repeat(P.phase, 2)
    lines = ["ply", "format ascii 1.0", f"comment oac-drake 3D primitives, frame {P.frame}",
             f"element vertex {2 * n}", "property float x", "property float y",
             "property float z", "property uchar red", "property uchar green",
             "property uchar blue", "property float confidence", "property float phase",
             f"element edge {n}", "property int vertex1", "property int vertex2", "end_header"]
    body = [f"{e[0]:.6f} {e[1]:.6f} {e[2]:.6f} {c[0]} {c[1]} {c[2]} {w:.4f} {f:.4f}"
            for e, c, w, f in zip(ends, col, conf, ph)]
    edges = [f"{2 * k} {2 * k + 1}" for k in range(n)]
    p.write_text("\n".join(lines + body + edges) + "\n")
    return p


def _read_ply_vertices(p: Path):
    """(comments, {property: array}) of the vertex element of an ASCII or binary PLY."""
    from oac_drake.errors import DataError

    raw = p.read_bytes()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise DataError(f"{p}: not a PLY file (no 'ply' magic / 'end_header')")
    nl = raw.find(b"\n", end)
    header = raw[:end].decode("ascii", "replace").splitlines()
    body = raw[nl + 1:] if nl >= 0 else b""
    fmt, comments, elements = None, [], []
    for line in header[1:]:
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] == "comment":
            comments.append(line[len("comment "):].strip())
        elif parts[0] == "element":
            elements.append([parts[1], int(parts[2]), []])
        elif parts[0] == "property":
            if not elements:
                raise DataError(f"{p}: property before any element in the header")
            if parts[1] == "list":
                elements[-1][2].append((parts[-1], "list", parts[2], parts[3]))
            else:
                if parts[1] not in _PLY_NP:
                    raise DataError(f"{p}: unknown PLY property type {parts[1]!r}")
                elements[-1][2].append((parts[2], parts[1]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise DataError(f"{p}: unsupported PLY format {fmt!r}")
    if not elements or elements[0][0] != "vertex":
        raise DataError(f"{p}: expected the first PLY element to be 'vertex'")
    _, n, props = elements[0]
    if any(len(pr) != 2 for pr in props):
        raise DataError(f"{p}: list properties on vertices are not supported")
    names = [pr[0] for pr in props]
    if fmt == "ascii":
        text = body.decode("ascii", "replace").split()
        k = len(props)
        if len(text) < n * k:
            raise DataError(f"{p}: {n} vertices of {k} values announced, the file has "
                            f"{len(text)} values")
        a = np.asarray(text[:n * k], float).reshape(n, k)
        data = {nm: a[:, i] for i, nm in enumerate(names)}
    else:
        e = "<" if fmt == "binary_little_endian" else ">"
        dt = np.dtype([(nm, e + _PLY_NP[t]) for nm, t in props])
        if len(body) < n * dt.itemsize:
            raise DataError(f"{p}: truncated: {n} vertices of {dt.itemsize} bytes announced, "
                            f"{len(body)} bytes present")
        rec = np.frombuffer(body[:n * dt.itemsize], dt, count=n)
        data = {nm: rec[nm].astype(float) for nm in names}
    return comments, data


def load_primitives_ply(path) -> Primitives3D:
    """Read a PLY written by :func:`save_primitives_ply` (ASCII or binary) back into
    :class:`Primitives3D` (frame from the ``comment frame`` line, "W" if absent).

    A plain point PLY (only ``x y z``, maybe ``nx ny nz`` and ``red green blue``) loads too:
    missing attributes get neutral values (direction +x, colours from red/green/blue or grey,
    phase 0, confidence 1, length 0)."""
    from oac_drake.errors import DataError

    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: no such PLY file")
    comments, d = _read_ply_vertices(p)
    for c in ("x", "y", "z"):
        if c not in d:
            raise DataError(f"{p}: vertex property {c!r} missing (expected x y z positions)")
    if "vertex1" in d or any("3D primitives, frame" in c for c in comments):
        raise DataError(f"{p}: a segment PLY (two vertices per primitive, for viewing) does "
                        "not load back; save with save_primitives_ply(..., segments=False)")
    frame = next((c.split()[1] for c in comments if c.startswith("frame ") and
                  len(c.split()) > 1), "W")
    n = len(d["x"])
    X = np.stack([d["x"], d["y"], d["z"]], axis=1)
    if all(k in d for k in ("nx", "ny", "nz")):
        D = np.stack([d["nx"], d["ny"], d["nz"]], axis=1)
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
