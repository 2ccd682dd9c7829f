"""Grasp hypotheses from the faces of the MVBB decomposition (paper C §VI-A, Fig. 9, Table III).

Every leaf box has six faces; each face gives two hypotheses, the gripper approaching along the
face's inward normal with its closing axis parallel to one of the two box edges spanning the face
(12 hypotheses per box: "It is clear that the number of overall faces is 12 times the number of
boxes"). Hypotheses are removed when

* the face is *blocked* by a neighbouring leaf box: a thin slab in front of the face (depth
  ``slab_depth``, the face shrunk by ``slab_shrink``) overlaps another leaf box (separating-axis
  test of oriented boxes);
* the face looks into the supporting table (outward normal pointing down, ``table_z`` given);
* the box is wider along the closing axis than the PG 70 can open (``max_opening`` minus a
  clearance), or the gripper would have to enter the table.

Two approach strategies, as in the paper (GraspIt!'s Barrett hand there, the PG 70 here):

* **backup**: start at ``standoff`` from the face centre along its normal, move along the approach
  until the first contact of any gripper box (housing or fingers, :func:`oac_drake.gripper.
  gripper_boxes_G` at the pre-grasp opening) with the object's points or with the table, then
  retreat ``backup`` and close;
* **pinch**: move the grasp centre to the depth of the box centre ("force a grasp on the centre of
  mass"), stopping earlier if a contact or the table comes first.

The boxes are "physically invisible": contacts and the quality (epsilon, L1 GWS volume,
:mod:`oac_drake.grasping.grasp_quality`) are computed on the real object points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake import gripper as pg70
from oac_drake.errors import InputError
from oac_drake.grasping.fit_split import BoxTree
from oac_drake.grasping.grasp_quality import DEFAULT_MU, estimate_normals, grasp_quality
from oac_drake.grasping.mvbb import _as_points

BACKUP, PINCH = 0, 1
STRATEGY_NAMES = ("backup", "pinch")

# reasons a hypothesis is not valid
OK, BLOCKED_BY_BOX, BLOCKED_BY_TABLE, TOO_WIDE, TABLE_COLLISION, NO_CONTACT = range(6)
REASONS = ("ok", "face blocked by a neighbouring box", "face blocked by the table",
           "wider than the gripper opening", "gripper would enter the table",
           "a pad touches nothing")


@dataclass(frozen=True)
class GraspHypotheses:
    """Box grasp hypotheses (struct of arrays, H rows), sorted best first.

    ``X_WG`` (H, 4, 4) grasp poses; ``box`` (H,) the tree node; ``face`` (H,) 0..5 = 2 * axis +
    (0 for the -axis face, 1 for +axis); ``closing_axis`` (H,) box axis along the jaws;
    ``width`` (H,) box extent along the closing axis; ``opening`` (H,) pre-grasp jaw width;
    ``strategy`` (H,) 0 backup / 1 pinch; ``reason`` (H,) 0 if valid else the REASONS index;
    ``epsilon``, ``volume`` (H,) grasp quality (0 if invalid or not force closure);
    ``squeeze_angle`` (H,) largest pad-normal angle to the closing axis (rad, NaN if invalid);
    ``score`` (H,) the ranking key.
    """

    X_WG: np.ndarray
    box: np.ndarray
    face: np.ndarray
    closing_axis: np.ndarray
    width: np.ndarray
    opening: np.ndarray
    strategy: np.ndarray
    reason: np.ndarray
    epsilon: np.ndarray
    volume: np.ndarray
    squeeze_angle: np.ndarray
    score: np.ndarray

    def __len__(self) -> int:
        return len(self.box)

    @property
    def valid(self) -> np.ndarray:
        return self.reason == OK

    @property
    def force_closure(self) -> np.ndarray:
        return self.valid & (self.epsilon > 0)

    def select(self, mask) -> "GraspHypotheses":
        return GraspHypotheses(*(getattr(self, f)[mask] for f in self.__dataclass_fields__))

    def as_dicts(self) -> list[dict]:
        out = []
        for i in range(len(self)):
            out.append({"box": int(self.box[i]), "face": int(self.face[i]),
                        "closing_axis": int(self.closing_axis[i]),
                        "strategy": STRATEGY_NAMES[int(self.strategy[i])],
                        "width": float(self.width[i]), "opening": float(self.opening[i]),
                        "valid": bool(self.reason[i] == OK), "reason": REASONS[int(self.reason[i])],
                        "epsilon": float(self.epsilon[i]), "volume": float(self.volume[i]),
                        "squeeze_angle_deg": (None if not np.isfinite(self.squeeze_angle[i])
                                              else float(np.degrees(self.squeeze_angle[i]))),
                        "X_WG": [[float(v) for v in row] for row in self.X_WG[i]]})
        return out


def obb_overlap(c1, R1, h1, c2, R2, h2, eps: float = 1e-12) -> bool:
    """Separating-axis test of two oriented boxes (centres, axes as columns, half extents)."""
    R = R1.T @ R2
    t = R1.T @ (np.asarray(c2) - np.asarray(c1))
    A = np.abs(R) + eps
    for i in range(3):
        if abs(t[i]) > h1[i] + A[i] @ h2:
            return False
    for j in range(3):
        if abs(t @ R[:, j]) > h1 @ A[:, j] + h2[j]:
            return False
    for i in range(3):
        for j in range(3):
            i1, i2 = (i + 1) % 3, (i + 2) % 3
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            ra = h1[i1] * A[i2, j] + h1[i2] * A[i1, j]
            rb = h2[j1] * A[i, j2] + h2[j2] * A[i, j1]
            if abs(t[i2] * R[i1, j] - t[i1] * R[i2, j]) > ra + rb:
                return False
    return True


def _first_contact(p_G0: np.ndarray, boxes) -> float:
    """Distance the gripper can move along +z_G from the start pose before any of its boxes
    touches a point (inf if none is in the way)."""
    s = np.inf
    for b in boxes:
        lo, hi = b.center_G - b.half_extents, b.center_G + b.half_extents
        m = ((p_G0[:, 0] >= lo[0]) & (p_G0[:, 0] <= hi[0]) & (p_G0[:, 1] >= lo[1])
             & (p_G0[:, 1] <= hi[1]) & (p_G0[:, 2] >= hi[2]))
        if m.any():
            s = min(s, float((p_G0[m, 2] - hi[2]).min()))
    return s


def _box_corners_G(boxes) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return np.vstack([b.center_G + signs * b.half_extents for b in boxes])


def box_grasp_hypotheses(points_W, tree: BoxTree, table_z: float | None = 0.0,
                         strategies=("backup", "pinch"), nodes=None,
                         max_opening: float = pg70.MAX_OPENING, clearance: float = 0.002,
                         preopen_margin: float = 0.02, standoff: float = 0.25,
                         backup: float = 0.005, table_clearance: float = 0.002,
                         slab_depth: float = 0.01, slab_shrink: float = 0.8,
                         mu: float = DEFAULT_MU, max_points: int = 6000, seed: int = 0
                         ) -> GraspHypotheses:
    """The 12 hypotheses of every leaf box of ``tree`` (or of ``nodes``) for each strategy,
    filtered and ranked by (force closure, epsilon, volume). ``points_W`` are the object points
    (same frame as the tree), ``table_z`` the height of the supporting plane (None: no table).
    """
    pts = _as_points(points_W, "points_W")
    strat = []
    for s in strategies:
        if s not in STRATEGY_NAMES:
            raise InputError(f"strategies: unknown strategy '{s}'; expected backup or pinch")
        strat.append(STRATEGY_NAMES.index(s))
    if len(pts) > max_points:
        pts = pts[np.random.default_rng(seed).choice(len(pts), max_points, replace=False)]
    normals = estimate_normals(pts)
    center = pts.mean(axis=0)
    radius = float(np.max(np.linalg.norm(pts - center, axis=1)))
    node_ids = tree.leaves if nodes is None else np.asarray(nodes, dtype=np.int64)
    pad_hx, pad_hz = 0.5 * pg70.FINGER_SIZE[0], 0.5 * pg70.PAD_DEPTH
    rows = {k: [] for k in ("X_WG", "box", "face", "closing_axis", "width", "opening",
                            "strategy", "reason", "epsilon", "volume", "squeeze_angle")}
    for b in node_ids:
        c, R, e = tree.centers[b], tree.rotations[b], tree.extents[b]
        for axis in range(3):
            for side in (0, 1):
                sgn = 1.0 if side else -1.0
                n = sgn * R[:, axis]
                fc = c + 0.5 * e[axis] * n
                # blocked by a neighbouring leaf box?
                blocked = False
                half_slab = 0.5 * e * slab_shrink
                half_slab[axis] = 0.5 * slab_depth
                slab_c = fc + n * (0.5 * slab_depth + 1e-6)
                for o in node_ids:
                    if o != b and obb_overlap(slab_c, R, half_slab, tree.centers[o],
                                              tree.rotations[o], 0.5 * tree.extents[o]):
                        blocked = True
                        break
                face_reason = BLOCKED_BY_BOX if blocked else OK
                if face_reason == OK and table_z is not None and n[2] < -0.7:
                    face_reason = BLOCKED_BY_TABLE
                for close_axis in [a for a in range(3) if a != axis]:
                    z_G = -n
                    y_G = R[:, close_axis]
                    x_G = np.cross(y_G, z_G)
                    R_WG = np.stack([x_G, y_G, z_G], axis=1)
                    width = float(e[close_axis])
                    opening = float(min(max_opening, width + preopen_margin))
                    boxes = pg70.gripper_boxes_G(opening)
                    p0 = fc + n * standoff
                    p_G0 = (pts - p0) @ R_WG
                    s_contact = _first_contact(p_G0, boxes)
                    s_table = np.inf
                    if table_z is not None:
                        cz = (_box_corners_G(boxes) @ R_WG.T + p0)[:, 2]
                        if z_G[2] < -1e-9:
                            s_table = float(((cz - table_z - table_clearance) / -z_G[2]).min())
                        elif cz.min() < table_z + table_clearance:
                            s_table = -np.inf
                    for st in strat:
                        reason = face_reason
                        if reason == OK and width > max_opening - clearance:
                            reason = TOO_WIDE
                        s_center = standoff + 0.5 * e[axis]
                        if st == BACKUP:
                            s = (s_contact - backup) if np.isfinite(s_contact) else s_center
                        else:
                            s = min(s_center, s_contact)
                        s = min(s, s_table)
                        reach = standoff - 0.5 * pg70.PAD_DEPTH  # pad front at the face
                        if reason == OK and (not np.isfinite(s) or s < reach):
                            # the pads cannot even reach the face without entering the table
                            reason = TABLE_COLLISION
                        X = np.eye(4)
                        X[:3, :3] = R_WG
                        X[:3, 3] = p0 + (s if np.isfinite(s) else standoff) * z_G
                        eps = vol = 0.0
                        squeeze = np.nan
                        if reason == OK:
                            q = grasp_quality(pts, X, opening, pad_hx, pad_hz, mu=mu,
                                              center_W=center, torque_radius=radius,
                                              normals_W=normals)
                            if q.num_contacts == 0:
                                reason = NO_CONTACT
                            eps, vol, squeeze = q.epsilon, q.volume, q.squeeze_angle
                        rows["X_WG"].append(X)
                        rows["box"].append(int(b))
                        rows["face"].append(2 * axis + side)
                        rows["closing_axis"].append(close_axis)
                        rows["width"].append(width)
                        rows["opening"].append(opening)
                        rows["strategy"].append(st)
                        rows["reason"].append(reason)
                        rows["epsilon"].append(eps)
                        rows["volume"].append(vol)
                        rows["squeeze_angle"].append(squeeze)
    H = {k: np.asarray(v) for k, v in rows.items()}
    if len(H["box"]) == 0:
        H["X_WG"] = np.zeros((0, 4, 4))
    valid = H["reason"] == OK
    # a scalar summary of the ranking (valid, force closure, epsilon)
    score = np.where(valid, 1.0 + (H["epsilon"] > 0) + H["epsilon"] + 1e-3 * H["volume"], 0.0)
    # rank: valid first, then force closure, then epsilon, then (for grasps without force
    # closure) the smaller squeeze angle, then volume
    sq = np.where(np.isfinite(H["squeeze_angle"]), H["squeeze_angle"], np.pi)
    order = np.lexsort((-H["volume"], sq, -H["epsilon"], -(H["epsilon"] > 0).astype(int),
                        -valid.astype(int)))
    H["score"] = score
    return GraspHypotheses(**{k: np.asarray(v)[order] for k, v in H.items()})
