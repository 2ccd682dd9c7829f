"""Object sets for honest evaluation: objects that no setting of oac-drake was tuned on.

Every view-memory and classification setting of oac-drake (the CCH feature scale, the GNG
e_max/r, the NIM patch size...) was chosen on the ten built-in everyday objects
(:data:`oac_drake.objects.EVERYDAY_OBJECTS`). To report figures on *other* objects, this module
makes **procedural objects**: each one a rigid composite of 2–4 primitive parts (a box,
cylinder, ellipsoid or sphere body with smaller parts on top or at a side), with its own sizes
and colours, all drawn from ``np.random.SeedSequence([seed, i])`` for object ``i``. The same
(seed, i) always gives the same object; different seeds give different sets. Seed 0 is the
*development/validation* set, seed 1000 the *evaluation* set (docs/benchmarks.md).

:func:`procedural_objects` returns :class:`~oac_drake.objects.ObjectSpec` objects (usable in a
scenario through :func:`object_sdf` like any built-in); :func:`view_objects` turns specs into the
normalised :class:`~oac_drake.views.ViewObject` list that :class:`~oac_drake.views.ViewRenderer`
renders.

**Unseen meshes and tables** (:func:`unseen_mesh`, :func:`unseen_table`): mesh *files* with the
properties of users' meshes, written with trimesh (no downloads) — the origin at the bottom, the
centre, a corner or far outside; units of m, cm or mm (the entry's ``scale`` says which); Y-up
files; OBJ with a good, missing or broken ``.mtl``, a texture or a missing texture, PLY with
vertex colours, OFF and STL with none, GLB with PBR colours, a texture or vertex colours; dark,
light and low-contrast colours against the table; open (non-watertight) meshes, several parts,
thin parts; 2–20 cm, some wider than the PG 70's 70 mm in every direction, some that fit the
jaws only when lying on their side. A **table** is 1–5 of them, each in one of its stable
poses (:func:`oac_drake.station.placement.stable_orientations`) turned by a random yaw, at
free spots of the workspace, as a :class:`~oac_drake.scenario.Scenario` and a YAML file.
**Table seeds below :data:`EVALUATION_TABLES_FROM` (1000) are the development set, seeds from
1000 on the evaluation set** (docs/benchmarks.md); :func:`check_table_seeds` refuses a range
that mixes them. Object ``i`` of table ``t`` is drawn from ``SeedSequence([t, i])``, the
table's layout from ``SeedSequence([t, TABLE_STREAM])``.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.errors import InputError
from oac_drake.objects import ObjectSpec, Part

__all__ = ["procedural_object", "procedural_objects", "view_objects", "UnseenMesh",
           "unseen_mesh", "unseen_meshes", "unseen_table", "unseen_tables", "table_split",
           "check_table_seeds", "EVALUATION_TABLES_FROM"]

_BODY_KINDS = ("box", "cylinder", "ellipsoid", "sphere")
_PART_KINDS = ("box", "cylinder", "sphere")


def _color(rng: np.random.Generator) -> tuple[float, float, float]:
    h, s, v = rng.uniform(0, 1), rng.uniform(0.25, 0.9), rng.uniform(0.45, 0.95)
    return tuple(round(c, 3) for c in colorsys.hsv_to_rgb(h, s, v))


def _part(kind: str, dims: np.ndarray, xyz, color, yaw: float = 0.0) -> Part:
    if kind == "box":
        size = tuple(float(d) for d in dims)
    elif kind == "cylinder":
        size = (float(min(dims[0], dims[1]) / 2), float(dims[2]))
    elif kind == "ellipsoid":
        size = tuple(float(d) / 2 for d in dims)
    else:
        size = (float(min(dims)) / 2,)
    return Part(kind, size, tuple(float(v) for v in xyz), (0.0, 0.0, float(yaw)), color=color)


def _extent(kind: str, dims: np.ndarray) -> np.ndarray:
    """Axis-aligned extent of a part built by :func:`_part` from ``dims``."""
    if kind == "cylinder":
        d = min(dims[0], dims[1])
        return np.array([d, d, dims[2]])
    if kind == "sphere":
        return np.full(3, min(dims))
    return np.asarray(dims, float)


def procedural_object(seed: int, index: int, name: str | None = None) -> ObjectSpec:
    """Object ``index`` of the procedural set ``seed`` (see the module docstring)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(index), 7]))
    body_kind = _BODY_KINDS[int(rng.integers(len(_BODY_KINDS)))]
    dims = rng.uniform([0.04, 0.04, 0.04], [0.12, 0.10, 0.16])
    body_color = _color(rng)
    ext = _extent(body_kind, dims)
    parts = [_part(body_kind, dims, (0.0, 0.0, ext[2] / 2), body_color)]
    n_extra = int(rng.integers(1, 4))
    for _ in range(n_extra):
        kind = _PART_KINDS[int(rng.integers(len(_PART_KINDS)))]
        d = rng.uniform(0.2, 0.6, 3) * ext
        d = np.maximum(d, 0.012)
        e = _extent(kind, d)
        color = _color(rng) if rng.random() < 0.7 else body_color
        if rng.random() < 0.5:                         # on top, off centre
            xy = rng.uniform(-0.3, 0.3, 2) * ext[:2]
            xyz = (xy[0], xy[1], ext[2] + e[2] / 2 - 0.002)
        else:                                          # at a side, at some height
            side = int(rng.integers(4))
            ax, sgn = side % 2, (1 if side < 2 else -1)
            p = np.zeros(3)
            p[ax] = sgn * (ext[ax] / 2 + e[ax] / 2 - 0.003)
            p[1 - ax] = rng.uniform(-0.25, 0.25) * ext[1 - ax]
            p[2] = rng.uniform(e[2] / 2, max(e[2] / 2, ext[2] - e[2] / 2))
            xyz = tuple(p)
        parts.append(_part(kind, d, xyz, color, yaw=float(rng.uniform(0, np.pi))))
    nm = name or f"proc{int(seed)}_{int(index):02d}"
    return ObjectSpec(nm, tuple(parts), 0.15, f"procedural object {index} of set {seed}")


