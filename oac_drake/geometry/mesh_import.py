"""One import path for every mesh the project loads (no pydrake): user meshes named in a
scenario, the built-in objects' OBJ parts, the view renderer's inputs, ground truth and the
MVBB commands.

:func:`import_mesh` reads OBJ, PLY, STL, OFF and GLB/glTF files through trimesh and returns an
:class:`ImportedMesh`:

* multi-part files (scenes: several OBJ groups, glTF nodes) are merged, with every node's
  transform applied;
* quads and n-gons are triangulated (by trimesh's readers), non-finite vertices, degenerate
  (zero-area) and duplicate faces are dropped, unreferenced vertices removed, windings made
  consistent (outward normals for closed meshes);
* vertex normals are added (smooth within 30°, sharp across steeper creases), because
  ``RenderEngineVtk`` refuses an OBJ without normals ("OBJ has no normals");
* the colours of the file are kept: one visual part per colour (diffuse from the material, the
  glTF base colour, or the vertex/face colours: a part with up to 16 distinct ones is split by
  colour, else its mean colour is used), textured parts as OBJ + ``.mtl`` + image;
* a missing or broken material (an OBJ's ``mtllib`` file absent or not a material file, a
  texture image absent or unreadable, an external glTF image absent) gives **one**
  :class:`MeshMaterialWarning` naming the file, and the parts it colours are drawn in the
  caller's default colour (``objects.DEFAULT_COLOR``, grey 0.7) instead of what the reader
  fabricates (trimesh's stand-in texture renders near black, grey ≤ 40);
* a copy Drake can render and collide is written once to the cache (OBJ files with normals),
  keyed by the SHA-256 of the file's bytes (and of its ``.mtl``, textures or glTF buffers) and
  the importer's version, so a changed file gets a new copy and an unchanged one is reused.

Units: the geometry stays in the file's units; the caller's ``scale`` (the scenario's ``scale``
field) is applied by Drake (``<scale>`` of the SDF mesh) and by :meth:`ImportedMesh.trimesh`.
:func:`import_mesh` warns (:class:`MeshUnitsWarning`) when the scaled mesh is larger than
:data:`MAX_PLAUSIBLE_EXTENT` (a file in millimetres read at scale 1) or smaller than
:data:`MIN_PLAUSIBLE_EXTENT`.

Errors: a missing file, an unknown suffix, a file trimesh cannot parse, or one that holds no
faces (a point cloud, a 2D drawing, text) raise :class:`~oac_drake.errors.MeshError` naming the
file and what was expected.

Cache directory: ``$OAC_DRAKE_CACHE`` if set, else ``~/.cache/oac_drake`` (:func:`cache_dir`).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.errors import MeshError

#: file suffixes read as meshes
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")
#: a scaled mesh larger than this (m) is "obviously" in the wrong units (e.g. millimetres)
MAX_PLAUSIBLE_EXTENT = 3.0
#: a scaled mesh smaller than this (m) is probably scaled twice
MIN_PLAUSIBLE_EXTENT = 0.002
#: crease angle (degrees) of the vertex normals: smooth below, sharp edges above
CREASE_ANGLE_DEG = 30.0
#: bump when the importer's output changes, so old cache entries are not reused
IMPORT_VERSION = "mesh-import-3-materials"


class MeshUnitsWarning(UserWarning):
    """A mesh's scaled size is implausible for a tabletop object (wrong units or scale)."""


class MeshMaterialWarning(UserWarning):
    """A mesh's material or texture file is missing or unreadable: the mesh is drawn in the
    default colour instead (one warning per file and process, naming the file)."""


def cache_dir() -> Path:
    """The cache directory: ``$OAC_DRAKE_CACHE`` or ``~/.cache/oac_drake`` (created); if that
    cannot be written, a folder in the system's temporary directory (with a warning)."""
    d = Path(os.environ.get("OAC_DRAKE_CACHE") or Path.home() / ".cache" / "oac_drake")
    try:
        d.mkdir(parents=True, exist_ok=True)
        if os.access(d, os.W_OK):
            return d
    except OSError:
        pass
    import tempfile

    t = Path(tempfile.gettempdir()) / "oac_drake_cache"
    t.mkdir(parents=True, exist_ok=True)
    if str(d) not in _WARNED_DIRS:
        _WARNED_DIRS.add(str(d))
        warnings.warn(f"cache directory '{d}' is not writable; using '{t}' (set OAC_DRAKE_CACHE)",
                      stacklevel=2)
    return t


