"""Reading and writing 3D point sets (.obj, .ply, .stl, .off, .glb/.gltf meshes; .ply, .pcd, .npy,
.xyz/.txt/.pts/.csv point clouds).

``load_points(path, scale=1.0)`` returns the file's points as an ``(N, 3)`` float64 array in the
file's units times ``scale``: the vertices of a mesh file (read through
:mod:`oac_drake.geometry.mesh_import`, the station's import path), or the points of a cloud
(``.npy`` holds an ``(N, 3)`` or ``(N, >=3)`` array; ``.xyz``-like text files hold whitespace or
comma separated rows whose first three columns are x, y, z; ``.pcd`` is the Point Cloud
Library's format, ascii or binary here, binary_compressed through Open3D, the ``baseline``
extra; a ``.ply`` without faces is a cloud). ``load_geometry`` also returns the mesh and colours. ``save_ply(path, points, colors=None, segments=None)``
writes a binary little-endian PLY point cloud (PLY through plyfile: :mod:`oac_drake.plyio`), optionally with per-point RGB colours and an
integer ``segment`` label per point (readable by :func:`load_points` and by trimesh/MeshLab).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.errors import InputError, ModelError

from oac_drake.geometry.mesh_import import MESH_SUFFIXES

TEXT_SUFFIXES = (".xyz", ".txt", ".pts", ".csv")
POINT_SUFFIXES = (".npy", ".pcd") + TEXT_SUFFIXES
SUPPORTED_SUFFIXES = MESH_SUFFIXES + POINT_SUFFIXES
OPEN3D_EXTRA = "pip install 'oac-drake[baseline]' (or pip install open3d)"


@dataclass(frozen=True)
class Geometry:
    """What a point or mesh file holds, scaled to the caller's units.

    ``points`` (N, 3): the mesh's (cleaned, merged) vertices or the cloud's points; ``mesh``: a
    trimesh for mesh files (None for clouds); ``colors`` (N, 3) uint8 or None; ``source``.
    """

    points: np.ndarray
    mesh: object | None
    colors: np.ndarray | None
    source: str

    @property
    def is_mesh(self) -> bool:
        return self.mesh is not None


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


_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "i1", ("I", 2): "<i2",
              ("I", 4): "<i4", ("I", 8): "<i8", ("U", 1): "u1", ("U", 2): "<u2",
              ("U", 4): "<u4", ("U", 8): "<u8"}


def _load_pcd(path: Path) -> np.ndarray:
    """x, y, z of a PCD file (Point Cloud Library format): ``ascii`` and ``binary`` data are
    read here; ``binary_compressed`` through Open3D (the ``baseline`` extra)."""
    raw = path.read_bytes()
    header, fields, size, typ, count, npts, data_kind, offset = {}, [], [], [], [], None, None, 0
    for _ in range(20):
        end = raw.find(b"\n", offset)
        if end < 0:
            break
        line = raw[offset:end].decode("ascii", errors="replace").strip()
        offset = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            data_kind = vals[0].lower() if vals else None
            break
    try:
        fields = header["FIELDS"]
        size = [int(v) for v in header["SIZE"]]
        typ = header["TYPE"]
        count = [int(v) for v in header.get("COUNT", ["1"] * len(fields))]
        npts = int(header["POINTS"][0]) if "POINTS" in header else \
            int(header["WIDTH"][0]) * int(header.get("HEIGHT", ["1"])[0])
    except (KeyError, ValueError, IndexError):
        raise ModelError(f"{path}: not a PCD file (expected a header with FIELDS, SIZE, TYPE, "
                         f"POINTS and DATA)") from None
    if not all(f in fields for f in "xyz"):
        raise ModelError(f"{path}: the PCD file has no x, y, z fields (has {' '.join(fields)})")
    if data_kind == "ascii":
        arr = np.loadtxt(raw[offset:].decode("ascii", errors="replace").splitlines(),
                         ndmin=2) if npts else np.zeros((0, sum(count)))
        cols = np.cumsum([0] + count)
        return np.c_[[arr[:, cols[fields.index(f)]] for f in "xyz"]].T
    if data_kind == "binary":
        try:
            dt = np.dtype([(f"{f}_{k}" if f == "_" else f, _PCD_TYPES[(t, z)],
                            (c,) if c > 1 else ())
                           for k, (f, z, t, c) in enumerate(zip(fields, size, typ, count))])
        except KeyError:
            raise ModelError(f"{path}: unsupported PCD field types {typ} / sizes {size}") from None
        rec = np.frombuffer(raw, dtype=dt, count=npts, offset=offset)
        return np.c_[rec["x"], rec["y"], rec["z"]].astype(np.float64)
    if data_kind == "binary_compressed":
        from oac_drake.optional import OptionalDependencyError, import_open3d

        try:
            o3d = import_open3d("reading a binary_compressed PCD file")
        except OptionalDependencyError as e:
            raise ModelError(f"{path}: {e}") from None
        return np.asarray(o3d.io.read_point_cloud(str(path)).points, np.float64)
    raise ModelError(f"{path}: unknown PCD DATA kind {data_kind!r} (expected ascii, binary or "
                     f"binary_compressed)")


def _check_scale(scale: float) -> float:
    s = float(scale)
    if not (s > 0 and np.isfinite(s)):
        raise InputError(f"scale: expected a positive number, got {scale!r}")
    return s


def load_geometry(path: str | Path, scale: float = 1.0) -> Geometry:
    """The points (and mesh, for mesh files) of ``path``, multiplied by ``scale``.

    Mesh files (OBJ, PLY with faces, STL, OFF, GLB/glTF) go through
    :func:`oac_drake.geometry.mesh_import.import_mesh` (cleaned, parts merged); a PLY without
    faces is a point cloud (with its colours); ``.pcd``, ``.npy`` and text files are clouds.
    Raises :class:`ModelError` (:class:`~oac_drake.errors.MeshError` for broken meshes) naming
    the file if it is missing, of an unknown type, empty, or holds non-finite values.
    """
    p = Path(path)
    s = _check_scale(scale)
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
        return Geometry(_finite_points(arr, str(p)) * s, None, None, str(p))
    if suffix in TEXT_SUFFIXES:
        return Geometry(_finite_points(_load_text(p), str(p)) * s, None, None, str(p))
    if suffix == ".pcd":
        return Geometry(_finite_points(_load_pcd(p), str(p)) * s, None, None, str(p))
    if suffix == ".ply" and _ply_is_point_cloud(p):
        from oac_drake.errors import DataError
        from oac_drake.plyio import read_ply

        try:
            ply = read_ply(p)
        except DataError as e:
            raise ModelError(f"cannot read as a PLY point cloud: {e}") from None
        v = ply.elements.get("vertex")
        names = set(v.dtype.names or ()) if v is not None else set()
        if not {"x", "y", "z"} <= names:
            raise ModelError(f"{p}: a PLY point cloud needs vertex properties x y z")
        pts = np.stack([np.asarray(v[k], np.float64) for k in "xyz"], axis=1)
        colors = (np.stack([np.asarray(v[k]) for k in ("red", "green", "blue")], axis=1)
                  .astype(np.uint8) if {"red", "green", "blue"} <= names else None)
        return Geometry(_finite_points(pts, str(p)) * s, None, colors, str(p))
    from oac_drake.geometry.mesh_import import import_mesh

    m = import_mesh(p, scale=s)
    return Geometry(_finite_points(m.vertices, str(p)) * s, m.trimesh(s), None, str(p))


def _ply_is_point_cloud(path: Path) -> bool:
    """True if a PLY file's header declares no faces (or zero of them)."""
    with open(path, "rb") as f:
        head = f.read(4096)
    end = head.find(b"end_header")
    text = head[: end if end > 0 else len(head)].decode("ascii", errors="replace")
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[0] == "element" and parts[1] == "face":
            return int(parts[2]) == 0 if parts[2].isdigit() else False
    return text.startswith("ply")