def procedural_objects(seed: int, n: int = 10) -> list[ObjectSpec]:
    """The first ``n`` objects of the procedural set ``seed``."""
    if int(n) < 1:
        raise InputError(f"procedural_objects: n must be >= 1, got {n}")
    return [procedural_object(seed, i) for i in range(int(n))]


def view_objects(specs: list[ObjectSpec]) -> list:
    """:class:`~oac_drake.views.ViewObject` list of ``specs``, normalised like the built-ins in
    :func:`oac_drake.views.resolve_objects` (bounding-box centre on the rotation axis, bounding
    sphere scaled to :data:`oac_drake.views.TARGET_RADIUS`)."""
    import trimesh

    from oac_drake.objects import object_mesh, object_sdf
    from oac_drake.views import TARGET_RADIUS, ViewObject

    out = []
    for i, spec in enumerate(specs):
        m = object_mesh(spec, 1.0)
        v = np.asarray(m.vertices, float)
        lo, hi = v.min(0), v.max(0)
        c = (lo + hi) / 2
        r = float(np.linalg.norm(v - c, axis=1).max())
        if not np.isfinite(r) or r <= 0:
            raise InputError(f"view_objects: object '{spec.name}' has zero size")
        s = TARGET_RADIUS / r
        hull = np.asarray(trimesh.convex.convex_hull(v).vertices, float)
        safe = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in spec.name)
        sdf = object_sdf(spec, f"view_obj_{i}_{safe}", scale=s)
        out.append(ViewObject(spec.name, sdf, c * s, (hi - lo) * s, TARGET_RADIUS, hull * s))
    return out


# ============================================================================ unseen meshes
#: table seeds from this on are the evaluation set (never used for tuning); below: development
EVALUATION_TABLES_FROM = 1000
#: the spawn key of a table's own stream (layout, object count), apart from its objects' streams
TABLE_STREAM = 999_983
#: the table top's colour (models/station/table.sdf): "low contrast" colours are near it
TABLE_RGB = (0.72, 0.66, 0.56)
JAW_OPENING = 0.070                   # the PG 70 (oac_drake.gripper.MAX_OPENING)

