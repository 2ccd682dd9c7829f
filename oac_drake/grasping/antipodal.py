"""Random antipodal parallel-jaw grasps: the baseline the MVBB box grasps are compared with.

A pair of object points (p1, p2) is antipodal for a parallel-jaw gripper with friction mu when
the line p1-p2 lies inside both friction cones: |n_i . d| >= cos(atan(mu)) with d the unit
direction p1 -> p2 and n_i the (unoriented) surface normals. :func:`random_antipodal_grasps`
draws random surface points, pairs each with the best-aligned point within the gripper's opening,
then draws a random approach direction orthogonal to the closing axis (from above or the side),
and keeps the grasp if the gripper's boxes contain no object point and stay above the table.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from oac_drake import gripper as pg70
from oac_drake.grasping.grasp_quality import estimate_normals
from oac_drake.grasping.mvbb import _as_points


def random_antipodal_grasps(points_W, num: int = 1, mu: float = 0.5, seed: int = 0,
                            table_z: float | None = 0.0, max_opening: float = pg70.MAX_OPENING,
                            clearance: float = 0.004, max_tries: int = 4000
                            ) -> list[tuple[np.ndarray, float]]:
    """Up to ``num`` random collision-free antipodal grasps ``(X_WG, opening)``."""
    pts = _as_points(points_W, "points_W")
    rng = np.random.default_rng(seed)
    nrm = estimate_normals(pts)
    tree = cKDTree(pts)
    cos_cone = np.cos(np.arctan(mu))
    out: list[tuple[np.ndarray, float]] = []
    for _ in range(max_tries):
        if len(out) >= num:
            break
        i = int(rng.integers(len(pts)))
        p1, n1 = pts[i], nrm[i]
        cand = np.array(tree.query_ball_point(p1, max_opening - clearance), dtype=np.int64)
        if len(cand) < 2:
            continue
        d = pts[cand] - p1
        dist = np.linalg.norm(d, axis=1)
        ok = dist > 0.005
        if not ok.any():
            continue
        cand, d, dist = cand[ok], d[ok], dist[ok]
        u = d / dist[:, None]
        a1 = np.abs(u @ n1)
        a2 = np.abs(np.einsum("ij,ij->i", u, nrm[cand]))
        good = (a1 >= cos_cone) & (a2 >= cos_cone)
        if not good.any():
            continue
        # the farthest aligned point: the opposite side of the object, not a neighbour
        j = cand[good][np.argmax(dist[good])]
        y = pts[j] - p1
        width = float(np.linalg.norm(y))
        y /= width
        centre = 0.5 * (p1 + pts[j])
        # random approach direction orthogonal to y, from above or the side
        v = rng.normal(size=3)
        z = v - (v @ y) * y
        if np.linalg.norm(z) < 1e-9:
            continue
        z /= np.linalg.norm(z)
        if table_z is not None and z[2] > 0:
            z = -z
        x = np.cross(y, z)
        X = np.eye(4)
        X[:3, :3] = np.stack([x, y, z], axis=1)
        X[:3, 3] = centre
        opening = float(min(max_opening, width + 0.02))
        p_G = (pts - centre) @ X[:3, :3]
        if pg70.points_in_gripper_boxes(p_G, opening).any():
            continue
        if table_z is not None:
            signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                              for sz in (-1, 1)], float)
            low = min(float(((b.center_G + signs * b.half_extents) @ X[:3, :3].T
                             + centre)[:, 2].min()) for b in pg70.gripper_boxes_G(opening))
            if low < table_z + 0.002:
                continue
        out.append((X, opening))
    return out
