"""The supervisor of paper E: the grasp-reflex OAC (B1) followed by the accumulation OAC (B2).

Sequence (paper E §3.3 and §4): **observe** (stereo → 2D/3D primitives → co-planar pairs,
collinear groups, co-colority) → **propose** EGAs (:mod:`oac_drake.grasping.ega`) → **reduce**
(collinear groups, co-colority, region of interest, table/floor, reachability by the station's
IK, self-collision; Table 1) → **execute** EGAs in rank order (pre-grasp, approach, force-limited
close, lift) judging each from the jaw width (§3.1). A failure moves on to the next EGA; if the
failed attempt changed the scene (the left image differs from the observed one) the robot
observes again, as in the paper. After a success, **accumulate** (§4.1): the object is turned in
front of the stereo head, 5° per frame about the vertical axis and then about a horizontal one,
and every frame runs :func:`oac_drake.accumulation.accumulator.accumulate_frame`. The jaw width is
watched all along; a slip stops the accumulation and says so. The outcome is an
:class:`~oac_drake.oac.records.ObjectBorn` record.

The supervisor drives a :class:`oac_drake.station.Station` through its motion helpers; it never
reads ground truth to decide anything. Ground truth is used only afterwards, by
:func:`evaluate_birth`, to measure the model and α, β, γ.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from oac_drake import gripper as pg70
from oac_drake.accumulation.accumulator import (AccumulationParams, AccumulationState,
                                                accumulate_frame)
from oac_drake.errors import IkError, OacError
from oac_drake.grasping import ega as E
from oac_drake.oac.records import AttemptRecord, ObjectBorn, OacRecord
from oac_drake.perception.types import Primitives2D, Primitives3D


@dataclass(frozen=True)
class BirthConfig:
    """Parameters of one birth episode (distances m, angles deg)."""

    max_attempts: int = 6                 # EGAs tried in total
    max_observations: int = 6            # a failure that changed the scene → observe again
    max_ik_checks: int = 100              # EGAs (best ranked first) sent to the IK stage
    pregrasp_distance: float = 0.08
    side_pregrasp_distance: float = 0.04  # side approaches: the arm's reach is short there
    # not in the paper: a side approach (not from above) first goes to a point this high above
    # the grasp, over the pre-grasp, and descends to it in a straight line; a joint-space move
    # straight to a low pre-grasp beside the object sweeps the fingers through it
    side_approach_height: float | None = 0.10
    approach_speed: float = 0.10
    lift_height: float = 0.12
    close_timeout: float = 1.5
    # hold at measured width - this; None: keep commanding "closed" (force-limited). The
    # squeeze centred the object between the formerly independent jaws; with the coupled PG 70
    # jaws it only adds false "lost" verdicts (bench reflex --quick: simple 0.50 vs 0.75)
    hold_squeeze: float | None = None
    frames: int = 36                      # accumulation frames (incl. the first)
    step_deg: float = 5.0
    # frame motion: shorter moves leave the object swinging in the hand at the image; longer
    # ones let the simulated grip creep (regularised friction, ~1 mm/s)
    frame_move_seconds: float | None = None   # None: the station picks the duration
    frame_settle_seconds: float = 0.25
    yaw_fraction: float = 0.67            # part of the frames turning about the vertical axis
    present_position: tuple = (0.0, 0.02, 0.26)
    scene_change_fraction: float = 0.002  # of pixels changed by > 25 grey levels → re-observe
    min_model_primitives: int = 5         # fewer confirmed features: nothing was born
    model_min_observations: int = 2       # not in the paper: also re-reconstructed by stereo
    proposal: E.ProposalParams = E.ProposalParams()
    rules: E.SuccessRules = E.SuccessRules()
    accumulation: AccumulationParams = AccumulationParams()


@dataclass
class Observation:
    index: int
    left_rgb: np.ndarray
    right_rgb: np.ndarray
    p2_left: Primitives2D
    p2_right: Primitives2D
    p3_W: Primitives3D
    pairs: np.ndarray
    egas: E.Egas
    reduced: E.Egas
    table: E.ReductionTable
    order: np.ndarray
    seconds: float


@dataclass
class BirthResult:
    born: bool
    outcome: str
    observations: list = field(default_factory=list)
    attempts: list = field(default_factory=list)
    oac_records: list = field(default_factory=list)
    object_born: ObjectBorn | None = None
    state: AccumulationState | None = None
    reports: list = field(default_factory=list)
    frames: list = field(default_factory=list)   # per accumulation frame: X_WG, width, sizes
    grasped_object: str | None = None            # ground truth, filled by evaluate_birth
    wall_seconds: float = 0.0
    timings: dict = field(default_factory=dict)
    accumulation_images: list = field(default_factory=list)   # a few (frame, left_rgb, uv, mu)

    @property
    def successful_ega_type(self) -> int | None:
        return None if self.object_born is None else self.object_born.ega_type


def _progress(progress, msg):
    if progress:
        progress(msg)


# ------------------------------------------------------------------------------ observe
def observe(st, cfg: BirthConfig, index: int = 0, progress=None) -> Observation:
    """Stereo → primitives → relations → EGAs → reduction (paper E §2, §3.1–§3.3)."""
    from oac_drake.perception.stereo import extract_primitives_3d

    t0 = time.perf_counter()
    L, R = st.render_stereo()
    stereo = st.stereo_calibration
    p2l, p2r, P = extract_primitives_3d(L, R, stereo)
    ik_cache: dict = {}

    def reachable(X, d):
        try:
            pre = pregrasp_pose(X, cfg)
            q_pre = st.solve_ik(pre, st.q_home, jaw_opening=max(d, 0.0), check_collision=False)
            q = st.solve_ik(X, q_pre, jaw_opening=max(d, 0.0), check_collision=False)
        except IkError:
            return False
        ik_cache[X.tobytes()] = (q_pre, q)
        return True

    def self_free(X, d):
        q_pre, q = ik_cache[X.tobytes()]
        return not st.collisions(q, d) and not st.collisions(q_pre, d)

    prop = E.propose_egas(P, [stereo.left, stereo.right], cfg.proposal, reachable, self_free,
                          cfg.max_ik_checks)
    _progress(progress, f"observation {index}: {len(p2l)}/{len(p2r)} 2D, {len(P)} 3D primitives, "
                        f"{len(prop.pairs)} co-planar pairs, {len(prop.egas)} EGAs")
    return Observation(index, L, R, p2l, p2r, prop.primitives, prop.pairs, prop.egas,
                       prop.reduced, prop.table, np.arange(len(prop.reduced)),
                       time.perf_counter() - t0)


# ------------------------------------------------------------------------------ B1
def _record_gripper(st, target: float, timeout: float, rules: E.SuccessRules) -> list[float]:
    st.set_gripper(target)
    trace = [st.gripper_width()]
    t_end = st.time + timeout
    while st.time < t_end:
        st.advance(0.04)
        trace.append(st.gripper_width())
        tail = trace[-rules.settle_samples:]
        if len(trace) > 6 and np.ptp(tail) < 0.3 * rules.settle_tolerance:
            break
    return trace


def jaw_offset(st) -> float:
    """(q_left - q_right)/2: where the finger pair's centre is along y of G (proprioception,
    :meth:`Station.jaw_positions`). ~0 with the station's coupled jaws (the real PG 70); it
    matters only for ``Station(coupled_jaws=False)``, where a held object may sit off-centre."""
    q = np.asarray(st.jaw_positions(), float)
    return float(q[0] - q[1]) / 2.0 if q.size >= 2 else 0.0


def _object_positions(st) -> dict:
    return {n: st.X_WO(n)[:3, 3].copy() for n in st.object_names}


def _is_side_approach(X_WG: np.ndarray) -> bool:
    return bool(X_WG[2, 2] >= -np.cos(np.deg2rad(45.0)))


def pregrasp_pose(X_WG: np.ndarray, cfg: BirthConfig) -> np.ndarray:
    """The pre-grasp: back along the approach by ``pregrasp_distance`` (from above) or
    ``side_pregrasp_distance`` (side approaches)."""
    d = cfg.side_pregrasp_distance if _is_side_approach(X_WG) else cfg.pregrasp_distance
    pre = np.array(X_WG, float, copy=True)
    pre[:3, 3] -= d * pre[:3, 2]
    return pre


def approach_waypoint(X_WG: np.ndarray, X_pre: np.ndarray, cfg: BirthConfig) -> np.ndarray | None:
    """For a side approach (+z of G not pointing down within 45°), the pose over the pre-grasp
    at ``side_approach_height`` above the grasp (same orientation); None for approaches from
    above or when the pre-grasp is already that high."""
    if cfg.side_approach_height is None or not _is_side_approach(X_WG):
        return None
    z = X_WG[2, 3] + cfg.side_approach_height
    if X_pre[2, 3] >= z - 1e-3:
        return None
    above = X_pre.copy()
    above[2, 3] = z
    return above


def execute_ega(st, egas: E.Egas, i: int, cfg: BirthConfig, index: int, obs_index: int
                ) -> AttemptRecord:
    """Pre-grasp, approach, force-limited close (open for EGA2), judge, lift, judge again."""
    t0 = time.perf_counter()
    t = int(egas.ega_type[i])
    X = egas.X_WG[i]
    delta = float(egas.opening[i])
    before = _object_positions(st)
    pre = pregrasp_pose(X, cfg)
    trace: list[float] = []
    try:
        st.open_gripper(delta if t != 2 else 0.0, duration=0.4)
        above = approach_waypoint(X, pre, cfg)
        if above is not None:
            st.move_to(above)
            st.move_linear(pre, speed=2 * cfg.approach_speed)
        else:
            st.move_to(pre)
        st.move_linear(X, speed=cfg.approach_speed)
        trace = _record_gripper(st, pg70.MAX_OPENING if t == 2 else 0.0, cfg.close_timeout,
                                cfg.rules)
        out = E.judge_grasp(t, trace, cfg.rules)
        success, reason, width = out.success, out.reason, out.final_width
        target = None
        if success and cfg.hold_squeeze is not None:
            # hold: command a width just below the measured one instead of "closed": each jaw's
            # PD then also centres the object (independent jaws would otherwise let the jaw pair
            # and the object drift along the closing axis), still squeezing ~kp·squeeze/2
            target = (max(0.0, width - cfg.hold_squeeze) if t != 2
                      else min(pg70.MAX_OPENING, width + cfg.hold_squeeze))
            st.set_gripper(target)
            st.advance(0.2)
        if success:
            st.lift(cfg.lift_height)
            w = st.gripper_width()
            # the paper's rule again after the lift: nothing between the jaws means they reached
            # their command (fully closed / fully open, or the hold target)
            gone = not E.still_holding(t, width, w, cfg.rules, slip_tolerance=np.inf)
            if target is not None:
                gone |= abs(w - target) < cfg.rules.settle_tolerance + 0.0005
            if gone:
                success, reason = False, f"lost during the lift (width {w * 1000:.1f} mm)"
    except IkError as e:
        success, reason, width = False, f"motion failed: {e}", st.gripper_width()
    after = _object_positions(st)
    touched = [n for n in before if np.linalg.norm(after[n] - before[n]) > 0.005]
    return AttemptRecord(index, obs_index, t, egas.params[i].round(5).tolist(), bool(success),
                         reason, float(width), trace, touched, time.perf_counter() - t0)


def _retreat(st, t: int, cfg: BirthConfig):
    try:
        st.open_gripper(0.0 if t == 2 else pg70.MAX_OPENING, duration=0.4)
        X = st.X_WG()
        X[:3, 3] -= cfg.pregrasp_distance * X[:3, 2]
        X[2, 3] = max(X[2, 3], 0.15)
        st.move_to(X)
    except IkError:
        pass
    st.move_joints(st.q_home)


def scene_changed(a: np.ndarray, b: np.ndarray, fraction: float) -> bool:
    ga = a.astype(np.int16).mean(axis=2)
    gb = b.astype(np.int16).mean(axis=2)
    return float(np.mean(np.abs(ga - gb) > 25)) > fraction


# ------------------------------------------------------------------------------ B2
def _rot(axis, deg):
    a = np.asarray(axis, float)
    a /= np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    th = np.deg2rad(deg)
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def rotation_schedule(cfg: BirthConfig, R0: np.ndarray) -> list[np.ndarray]:
    """Orientations of G for the accumulation frames: 5° steps about the vertical axis, then
    about the gripper's x axis (several axes so more of the object is seen)."""
    n_yaw = int(round(cfg.frames * cfg.yaw_fraction))
    out, yaw, tilt = [], 0.0, 0.0
    for k in range(cfg.frames):
        if k > 0:
            if k < n_yaw:
                yaw += cfg.step_deg
            else:
                tilt += cfg.step_deg
        # tilt about the gripper's own x axis, kept horizontal: gravity's torque about the
        # closing axis y_G is ∝ g·x_G = 0, so the object does not pivot between the pads
        out.append(_rot([0, 0, 1], yaw) @ R0 @ _rot([1, 0, 0], tilt))
    return out


