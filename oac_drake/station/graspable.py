"""Is an object graspable at all? **Ground truth, for evaluation only.**

The unseen-table benchmark counts births among the objects the robot *could* pick up: an object
wider than the PG 70's 70 mm in every direction, or lying where no pose of the gripper that
holds it is reachable, is no failure of perception or of the grasp reflex. :func:`graspability`
decides it from the object's **true mesh at its true pose** (never seen by the robot) and the
robot-only IK (:class:`~oac_drake.station.ik.RobotIk`, a fresh instance: arm, gripper, table; no
objects):

an object is graspable when some EGA-like parallel-jaw grasp (paper E §3: the jaws close along
y_G, approach along z_G — from above, from the side, or tilted by 45°) exists such that

1. the object's surface inside the finger pads' region (±10 mm across the pad, the pad's 30 mm
   depth along the approach) spans at most the opening minus 2 × :data:`CLEARANCE` along the
   closing axis and at least :data:`MIN_WIDTH` (the jaws close on something, force-limited);
2. at both contact sides some surface normals lie in the friction cone about the closing axis
   (μ = :data:`MU`): the jaws do not slide off;
3. the gripper's housing and fingers at that opening, and the volume they sweep while
   approaching along z_G, hold no point of the object, and no part of them is below the table
   top (+2 mm);
4. the arm reaches the grasp pose and the pre-grasp pose (8 cm back along the approach) with a
   collision-free IK solution (table, floor, self).

The candidates are a grid of closing axes (every 15°) and approach directions, and of grasp
centres over the object (1 cm); conditions 1–3 are checked on ~2000 surface samples for every
candidate, 4 (IK, slow) on the first :data:`MAX_IK_CHECKS` that pass 1–3 in a fixed order (the
widest contact region first). EGA2 (opening inside a cavity) is not considered: an object
graspable only from inside counts as not graspable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake import gripper as pg70

#: free space (m) between each jaw and the object when the gripper arrives
CLEARANCE = 0.004
#: narrowest object section the jaws are said to hold (m)
MIN_WIDTH = 0.003
#: friction coefficient of the antipodal check
MU = 0.6
#: candidates sent to the IK per object
MAX_IK_CHECKS = 16
PREGRASP = 0.08
PAD_HALF_X = float(pg70.FINGER_SIZE[0]) / 2
PAD_HALF_Z = float(pg70.PAD_DEPTH) / 2


@dataclass(frozen=True)
class Graspability:
    """The verdict: ``graspable``; ``reason`` (a sentence); ``X_WG``/``opening`` of the grasp
    found (None if none); counts of candidates that fit the jaws (1–3) and that were reachable
    (4), and how many went to the IK."""

    graspable: bool
    reason: str
    X_WG: np.ndarray | None = None
    opening: float | None = None
    fitting: int = 0
    ik_checked: int = 0
    approach: str = ""

    def as_dict(self) -> dict:
        return dict(graspable=bool(self.graspable), reason=self.reason,
                    opening=None if self.opening is None else round(float(self.opening), 4),
                    fitting=int(self.fitting), ik_checked=int(self.ik_checked),
                    approach=self.approach,
                    X_WG=None if self.X_WG is None else np.round(self.X_WG, 5).tolist())


def _frames() -> list[tuple[str, np.ndarray]]:
    """(approach class, R_WG) candidates: z_G the approach, y_G the closing axis."""
    out = []
    for th in np.deg2rad(np.arange(0, 180, 15)):          # from above
        y = np.array([np.cos(th), np.sin(th), 0.0])
        z = np.array([0.0, 0.0, -1.0])
        out.append(("above", np.c_[np.cross(y, z), y, z]))
    for ph in np.deg2rad(np.arange(0, 360, 30)):           # from the side, tilted 45°
        for tilt, cls in ((0.0, "side"), (np.pi / 4, "tilted")):
            z = np.array([np.cos(ph) * np.cos(tilt), np.sin(ph) * np.cos(tilt), -np.sin(tilt)])
            y_h = np.array([-np.sin(ph), np.cos(ph), 0.0])     # horizontal closing
            out.append((cls, np.c_[np.cross(y_h, z), y_h, z]))
            if cls == "side":                                   # vertical closing
                y_v = np.cross(z, y_h)
                y_v = y_v if y_v[2] > 0 else -y_v
                out.append((cls, np.c_[np.cross(y_v, z), y_v, z]))
    return out


def _swept_boxes(opening: float):
    """The gripper's boxes in G at ``opening``, each extended backwards (-z_G) by the approach
    (what it sweeps while moving in along +z_G)."""
    out = []
    for b in pg70.gripper_boxes_G(opening):
        c, h = np.array(b.center_G, float), np.array(b.half_extents, float)
        lo, hi = c - h, c + h
        lo[2] -= PREGRASP + 0.1
        out.append((lo, hi))
    return out


def fitting_grasps(points_W: np.ndarray, normals_W: np.ndarray, table_z: float = 0.0,
                   step: float = 0.01) -> list[tuple[float, str, np.ndarray, float]]:
    """Candidate grasps meeting conditions 1–3 (module docstring) for the surface samples
    ``points_W`` with unit normals ``normals_W``: ``(score, approach class, X_WG, opening)``,
    best (widest contact region) first."""
    P = np.asarray(points_W, float)
    N = np.asarray(normals_W, float)
    cos_cone = np.cos(np.arctan(MU))
    cands = []
    for cls, R in _frames():
        q = P @ R                         # points in G axes (about W's origin)
        nq = N @ R
        x, y, z = q[:, 0], q[:, 1], q[:, 2]
        for x0 in np.arange(x.min(), x.max() + step, step):
            sx = np.abs(x - x0) <= PAD_HALF_X
            if not sx.any():
                continue
            zs = z[sx]
            for z0 in np.arange(zs.min() + PAD_HALF_Z * 0.3, zs.max() + PAD_HALF_Z, step):
                sel = sx & (np.abs(z - z0) <= PAD_HALF_Z)
                if sel.sum() < 6:
                    continue
                ys = y[sel]
                lo_y, hi_y = float(ys.min()), float(ys.max())
                width = hi_y - lo_y
                if not (MIN_WIDTH <= width <= pg70.MAX_OPENING - 2 * CLEARANCE):
                    continue
                ny = nq[sel, 1]
                near_lo = ys < lo_y + 0.002
                near_hi = ys > hi_y - 0.002
                if not ((np.abs(ny[near_lo]) >= cos_cone).any()
                        and (np.abs(ny[near_hi]) >= cos_cone).any()):
                    continue
                y0 = (lo_y + hi_y) / 2
                opening = min(pg70.MAX_OPENING, width + 2 * CLEARANCE)
                c = np.array([x0, y0, z0])
                p_G = q - c
                hit = False
                for blo, bhi in _swept_boxes(opening):
                    if np.any(np.all((p_G >= blo) & (p_G <= bhi), axis=1)):
                        hit = True
                        break
                if hit:
                    continue
                X = np.eye(4)
                X[:3, :3] = R
                X[:3, 3] = R @ c
                corners = _gripper_corners_W(X, opening)
                if corners[:, 2].min() < table_z + 0.002:
                    continue
                cands.append((float(sel.sum()), cls, X, float(opening)))
    cands.sort(key=lambda t: -t[0])
    return cands


def _gripper_corners_W(X_WG: np.ndarray, opening: float) -> np.ndarray:
    pts = []
    for b in pg70.gripper_boxes_G(opening):
        c, h = np.asarray(b.center_G, float), np.asarray(b.half_extents, float)
        for sx in (-1, 1):
            for sy in (-1, 1):
                for sz in (-1, 1):
                    pts.append(c + h * [sx, sy, sz])
    p = np.asarray(pts)
    return p @ X_WG[:3, :3].T + X_WG[:3, 3]


def graspability(mesh_W, ik=None, *, q_home=None, table_z: float = 0.0, samples: int = 2000,
                 seed: int = 0, max_ik_checks: int = MAX_IK_CHECKS) -> Graspability:
    """Decide from the true mesh ``mesh_W`` (trimesh, in W at its true pose) whether some
    EGA-like grasp fits the jaws and is reachable (module docstring). ``ik``: a
    :class:`~oac_drake.station.ik.RobotIk` (a fresh one, seeded ``seed``, if None); ``q_home``:
    the IK's seed posture (default: the station's home). Evaluation only."""
    import trimesh

    from oac_drake.errors import IkError

    pts, fidx = trimesh.sample.sample_surface_even(mesh_W, samples, seed=seed)
    if len(pts) < samples // 2:
        pts, fidx = trimesh.sample.sample_surface(mesh_W, samples, seed=seed)
    nrm = np.asarray(mesh_W.face_normals)[fidx]
    pts = np.vstack([pts, np.asarray(mesh_W.vertices)])
    nrm = np.vstack([nrm, np.asarray(mesh_W.vertex_normals)])
    cands = fitting_grasps(pts, nrm, table_z)
    if not cands:
        ext = np.ptp(np.asarray(mesh_W.vertices), axis=0) * 1000
        return Graspability(False, f"no parallel-jaw grasp fits the {pg70.MAX_OPENING * 1000:.0f} "
                                   f"mm jaws without touching it or the table (size "
                                   f"{ext[0]:.0f} × {ext[1]:.0f} × {ext[2]:.0f} mm)")
    if ik is None:
        from oac_drake.station.ik import RobotIk

        ik = RobotIk(seed=seed + 1)
    if q_home is None:
        from oac_drake.scenario import Scenario

        q_home = np.deg2rad(np.asarray(Scenario().arm_home_deg, float))
    # IK on a spread of candidates: the best of each approach class first, then the rest
    order, seen = [], set()
    for cls in ("above", "tilted", "side"):
        for k, c in enumerate(cands):
            if c[1] == cls and k not in seen:
                order.append(k)
                seen.add(k)
                break
    order += [k for k in range(len(cands)) if k not in seen]
    checked, last = 0, ""
    for k in order[:max_ik_checks]:
        _, cls, X, opening = cands[k]
        checked += 1
        pre = X.copy()
        pre[:3, 3] -= X[:3, 2] * PREGRASP
        try:
            q = ik.solve(X, q_home, q_home, jaw_opening=opening)
            ik.solve(pre, q, q_home, jaw_opening=opening)
        except IkError as e:
            last = str(e)
            continue
        return Graspability(True, f"a grasp from {cls} fits ({opening * 1000:.0f} mm opening) "
                                  f"and is reachable", X, opening, len(cands), checked, cls)
    return Graspability(False, f"{len(cands)} grasps fit the jaws, none of the {checked} "
                               f"checked is reachable ({last[:120]})", None, None, len(cands),
                        checked)
