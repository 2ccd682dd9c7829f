"""Motion planning of the station as pure functions that return joint trajectories.

Nothing here advances time or reads the simulator: a planner (the :class:`OacSupervisor`, a
user's script) asks for a trajectory starting at ``t0`` from the joints it last commanded, and
feeds it to the station's ``arm.desired_state`` input with :func:`desired_state`. Poses are 4×4
arrays (``X_WG``: the grasp frame G in W); G's +z is the approach direction, +y the closing axis.
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.trajectories import PiecewisePolynomial

from oac_drake import arm as arm_model
from oac_drake.errors import IkError


def hold(q: np.ndarray, t0: float = 0.0) -> PiecewisePolynomial:
    """Stay at ``q`` from ``t0`` on."""
    q = np.asarray(q, float)
    return PiecewisePolynomial.ZeroOrderHold([t0, t0 + 1.0], np.c_[q, q])


#: the shortest joint-space move (s) unless the caller asks for another (``min_seconds``)
MIN_MOVE_SECONDS = 0.4


def move_duration(q0, q1, speed_scale: float = 0.35,
                  min_seconds: float = MIN_MOVE_SECONDS) -> float:
    """Duration (s) of a joint-space move: the slowest joint at ``speed_scale`` of the RX60's
    velocity limits, ×1.5 for the cubic's peak, at least ``min_seconds``."""
    dq = np.abs(np.asarray(q1, float) - np.asarray(q0, float))
    return float(max(min_seconds, np.max(dq / (arm_model.VELOCITY_LIMITS * speed_scale)) * 1.5))


def joint_path(qs, times, t0: float) -> PiecewisePolynomial:
    """Cubic through the joint knots ``qs`` at ``t0 + times`` with zero end velocities."""
    Q = np.column_stack([np.asarray(q, float) for q in qs])
    T = t0 + np.asarray(times, float)
    z = np.zeros(Q.shape[0])
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(T, Q, z, z)


def joint_move(q0, q1, t0: float, duration: float | None = None,
               min_seconds: float = MIN_MOVE_SECONDS) -> PiecewisePolynomial:
    """A joint-space move from ``q0`` to ``q1`` starting at ``t0`` (``duration`` None:
    :func:`move_duration` with ``min_seconds``)."""
    d = move_duration(q0, q1, min_seconds=min_seconds) if duration is None else float(duration)
    return joint_path([q0, q1], [0.0, d], t0)


def joint_move_to(ik, q0, X_WG, t0: float, *, q_home=None, jaw_opening: float,
                  duration: float | None = None,
                  min_seconds: float = MIN_MOVE_SECONDS) -> PiecewisePolynomial:
    """A joint-space move from ``q0`` to the IK solution (nearest ``q0``) for ``X_WG``; raises
    :class:`IkError` when there is none."""
    q = ik.solve(X_WG, q0, q_home, jaw_opening=jaw_opening)
    return joint_move(q0, q, t0, duration, min_seconds)


def linear_path(ik, q0, X_target, t0: float, *, speed: float = 0.08, q_home=None,
                jaw_opening: float, check_collision: bool = True,
                step: float = 0.02, max_joint_step: float | None = None) -> PiecewisePolynomial:
    """A straight-line motion of G from FK(``q0``) to ``X_target`` (position interpolated,
    orientation slerped), as IK waypoints every ``step`` metres tracked by a cubic at ``speed``
    m/s. Raises :class:`IkError` if a waypoint has no solution, or — with ``max_joint_step``
    (rad) — if a joint turns more than that between two waypoints: the IK then jumped to another
    branch, and the joint-space interpolation between them would sweep G far off the line."""
    X0 = ik.fk(q0)
    X1 = X_target if isinstance(X_target, RigidTransform) else RigidTransform(
        np.asarray(X_target, float))
    dist = float(np.linalg.norm(X1.translation() - X0.translation()))
    n = max(2, int(np.ceil(dist / step)))
    qs, q = [np.asarray(q0, float)], np.asarray(q0, float)
    R0, R1 = X0.rotation().ToQuaternion(), X1.rotation().ToQuaternion()
    for k in range(1, n + 1):
        s = k / n
        p = (1 - s) * X0.translation() + s * X1.translation()
        q = ik.solve(RigidTransform(RotationMatrix(R0.slerp(s, R1)), p), q, q_home,
                     jaw_opening=jaw_opening, check_collision=check_collision)
        if max_joint_step is not None and np.max(np.abs(q - qs[-1])) > max_joint_step:
            raise IkError(f"linear_path: no continuous straight-line motion to p_WG = "
                          f"{np.round(X1.translation(), 3).tolist()} (a joint turns "
                          f"{np.degrees(np.max(np.abs(q - qs[-1]))):.0f}° between waypoints "
                          f"{k - 1} and {k} of {n})")
        qs.append(q)
    d = max(0.3, dist / speed)
    return joint_path(qs, np.linspace(0, d, n + 1), t0)