def accumulate_object(st, attempt: AttemptRecord, X_WG_grasp: np.ndarray, cfg: BirthConfig,
                      result: BirthResult, progress=None, keep_images: int = 4) -> ObjectBorn:
    """The accumulation OAC (paper E §4.1) on the object held by the gripper."""
    from oac_drake.perception.stereo import extract_primitives_3d

    stereo = st.stereo_calibration
    R0 = st.X_WG()[:3, :3]
    state = AccumulationState.empty()
    width0 = st.gripper_width()
    stop = "completed"
    used = 0
    schedule = rotation_schedule(cfg, R0)
    keep_at = set(np.linspace(0, cfg.frames - 1, keep_images).round().astype(int).tolist())
    t_sim = t_perc = 0.0
    it = range(cfg.frames)
    try:
        from tqdm import tqdm
        it = tqdm(it, desc="accumulation", leave=False, disable=progress is None)
    except ImportError:  # pragma: no cover
        pass
    for k in it:
        T = np.eye(4)
        T[:3, :3] = schedule[k]
        T[:3, 3] = cfg.present_position
        ts = time.perf_counter()
        try:
            st.move_to(T, duration=cfg.frame_move_seconds, settle=cfg.frame_settle_seconds)
        except IkError as e:
            stop = f"rotation stopped at frame {k}: pose unreachable ({str(e)[:80]})"
            break
        t_sim += time.perf_counter() - ts
        w = st.gripper_width()
        if not E.still_holding(attempt.ega_type, width0, w, cfg.rules):
            stop = (f"object slipped at frame {k}: jaw width {width0 * 1000:.1f} → "
                    f"{w * 1000:.1f} mm; accumulation stopped")
            break
        tp = time.perf_counter()
        L, R = st.render_stereo()
        p2l, p2r, P = extract_primitives_3d(L, R, stereo)
        X_WG = st.X_WG()
        state, rep = accumulate_frame(state, X_WG, P, p2l, p2r, stereo, X_WG, w, cfg.accumulation,
                                      jaw_offset(st))
        t_perc += time.perf_counter() - tp
        result.reports.append(rep)
        # ground truth for the evaluation only (never used to decide): objects in G
        X_GW = np.linalg.inv(X_WG)
        truth = {n: X_GW @ st.X_WO(n) for n in st.object_names}
        result.frames.append(dict(frame=k, X_WG=X_WG, width=w, num_3d=len(P), X_GO_true=truth,
                                  jaw_offset=jaw_offset(st),
                                  num_accumulated=rep.num_accumulated, num_model=rep.num_model,
                                  eliminated_gripper=rep.eliminated_gripper))
        if k in keep_at:
            result.accumulation_images.append((k, L, rep.predicted_uv_left, rep.predicted_mu_left))
        used += 1
    result.state = state
    result.timings["accumulation_motion_s"] = t_sim
    result.timings["accumulation_perception_s"] = t_perc
    model = state.model(cfg.accumulation.keep_confidence,
                        min_observations=cfg.model_min_observations)
    _progress(progress, f"accumulation: {used} frames, {len(state)} accumulated, "
                        f"{len(model)} in the model ({stop})")
    result.timings["jaw_offset"] = jaw_offset(st)
    return ObjectBorn(attempt.ega_type, attempt.index, model, used, width0, stop, X_WG_grasp)