_WARNED_DIRS: set = set()


@dataclass(frozen=True)
class VisualPart:
    """One renderable part of an imported mesh, as files in the cache.

    ``path``: OBJ with vertex normals (with its ``.mtl`` and image if ``textured``);
    ``plain_path``: the same geometry without any material (used when a colour override must
    win over the file's texture); ``color``: RGBA in 0..1 from the file, or None when the file
    gives this part no colour (the caller's default applies).
    """

    path: Path
    plain_path: Path
    color: tuple | None
    textured: bool


@dataclass(frozen=True, eq=False)
class ImportedMesh:
    """A cleaned, triangulated mesh in the file's units (see the module docstring).

    ``vertices``/``faces`` are the merged geometry (read-only arrays, vertices merged by
    position) used for physics, mass properties, MVBB and ground truth; ``parts`` the renderable
    files; ``notes`` says what the importer changed (dropped faces, merged parts, ...).
    """

    source: Path
    content_hash: str
    vertices: np.ndarray
    faces: np.ndarray
    parts: tuple
    notes: tuple
    num_input_parts: int
    material_problems: tuple = ()     # what was wrong with the file's materials (warned once)

    @property
    def has_colors(self) -> bool:
        """True if the file gives any part a colour or a texture."""
        return any(p.color is not None or p.textured for p in self.parts)

    @property
    def extent(self) -> np.ndarray:
        """Axis-aligned size (file units)."""
        return np.ptp(self.vertices, axis=0)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    @property
    def is_watertight(self) -> bool:
        return bool(self.trimesh().is_watertight)

    def trimesh(self, scale: float = 1.0):
        """A new trimesh of the merged geometry, scaled by ``scale`` (no visuals)."""
        import trimesh

        return trimesh.Trimesh(np.array(self.vertices) * float(scale), np.array(self.faces),
                               process=False)


# ------------------------------------------------------------------------------------------
# reading

def _obj_mtllibs(obj: Path) -> list[Path]:
    """The material libraries an OBJ file names (``mtllib`` lines), as paths beside it."""
    text = obj.read_text(errors="replace")
    return [obj.parent / m.group(1) for m in re.finditer(r"^\s*mtllib\s+(.+?)\s*$", text, re.M)]


def _mtl_maps(mtl_text: str, key: str = r"map_\w+") -> list[tuple[str, str]]:
    """The texture maps of a material file's text: (statement, file name) for every line
    ``key [options] FILE`` (``map_Kd``, ``map_Bump`` ...)."""
    return [(t.group(1), t.group(2)) for t in
            re.finditer(rf"^\s*({key})\s+(?:-\S+\s+\S+\s+)*(\S+)\s*$", mtl_text, re.M)]


def _gltf_uris(gltf: Path, kinds=("buffers", "images")) -> list[str]:
    """The external (not ``data:``) URIs of a glTF file's ``kinds`` entries."""
    data = json.loads(gltf.read_text(errors="replace"))
    return [u for k in kinds for item in data.get(k, [])
            if (u := item.get("uri", "")) and not u.startswith("data:")]


def _companions(path: Path) -> list[Path]:
    """Files a mesh file refers to (OBJ: .mtl and its texture maps; glTF: buffers, images)."""
    out: list[Path] = []
    suffix = path.suffix.lower()
    try:
        if suffix == ".obj":
            for mtl in _obj_mtllibs(path):
                if mtl.is_file():
                    out.append(mtl)
                    out += [tex for _, f in _mtl_maps(mtl.read_text(errors="replace"))
                            if (tex := mtl.parent / f).is_file()]
        elif suffix == ".gltf":
            out += [path.parent / u for u in _gltf_uris(path) if (path.parent / u).is_file()]
    except (OSError, ValueError):
        pass   # the reader reports unreadable files
    return out


def file_hash(path: Path) -> str:
    """SHA-256 (hex) of a mesh file's bytes, its companion files' bytes and the importer's
    version: the cache key of an imported mesh."""
    h = hashlib.sha256(IMPORT_VERSION.encode())
    for p in [path] + _companions(path):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _image_readable(path: Path) -> bool:
    try:
        from PIL import Image

        with Image.open(path) as im:
            im.verify()
        return True
    except Exception:  # noqa: BLE001 - any reader error means "cannot be read"
        return False