def concatenate(first: PiecewisePolynomial, second: PiecewisePolynomial) -> PiecewisePolynomial:
    """``first`` then ``second`` (which must start where and when ``first`` ends)."""
    out = copy.deepcopy(first)
    out.ConcatenateInTime(second)
    return out


def with_pause(first, t_resume, second):
    """``first``, a hold at its end until ``t_resume``, then ``second`` (starting there)."""
    q = end_position(first)
    out = concatenate(first, joint_path([q, q], [0.0, t_resume - first.end_time()],
                                        first.end_time())) \
        if t_resume > first.end_time() + 1e-9 else first
    return concatenate(out, second)


def desired_state(traj: PiecewisePolynomial, t: float) -> np.ndarray:
    """[q(t), q̇(t)] of ``traj``, holding the end knot (zero velocity) after its end."""
    t0, t1 = traj.start_time(), traj.end_time()
    tc = t0 if t < t0 else (t1 if t > t1 else float(t))   # (evaluated at every 2 ms step)
    q = traj.value(tc).ravel()
    if t >= t1 or traj.get_number_of_segments() == 0:
        return np.concatenate((q, np.zeros_like(q)))
    return np.concatenate((q, traj.EvalDerivative(tc, 1).ravel()))


def end_position(traj: PiecewisePolynomial) -> np.ndarray:
    return traj.value(traj.end_time()).ravel()


def grasp_and_lift_plan(ik, q_home, X_grasp, *, t0: float = 0.3, approach_height: float = 0.12,
                        lift: float = 0.12, close_seconds: float = 1.0,
                        open_width: float | None = None, hold_width: float = 0.0):
    """A scripted top-down grasp as two trajectories to feed the station's inputs from
    ``TrajectorySource`` systems: the arm (q, 6 rows: use ``output_derivative_order=1`` for
    ``arm.desired_state``) goes from home to ``approach_height`` above ``X_grasp`` and straight
    down to it, the jaws close (width → ``hold_width``) for ``close_seconds``, then the arm lifts
    by ``lift``; the width trajectory is a zero-order hold. Starts at ``t0`` (the objects settle
    before). Returns (arm, width)."""
    from oac_drake import gripper as pg70

    w_open = pg70.MAX_OPENING if open_width is None else float(open_width)
    X_grasp = np.asarray(X_grasp, float)
    pre = lifted_pose(X_grasp, approach_height)
    q_pre = ik.solve(pre, q_home, q_home, jaw_opening=w_open)
    arm = joint_path([q_home, q_home], [0.0, t0], 0.0)
    arm = concatenate(arm, joint_move(q_home, q_pre, t0))
    q_pre_end = end_position(arm)
    arm = concatenate(arm, joint_path([q_pre_end, q_pre_end], [0.0, 0.6], arm.end_time()))
    arm = concatenate(arm, linear_path(ik, q_pre_end, X_grasp, arm.end_time(), q_home=q_home,
                                       jaw_opening=w_open))
    t_close = arm.end_time() + 0.2
    q_g = end_position(arm)
    arm = concatenate(arm, joint_path([q_g, q_g], [0.0, t_close + close_seconds - arm.end_time()],
                                      arm.end_time()))
    arm = concatenate(arm, linear_path(ik, q_g, lifted_pose(X_grasp, lift), arm.end_time(),
                                       q_home=q_home, jaw_opening=max(hold_width, 0.0)))
    width = PiecewisePolynomial.ZeroOrderHold([0.0, t_close, arm.end_time() + 1.0],
                                              [[w_open, hold_width, hold_width]])
    return arm, width