_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_FILE_TYPES = ("obj", "ply", "stl", "off", "glb")
_FILE_TYPE_P = (0.3, 0.2, 0.2, 0.1, 0.2)
_MATERIALS = {   # file type -> (material kinds, probabilities)
    "obj": (("mtl", "texture", "missing_mtl", "broken_mtl", "missing_texture", "none"),
            (0.25, 0.15, 0.2, 0.15, 0.15, 0.1)),
    "ply": (("vertex_colors", "none"), (0.7, 0.3)),
    "stl": (("none",), (1.0,)),
    "off": (("none",), (1.0,)),
    "glb": (("pbr", "texture", "vertex_colors", "none"), (0.5, 0.2, 0.2, 0.1)),
}
#: shapes and their draw weights
_SHAPES = {"box": 2, "cylinder": 2, "puck": 1.2, "big": 0.8, "mug": 1, "bowl": 1,
           "bottle": 1, "bracket": 1, "tray": 1, "cone": 1, "capsule": 1, "dumbbell": 1,
           "ring": 0.7, "tiny": 1}


@dataclass(frozen=True)
class UnseenMesh:
    """One generated mesh file and what it is like (see the module docstring).

    ``path``: the mesh file (its ``.mtl``/texture beside it); ``scale``: file units → m (the
    scenario entry's ``scale``); ``color``: the entry's ``color`` (None: the file's own colours,
    or the default grey); ``intended_rgb``: the colour the file means (what renders unless the
    material is missing or broken); ``extent_m``: size (m) in its upright pose; ``wide``: wider
    than the jaws in every direction; ``fits_only_lying``: wider than the jaws from above when
    upright, fits when lying on its side; ``upright_rpy_deg``: the entry rotation that stands a
    Y-up file upright."""

    name: str
    path: str
    scale: float
    units: str
    up: str
    origin: str
    file_type: str
    material: str
    contrast: str
    shape: str
    watertight: bool
    parts: int
    thin: bool
    extent_m: tuple
    wide: bool
    fits_only_lying: bool
    intended_rgb: tuple
    color: tuple | None
    upright_rpy_deg: tuple

    def as_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)

    def entry(self, **kw):
        """A scenario :class:`~oac_drake.scenario.ObjectEntry` of this mesh."""
        from oac_drake.scenario import ObjectEntry

        return ObjectEntry(name=self.name, mesh=self.path, scale=self.scale,
                           color=None if self.color is None else list(self.color), **kw)


def _contrast_color(rng: np.random.Generator, kind: str) -> tuple:
    if kind == "dark":
        h, sat, v = rng.uniform(0, 1), rng.uniform(0, 0.6), rng.uniform(0.03, 0.12)
    elif kind == "light":
        h, sat, v = rng.uniform(0, 1), rng.uniform(0, 0.12), rng.uniform(0.9, 1.0)
    elif kind == "low_contrast":
        c = np.clip(np.asarray(TABLE_RGB) + rng.uniform(-0.05, 0.05, 3), 0, 1)
        return tuple(round(float(x), 3) for x in c)
    else:
        h, sat, v = rng.uniform(0, 1), rng.uniform(0.3, 0.9), rng.uniform(0.4, 0.9)
    return tuple(round(float(x), 3) for x in colorsys.hsv_to_rgb(h, sat, v))


