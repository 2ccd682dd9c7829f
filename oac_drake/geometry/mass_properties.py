"""Mass, centre of mass and rotational inertia of solid meshes (no pydrake).

:func:`solid_mass_properties` integrates a closed mesh exactly (trimesh's divergence-theorem
integrals). A mesh that is not closed has no inside; then, in order: its holes are filled if that
closes it; else the union of its convex pieces (from the collision decomposition) is integrated on
a regular grid; else its convex hull is used. :attr:`MassProperties.method` says which.

Units: whatever the vertices are in (the callers pass metres). Inertia is about the centre of
mass, in the mesh's axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.errors import InputError

#: default density of a user mesh without a given mass (kg/m³): a hard plastic / dense wood
DEFAULT_DENSITY = 600.0


@dataclass(frozen=True)
class MassProperties:
    """mass (kg), com (3,), inertia (3, 3) about the com, volume (m³), method (how obtained)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    volume: float
    method: str

    def with_mass(self, mass: float) -> "MassProperties":
        """The same distribution scaled to ``mass``."""
        k = float(mass) / self.mass if self.mass > 0 else 0.0
        return MassProperties(float(mass), self.com, self.inertia * k, self.volume, self.method)

    def transformed(self, R: np.ndarray, p: np.ndarray) -> "MassProperties":
        """Expressed in a frame where the body's points x map to R x + p."""
        R = np.asarray(R, float)
        return MassProperties(self.mass, R @ self.com + np.asarray(p, float),
                              R @ self.inertia @ R.T, self.volume, self.method)


def combine(items: list[MassProperties], method: str | None = None) -> MassProperties:
    """Mass properties of rigidly joined bodies (parallel-axis theorem)."""
    if not items:
        raise InputError("combine: expected at least one body")
    m = sum(i.mass for i in items)
    if not m > 0:
        raise InputError("combine: total mass must be > 0")
    com = sum(i.mass * i.com for i in items) / m
    inertia = np.zeros((3, 3))
    for i in items:
        d = i.com - com
        inertia += i.inertia + i.mass * (d @ d * np.eye(3) - np.outer(d, d))
    methods = method or "; ".join(sorted({i.method for i in items}))
    return MassProperties(float(m), com, inertia, float(sum(i.volume for i in items)), methods)


def _from_closed(mesh, density: float, method: str) -> MassProperties:
    mp = mesh.mass_properties   # density 1
    vol = float(mp["volume"])
    if vol < 0:   # inverted windings
        mesh = mesh.copy()
        mesh.invert()
        mp = mesh.mass_properties
        vol = float(mp["volume"])
    return MassProperties(vol * density, np.asarray(mp["center_mass"], float),
                          np.asarray(mp["inertia"], float) * density, vol, method)


def union_mass_properties(pieces: list[np.ndarray], density: float = 1.0,
                          resolution: int = 64) -> MassProperties:
    """Mass properties of the union of convex pieces (each given by its vertices), integrated
    on a regular grid of ``resolution`` cells along the longest side (cell centres inside any
    piece count, each cell adds its own box inertia). Overlaps are counted once."""
    from scipy.spatial import ConvexHull

    pieces = [np.asarray(v, float) for v in pieces if len(v) >= 4]
    if not pieces:
        raise InputError("union_mass_properties: expected convex pieces with >= 4 vertices")
    lo = np.min([v.min(axis=0) for v in pieces], axis=0)
    hi = np.max([v.max(axis=0) for v in pieces], axis=0)
    h = float(np.max(hi - lo)) / resolution
    n = np.maximum(1, np.ceil((hi - lo) / h).astype(int))
    axes = [lo[i] + (np.arange(n[i]) + 0.5) * h for i in range(3)]
    G = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.zeros(len(G), bool)
    for v in pieces:
        try:
            eq = ConvexHull(v).equations
        except Exception:   # flat piece: no volume
            continue
        sel = np.all((G >= v.min(axis=0)) & (G <= v.max(axis=0)), axis=1) & ~inside
        idx = np.flatnonzero(sel)
        ok = np.all(G[idx] @ eq[:, :3].T + eq[:, 3] <= 1e-12, axis=1)
        inside[idx[ok]] = True
    P = G[inside]
    if len(P) == 0:
        raise InputError("union_mass_properties: the pieces enclose no grid cell")
    cell = h ** 3
    vol = len(P) * cell
    com = P.mean(axis=0)
    d = P - com
    inertia = density * cell * ((d ** 2).sum() * np.eye(3) - d.T @ d)
    inertia += density * vol * h ** 2 / 6 * np.eye(3)
    return MassProperties(vol * density, com, inertia, vol,
                          f"union of {len(pieces)} convex pieces")


def solid_mass_properties(mesh, *, mass: float | None = None, density: float | None = None,
                          pieces: list[np.ndarray] | None = None) -> MassProperties:
    """Mass properties of the solid bounded by ``mesh`` (a trimesh).

    Give ``mass`` (kg; the density follows from the volume) or ``density`` (kg/m³; default
    :data:`DEFAULT_DENSITY`). ``pieces`` (convex vertex arrays) are the fallback for a mesh that
    is not closed (see the module docstring).
    """
    import trimesh

    if mass is not None and not mass > 0:
        raise InputError(f"mass: expected a positive number (kg), got {mass!r}")
    rho = DEFAULT_DENSITY if density is None else float(density)
    if not rho > 0:
        raise InputError(f"density: expected a positive number (kg/m³), got {density!r}")
    if mesh.is_watertight and abs(mesh.volume) > 0:
        mp = _from_closed(mesh, rho, "mesh volume")
    else:
        filled = mesh.copy()
        try:
            filled.merge_vertices()
            filled.fill_holes()
        except Exception:
            pass
        if filled.is_watertight and abs(filled.volume) > 0:
            mp = _from_closed(filled, rho, "mesh volume (holes filled; the mesh is not closed)")
        elif pieces:
            mp = union_mass_properties(pieces, rho)
            mp = MassProperties(mp.mass, mp.com, mp.inertia, mp.volume,
                                mp.method + " (the mesh is not closed)")
        else:
            hull = trimesh.convex.convex_hull(np.asarray(mesh.vertices))
            mp = _from_closed(hull, rho, "convex hull (the mesh is not closed)")
    return mp.with_mass(mass) if mass is not None else mp