# ------------------------------------------------------------------------------ grasp poses
def is_side_approach(X_WG: np.ndarray, max_tilt_deg: float = 45.0) -> bool:
    """The approach (+z of G) does not point down within ``max_tilt_deg``."""
    return bool(np.asarray(X_WG)[2, 2] >= -np.cos(np.deg2rad(max_tilt_deg)))


def pregrasp_pose(X_WG: np.ndarray, distance: float, side_distance: float) -> np.ndarray:
    """The pre-grasp: back along the approach by ``distance`` (from above) or ``side_distance``
    (side approaches, where the arm's reach is short)."""
    d = side_distance if is_side_approach(X_WG) else distance
    pre = np.array(X_WG, float, copy=True)
    pre[:3, 3] -= d * pre[:3, 2]
    return pre


def rank_side_pregrasps(X_WG: np.ndarray, points_W: np.ndarray, opening: float,
                        distances, height: float | None, *, margin: float = 0.003,
                        step: float = 0.01) -> list[tuple[float, int]]:
    """Side approach: the pre-grasp distances ``distances`` ranked by how many of ``points_W``
    (what the robot knows is there, e.g. the object's model placed by its estimated pose and the
    scene's perceived points) the gripper's boxes (at jaw width ``opening``, inflated by
    ``margin``) pass through on the straight descent from the approach waypoint
    (:func:`approach_waypoint`, ``height`` above the grasp) to the pre-grasp, sampled every
    ``step``: fewest first, then the shorter distance. The final approach, from the pre-grasp to
    the grasp, is not checked (the fingers are meant to close around the object there).

    Returns [(distance, points hit), ...]."""
    from oac_drake import gripper as pg70

    X_WG = np.asarray(X_WG, float)
    pts = np.asarray(points_W, float).reshape(-1, 3)
    out = []
    for d in distances:
        pre = pregrasp_pose(X_WG, 0.0, float(d))
        above = approach_waypoint(X_WG, pre, height)
        z0 = pre[2, 3]
        z1 = above[2, 3] if above is not None else z0
        hit = np.zeros(len(pts), bool)
        for z in np.linspace(z0, z1, max(2, int(np.ceil((z1 - z0) / step)) + 1)):
            X = pre.copy()
            X[2, 3] = z
            p_G = (pts - X[:3, 3]) @ X[:3, :3]
            hit |= pg70.points_in_gripper_boxes(p_G, opening, margin)
        out.append((float(d), int(hit.sum())))
    return sorted(out, key=lambda r: (r[1], r[0]))


def approach_waypoint(X_WG: np.ndarray, X_pre: np.ndarray, height: float | None
                      ) -> np.ndarray | None:
    """For a side approach, the pose over the pre-grasp at ``height`` above the grasp (same
    orientation): a joint-space move straight to a low pre-grasp beside the object would sweep
    the fingers through it. None for approaches from above, or when the pre-grasp is that high."""
    if height is None or not is_side_approach(X_WG):
        return None
    z = X_WG[2, 3] + height
    if X_pre[2, 3] >= z - 1e-3:
        return None
    above = np.array(X_pre, float, copy=True)
    above[2, 3] = z
    return above