def _shape_parts(shape: str, rng: np.random.Generator) -> tuple[list, bool]:
    """The parts (trimesh, z up, origin at the bottom centre, metres) of ``shape`` and whether
    it has thin parts (< 6 mm). Coarse tessellations (24 sections) keep the convex
    decomposition of the non-convex ones (mug, bowl, bottle, ring) to seconds."""
    import trimesh
    from trimesh.creation import annulus, box, capsule, cone, cylinder, icosphere, revolve, torus

    def at(m, z=0.0, xy=(0.0, 0.0)):
        m.apply_translation([xy[0], xy[1], z - m.bounds[0][2]])
        return m

    u = rng.uniform
    if shape == "box":
        return [at(box(extents=u([0.025, 0.03, 0.02], [0.07, 0.16, 0.16])))], False
    if shape == "tiny":
        return [at(box(extents=u([0.02, 0.02, 0.015], [0.03, 0.035, 0.03])))], False
    if shape == "cylinder":
        return [at(cylinder(radius=u(0.012, 0.035), height=u(0.04, 0.18), sections=24))], False
    if shape == "puck":        # wider than the jaws from above, fits lying on its side
        return [at(cylinder(radius=u(0.04, 0.06), height=u(0.03, 0.055), sections=24))], False
    if shape == "big":         # wider than the jaws in every direction
        if rng.random() < 0.5:
            return [at(icosphere(subdivisions=2, radius=u(0.042, 0.065)))], False
        return [at(box(extents=u([0.08, 0.08, 0.075], [0.13, 0.13, 0.12])))], False
    if shape == "cone":
        return [at(cone(radius=u(0.025, 0.05), height=u(0.05, 0.15), sections=24))], False
    if shape == "capsule":
        c = capsule(height=u(0.04, 0.12), radius=u(0.012, 0.03), count=[12, 12])
        c.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
        return [at(c)], False
    if shape == "mug":
        r, h, wall = u(0.028, 0.045), u(0.06, 0.11), u(0.003, 0.005)
        body = at(annulus(r_min=r - wall, r_max=r, height=h, sections=24))
        bottom = at(cylinder(radius=r - wall, height=wall, sections=24))
        handle = torus(major_radius=h * 0.28, minor_radius=u(0.004, 0.007), major_sections=24,
                       minor_sections=10)
        handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
        handle.apply_translation([r + h * 0.2, 0, h / 2])
        return [body, bottom, handle], True
    if shape == "bowl":        # an open shell of zero thickness: not watertight, thin
        r, h = u(0.04, 0.09), u(0.03, 0.07)
        prof = np.array([[0.0, 0.0], [r * 0.55, 0.0], [r * 0.85, h * 0.45], [r, h]])
        return [at(revolve(prof, sections=24))], True
    if shape == "bottle":
        r, h = u(0.02, 0.034), u(0.1, 0.2)
        n = u(0.3, 0.5) * r
        prof = np.array([[0, 0], [r, 0], [r, h * 0.65], [n, h * 0.82], [n, h], [0, h]])
        return [at(revolve(prof, sections=24))], False
    if shape == "bracket":     # an L of two thin plates
        t, a, b, w = u(0.003, 0.006), u(0.04, 0.12), u(0.03, 0.1), u(0.02, 0.06)
        base = at(box(extents=[a, w, t]))
        wall = at(box(extents=[t, w, b]))
        wall.apply_translation([-a / 2 + t / 2, 0, 0])
        return [base, wall], True
    if shape == "tray":        # a thin base with four thin walls
        a, b, t, h = u(0.06, 0.16), u(0.05, 0.12), u(0.003, 0.005), u(0.015, 0.035)
        parts = [at(box(extents=[a, b, t]))]
        for sx in (-1, 1):
            m = at(box(extents=[t, b, h]))
            m.apply_translation([sx * (a / 2 - t / 2), 0, 0])
            parts.append(m)
        for sy in (-1, 1):
            m = at(box(extents=[a, t, h]))
            m.apply_translation([0, sy * (b / 2 - t / 2), 0])
            parts.append(m)
        return parts, True
    if shape == "dumbbell":
        r, L = u(0.015, 0.03), u(0.06, 0.14)
        bar = cylinder(radius=r * 0.4, height=L, sections=24)
        bar.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
        bar.apply_translation([0, 0, r])
        ends = []
        for sx in (-1, 1):
            e = icosphere(subdivisions=2, radius=r)
            e.apply_translation([sx * L / 2, 0, r])
            ends.append(e)
        return [bar] + ends, False
    if shape == "ring":        # a flat ring: wide, but its rim can be pinched
        R, r = u(0.03, 0.06), u(0.004, 0.01)
        return [at(torus(major_radius=R, minor_radius=r, major_sections=24, minor_sections=10))], r < 0.006
    raise ValueError(shape)


def _open_mesh(m, rng):
    """``m`` with a hole: its downward-facing faces (open underneath) or a random patch."""
    m = m.copy()
    if rng.random() < 0.5:
        keep = m.face_normals[:, 2] > -0.9
    else:
        c = m.triangles_center
        seed = c[int(rng.integers(len(c)))]
        d = np.linalg.norm(c - seed, axis=1)
        keep = d > np.quantile(d, 0.08)
    if keep.all() or (~keep).all():
        keep = np.arange(len(m.faces)) % 11 != 0
    m.update_faces(keep)
    m.remove_unreferenced_vertices()
    return m


