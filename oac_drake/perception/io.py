"""Writing primitives: 2D overlays on images (PNG-ready arrays) and 3D segments as PLY."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from oac_drake.errors import InputError
from oac_drake.perception.types import Primitives2D, Primitives3D

__all__ = ["draw_primitives_2d", "save_primitives_ply", "save_primitives_npz",
           "load_primitives_npz"]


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


def save_primitives_ply(path, P: Primitives3D, half_length: float | None = None) -> Path:
    """Write 3D primitives as an ASCII PLY of line segments: 2 vertices per primitive (the ends
    of a segment along Θ, coloured by the middle colour) and one ``edge`` element per primitive,
    plus per-vertex ``confidence`` and ``phase``."""
    if not isinstance(P, Primitives3D):
        raise InputError(f"save_primitives_ply: expected Primitives3D, got {type(P).__name__}")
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
