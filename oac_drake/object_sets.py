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
"""

from __future__ import annotations

import colorsys

import numpy as np

from oac_drake.errors import InputError
from oac_drake.objects import ObjectSpec, Part

__all__ = ["procedural_object", "procedural_objects", "view_objects"]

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