def _texture_problem(tex: Path, where: str) -> list[str]:
    """[a sentence] when the texture file ``tex`` (referred to as ``where``) is absent or not a
    readable image, else []."""
    if not tex.is_file():
        return [f"texture '{tex}' ({where}) does not exist"]
    if not _image_readable(tex):
        return [f"texture '{tex}' ({where}) is not a readable image"]
    return []


def material_problems(path: str | Path) -> list[str]:
    """What is wrong with the material files a mesh file refers to (empty: nothing), each a
    sentence naming the file: an OBJ's ``mtllib`` absent or holding no ``newmtl``, a texture
    map absent or not a readable image; a glTF's external image absent or unreadable."""
    p = Path(path)
    out: list[str] = []
    suffix = p.suffix.lower()
    try:
        if suffix == ".obj":
            for mtl in _obj_mtllibs(p):
                if not mtl.is_file():
                    out.append(f"material library '{mtl}' (mtllib of {p.name}) does not exist")
                    continue
                mtext = mtl.read_text(errors="replace")
                if not re.search(r"^\s*newmtl\s+\S+", mtext, re.M):
                    out.append(f"material library '{mtl}' defines no material (no 'newmtl' "
                               f"line): not a material file")
                    continue
                for _, f in _mtl_maps(mtext, "map_Kd"):
                    out += _texture_problem(mtl.parent / f, f"map_Kd in {mtl.name}")
        elif suffix == ".gltf":
            for uri in _gltf_uris(p, ("images",)):
                out += _texture_problem(p.parent / uri, f"image of {p.name}")
    except (OSError, ValueError):
        pass   # the reader reports unreadable mesh files
    return out


def _load_parts(path: Path) -> list:
    """The triangle meshes of ``path`` (scene nodes with their transforms applied)."""
    import trimesh

    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as e:  # trimesh raises many types on bad files
        raise MeshError(f"{path}: cannot read as a {path.suffix.lower()} mesh "
                        f"({type(e).__name__}: {e}); expected a mesh file "
                        f"({', '.join(MESH_SUFFIXES)}) with faces") from None
    geoms = loaded.dump() if isinstance(loaded, trimesh.Scene) else [loaded]
    meshes = [g for g in geoms if isinstance(g, trimesh.Trimesh) and len(g.faces) > 0]
    if not meshes:
        kinds = sorted({type(g).__name__ for g in geoms})
        held = ("only " + ", ".join(kinds)) if kinds else "nothing readable as geometry"
        raise MeshError(f"{path}: no faces found (the file holds {held}); expected a mesh "
                        f"file ({', '.join(MESH_SUFFIXES)}) with triangles or polygons")
    return meshes


def _part_color(g):
    """(RGBA in 0..1 or None, textured) of one loaded part."""
    import trimesh

    v = g.visual
    if isinstance(v, trimesh.visual.TextureVisuals):
        mat = v.material
        img = getattr(mat, "image", None)
        if img is None:
            img = getattr(mat, "baseColorTexture", None)
        if img is not None and v.uv is not None and len(v.uv) == len(g.vertices):
            return None, True
        c = getattr(mat, "main_color", None)
        return (None if c is None else tuple(np.asarray(c, float) / 255.0)), False
    if isinstance(v, trimesh.visual.ColorVisuals) and v.defined:
        c = np.asarray(v.vertex_colors if v.kind == "vertex" else v.face_colors, float)
        return tuple(c.mean(axis=0) / 255.0), False
    return None, False


def _split_by_color(g, max_colors: int = 16) -> list:
    """[(mesh, RGBA or None, textured)]: a part with per-vertex/per-face colours of at most
    ``max_colors`` distinct values is split into one sub-mesh per colour (Drake colours a
    visual with one diffuse colour); any other part stays whole with :func:`_part_color`."""
    import trimesh

    v = g.visual
    if isinstance(v, trimesh.visual.ColorVisuals) and v.defined:
        fc = np.asarray(v.face_colors, float)
        keys, inv = np.unique(np.round(fc / 255.0, 2), axis=0, return_inverse=True)
        inv = np.asarray(inv).ravel()
        if 1 < len(keys) <= max_colors:
            out = []
            for k in range(len(keys)):
                sub = trimesh.Trimesh(g.vertices, g.faces[inv == k], process=False)
                sub.remove_unreferenced_vertices()
                out.append((sub, tuple(fc[inv == k].mean(axis=0) / 255.0), False))
            return out
    c, t = _part_color(g)
    return [(g, c, t)]