def _write_obj(path: Path, parts, colors, material: str, rng) -> None:
    """A user-style OBJ: groups, no normals, ``usemtl`` per part; the ``.mtl`` and a texture
    as ``material`` says (``mtl``, ``texture``, ``missing_mtl``, ``broken_mtl``,
    ``missing_texture``, ``none``)."""
    from PIL import Image

    stem = path.stem
    lines = ["# written by oac_drake.object_sets (a user-style OBJ)"]
    if material != "none":
        lines.append(f"mtllib {stem}.mtl")
    textured = material in ("texture", "missing_texture")
    off = 0
    for k, m in enumerate(parts):
        lines.append(f"g part{k}")
        if material != "none":
            lines.append(f"usemtl mat{k}")
        for v in m.vertices:
            lines.append(f"v {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}")
        if textured:
            lo, hi = m.vertices.min(0), m.vertices.max(0)
            uv = (m.vertices[:, :2] - lo[:2]) / np.maximum(hi[:2] - lo[:2], 1e-9)
            for t in uv:
                lines.append(f"vt {t[0]:.5f} {t[1]:.5f}")
            lines += [f"f {a + off}/{a + off} {b + off}/{b + off} {c + off}/{c + off}"
                      for a, b, c in m.faces + 1]
        else:
            lines += [f"f {a + off} {b + off} {c + off}" for a, b, c in m.faces + 1]
        off += len(m.vertices)
    path.write_text("\n".join(lines) + "\n")
    mtl = path.with_suffix(".mtl")
    if material in ("mtl", "texture", "missing_texture"):
        out = []
        for k, c in enumerate(colors):
            out += [f"newmtl mat{k}", f"Kd {c[0]:.3f} {c[1]:.3f} {c[2]:.3f}",
                    "Ka 0 0 0", "Ks 0.1 0.1 0.1", "Ns 10"]
            if textured:
                out.append(f"map_Kd {stem}_tex{k}.png")
        mtl.write_text("\n".join(out) + "\n")
        if material == "texture":
            for k, c in enumerate(colors):
                img = np.zeros((32, 32, 3), np.uint8)
                img[:] = np.asarray(c) * 255
                img[::8] = np.clip(np.asarray(c) * 255 * 0.6, 0, 255)   # stripes
                Image.fromarray(img).save(path.parent / f"{stem}_tex{k}.png")
    elif material == "broken_mtl":
        mtl.write_bytes(bytes(rng.integers(0, 256, 200, dtype=np.uint8)).replace(b"newmtl", b""))


def _write_glb(path: Path, parts, colors, material: str) -> None:
    import trimesh
    from PIL import Image

    scene = trimesh.Scene()
    for k, (m, c) in enumerate(zip(parts, colors)):
        m = m.copy()
        rgba = np.r_[np.asarray(c) * 255, 255].astype(np.uint8)
        if material == "pbr":
            m.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
                baseColorFactor=rgba))
        elif material == "texture":
            lo, hi = m.vertices.min(0), m.vertices.max(0)
            uv = (m.vertices[:, :2] - lo[:2]) / np.maximum(hi[:2] - lo[:2], 1e-9)
            img = np.zeros((16, 16, 3), np.uint8)
            img[:] = rgba[:3]
            m.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(img))
        elif material == "vertex_colors":
            m.visual = trimesh.visual.ColorVisuals(m, vertex_colors=np.tile(rgba, (len(
                m.vertices), 1)))
        scene.add_geometry(m, node_name=f"part{k}", geom_name=f"part{k}")
    path.write_bytes(scene.export(file_type="glb"))


