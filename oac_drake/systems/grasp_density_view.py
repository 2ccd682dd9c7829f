"""Grasp densities in Meshcat: samples of an object's grasp density
(:class:`oac_drake.cognition.grasp_density.GraspDensity`) drawn as small PG 70 grippers at the
object's pose, coloured by their estimated success probability (red 0 → green 1).

Each gripper is three segments in its frame G (:mod:`oac_drake.gripper`: +z the approach, ±y
the jaws): the palm across the opening, the two fingers up to the pads' centre (G's origin) and
a stem back towards the flange.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Meshcat, Rgba

#: colour bins of the success probability
N_BINS = 5


def gripper_segments_G(opening: float, palm: float = 0.03, stem: float = 0.03):
    """The four segments of one gripper drawing in G — the palm across the opening, the two
    fingers up to the pads' centre, the stem — as (4, 3) starts and (4, 3) ends."""
    h = max(float(opening), 0.01) / 2
    s = np.array([[0, -h, -palm], [0, -h, -palm], [0, h, -palm], [0, 0, -palm]], float)
    e = np.array([[0, h, -palm], [0, -h, 0.0], [0, h, 0.0], [0, 0, -palm - stem]], float)
    return s, e


def draw_grasp_density(meshcat: Meshcat, density, X_WO: np.ndarray,
                       path: str = "/oac/grasp_density", n: int = 40,
                       rng: np.random.Generator | int = 0, line_width: float = 2.0) -> int:
    """Draw ``n`` samples of ``density`` at the object pose ``X_WO`` under ``path`` (replacing
    what was there); returns how many were drawn."""
    meshcat.Delete(path)
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    P, Q, _, opening, _ = density.sample(int(n), rng)
    prob = density.success_probability(P, Q)
    from oac_drake.geometry import quaternion as qt

    R = qt.to_matrix(Q)
    X_WO = np.asarray(X_WO, float)
    bins = np.minimum((prob * N_BINS).astype(int), N_BINS - 1)
    for b in range(N_BINS):
        sel = np.flatnonzero(bins == b)
        if not sel.size:
            continue
        starts, ends = [], []
        for i in sel:
            s, e = gripper_segments_G(opening[i])
            for a, out in ((s, starts), (e, ends)):
                p_O = a @ R[i].T + P[i]
                out.append(p_O @ X_WO[:3, :3].T + X_WO[:3, 3])
        t = (b + 0.5) / N_BINS
        meshcat.SetLineSegments(f"{path}/p{b}", np.asfortranarray(np.vstack(starts).T),
                                np.asfortranarray(np.vstack(ends).T), line_width,
                                Rgba(1.0 - t, t, 0.1, 1.0))
    return int(len(P))
