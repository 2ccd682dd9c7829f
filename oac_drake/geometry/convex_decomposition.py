"""Convex decomposition of non-convex meshes for collision (CoACD; no pydrake).

Drake uses a ``Mesh`` in a collision role as its convex hull for point contact, so a mug or a
bowl collides as a solid lump and its rim cannot be pinched. :func:`convex_decomposition` splits
a mesh into convex pieces with CoACD (Wei et al., "Approximate convex decomposition for 3D
meshes with collision-aware concavity and tree search", SIGGRAPH 2022; PyPI ``coacd``); each
piece becomes one ``<mesh>`` with ``<drake:declare_convex/>`` in the object's SDF.

* Each connected part is decomposed on its own (a handle pushed into a body makes the whole
  self-intersecting, which CoACD would remesh first, slowly).
* A mesh with more than ``max_faces`` faces is first simplified (quadric edge collapse), since
  CoACD's time grows with the face count; the pieces are hulls, so a deviation of a fraction of
  a millimetre does not matter.
* A mesh that is already convex (closed, volume within ``convex_tolerance`` of its hull's) is
  kept as one piece, without running CoACD.
* The mesh is centred and scaled to a unit box before CoACD runs (so the result does not depend
  on the file's units) and the pieces are mapped back.
* The built-in objects' pieces ship in ``oac_drake/models/convex/<key>/`` (found by the same key).
* Results are cached in ``cache_dir()/convex/<key>/`` (``piece_NNN.obj`` + ``pieces.json``), the
  key being the SHA-256 of the vertex and face arrays and the parameters: the
  second call for the same geometry and parameters reads the files and does not run CoACD.

:func:`benchmark_decomposition` times a 10k-face non-convex mesh (a mug with a handle).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from oac_drake.errors import MeshError
from oac_drake.geometry.mesh_import import cache_dir

DECOMPOSITION_VERSION = "convex-2"


@dataclass(frozen=True)
class DecompositionParams:
    """Parameters of :func:`convex_decomposition` (CoACD's names; defaults tuned for tabletop
    objects on 2 cores: a 512-face mug body in ~2 s, a 10k-face mug in ~7 s, see
    :func:`benchmark_decomposition`).

    threshold: CoACD's concavity threshold, relative to the (unit-box normalised) mesh size;
        smaller gives more, tighter pieces (CoACD default 0.05).
    max_convex_hull: upper bound on the number of pieces (-1: none); merging down to it is slow.
    preprocess_mode: "auto" (remesh only non-manifold input), "on" or "off".
    preprocess_resolution: voxel resolution of that remeshing (CoACD default 50).
    resolution: surface samples per piece for the concavity metric (CoACD default 2000).
    mcts_nodes, mcts_iterations, mcts_max_depth: the tree search of the cutting planes
        (CoACD defaults 20, 150, 3; lower is faster and slightly coarser).
    max_ch_vertex: maximum vertices per convex piece.
    seed: CoACD's random seed (results are reproducible for a seed).
    convex_tolerance: a closed mesh whose volume is within this fraction of its convex hull's is
        one piece (no CoACD run).
    max_faces: CoACD's time grows with the face count (a cut costs ~0.7 ms per face here), so
        a mesh with more faces is first simplified to this many by quadric edge collapse
        (Open3D's, when installed: the ``baseline`` extra; else ``fast-simplification``'s if
        installed; it fails on meshes of long sliver triangles such as CAD exports), kept
        only if it stays within ``max_deviation`` of the original; 0 disables this.
    max_deviation: largest allowed distance of the original's vertices from the simplified
        mesh, as a fraction of the mesh's largest extent.
    """

    threshold: float = 0.05
    max_convex_hull: int = -1
    preprocess_mode: str = "auto"
    preprocess_resolution: int = 50
    resolution: int = 1000
    mcts_nodes: int = 10
    mcts_iterations: int = 60
    mcts_max_depth: int = 3
    max_ch_vertex: int = 128
    seed: int = 0
    convex_tolerance: float = 0.01
    max_faces: int = 1500
    max_deviation: float = 0.005

    def coacd_kwargs(self) -> dict:
        d = asdict(self)
        for k in ("convex_tolerance", "max_faces", "max_deviation"):
            d.pop(k)
        return d


@dataclass(frozen=True)
class ConvexDecomposition:
    """Convex pieces of a mesh, in the mesh's units.

    ``files``: one OBJ per piece (in the cache; what the SDF references); ``piece_hashes``: SHA-256
    of each piece's vertex array; ``seconds``: time CoACD took when the pieces were computed (kept
    in the cache, so it is reported for cached results too); ``from_cache``: whether this call read
    the cache; ``method``: "convex" (the mesh was convex) or "coacd".
    """

    pieces: tuple          # of (K, 3) float arrays: each piece's hull vertices
    files: tuple           # of Path
    piece_hashes: tuple    # of str
    seconds: float
    from_cache: bool
    method: str
    key: str
    note: str = ""

    @property
    def num_pieces(self) -> int:
        return len(self.pieces)

    def meshes(self, scale: float = 1.0) -> list:
        """The pieces as closed convex trimeshes (scaled)."""
        import trimesh

        return [trimesh.convex.convex_hull(np.asarray(v) * scale) for v in self.pieces]


def shipped_dir() -> Path:
    """``oac_drake/models/convex``: decompositions of the built-in objects' meshes, written by
    ``models/generate_models.py`` with the default parameters (read-only, looked up after the
    cache; a different CoACD version or parameters give other keys and are computed)."""
    from oac_drake.resources import models_dir

    return models_dir() / "convex"


def _coacd_version() -> str:
    try:
        from importlib.metadata import version

        return version("coacd")
    except Exception:
        return "unknown"


def decomposition_key(vertices: np.ndarray, faces: np.ndarray, params: DecompositionParams) -> str:
    """Cache key: SHA-256 of the geometry (float64 vertices, int64 faces), the parameters and
    :data:`DECOMPOSITION_VERSION`. Not the CoACD version (recorded in ``pieces.json``): pieces
    made by another version are still convex pieces of the same mesh."""
    h = hashlib.sha256(DECOMPOSITION_VERSION.encode())
    h.update(np.ascontiguousarray(vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, np.int64).tobytes())
    h.update(json.dumps(asdict(params), sort_keys=True).encode())
    return h.hexdigest()


def _run_coacd(vertices: np.ndarray, faces: np.ndarray, params: DecompositionParams) -> list:
    """CoACD on a mesh (normalised to a unit box); returns a list of (K, 3) vertex arrays."""
    try:
        import coacd
    except ImportError:
        raise MeshError("convex decomposition needs the 'coacd' package (pip install coacd)") \
            from None
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    c = (lo + hi) / 2
    s = float(np.max(hi - lo)) or 1.0
    coacd.set_log_level("error")
    out = coacd.run_coacd(coacd.Mesh((vertices - c) / s, np.asarray(faces, np.int32)),
                          **params.coacd_kwargs())
    return [np.asarray(v, float) * s + c for v, _ in out]


def _simplify_open3d(V, F, target):
    from oac_drake.optional import OptionalDependencyError, import_open3d

    try:
        o3d = import_open3d("mesh simplification")
    except OptionalDependencyError as e:
        raise ImportError(str(e)) from None

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(F))
    s = m.simplify_quadric_decimation(int(target))
    return np.asarray(s.vertices, float), np.asarray(s.triangles, np.int64)


def _simplify_fqmr(V, F, target):
    import fast_simplification

    v, f = fast_simplification.simplify(V, np.asarray(F, np.int32), 1.0 - target / len(F))
    return np.asarray(v, float), np.asarray(f, np.int64)


def simplify_for_decomposition(V: np.ndarray, F: np.ndarray, params: DecompositionParams):
    """``(V, F, note)``: the mesh simplified to ``params.max_faces`` faces if it has more and a
    simplifier keeps it within ``params.max_deviation`` (else the mesh unchanged); ``note`` says
    what happened."""
    import trimesh

    if not params.max_faces or len(F) <= params.max_faces:
        return V, F, "not simplified"
    lo, hi = V.min(axis=0), V.max(axis=0)
    c, s = (lo + hi) / 2, float(np.max(hi - lo)) or 1.0
    Vn = (V - c) / s
    ref = trimesh.Trimesh(Vn, F, process=False)
    tried = []
    for name, fn in (("open3d", _simplify_open3d), ("fast-simplification", _simplify_fqmr)):
        try:
            v, f = fn(Vn, F, params.max_faces)
        except ImportError:
            tried.append(f"{name} not installed")
            continue
        except Exception as e:  # a simplifier failing is not fatal: CoACD runs on the original
            tried.append(f"{name} failed ({type(e).__name__})")
            continue
        if len(f) == 0 or len(f) > 1.2 * params.max_faces:
            tried.append(f"{name} kept {len(f)} faces")
            continue
        sm = trimesh.Trimesh(v, f, process=False)
        probe = Vn[np.linspace(0, len(Vn) - 1, min(len(Vn), 4000)).astype(int)]
        dev = float(trimesh.proximity.closest_point(sm, probe)[1].max())
        dev_back = float(trimesh.proximity.closest_point(ref, v)[1].max()) if len(v) else 1.0
        if max(dev, dev_back) > params.max_deviation:
            tried.append(f"{name} deviated {max(dev, dev_back) * 100:.2f} % of the size")
            continue
        return (v * s + c, f, f"simplified {len(F)} -> {len(f)} faces with {name} (max "
                f"deviation {max(dev, dev_back) * s:.3g} in mesh units)")
    return V, F, "not simplified: " + "; ".join(tried)


def _hull(v: np.ndarray):
    import trimesh

    try:
        return trimesh.convex.convex_hull(v)
    except Exception:
        return None


def _piece_hash(v: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(v, np.float64).tobytes()).hexdigest()


def _load_cached(folder: Path) -> ConvexDecomposition | None:
    man = folder / "pieces.json"
    if not man.is_file():
        return None
    d = json.loads(man.read_text())
    files = tuple(folder / f for f in d["files"])
    if not all(f.is_file() for f in files):
        return None
    pieces = tuple(np.load(folder / "pieces.npz")[f"p{k}"] for k in range(len(files)))
    return ConvexDecomposition(pieces, files, tuple(d["piece_hashes"]), float(d["seconds"]),
                               True, d["method"], folder.name, d.get("note", ""))


def convex_decomposition(vertices, faces=None, params: DecompositionParams | None = None,
                         *, watertight: bool | None = None) -> ConvexDecomposition:
    """Convex pieces of the mesh (``vertices`` (N, 3), ``faces`` (M, 3)), or of a trimesh given as
    the first argument; cached (see the module docstring).

    Raises :class:`~oac_drake.errors.MeshError` if the mesh has no faces or CoACD is missing.
    """
    import trimesh

    if faces is None and hasattr(vertices, "faces"):
        vertices, faces = vertices.vertices, vertices.faces
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise MeshError(f"convex decomposition: expected vertices (N, 3) and faces (M, 3), got "
                        f"{V.shape} and {F.shape}")
    p = params or DecompositionParams()
    key = decomposition_key(V, F, p)
    folder = cache_dir() / "convex" / key[:24]
    cached = _load_cached(folder)
    if cached is None:   # the pieces of the built-in objects ship with the package
        cached = _load_cached(shipped_dir() / key[:24])
    if cached is not None:
        return cached
    mesh = trimesh.Trimesh(V, F, process=False)
    t0 = time.perf_counter()
    # connected parts one by one: a handle pushed into a body makes the whole self-intersecting,
    # which CoACD would remesh (slowly); each part alone is a clean input
    comps = mesh.split(only_watertight=False) if len(F) > 1 else [mesh]
    comps = [c for c in comps if len(c.faces)] or [mesh]
    raw, notes, ran = [], [], False
    for c in comps:
        closed = c.is_watertight if (watertight is None or len(comps) > 1) else watertight
        hull = _hull(np.asarray(c.vertices))
        if (closed and hull is not None and hull.volume > 0
                and abs(c.volume) >= (1.0 - p.convex_tolerance) * hull.volume):
            raw.append(np.asarray(hull.vertices, float))
            notes.append("convex: one piece")
            continue
        Vs, Fs, note = simplify_for_decomposition(np.asarray(c.vertices, float),
                                                  np.asarray(c.faces, np.int64), p)
        raw += _run_coacd(Vs, Fs, p)
        notes.append(note)
        ran = True
    method = "coacd" if ran else "convex"
    note = (f"{len(comps)} connected parts: " if len(comps) > 1 else "") + "; ".join(
        sorted(set(notes)))
    seconds = time.perf_counter() - t0
    pieces = []
    for v in raw:
        h = _hull(v)
        if h is not None and h.volume > 0:
            pieces.append(np.asarray(h.vertices, float))
    if not pieces:
        raise MeshError("convex decomposition produced no piece with volume (a flat mesh?)")
    tmp = folder.parent / f".tmp-{folder.name}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir(parents=True)
    names = []
    try:
        for k, v in enumerate(pieces):
            name = f"piece_{k:03d}.obj"
            trimesh.convex.convex_hull(v).export(tmp / name, include_normals=True)
            names.append(name)
        np.savez(tmp / "pieces.npz", **{f"p{k}": v for k, v in enumerate(pieces)})
        hashes = [_piece_hash(v) for v in pieces]
        (tmp / "pieces.json").write_text(json.dumps(dict(
            files=names, piece_hashes=hashes, seconds=seconds, method=method, note=note,
            params=asdict(p), coacd=_coacd_version(), num_faces=int(len(F))), indent=1))
        try:
            tmp.rename(folder)
        except OSError:   # written meanwhile by another process
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return ConvexDecomposition(tuple(pieces), tuple(folder / n for n in names), tuple(hashes),
                               seconds, False, method, folder.name, note)


def benchmark_mesh(target_faces: int = 10000):
    """A deterministic non-convex test mesh of about ``target_faces`` faces: a mug (revolved
    shell, outer radius 40 mm, wall 4 mm, 90 mm high) with a closed tube handle."""
    import trimesh

    sections = max(16, int(np.ceil(target_faces / 11.9)))   # ~8 body + 4 handle faces each
    ro, ri, h, b = 0.040, 0.036, 0.090, 0.006
    body = trimesh.creation.revolve(np.array([[0, 0], [ro, 0], [ro, h], [ri, h], [ri, b],
                                              [0, b]], float), sections=sections)
    handle = tube_arc(0.022, 0.006, -1.9, 1.9, max(8, sections // 8), 16)
    handle.apply_translation([ro + 0.002, 0, h / 2])
    return trimesh.util.concatenate([body, handle])


def tube_arc(major_radius: float, minor_radius: float, a0: float, a1: float, n_arc: int = 24,
             n_ring: int = 16):
    """A closed tube (with flat end caps) along an arc of radius ``major_radius`` in the x-z
    plane from angle ``a0`` to ``a1`` (0 = +x, counter-clockwise towards +z): a mug handle."""
    import trimesh

    ang = np.linspace(a0, a1, n_arc + 1)
    phi = np.linspace(0, 2 * np.pi, n_ring, endpoint=False)
    verts = []
    for a in ang:
        c = major_radius * np.array([np.cos(a), 0.0, np.sin(a)])
        radial = np.array([np.cos(a), 0.0, np.sin(a)])
        for f in phi:
            verts.append(c + minor_radius * (np.cos(f) * radial + np.sin(f) * np.array([0, 1, 0])))
    verts = np.array(verts)
    faces = []
    for i in range(n_arc):
        for j in range(n_ring):
            a, b = i * n_ring + j, i * n_ring + (j + 1) % n_ring
            c, d = a + n_ring, b + n_ring
            faces += [[a, b, d], [a, d, c]]
    centres = len(verts)
    verts = np.vstack([verts, major_radius * np.array([[np.cos(a0), 0, np.sin(a0)],
                                                       [np.cos(a1), 0, np.sin(a1)]])])
    last = n_arc * n_ring
    for j in range(n_ring):
        faces.append([centres, (j + 1) % n_ring, j])
        faces.append([centres + 1, last + j, last + (j + 1) % n_ring])
    m = trimesh.Trimesh(verts, np.array(faces), process=True)
    trimesh.repair.fix_normals(m)
    return m


def benchmark_decomposition(target_faces: int = 10000, params: DecompositionParams | None = None,
                            verbose: bool = True) -> dict:
    """Time :func:`convex_decomposition` of :func:`benchmark_mesh` once without the cache (a
    fresh temporary cache directory) and once from the cache; prints and returns the figures
    (``faces``, ``pieces``, ``first_seconds``, ``coacd_seconds``, ``cached_seconds``)."""
    import os
    import tempfile

    m = benchmark_mesh(target_faces)
    p = params or DecompositionParams()
    old = os.environ.get("OAC_DRAKE_CACHE")
    with tempfile.TemporaryDirectory() as d:
        os.environ["OAC_DRAKE_CACHE"] = d
        try:
            t0 = time.perf_counter()
            first = convex_decomposition(m, params=p)
            t1 = time.perf_counter()
            second = convex_decomposition(m, params=p)
            t2 = time.perf_counter()
        finally:
            if old is None:
                os.environ.pop("OAC_DRAKE_CACHE", None)
            else:
                os.environ["OAC_DRAKE_CACHE"] = old
    out = dict(faces=int(len(m.faces)), pieces=first.num_pieces, first_seconds=t1 - t0,
               coacd_seconds=first.seconds, cached_seconds=t2 - t1, note=first.note,
               cached_same_pieces=first.piece_hashes == second.piece_hashes,
               params=asdict(p))
    if verbose:
        print(f"convex decomposition of a {out['faces']}-face mug: {out['pieces']} pieces in "
              f"{out['first_seconds']:.2f} s ({first.note}); from the cache "
              f"{out['cached_seconds'] * 1000:.1f} ms")
    return out