# ------------------------------------------------------------------------------ episode
def run_birth_episode(st, cfg: BirthConfig = BirthConfig(), progress=None,
                      accumulate: bool = True) -> BirthResult:
    """One whole episode: observe, propose, reduce, try EGAs, accumulate. Never raises for the
    expected bad situations (no pairs, nothing reachable, every EGA fails, slip): they end in a
    :class:`BirthResult` with ``born = False`` and an ``outcome`` saying why."""
    t0 = time.perf_counter()
    res = BirthResult(False, "")
    n_try = 0
    obs = None
    while len(res.observations) < cfg.max_observations and n_try < cfg.max_attempts:
        obs = observe(st, cfg, len(res.observations), progress)
        res.observations.append(obs)
        _progress(progress, obs.table.format())
        if len(obs.pairs) == 0:
            res.outcome = "no co-planar pairs of primitives: nothing to propose"
            break
        if len(obs.reduced) == 0:
            res.outcome = "no EGA survived the reductions (none reachable / collision free)"
            break
        rescan = False
        for i in obs.order:
            if n_try >= cfg.max_attempts:
                break
            att = execute_ega(st, obs.reduced, int(i), cfg, n_try, obs.index)
            n_try += 1
            res.attempts.append(att)
            _progress(progress, f"attempt {att.index}: EGA{att.ega_type} → "
                                f"{'success' if att.success else 'failure'} ({att.reason})")
            res.oac_records.append(OacRecord(
                "grasp_reflex", f"co-planar pair → EGA{att.ega_type}",
                f"EGA{att.ega_type} {np.round(att.params, 3).tolist()}",
                "jaw width between closed and open limits", att.reason, att.success))
            if att.success:
                if not accumulate:
                    res.born, res.outcome = False, "grasped (accumulation not run)"
                    res.wall_seconds = time.perf_counter() - t0
                    return res
                born = accumulate_object(st, att, obs.reduced.X_WG[int(i)], cfg, res, progress)
                res.object_born = born
                res.born = (born.frames_used >= max(2, cfg.accumulation.n_fix + 1)
                            and len(born.model) >= cfg.min_model_primitives)
                res.outcome = ("object born: " if res.born else "grasped but no object: ") + born.stop_reason
                res.oac_records.append(OacRecord(
                    "accumulation", "grasp reflex succeeded",
                    f"rotate {cfg.step_deg}°/frame, {born.frames_used} frames",
                    "features moving with the hand are confirmed", born.stop_reason, res.born))
                res.wall_seconds = time.perf_counter() - t0
                return res
            _retreat(st, att.ega_type, cfg)
            L, _ = st.render_stereo()
            if scene_changed(L, obs.left_rgb, cfg.scene_change_fraction):
                _progress(progress, "the scene changed: observing again")
                rescan = True
                break
        if not rescan:
            if not res.outcome:
                res.outcome = f"every EGA failed ({n_try} attempts)"
            break
    if not res.outcome:
        res.outcome = f"every EGA failed ({n_try} attempts, {len(res.observations)} observations)"
    res.wall_seconds = time.perf_counter() - t0
    return res


