"""What the exploring robot decides before each grasp, as pure functions (no Drake): which of
an observation's EGAs to try in which order, why there is nothing to try, and whether an
object's budget is used up. The explore sequencer (:mod:`oac_drake.systems.explore_sequencer`)
calls them; none of this is in paper E, which stops after its first failure."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.cognition.records import Stage


@dataclass(frozen=True)
class Budget:
    """The patient reflex's budget per object: attempts, looks (frames observed) and simulated
    seconds."""

    attempts: int = 12
    looks: int = 10
    seconds: float = 300.0

    def used_up(self, attempts: int, looks: int, seconds: float,
                another_look: bool = True) -> str | None:
        """Why the budget is used up for another attempt (``another_look``: and a look before
        it); None when it is not."""
        if attempts >= self.attempts:
            return f"{self.attempts} attempts"
        if another_look and looks >= self.looks:
            return f"{self.looks} observations"
        if seconds >= self.seconds:
            return f"{self.seconds:.0f} s"
        return None


def near_tried(X_a: np.ndarray, X_tried, tol_m: float = 0.01, tol_deg: float = 20.0
               ) -> np.ndarray:
    """(M,) True where a candidate pose (M, 4, 4) is near (≤ ``tol_m``, ≤ ``tol_deg``) one of
    the poses in ``X_tried`` — a grasp the robot already tried in this scene."""
    X_a = np.asarray(X_a, float).reshape(-1, 4, 4)
    out = np.zeros(len(X_a), bool)
    c = np.cos(np.deg2rad(tol_deg))
    for X in X_tried:
        X = np.asarray(X, float)
        d = np.linalg.norm(X_a[:, :3, 3] - X[:3, 3], axis=1)
        # the jaws are symmetric about the approach: the closing axis's sign does not matter
        same_z = np.einsum("mi,i->m", X_a[:, :3, 2], X[:3, 2]) >= c
        same_y = np.abs(np.einsum("mi,i->m", X_a[:, :3, 1], X[:3, 1])) >= c
        out |= (d <= tol_m) & same_z & same_y
    return out


def in_regions(p_W: np.ndarray, regions, radius: float = 0.06) -> np.ndarray:
    """(M,) True where a position (M, ≥2) lies within ``radius`` (horizontally) of one of the
    ``regions`` ((x, y) centres the explorer gave up)."""
    p = np.asarray(p_W, float).reshape(-1, 3)[:, :2] if len(p_W) else np.zeros((0, 2))
    out = np.zeros(len(p), bool)
    for c in regions:
        out |= np.linalg.norm(p - np.asarray(c, float), axis=1) <= radius
    return out


#: EGAs this close (m, horizontally) to a spot where the explorer parked a born object are
#: left out: it is known already (its edges lie up to ~6 cm from the spot, the grasp offset
#: adds a little)
PARKED_RADIUS = 0.08


#: primitives this close (m, horizontally) chain into one parked object (:func:`parked_points`)
PARKED_LINK = 0.025
#: EGAs this close (m, horizontally) to a point of a parked object are left out
PARKED_MARGIN = 0.03


def parked_points(points_W: np.ndarray, parked, radius: float = PARKED_RADIUS,
                  link: float = PARKED_LINK) -> np.ndarray:
    """The seen points (horizontal (x, y)) of the objects the explorer parked: those within
    ``radius`` of a parking spot, grown by every point that chains to them in steps of at most
    ``link`` — a parked object that toppled or was pushed off its spot still reaches back to
    it. From the current observation (``points_W``: e.g. its 3D primitives), so it follows the
    objects where they are now, not where they were put. Not in the paper. Returns (K, 2)."""
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    p = np.asarray(points_W, float).reshape(-1, 3)[:, :2] if len(points_W) else np.zeros((0, 2))
    if not len(p) or not len(parked):
        return np.zeros((0, 2))
    seed = in_regions(np.c_[p, np.zeros(len(p))], parked, radius)
    if not seed.any():
        return np.zeros((0, 2))
    tree = cKDTree(p)
    _, label = connected_components(tree.sparse_distance_matrix(tree, link,
                                                                output_type="coo_matrix"),
                                    directed=False)
    return p[np.isin(label, np.unique(label[seed]))]


def trial_order(X_WG: np.ndarray, X_tried, regions=(), parked=(), points_W=None
                ) -> tuple[np.ndarray, int]:
    """The order in which to try ranked EGAs (M, 4, 4): their rank order, those near an
    attempt that failed last, those in a given-up region or within :data:`PARKED_RADIUS` of
    a spot where a born object was parked (``parked``: (x, y) centres) left out — and, given
    the observation's points (``points_W``), those within :data:`PARKED_MARGIN` of a parked
    object's points (:func:`parked_points`). The two rules overlap but neither replaces the
    other: the spot rule also holds when the parked object's edges are not seen (occluded, too
    dark), the points rule follows an object that left its spot. Returns (indices, how many
    were moved last)."""
    X_WG = np.asarray(X_WG, float).reshape(-1, 4, 4)
    demote = near_tried(X_WG, X_tried)
    keep = ~in_regions(X_WG[:, :3, 3], regions) & \
        ~in_regions(X_WG[:, :3, 3], parked, PARKED_RADIUS)
    if points_W is not None and len(parked) and len(X_WG):
        q = parked_points(points_W, parked)
        if len(q):
            from scipy.spatial import cKDTree

            d, _ = cKDTree(q).query(X_WG[:, :2, 3])
            keep &= d > PARKED_MARGIN
    order = np.r_[np.flatnonzero(keep & ~demote), np.flatnonzero(keep & demote)].astype(int)
    return order, int(np.sum(keep & demote))


def nothing_to_try(proposal, fresh: int, given: bool = False) -> tuple[Stage, str]:
    """Why an observation gives nothing to try (``fresh``: candidates not like a failed one):
    no primitives, no co-planar pairs, no EGA after the reductions (naming the reduction that
    removed the last ones), or only EGAs like those that failed."""
    if len(proposal.primitives) == 0 and not given:
        return Stage.NO_PRIMITIVES, "no 3D primitives"
    if len(proposal.pairs) == 0:
        return Stage.NO_PAIRS, "no co-planar pairs of primitives"
    if len(proposal.reduced) == 0:
        return Stage.NO_EGA, (f"no EGA survived the reductions "
                              f"({proposal.table.emptied_by() or '?'} removed the last ones)")
    return Stage.BUDGET, "every EGA left is like one that failed or where the robot gave up"


#: at most this much (m) does :func:`place_grasp_pose` raise a put-down above the grasp height
MAX_PLACE_RAISE = 0.03


def place_grasp_pose(X_WG_grasp: np.ndarray, model_points_O: np.ndarray, *,
                     table_z: float = 0.0, clearance: float = 0.0, quantile: float = 0.02,
                     max_raise: float = MAX_PLACE_RAISE) -> tuple[np.ndarray, float]:
    """Where to hold the hand to put a born object down without pushing it into the table
    (not in the papers). The put-down holds G with the grasp's orientation at the grasp's
    height: right when the object sits in the hand as it sat when picked. An object that slid
    down in the jaws while lifted and turned (common for a wide grasp on a can) reaches below
    that, and lowering it there drives it into the table and knocks it over — a can then rolls
    back into the workspace and is born a second time. The born model's points (frame O = G
    at the grasp, the features that moved with the hand) show how far the object reaches below
    G now: with G at the grasp's orientation, the ``quantile`` lowest model point must end at
    least ``clearance`` above ``table_z`` (the executor adds its ``place_clearance``).
    Returns (the grasp pose to place by, raised by that much, at most ``max_raise``; the raise
    in m). Never lowers; no model points: unchanged."""
    X = np.array(X_WG_grasp, float)
    p = np.asarray(model_points_O, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if not len(p):
        return X, 0.0
    z_low = float(np.quantile(p @ X[2, :3], quantile))     # the points' heights below G
    need = table_z + clearance - (X[2, 3] + z_low)
    raise_m = float(np.clip(need, 0.0, max_raise))
    X[2, 3] += raise_m
    return X, raise_m