class ArmMotions:
    """Trajectories of one arm from the joints it last commanded, with an IK of the caller's
    (pure: every call plans from its arguments). ``settle``: the pause (s) between two
    segments."""

    def __init__(self, ik, q_home, settle: float = 0.25):
        self.ik, self.q_home, self.settle = ik, np.asarray(q_home, float), float(settle)

    def fk(self, q) -> np.ndarray:
        return self.ik.fk(q).GetAsMatrix4()

    def joint_to(self, q0, X_WG, t0: float, width: float, duration=None,
                 min_seconds: float = MIN_MOVE_SECONDS):
        return joint_move_to(self.ik, q0, X_WG, t0, q_home=self.q_home, jaw_opening=width,
                             duration=duration, min_seconds=min_seconds)

    def linear_to(self, q0, X_WG, t0: float, width: float, speed: float, max_joint_step=None):
        return linear_path(self.ik, q0, X_WG, t0, speed=speed, q_home=self.q_home,
                           jaw_opening=width, max_joint_step=max_joint_step)

    def home_via(self, q0, X_away, t0: float, width: float, speed: float | None = None):
        """To ``X_away`` (a straight line at ``speed``, else a joint move), a pause, then home;
        straight home when ``X_away`` has no IK solution."""
        try:
            first = (self.linear_to(q0, X_away, t0, width, speed) if speed
                     else self.joint_to(q0, X_away, t0, width))
        except IkError:
            return joint_move(q0, self.q_home, t0)
        t1 = first.end_time() + self.settle
        return with_pause(first, t1, joint_move(end_position(first), self.q_home, t1))


def pregrasp_motion(ik, q0, X_WG, t0: float, *, q_home, jaw_opening: float, distance: float,
                    side_distance: float, side_height: float | None, speed: float,
                    settle: float, max_joint_step: float | None = None, known_points_W=None,
                    side_distances=()) -> PiecewisePolynomial:
    """The motion from ``q0`` to the pre-grasp of ``X_WG`` (:func:`pregrasp_pose`): a joint
    move; for a side approach, a joint move to the waypoint above (:func:`approach_waypoint`),
    a pause of ``settle``, then straight down at ``speed``. With ``known_points_W`` and
    ``side_distances`` a side pre-grasp is tried at each distance, fewest known points swept
    first (:func:`rank_side_pregrasps`). Raises :class:`IkError` when no distance works."""
    distances = [side_distance]
    if len(side_distances) and known_points_W is not None and is_side_approach(X_WG):
        distances = [d for d, _ in rank_side_pregrasps(X_WG, known_points_W, jaw_opening,
                                                       side_distances, side_height)]
    err = None
    for d in distances:
        pre = pregrasp_pose(X_WG, distance, d)
        above = approach_waypoint(X_WG, pre, side_height)
        try:
            if above is None:
                return joint_move_to(ik, q0, pre, t0, q_home=q_home, jaw_opening=jaw_opening)
            first = joint_move_to(ik, q0, above, t0, q_home=q_home, jaw_opening=jaw_opening)
            t1 = first.end_time() + settle
            second = linear_path(ik, end_position(first), pre, t1, speed=speed, q_home=q_home,
                                 jaw_opening=jaw_opening, max_joint_step=max_joint_step)
            return with_pause(first, t1, second)
        except IkError as e:
            err = e
    raise err


def place_poses(X_WG_grasp, spots, clearance: float,
                yaws_deg=(0.0, 90.0, -90.0, 180.0, 45.0, -45.0)) -> list[tuple[int, np.ndarray]]:
    """Candidate poses of G to put a held object down at ``spots`` ((x, y) in W): the grasp's
    orientation turned about the vertical by each of ``yaws_deg``, G as high above the table
    as at the grasp (+ ``clearance``: the object stands as it stood when picked). Returns
    [(spot index, X_WG), ...] in trial order."""
    X_g = np.asarray(X_WG_grasp, float)
    out = []
    for k, (x, y) in enumerate(spots):
        for yaw in yaws_deg:
            X = np.eye(4)
            X[:3, :3] = _rot([0, 0, 1], yaw) @ X_g[:3, :3]
            X[:3, 3] = [x, y, X_g[2, 3] + clearance]
            out.append((k, X))
    return out


def place_motion(ik, q0, candidates, t0: float, *, q_home, jaw_opening: float,
                 approach: float):
    """The first of ``candidates`` ([(label, X_WG), ...], e.g. :func:`place_poses`) where G and
    the pose ``approach`` above it both have IK solutions. Returns (the joint move to the pose
    above, the place pose X_WG, its label); raises :class:`IkError` when none works."""
    for label, X in candidates:
        try:
            traj = joint_move_to(ik, q0, lifted_pose(X, approach), t0, q_home=q_home,
                                 jaw_opening=jaw_opening)
            ik.solve(X, end_position(traj), q_home, jaw_opening=jaw_opening)
        except IkError:
            continue
        return traj, np.asarray(X, float), label
    raise IkError(f"place: no reachable pose among {len(candidates)} candidates")