# ------------------------------------------------------------------------------ evaluation
def evaluate_birth(st, res: BirthResult, correct_distance: float = 0.005) -> dict:
    """Ground-truth figures of a born object (never used by the supervisor itself).

    The grasped object is the one that moved with the hand; its true surface is expressed in O
    (G at the first accumulation frame). Returns the within-5 mm fraction, the foreign fraction
    (> 1 cm: gripper/background left), coverage and α, β, γ (:mod:`..accumulation.evaluation`).
    """
    from oac_drake.accumulation.evaluation import (SurfaceDistance, estimate_rates,
                                                   surface_coverage, within_fraction)

    out = dict(model_within_5mm_fraction=None, foreign_fraction=None, coverage=None,
               alpha=None, beta=None, gamma=None)
    if res.object_born is None or not res.frames:
        return out
    X_WG = st.X_WG()
    d = {n: np.linalg.norm(st.X_WO(n)[:3, 3] - X_WG[:3, 3]) for n in st.object_names}
    name = min(d, key=d.get)
    if d[name] > 0.25:
        return out
    res.grasped_object = name
    # object pose in O now (it moved with the hand; no assumption that it did not slip)
    X_GW = np.linalg.inv(X_WG)
    mesh_O = st.object_mesh_W(name).copy()
    mesh_O.apply_transform(X_GW)
    dist = SurfaceDistance(mesh_O)
    model = res.object_born.model
    out["model_within_5mm_fraction"] = within_fraction(model.X, dist, 0.005)
    out["model_within_2mm_fraction"] = within_fraction(model.X, dist, 0.002)
    out["foreign_fraction"] = (float(np.mean(dist(model.X) > 0.01)) if len(model) else None)
    out["coverage"] = surface_coverage(mesh_O, model.X, 0.01, opening=res.object_born.grasp_width,
                                       jaw_offset=res.timings.get("jaw_offset", 0.0))
    if res.state is not None:        # the paper's rule alone (confidence fixed and >= 0.5)
        pm = res.state.model(min_observations=1)
        out["paper_rule_model_num_primitives"] = len(pm)
        out["paper_rule_within_5mm_fraction"] = within_fraction(pm.X, dist, 0.005)
        out["paper_rule_coverage"] = surface_coverage(
            mesh_O, pm.X, 0.01, opening=res.object_born.grasp_width,
            jaw_offset=res.timings.get("jaw_offset", 0.0))
    try:
        r = estimate_rates(res.reports, dist, correct_distance)
        out.update(alpha=r.alpha, beta=r.beta, gamma=r.gamma, rate_counts=dict(
            entered=r.num_entered, tests_correct=r.num_tests_correct,
            tests_erroneous=r.num_tests_erroneous))
    except OacError:
        pass
    out["grasped_object"] = name
    return out