def _clean_part(g, notes: list, name: str):
    """Drop non-finite vertices, degenerate and duplicate faces; returns the cleaned copy."""
    g = g.copy()
    v = np.asarray(g.vertices, float)
    bad_v = ~np.isfinite(v).all(axis=1)
    if bad_v.any():
        keep = ~bad_v[g.faces].any(axis=1)
        notes.append(f"{name}: dropped {int((~keep).sum())} faces with non-finite vertices")
        g.update_faces(keep)
    n0 = len(g.faces)
    g.update_faces(g.nondegenerate_faces(height=1e-12))
    n1 = len(g.faces)
    g.update_faces(g.unique_faces())
    n2 = len(g.faces)
    g.remove_unreferenced_vertices()
    if n0 - n1:
        notes.append(f"{name}: dropped {n0 - n1} degenerate faces")
    if n1 - n2:
        notes.append(f"{name}: dropped {n1 - n2} duplicate faces")
    return g


def _with_normals(g):
    """``g`` split along creases steeper than :data:`CREASE_ANGLE_DEG`, normals computed."""
    import trimesh

    try:
        s = trimesh.graph.smooth_shade(g, angle=np.radians(CREASE_ANGLE_DEG), facet_minarea=None)
        if len(s.faces) != len(g.faces):
            s = g
    except Exception:  # odd topology: keep the mesh, smooth normals
        s = g
    _ = s.vertex_normals   # computed and cached, so export_obj writes them
    return s


def _export_part(g, folder: Path, stem: str, textured: bool) -> tuple[Path, Path]:
    from trimesh.exchange.obj import export_obj

    plain = folder / f"{stem}.obj"
    text = export_obj(g, include_normals=True, include_color=False, include_texture=False)
    plain.write_text(text)
    if not textured:
        return plain, plain
    text, files = export_obj(g, include_normals=True, include_color=False,
                             include_texture=True, return_texture=True,
                             mtl_name=f"{stem}.mtl")
    tex = folder / f"{stem}_tex.obj"
    tex.write_text(text)
    for fname, data in files.items():
        (folder / fname).write_bytes(data)
    return tex, plain


def _write_cache(folder: Path, parts, colors, textured) -> list[dict]:
    """Write the visual OBJ files into ``folder`` (atomically: a temporary folder renamed)."""
    tmp = folder.parent / f".tmp-{folder.name}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir(parents=True)
    info = []
    try:
        for k, (g, c, t) in enumerate(zip(parts, colors, textured)):
            path, plain = _export_part(_with_normals(g), tmp, f"visual_{k}", t)
            info.append(dict(path=path.name, plain_path=plain.name,
                             color=None if c is None else [float(x) for x in c], textured=t))
        (tmp / "parts.json").write_text(json.dumps(info, indent=1))
        try:
            tmp.rename(folder)
        except OSError:   # another process wrote it meanwhile: keep theirs
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return json.loads((folder / "parts.json").read_text())


def _group_by_color(parts, colors, textured):
    """Concatenate untextured parts of the same colour (one visual per colour)."""
    import trimesh

    groups: dict = {}
    out = []
    for g, c, t in zip(parts, colors, textured):
        if t:
            out.append((g, c, True))
            continue
        key = None if c is None else tuple(np.round(c, 3))
        groups.setdefault(key, []).append(g)
    for key, gs in groups.items():
        plain = [trimesh.Trimesh(x.vertices, x.faces, process=False) for x in gs]
        m = plain[0] if len(plain) == 1 else trimesh.util.concatenate(plain)
        out.append((m, None if key is None else tuple(float(x) for x in key), False))
    return out


_MEMO: dict = {}
_WARNED: set = set()


def import_mesh(path: str | Path, scale: float = 1.0, *, warn_units: bool = True) -> ImportedMesh:
    """Read, clean and cache the mesh file ``path`` (see the module docstring).

    ``scale`` (file units → metres) is only used to check the size and warn
    (:class:`MeshUnitsWarning`); the returned geometry is in the file's units. Results are
    memoised per (path, modification time, size) within the process.
    """
    p = Path(path)
    if not p.is_file():
        raise MeshError(f"mesh file '{p}' does not exist")
    suffix = p.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(f"{p}: unsupported mesh type '{suffix}'; expected one of "
                        f"{', '.join(MESH_SUFFIXES)}")
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size, str(cache_dir()))
    mesh = _MEMO.get(key)
    if mesh is None or not all(v.path.is_file() for v in mesh.parts):
        mesh = _import(p.resolve())
        _MEMO[key] = mesh
    warn_materials(mesh)
    if warn_units:
        check_units(mesh, scale)
    return mesh