def unseen_mesh(seed: int, index: int, out_dir: str | Path) -> UnseenMesh:
    """Write mesh ``index`` of set ``seed`` into ``out_dir`` (created) and describe it.

    Drawn from ``np.random.SeedSequence([seed, index])``: the same (seed, index) gives the same
    file bytes (no time stamps, no downloads)."""
    import trimesh

    seed, index = int(seed), int(index)
    if seed < 0 or index < 0:
        raise InputError(f"unseen_mesh: seed and index must be >= 0, got {seed}, {index}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
    shapes = list(_SHAPES)
    w = np.asarray([_SHAPES[k] for k in shapes], float)
    shape = shapes[int(rng.choice(len(shapes), p=w / w.sum()))]
    parts, thin = _shape_parts(shape, rng)
    contrast = str(rng.choice(["dark", "light", "low_contrast", "normal"],
                              p=[0.2, 0.2, 0.2, 0.4]))
    base = _contrast_color(rng, contrast)
    colors = [base] + [(_contrast_color(rng, "normal") if rng.random() < 0.4 else base)
                       for _ in parts[1:]]
    # size, as it stands: 2-20 cm
    allv = np.vstack([m.vertices for m in parts])
    ext = np.ptp(allv, axis=0)
    if ext.max() > 0.20:
        f = 0.20 / ext.max()
        parts = [m.apply_scale(f) or m for m in parts]
    elif ext.max() < 0.02:
        f = 0.02 / ext.max()
        parts = [m.apply_scale(f) or m for m in parts]
    allv = np.vstack([m.vertices for m in parts])
    ext = np.ptp(allv, axis=0)
    watertight = all(m.is_watertight for m in parts)
    if watertight and rng.random() < 0.25:
        k = int(rng.integers(len(parts)))
        parts[k] = _open_mesh(parts[k], rng)
        watertight = False
    horiz = ext[:2]
    wide = bool(ext.min() > JAW_OPENING + 0.005)
    fits_lying = bool(horiz.min() > JAW_OPENING + 0.005 and ext[2] < JAW_OPENING - 0.01)
    # file properties
    file_type = _FILE_TYPES[int(rng.choice(len(_FILE_TYPES), p=_FILE_TYPE_P))]
    kinds, p = _MATERIALS[file_type]
    material = str(rng.choice(kinds, p=p))
    units = ("m", "cm", "mm")[int(rng.integers(3))]
    up = "y" if rng.random() < (0.7 if file_type == "glb" else 0.3) else "z"
    origin = str(rng.choice(["bottom", "centre", "corner", "far"], p=[0.25, 0.3, 0.25, 0.2]))
    lo, hi = allv.min(0), allv.max(0)
    if origin == "centre":
        shift = -(lo + hi) / 2
    elif origin == "corner":
        shift = -lo
    elif origin == "far":
        d = rng.normal(size=3)
        shift = d / np.linalg.norm(d) * rng.uniform(0.3, 1.0)
    else:
        shift = np.zeros(3)
    T = np.eye(4)
    if up == "y":           # the file's up is +y: (x, y, z)_z-up -> (x, z, -y)
        T[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    T[:3, 3] = T[:3, :3] @ shift
    S = np.eye(4) * (1.0 / _UNITS[units])
    S[3, 3] = 1.0
    parts = [m.copy().apply_transform(S @ T) for m in parts]
    name = f"u{seed}_{index}"
    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.{file_type}"
    if file_type == "obj":
        _write_obj(path, parts, colors, material, rng)
    elif file_type == "glb":
        _write_glb(path, parts, colors, material)
    else:
        m = trimesh.util.concatenate([trimesh.Trimesh(x.vertices, x.faces, process=False)
                                      for x in parts])
        if file_type == "ply" and material == "vertex_colors":
            vc = np.vstack([np.tile(np.r_[np.asarray(c) * 255, 255], (len(x.vertices), 1))
                            for x, c in zip(parts, colors)]).astype(np.uint8)
            m.visual = trimesh.visual.ColorVisuals(m, vertex_colors=vc)
        data = m.export(file_type=file_type)
        path.write_bytes(data if isinstance(data, bytes) else data.encode())
    colored_file = material in ("mtl", "texture", "pbr", "vertex_colors")
    # uncoloured or broken files: half of the users give the scenario a colour
    color = None if colored_file or rng.random() < 0.5 else base
    return UnseenMesh(
        name=name, path=str(path.resolve()), scale=_UNITS[units], units=units, up=up,
        origin=origin, file_type=file_type, material=material, contrast=contrast, shape=shape,
        watertight=bool(watertight), parts=len(parts), thin=bool(thin),
        extent_m=tuple(round(float(x), 4) for x in ext), wide=wide, fits_only_lying=fits_lying,
        intended_rgb=base, color=color,
        upright_rpy_deg=(90.0, 0.0, 0.0) if up == "y" else (0.0, 0.0, 0.0))


def unseen_meshes(seed: int, n: int, out_dir: str | Path) -> list[UnseenMesh]:
    """Meshes ``0 .. n-1`` of set ``seed`` (:func:`unseen_mesh`)."""
    if int(n) < 1:
        raise InputError(f"unseen_meshes: n must be >= 1, got {n}")
    return [unseen_mesh(seed, i, out_dir) for i in range(int(n))]


def table_split(seed: int) -> str:
    """``"development"`` for table seeds below :data:`EVALUATION_TABLES_FROM`, else
    ``"evaluation"`` (the written rule of docs/benchmarks.md)."""
    return "evaluation" if int(seed) >= EVALUATION_TABLES_FROM else "development"


def check_table_seeds(first: int, n: int) -> str:
    """The split of tables ``first .. first + n - 1``; raises
    :class:`~oac_drake.errors.InputError` when the range mixes development and evaluation
    tables or has a negative seed."""
    first, n = int(first), int(n)
    if first < 0 or n < 1:
        raise InputError(f"tables: expected a seed >= 0 and at least one table, got seed "
                         f"{first}, {n} tables")
    a, b = table_split(first), table_split(first + n - 1)
    if a != b:
        raise InputError(f"tables {first}..{first + n - 1} mix development (< "
                         f"{EVALUATION_TABLES_FROM}) and evaluation (>= "
                         f"{EVALUATION_TABLES_FROM}) tables; choose a range on one side")
    return a


def unseen_table(seed: int, out_dir: str | Path, *, max_objects: int = 5,
                 n_objects: int | None = None):
    """Table ``seed``: 1–``max_objects`` unseen meshes (``n_objects`` to fix the count), each
    in a stable pose drawn by its probability and turned by a random yaw, at free spots whose
    footprints clear each other (:func:`oac_drake.station.placement.placement_poses`), written
    to ``out_dir/table_<seed>/`` (meshes and ``table.yaml``). Returns ``(scenario, meshes)``;
    objects that find no free spot are left out (the last first)."""
    import yaml

    from oac_drake.errors import ScenarioError
    from oac_drake.scenario import Scenario, load_scenario
    from oac_drake.station.placement import (rpy_deg_of, rpy_matrix, spec_of_entry,
                                             placement_poses, stable_orientations)

    seed = int(seed)
    rng = np.random.default_rng(np.random.SeedSequence([seed, TABLE_STREAM]))
    n = int(n_objects) if n_objects is not None else int(rng.integers(1, int(max_objects) + 1))
    folder = Path(out_dir) / f"table_{seed:05d}"
    meshes = [unseen_mesh(seed, i, folder) for i in range(n)]
    entries = []
    for m in meshes:
        e = m.entry()
        poses = stable_orientations(spec_of_entry(e), e.scale)
        prob = np.asarray([q for _, q in poses], float)
        R = poses[int(rng.choice(len(poses), p=prob / prob.sum()))][0]
        R = rpy_matrix([0.0, 0.0, float(rng.uniform(0, 360))]) @ R
        e.rpy_deg = [round(v, 4) for v in rpy_deg_of(R)]
        entries.append(e)
    scenario_seed = int(rng.integers(0, 2 ** 31 - 1))
    while True:
        sc = Scenario(objects=entries, seed=scenario_seed, source=str(folder / "table.yaml"))
        try:
            X = placement_poses(sc)
            break
        except ScenarioError:
            if len(entries) == 1:
                raise
            entries = entries[:-1]
            meshes = meshes[:-1]
    objs = []
    for e in entries:
        d = dict(name=e.name, mesh=Path(e.mesh).name, scale=e.scale,
                 position=[round(float(X[e.name][0, 3]), 5), round(float(X[e.name][1, 3]), 5),
                           0.0], rpy_deg=e.rpy_deg)
        if e.color is not None:
            d["color"] = list(e.color)
        objs.append(d)
    text = (f"# unseen table {seed} ({table_split(seed)} set), oac_drake.object_sets."
            f"unseen_table\n" + yaml.safe_dump(dict(seed=scenario_seed, objects=objs),
                                                sort_keys=False))
    path = folder / "table.yaml"
    path.write_text(text)
    return load_scenario(path), meshes


def unseen_tables(first: int, n: int, out_dir: str | Path) -> list:
    """Tables ``first .. first + n - 1`` (:func:`unseen_table`), all of one split
    (:func:`check_table_seeds`)."""
    check_table_seeds(first, n)
    return [unseen_table(first + k, out_dir) for k in range(int(n))]