def lifted_pose(X_WG: np.ndarray, dz: float) -> np.ndarray:
    X = np.array(X_WG, float, copy=True)
    X[2, 3] += dz
    return X


def retreat_pose(X_WG: np.ndarray, distance: float, min_height: float = 0.15) -> np.ndarray:
    """Back along the approach by ``distance``, at least ``min_height`` above the table."""
    X = np.array(X_WG, float, copy=True)
    X[:3, 3] -= distance * X[:3, 2]
    X[2, 3] = max(X[2, 3], min_height)
    return X


def _rot(axis, deg) -> np.ndarray:
    a = np.asarray(axis, float)
    a /= np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    th = np.deg2rad(deg)
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def rotation_schedule(R0: np.ndarray, frames: int, step_deg: float, yaw_fraction: float
                      ) -> list[np.ndarray]:
    """Orientations of G for the accumulation frames (paper E §4.1: the object turned 5° per
    frame in front of the cameras): ``step_deg`` steps about the vertical axis for the first
    ``yaw_fraction`` of the frames, then about the gripper's own x axis (kept horizontal:
    gravity's torque about the closing axis y_G is ∝ g·x_G = 0, so the object does not pivot
    between the pads), so more of the object is seen."""
    n_yaw = int(round(frames * yaw_fraction))
    out, yaw, tilt = [], 0.0, 0.0
    for k in range(frames):
        if k > 0:
            if k < n_yaw:
                yaw += step_deg
            else:
                tilt += step_deg
        out.append(_rot([0, 0, 1], yaw) @ np.asarray(R0, float) @ _rot([1, 0, 0], tilt))
    return out


def grasp_pose_top_down(p_WG, closing_axis_W) -> np.ndarray:
    """X_WG for a vertical top-down grasp at ``p_WG`` closing along the horizontal
    ``closing_axis_W``: z_G = -z_W, y_G = closing axis (projected to horizontal)."""
    y = np.asarray(closing_axis_W, float).copy()
    y[2] = 0.0
    if np.linalg.norm(y) < 1e-9:
        raise IkError("grasp_pose_top_down: closing axis must have a horizontal component")
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, -1.0])
    T = np.eye(4)
    T[:3, :3] = np.c_[np.cross(y, z), y, z]
    T[:3, 3] = p_WG
    return T


class IkFeasibility:
    """The reachability and self-collision stages of the EGA reduction (paper E §3.2, Table 1)
    with the robot-only IK: an EGA is reachable when both its pre-grasp (see
    :func:`pregrasp_pose`) and its grasp pose have IK solutions, and self-collision free when
    neither posture makes the robot touch itself, the table or the floor."""

    def __init__(self, ik, q_home, pregrasp_distance: float = 0.08,
                 side_pregrasp_distance: float = 0.04):
        self._ik = ik
        self._q_home = np.asarray(q_home, float)
        self._d = (float(pregrasp_distance), float(side_pregrasp_distance))
        self._cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def reachable(self, X_WG: np.ndarray, opening: float) -> bool:
        w = max(float(opening), 0.0)
        try:
            pre = pregrasp_pose(X_WG, *self._d)
            q_pre = self._ik.solve(pre, self._q_home, self._q_home, jaw_opening=w,
                                   check_collision=False)
            q = self._ik.solve(X_WG, q_pre, self._q_home, jaw_opening=w, check_collision=False)
        except IkError:
            return False
        self._cache[np.asarray(X_WG).tobytes()] = (q_pre, q)
        return True

    def self_collision_free(self, X_WG: np.ndarray, opening: float) -> bool:
        key = np.asarray(X_WG).tobytes()
        if key not in self._cache and not self.reachable(X_WG, opening):
            return False
        q_pre, q = self._cache[key]
        return not self._ik.collisions(q, opening) and not self._ik.collisions(q_pre, opening)