def check_units(mesh: ImportedMesh, scale: float = 1.0) -> str | None:
    """Warn (once per file and scale) if ``mesh`` at ``scale`` has an implausible size;
    returns the message or None."""
    ext = float(np.max(mesh.extent)) * float(scale)
    msg = None
    if ext > MAX_PLAUSIBLE_EXTENT:
        msg = (f"{mesh.source}: the mesh is {ext:.3g} m across at scale {scale:g} (over "
               f"{MAX_PLAUSIBLE_EXTENT:g} m); it is probably in millimetres: use scale "
               f"{scale * 0.001:g}")
    elif ext < MIN_PLAUSIBLE_EXTENT:
        msg = (f"{mesh.source}: the mesh is only {ext * 1000:.3g} mm across at scale {scale:g}; "
               f"is the scale applied twice?")
    if msg and (mesh.source, float(scale)) not in _WARNED:
        _WARNED.add((mesh.source, float(scale)))
        warnings.warn(msg, MeshUnitsWarning, stacklevel=3)
    return msg


def warn_materials(mesh: ImportedMesh) -> None:
    """One :class:`MeshMaterialWarning` per file (and process) listing its material problems."""
    if mesh.material_problems and str(mesh.source) not in _WARNED_MATERIALS:
        _WARNED_MATERIALS.add(str(mesh.source))
        warnings.warn(f"{mesh.source}: " + "; ".join(mesh.material_problems)
                      + " — drawn in the default colour instead", MeshMaterialWarning,
                      stacklevel=3)


_WARNED_MATERIALS: set = set()


def _import(p: Path) -> ImportedMesh:
    import trimesh

    h = file_hash(p)
    raw = _load_parts(p)
    problems = material_problems(p)
    # a missing/broken material library or texture: what the reader made of it is a stand-in
    # (trimesh's default material, a near-black stand-in texture, or the Kd that only tints a
    # texture): the part is drawn in the caller's default colour
    bad = bool(problems)
    notes: list[str] = list(problems)
    parts, colors, textured = [], [], []
    for k, g in enumerate(raw):
        name = g.metadata.get("name") or f"part {k}"
        g = _clean_part(g, notes, str(name))
        if len(g.faces) == 0:
            notes.append(f"{name}: no faces left after cleaning; skipped")
            continue
        for sub, c, t in _split_by_color(g):
            if bad and (t or p.suffix.lower() == ".obj"):
                c, t = None, False
            parts.append(sub)
            colors.append(c)
            textured.append(t)
    if not parts:
        raise MeshError(f"{p}: every face is degenerate (zero area); expected a mesh with "
                        f"triangles or polygons of non-zero area")
    if len(raw) > 1:
        notes.append(f"merged {len(raw)} parts")
    merged = trimesh.util.concatenate([trimesh.Trimesh(g.vertices, g.faces, process=False)
                                       for g in parts])
    merged.merge_vertices()
    merged.update_faces(merged.nondegenerate_faces(height=1e-12))
    merged.update_faces(merged.unique_faces())
    merged.remove_unreferenced_vertices()
    try:
        trimesh.repair.fix_normals(merged, multibody=True)
    except Exception:  # pragma: no cover - odd topology: keep the file's windings
        notes.append("could not make the face windings consistent")
    folder = cache_dir() / "mesh" / h[:24]
    grouped = _group_by_color(parts, colors, textured)
    if (folder / "parts.json").is_file():
        info = json.loads((folder / "parts.json").read_text())
    else:
        folder.parent.mkdir(parents=True, exist_ok=True)
        info = _write_cache(folder, [g for g, _, _ in grouped], [c for _, c, _ in grouped],
                            [t for _, _, t in grouped])
    vis = tuple(VisualPart(folder / d["path"], folder / d["plain_path"],
                           None if d["color"] is None else tuple(d["color"]), bool(d["textured"]))
                for d in info)
    V = np.asarray(merged.vertices, float)
    F = np.asarray(merged.faces, np.int64)
    V.setflags(write=False)
    F.setflags(write=False)
    return ImportedMesh(p, h, V, F, vis, tuple(notes), len(raw), tuple(problems))

