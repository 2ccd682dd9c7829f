"""Reading and writing 3D point sets (.obj, .ply, .stl, .off, .glb, .npy, .xyz/.txt/.pts/.csv).

``load_points(path)`` returns the file's points as an ``(N, 3)`` float64 array in the file's own
units, with no rescaling: the vertices of a mesh file, or the rows of a point file (``.npy`` holds
an ``(N, 3)`` or ``(N, >=3)`` array; ``.xyz``-like text files hold whitespace or comma separated
rows whose first three columns are x, y, z). ``save_ply(path, points, colors=None, segments=None)``
writes a binary little-endian PLY point cloud, optionally with per-point RGB colours and an
integer ``segment`` label per point (readable by :func:`load_points` and by trimesh/MeshLab).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from oac_drake.errors import InputError, ModelError

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")
TEXT_SUFFIXES = (".xyz", ".txt", ".pts", ".csv")
SUPPORTED_SUFFIXES = MESH_SUFFIXES + (".npy",) + TEXT_SUFFIXES


def _finite_points(points: np.ndarray, source: str) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ModelError(f"{source}: expected an (N, 3) array of points, got shape {pts.shape}")
    pts = np.ascontiguousarray(pts[:, :3])
    if pts.shape[0] == 0:
        raise ModelError(f"{source}: the file holds no points")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise ModelError(f"{source}: {int(bad.sum())} of {len(pts)} points are not finite "
                         f"(first bad row {int(np.argmax(bad))})")
    return pts


def _load_mesh_vertices(path: Path) -> np.ndarray:
    import trimesh

    try:
        loaded = trimesh.load(str(path), process=False, force=None)
    except Exception as e:  # trimesh raises many types on bad files
        raise ModelError(f"{path}: cannot read as a mesh/point file "
                         f"({type(e).__name__}: {e})") from e
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if hasattr(g, "vertices")]
        if not geoms:
            raise ModelError(f"{path}: the file holds no geometry")
        verts = np.vstack([np.asarray(g.vertices) for g in geoms])
    elif hasattr(loaded, "vertices"):
        verts = np.asarray(loaded.vertices)
    else:
        raise ModelError(f"{path}: unsupported content {type(loaded).__name__}")
    return verts


def _load_text(path: Path) -> np.ndarray:
    rows = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            s = line.strip()
            if not s or s[0] in "#/%":
                continue
            parts = s.replace(",", " ").replace(";", " ").split()
            try:
                vals = [float(p) for p in parts[:3]]
            except ValueError:
                if not rows:  # a header line
                    continue
                raise ModelError(f"{path}:{lineno}: expected three numbers x y z, got {s[:60]!r}")
            if len(vals) < 3:
                raise ModelError(f"{path}:{lineno}: expected three numbers x y z, got {s[:60]!r}")
            rows.append(vals)
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def load_points(path: str | Path) -> np.ndarray:
    """Points of ``path`` as an ``(N, 3)`` float64 array (mesh vertices or point rows).

    Raises :class:`ModelError` if the file is missing, of an unknown type, empty or holds
    non-finite values.
    """
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"{p}: no such file")
    suffix = p.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise ModelError(f"{p}: unsupported point file type '{suffix}'; expected one of "
                         f"{', '.join(SUPPORTED_SUFFIXES)}")
    if suffix == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except Exception as e:
            raise ModelError(f"{p}: cannot read as .npy ({e})") from e
        return _finite_points(arr, str(p))
    if suffix in TEXT_SUFFIXES:
        return _finite_points(_load_text(p), str(p))
    return _finite_points(_load_mesh_vertices(p), str(p))


def save_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None,
             segments: np.ndarray | None = None) -> Path:
    """Write ``points`` (N, 3) as a binary PLY; ``colors`` (N, 3) uint8 or floats in [0, 1];
    ``segments`` (N,) integer labels (written as the int32 vertex property ``segment``)."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"save_ply: points must have shape (N, 3), got {pts.shape}")
    n = len(pts)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header_props = ["property float x", "property float y", "property float z"]
    if colors is not None:
        c = np.asarray(colors)
        if c.shape != (n, 3):
            raise InputError(f"save_ply: colors must have shape ({n}, 3), got {c.shape}")
        if c.dtype.kind == "f":
            c = np.clip(np.round(c * 255.0), 0, 255)
        c = c.astype(np.uint8)
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header_props += ["property uchar red", "property uchar green", "property uchar blue"]
    if segments is not None:
        s = np.asarray(segments)
        if s.shape != (n,):
            raise InputError(f"save_ply: segments must have shape ({n},), got {s.shape}")
        fields += [("segment", "<i4")]
        header_props += ["property int segment"]
    data = np.empty(n, dtype=fields)
    data["x"], data["y"], data["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    if colors is not None:
        data["red"], data["green"], data["blue"] = c[:, 0], c[:, 1], c[:, 2]
    if segments is not None:
        data["segment"] = s.astype(np.int32)
    header = "\n".join(["ply", "format binary_little_endian 1.0", f"element vertex {n}",
                        *header_props, "end_header"]) + "\n"
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(data.tobytes())
    return out