def load_points(path: str | Path, scale: float = 1.0) -> np.ndarray:
    """Points of ``path`` as an ``(N, 3)`` float64 array (mesh vertices or point rows), times
    ``scale`` (see :func:`load_geometry`)."""
    return load_geometry(path, scale).points


def save_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None,
             segments: np.ndarray | None = None) -> Path:
    """Write ``points`` (N, 3) as a binary PLY (:mod:`oac_drake.plyio`, plyfile); ``colors``
    (N, 3) uint8 or floats in [0, 1]; ``segments`` (N,) integer labels (written as the int32
    vertex property ``segment``)."""
    from oac_drake.plyio import write_ply

    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"save_ply: points must have shape (N, 3), got {pts.shape}")
    n = len(pts)
    props = [("x", "f4", pts[:, 0]), ("y", "f4", pts[:, 1]), ("z", "f4", pts[:, 2])]
    if colors is not None:
        c = np.asarray(colors)
        if c.shape != (n, 3):
            raise InputError(f"save_ply: colors must have shape ({n}, 3), got {c.shape}")
        if c.dtype.kind == "f":
            c = np.clip(np.round(c * 255.0), 0, 255)
        c = c.astype(np.uint8)
        props += [("red", "u1", c[:, 0]), ("green", "u1", c[:, 1]), ("blue", "u1", c[:, 2])]
    if segments is not None:
        sg = np.asarray(segments)
        if sg.shape != (n,):
            raise InputError(f"save_ply: segments must have shape ({n},), got {sg.shape}")
        props += [("segment", "i4", sg.astype(np.int32))]
    return write_ply(path, props)
