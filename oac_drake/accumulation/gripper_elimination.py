"""Gripper elimination (paper E §4.1, Fig. 7).

The end effector moves with the grasped object, so its contours are confirmed by the motion
prediction just like the object's. Knowing its geometry, the primitives inside the three
bounding boxes of the gripper (housing and two fingers, in the gripper frame G, at the current
jaw opening) are removed. Boxes come from :func:`oac_drake.gripper.gripper_boxes_G`.
"""

from __future__ import annotations

import numpy as np

from oac_drake import gripper as pg70
from oac_drake.errors import InputError
from oac_drake.perception.types import Primitives3D


def points_in_gripper_boxes_G(p_G: np.ndarray, opening: float, margin: float = 0.0,
                              jaw_offset: float = 0.0) -> np.ndarray:
    """(N,) bool: points in G inside the housing or a finger box; the fingers' pair centre is
    shifted by ``jaw_offset`` along y (the jaws are driven independently, so a grasped object
    can sit off-centre: offset = (q_left - q_right) / 2)."""
    p = np.asarray(p_G, float).reshape(-1, 3)
    inside = np.zeros(len(p), bool)
    for b in pg70.gripper_boxes_G(opening, margin):
        c = b.center_G.copy()
        if b.name != "housing":
            c[1] += jaw_offset
        inside |= np.all(np.abs(p - c) <= b.half_extents, axis=1)
    return inside


def gripper_mask_W(p_W: np.ndarray, X_WG: np.ndarray, opening: float, margin: float = 0.005,
                   jaw_offset: float = 0.0) -> np.ndarray:
    """(N,) bool: points given in W that lie inside the gripper's bounding boxes (+ margin)."""
    T = np.asarray(X_WG, float)
    if T.shape != (4, 4):
        raise InputError(f"gripper elimination: X_WG must be 4x4, got {T.shape}")
    p = np.asarray(p_W, float).reshape(-1, 3)
    p_G = (p - T[:3, 3]) @ T[:3, :3]           # R^T (p - t)
    return points_in_gripper_boxes_G(p_G, opening, margin, jaw_offset)


def eliminate_gripper(P: Primitives3D, X_FG: np.ndarray, opening: float, margin: float = 0.005,
                      jaw_offset: float = 0.0) -> tuple[Primitives3D, np.ndarray]:
    """Remove primitives (expressed in frame F, pose of G in F given) inside the gripper boxes.

    Returns (kept primitives, boolean mask of the removed ones)."""
    inside = gripper_mask_W(P.X, X_FG, opening, margin, jaw_offset)
    return P.subset(np.flatnonzero(~inside)), inside