def birth_summary(res: BirthResult, evaluation: dict | None = None) -> dict:
    """The JSON figures of an episode (keys of the ``oac-drake birth`` JSON)."""
    ob = res.object_born
    out = dict(
        born=bool(res.born), outcome=res.outcome,
        attempts=[a.as_dict() for a in res.attempts],
        num_attempts=len(res.attempts),
        num_observations=len(res.observations),
        successful_ega_type=None if ob is None else int(ob.ega_type),
        reduction_table=res.observations[0].table.as_dicts() if res.observations else [],
        reduction_tables=[o.table.as_dicts() for o in res.observations],
        egas_by_type=[{f"EGA{t}": c for t, c in o.egas.counts_by_type().items()}
                      for o in res.observations],
        model_num_primitives=0 if ob is None else len(ob.model),
        frames_used=0 if ob is None else ob.frames_used,
        stop_reason=None if ob is None else ob.stop_reason,
        object_born=None if ob is None else ob.as_dict(),
        oac_records=[r.as_dict() for r in res.oac_records],
        wall_seconds=round(res.wall_seconds, 3),
        timings={k: round(v, 3) for k, v in res.timings.items()},
    )
    ev = dict(model_within_5mm_fraction=None, coverage=None, alpha=None, beta=None, gamma=None)
    if evaluation:
        ev.update(evaluation)
    out.update(ev)
    return _clean(out)


def _clean(o):
    """NaN → None and numpy scalars → python, so the JSON is valid."""
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o
