"""Test shapes for the MVBB decomposition (paper C §V, Fig. 6 / Table I analogues).

The paper used four complete, dense, noise-free vertex models (Mug 1 725 points, Duck 1 824,
Homer 5 103, Stanford Bunny 35 947). We cannot ship those, so we generate deterministic stand-ins:

* :func:`bunny_like_points` — a dense "bunny-like scan": the surface of a union of ellipsoids
  (body, haunch, head, two long ears, tail), sampled to 35 947 points by default.
* :func:`object_surface_points` — surface samples of a built-in object of
  :mod:`oac_drake.objects` (``mug``, ``duck``, ...), with the parts' hidden inner surfaces
  removed, so the points are what a complete scan of the object would see.
* :func:`box_points`, :func:`two_boxes_points` — boxes for the tests.

All are seeded and need only numpy/trimesh. :func:`write_shapes` writes them as PLY files under
``models/shapes/``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from oac_drake.errors import InputError
from oac_drake.resources import model_path

SHAPES_DIR = model_path("shapes")

# (centre, semi-axes, rotation about y in rad) of the bunny-like ellipsoids, metres
_BUNNY = [
    ((0.000, 0.000, 0.055), (0.070, 0.050, 0.052), 0.20),    # body
    ((-0.035, 0.000, 0.040), (0.045, 0.052, 0.042), 0.00),   # haunch
    ((0.062, 0.000, 0.100), (0.033, 0.030, 0.030), -0.30),   # head
    ((0.052, 0.016, 0.150), (0.011, 0.008, 0.045), -0.35),   # left ear
    ((0.060, -0.018, 0.148), (0.011, 0.008, 0.043), -0.10),  # right ear
    ((-0.078, 0.000, 0.060), (0.014, 0.014, 0.014), 0.00),   # tail
]


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _ellipsoid_union_surface(ells, n: int, rng: np.random.Generator) -> np.ndarray:
    areas = []
    for _, (a, b, c), _ in ells:  # Knud Thomsen's approximation of the ellipsoid area
        p = 1.6075
        areas.append(4 * np.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3) ** (1 / p))
    w = np.array(areas) / np.sum(areas)
    out = []
    have = 0
    while have < n:
        m = int(1.6 * (n - have)) + 64
        which = rng.choice(len(ells), size=m, p=w)
        d = rng.normal(size=(m, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        pts = np.empty((m, 3))
        for k, (c, ax, ang) in enumerate(ells):
            sel = which == k
            pts[sel] = (d[sel] * np.asarray(ax)) @ _rot_y(ang).T + np.asarray(c)
        keep = np.ones(m, dtype=bool)
        for k, (c, ax, ang) in enumerate(ells):  # drop points inside another ellipsoid
            loc = ((pts - np.asarray(c)) @ _rot_y(ang)) / np.asarray(ax)
            inside = (loc ** 2).sum(axis=1) < 1.0 - 1e-9
            keep &= ~(inside & (which != k))
        out.append(pts[keep])
        have += int(keep.sum())
    return np.vstack(out)[:n]


def bunny_like_points(n: int = 35947, seed: int = 0) -> np.ndarray:
    """A dense bunny-like scan (N, 3) in metres, resting on z = 0 (about 0.17 x 0.10 x 0.19 m)."""
    if n < 10:
        raise InputError(f"n: expected at least 10 points, got {n}")
    pts = _ellipsoid_union_surface(_BUNNY, n, np.random.default_rng(seed))
    pts[:, 2] -= pts[:, 2].min()
    return pts


def object_surface_points(name: str, n: int = 2000, seed: int = 0, scale: float = 1.0,
                          physical: bool = False) -> np.ndarray:
    """Surface samples (N, 3) of the built-in object ``name`` in its frame O (hidden inner
    surfaces of overlapping parts removed).

    ``physical=False`` samples the visual surface (what a camera sees); ``physical=True`` the
    surface the physics engine uses: the collision parts, meshes as their convex pieces
    (:func:`oac_drake.objects.collision_meshes`), e.g. a mug with its cavity and handle.
    """
    import trimesh

    from oac_drake.objects import collision_meshes, get_object, part_mesh

    spec = get_object(name)
    if physical:
        parts = collision_meshes(spec, scale)
    else:
        parts = [part_mesh(p, scale) for p in spec.parts if p.visual]
    areas = np.array([m.area for m in parts])
    rng = np.random.default_rng(seed)
    out, have = [], 0
    while have < n:
        m_tot = int(1.5 * (n - have)) + 64
        counts = rng.multinomial(m_tot, areas / areas.sum())
        chunk = []
        for k, (m, c) in enumerate(zip(parts, counts)):
            if c == 0:
                continue
            p, _ = trimesh.sample.sample_surface(m, int(c), seed=int(rng.integers(2**31)))
            keep = np.ones(len(p), dtype=bool)
            for j, other in enumerate(parts):
                if j != k and other.is_watertight:
                    keep &= ~other.contains(p)
            chunk.append(p[keep])
        pts = np.vstack(chunk)
        out.append(pts[rng.permutation(len(pts))])
        have += len(pts)
    return np.vstack(out)[:n]


def box_points(extent=(0.1, 0.06, 0.04), n: int = 500, seed: int = 0, surface: bool = True,
               R: np.ndarray | None = None, center=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Points on the surface (or in the volume) of a box, optionally rotated/translated."""
    rng = np.random.default_rng(seed)
    e = np.asarray(extent, dtype=np.float64)
    p = (rng.random((n, 3)) - 0.5) * e
    if surface:
        ax = rng.integers(0, 3, size=n)
        side = rng.choice([-0.5, 0.5], size=n)
        p[np.arange(n), ax] = side * e[ax]
        # make sure all 8 corners are present so the box is exactly spanned
        corners = np.array([[sx, sy, sz] for sx in (-.5, .5) for sy in (-.5, .5)
                            for sz in (-.5, .5)]) * e
        p[:8] = corners
    if R is not None:
        p = p @ np.asarray(R).T
    return p + np.asarray(center, dtype=np.float64)


def two_boxes_points(n: int = 800, gap: float = 0.1, seed: int = 0) -> np.ndarray:
    """Two well-separated boxes of different size (for the split tests)."""
    a = box_points((0.06, 0.05, 0.04), n // 2, seed, center=(0, 0, 0))
    b = box_points((0.04, 0.05, 0.07), n - n // 2, seed + 1, center=(0.05 + gap, 0, 0.01))
    return np.vstack([a, b])


def shape_points(name: str, seed: int = 0) -> np.ndarray:
    """The benchmark shapes: ``bunny`` (35 947 points), ``mug`` (1 725), ``duck`` (1 824) — the
    paper's point counts — or any built-in object name (2 000 points)."""
    if name == "bunny":
        return bunny_like_points(35947, seed)
    counts = {"mug": 1725, "duck": 1824}
    return object_surface_points(name, counts.get(name, 2000), seed)


def write_shapes(directory: Path = SHAPES_DIR) -> list[Path]:
    """Write the benchmark shapes as PLY (``bunny_like.ply``, ``mug.ply``, ``duck.ply``)."""
    from oac_drake.geometry.pointcloud_io import save_ply

    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for name, fname in (("bunny", "bunny_like.ply"), ("mug", "mug.ply"), ("duck", "duck.ply")):
        out.append(save_ply(directory / fname, shape_points(name)))
    return out


if __name__ == "__main__":
    for p in write_shapes():
        print(p, p.stat().st_size, "bytes")
