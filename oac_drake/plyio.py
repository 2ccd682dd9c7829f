"""PLY files through one library, `plyfile <https://pypi.org/project/plyfile/>`_.

Every PLY oac-drake writes or reads as points (3D primitives, their viewing segments, point
clouds) goes through :func:`write_ply` / :func:`read_ply`: ASCII or binary little-endian,
typed per-vertex properties (custom ones included, e.g. the primitives' edge tangent
``tx ty tz``), header comments and an optional ``edge`` element. Mesh files with faces are read
by trimesh with the other mesh formats (:mod:`oac_drake.geometry.mesh_import`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.errors import DataError, InputError

__all__ = ["PlyContents", "write_ply", "read_ply"]


@dataclass(frozen=True)
class PlyContents:
    """A PLY file's header comments and elements (name → numpy structured array)."""

    comments: list
    elements: dict
    text: bool

    def vertex(self) -> np.ndarray:
        return self.elements["vertex"]

    def has(self, element: str) -> bool:
        return element in self.elements


def _structured(columns, where: str) -> np.ndarray:
    """``[(name, numpy dtype, values), ...]`` → a structured array (one row per vertex)."""
    n = None
    for name, _, values in columns:
        v = np.asarray(values)
        if v.ndim != 1:
            raise InputError(f"{where}: property {name!r}: expected one value per element, "
                             f"got shape {v.shape}")
        if n is None:
            n = len(v)
        elif len(v) != n:
            raise InputError(f"{where}: property {name!r} has {len(v)} values, expected {n}")
    rec = np.empty(n or 0, dtype=[(name, dt) for name, dt, _ in columns])
    for name, _, values in columns:
        rec[name] = values
    return rec


def write_ply(path, vertex, *, comments=(), binary: bool = True, edges=None) -> Path:
    """Write a PLY file of vertices (and optionally edges) with :mod:`plyfile`.

    Args:
        path: file to write (its folder is created).
        vertex: the vertex properties in file order: a structured array, or a list of
            ``(name, dtype, values)`` with numpy dtypes (``"f8"`` → ``double``, ``"f4"`` →
            ``float``, ``"u1"`` → ``uchar``, ``"i4"`` → ``int``, ...).
        comments: header comment lines (without ``comment``).
        binary: binary little-endian (default) or ASCII (doubles written with 17+ significant
            digits, so they load back exactly).
        edges: optional ``(M, 2)`` integer vertex indices: an ``edge`` element with
            ``vertex1 vertex2`` (int), as MeshLab and CloudCompare read line segments.

    Returns:
        the path written.
    """
    from plyfile import PlyData, PlyElement

    p = Path(path)
    rec = vertex if isinstance(vertex, np.ndarray) else _structured(vertex, str(p))
    elements = [PlyElement.describe(rec, "vertex")]
    if edges is not None:
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        elements.append(PlyElement.describe(
            _structured([("vertex1", "i4", e[:, 0]), ("vertex2", "i4", e[:, 1])], str(p)),
            "edge"))
    p.parent.mkdir(parents=True, exist_ok=True)
    PlyData(elements, text=not binary, byte_order="<",
            comments=[str(c) for c in comments]).write(str(p))
    return p


def read_ply(path) -> PlyContents:
    """Read a PLY file (ASCII or binary, any elements) with :mod:`plyfile`; a file that is not
    a readable PLY raises :class:`~oac_drake.errors.DataError` naming it."""
    from plyfile import PlyData, PlyParseError

    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: no such PLY file")
    with open(p, "rb") as f:
        if f.read(3) != b"ply":
            raise DataError(f"{p}: not a PLY file (no 'ply' magic)")
    try:
        ply = PlyData.read(str(p))
    except (PlyParseError, ValueError, EOFError, OSError, IndexError) as e:
        raise DataError(f"{p}: not a readable PLY file ({type(e).__name__}: {e})") from None
    elements = {}
    for el in ply.elements:
        try:
            elements[el.name] = el.data
        except Exception as e:  # noqa: BLE001 - a malformed element of a third-party file
            raise DataError(f"{p}: element {el.name!r} is unreadable ({e})") from None
    return PlyContents(list(ply.comments), elements, bool(ply.text))
