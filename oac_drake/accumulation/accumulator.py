"""Accumulation of an object's 3D primitives under a known motion (paper E §4, Fig. 6–8).

After the grasp reflex has given physical control over a "thing", the robot moves it in front of
the stereo head. The accumulated primitives live in the object frame O (the gripper frame at the
grasp, O ≡ G: once held, the object moves with the hand, so X_WO(t) = X_WG(t)). Every frame t:

1. **Prediction (RBM).** Each accumulated primitive is moved by the known rigid body motion,
   Π^t = RBM(Π^(t-1)) — here directly X_W = X_WO(t)·X_O, which composes the frame-to-frame
   motions — and projected into both cameras (phase and colour taken as constant, §2.2).
2. **Verification → μ_t.** A prediction is confirmed (μ_t = 1) when a 2D primitive newly
   extracted in the image lies within ``match_radius_px`` of the projection across the edge
   (and within the patch size ρ along it: primitives sample a contour every ρ), with a similar
   orientation and a matching colour on at least one side (the other side may be background
   that changes as the object turns), in the left *and* the right image.
3. **Confidence.** For primitives younger than n = ``n_fix`` predictions, n and m are updated
   and the confidence recomputed by Eq. 7 (:mod:`.confidence`); after n_fix predictions the
   confidence is fixed for good and the primitive is forgotten if it is below
   ``keep_confidence``.
4. **New primitives.** The 3D primitives reconstructed at frame t near the hand
   (``crop_radius``), minus those inside the gripper's bounding boxes (gripper elimination,
   Fig. 7) and those behind the flange (the arm), are expressed in O. One that coincides with an accumulated primitive (position within
   ``merge_distance``, direction within ``merge_angle``) refines it (running mean of the
   positions seen, which averages stereo noise over views); the others enter with n = m = 0 and
   confidence α.

The output model is the set of primitives whose confidence is fixed and ≥ ``keep_confidence``
(:meth:`AccumulationState.model`). Per-frame reports keep every prediction test (id, μ) and
every entry (id, position) so α, β, γ can be measured against ground truth
(:mod:`.evaluation`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from oac_drake.accumulation.confidence import (PAPER_ALPHA, PAPER_BETA, PAPER_GAMMA,
                                               bayes_confidence, check_rates)
from oac_drake import gripper as pg70
from oac_drake.accumulation.gripper_elimination import gripper_mask_W
from oac_drake.errors import InputError
from oac_drake.perception.relations import project_primitives, rbm_predict
from oac_drake.perception.types import (CameraCalibration, Primitives2D, Primitives3D,
                                        StereoCalibration)


@dataclass(frozen=True)
class AccumulationParams:
    """Parameters of :func:`accumulate_frame` (paper values for α, β, γ, n)."""

    alpha: float = PAPER_ALPHA
    beta: float = PAPER_BETA
    gamma: float = PAPER_GAMMA
    n_fix: int = 5
    keep_confidence: float = 0.5
    match_radius_px: float = 2.5         # max distance across the edge (to the observed line)
    match_along_px: float | None = None  # max distance along the edge (None: the patch size ρ)
    match_angle: float = np.deg2rad(30.0)
    match_color: float | None = 0.25     # max mean |ΔRGB| of the best side; None: no colour test
    merge_distance: float = 0.005
    merge_angle: float = np.deg2rad(25.0)
    crop_radius: float = 0.20            # only primitives within this of the gripper centre enter
    gripper_margin: float = 0.006
    eliminate_behind_flange: bool = True  # the arm behind the flange moves with the hand too
    image_margin_px: float = 4.0
    require_both_cameras: bool = True

    def __post_init__(self):
        check_rates(self.alpha, self.beta, self.gamma)
        if int(self.n_fix) < 1:
            raise InputError(f"AccumulationParams.n_fix must be >= 1, got {self.n_fix}")


@dataclass(frozen=True)
class AccumulationState:
    """The accumulated primitives (struct of arrays, positions in the object frame O)."""

    X: np.ndarray            # (N, 3) in O
    direction: np.ndarray    # (N, 3)
    phase: np.ndarray
    color: np.ndarray        # (N, 3, 3)
    length: np.ndarray
    n: np.ndarray            # predictions tested (until fixed)
    m: np.ndarray            # confirmations
    confidence: np.ndarray
    fixed: np.ndarray        # bool
    n_obs: np.ndarray        # observations averaged into X
    ids: np.ndarray          # unique id, stable over frames
    born: np.ndarray         # frame of entry
    frame: int = 0
    next_id: int = 0

    @staticmethod
    def empty() -> "AccumulationState":
        z = np.zeros(0)
        return AccumulationState(np.zeros((0, 3)), np.zeros((0, 3)), z, np.zeros((0, 3, 3)), z,
                                 np.zeros(0, int), np.zeros(0, int), z, np.zeros(0, bool),
                                 np.zeros(0, int), np.zeros(0, int), np.zeros(0, int))

    def __len__(self) -> int:
        return int(self.X.shape[0])

    def subset(self, idx) -> "AccumulationState":
        idx = np.asarray(idx)
        return replace(self, **{k: getattr(self, k)[idx] for k in _ARRAYS})

    def primitives(self, idx=None) -> Primitives3D:
        s = self if idx is None else self.subset(idx)
        return Primitives3D(s.X, s.direction if len(s) else np.zeros((0, 3)), s.phase, s.color,
                            s.confidence, s.length, "O")

    def model_mask(self, keep_confidence: float = 0.5, include_unfixed: bool = False,
                   min_observations: int = 1) -> np.ndarray:
        ok = (self.confidence >= keep_confidence) & (self.n_obs >= min_observations)
        return ok if include_unfixed else ok & self.fixed

    def model(self, keep_confidence: float = 0.5, include_unfixed: bool = False,
              min_observations: int = 1) -> Primitives3D:
        """The object model: primitives in O with their (Eq. 7) confidences.

        ``min_observations`` > 1 (not in the paper) also asks that the primitive was
        reconstructed again by stereo in that many frames (merged), which removes wrong stereo
        matches that slide along a contour and so keep being confirmed."""
        return self.primitives(np.flatnonzero(
            self.model_mask(keep_confidence, include_unfixed, min_observations)))


_ARRAYS = ("X", "direction", "phase", "color", "length", "n", "m", "confidence", "fixed",
           "n_obs", "ids", "born")


@dataclass(frozen=True)
class FrameReport:
    """What happened at one frame (for the figures and the α/β/γ measurement)."""

    frame: int
    tested_ids: np.ndarray       # ids whose prediction was tested this frame (unfixed ones)
    tested_mu: np.ndarray        # μ_t of those tests
    all_tested_ids: np.ndarray   # every visible prediction (fixed ones too)
    all_tested_mu: np.ndarray
    entered_ids: np.ndarray
    entered_X_O: np.ndarray      # their positions at entry (the stereo hypothesis)
    forgotten_ids: np.ndarray
    merged: int
    eliminated_gripper: int
    cropped: int
    num_accumulated: int
    num_model: int
    predicted_uv_left: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    predicted_mu_left: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))


def project_directions(cam: CameraCalibration, X_W: np.ndarray, d_W: np.ndarray):
    """Project 3D points with tangents (via :func:`oac_drake.perception.relations.project_primitives`):
    pixels (N, 2) (-1e9 where not projectable), tangent angle θ in [0, π) (N,), depth (N,)."""
    n = len(X_W)
    P = Primitives3D(X_W, d_W, np.zeros(n), np.zeros((n, 3, 3)), np.ones(n), np.ones(n), "W")
    return _project(P, cam)


def _project(P: Primitives3D, cam: CameraCalibration):
    uv, theta, z = project_primitives(P, cam)
    ok = (z > 1e-6) & np.all(np.isfinite(uv), axis=1)
    return np.where(ok[:, None], uv, -1e9), theta, np.where(ok, z, -1.0)


def match_predictions(uv: np.ndarray, theta: np.ndarray, color: np.ndarray, obs: Primitives2D,
                      params: AccumulationParams, k: int = 6) -> np.ndarray:
    """(M,) bool: predicted 2D primitives confirmed by an extracted one (paper E §4.1, Fig. 6)."""
    M = len(uv)
    if M == 0 or len(obs) == 0:
        return np.zeros(M, bool)
    tree = cKDTree(obs.x)
    k = min(k, len(obs))
    along = (float(np.median(obs.size)) if params.match_along_px is None
             else float(params.match_along_px))
    reach = float(np.hypot(max(along, params.match_radius_px), params.match_radius_px))
    dist, idx = tree.query(uv, k=k, distance_upper_bound=reach)
    dist, idx = dist.reshape(M, k), idx.reshape(M, k)
    valid = np.isfinite(dist)
    j = np.where(valid, idx, 0)
    # primitives sample a contour every ρ pixels: compare with the observed primitive's *line*
    # (offset across the edge) and allow up to ρ along it
    off = uv[:, None, :] - obs.x[j]
    t = np.stack([np.cos(obs.theta[j]), np.sin(obs.theta[j])], axis=-1)
    a = np.abs(np.sum(off * t, axis=-1))
    c = np.abs(off[..., 0] * t[..., 1] - off[..., 1] * t[..., 0])
    valid &= (c <= params.match_radius_px) & (a <= max(along, params.match_radius_px))
    dth = np.abs(theta[:, None] - obs.theta[j])
    dth = np.minimum(dth, np.pi - dth)
    ok = valid & (dth <= params.match_angle)
    if params.match_color is not None:
        pc = color[:, None, [0, 2], :]                 # (M, 1, 2 sides, 3)
        oc = obs.color[j][:, :, [0, 2], :]             # (M, k, 2, 3)
        # best side pairing: some side of the prediction matches some side of the observation
        diff = np.abs(pc[:, :, :, None, :] - oc[:, :, None, :, :]).mean(axis=-1)  # (M,k,2,2)
        ok &= diff.min(axis=(2, 3)) <= params.match_color
    return ok.any(axis=1)


def _visible(uv, depth, cam: CameraCalibration, margin: float):
    return ((depth > 0) & (uv[:, 0] >= margin) & (uv[:, 1] >= margin)
            & (uv[:, 0] <= cam.width - 1 - margin) & (uv[:, 1] <= cam.height - 1 - margin))


def _check_pose(X, name):
    T = np.asarray(X, float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"accumulate_frame: {name} must be a finite 4x4 pose, got shape {T.shape}")
    return T


def accumulate_frame(state: AccumulationState, X_WO: np.ndarray, primitives_3d_W: Primitives3D,
                     primitives_2d_left: Primitives2D, primitives_2d_right: Primitives2D,
                     stereo: StereoCalibration, X_WG: np.ndarray | None = None,
                     opening: float = 0.0, params: AccumulationParams = AccumulationParams(),
                     jaw_offset: float = 0.0) -> tuple[AccumulationState, FrameReport]:
    """One accumulation step (paper E §4.1); returns the new state and a :class:`FrameReport`.

    Args:
        state: accumulated primitives so far (``AccumulationState.empty()`` at the start).
        X_WO: current pose of the object frame (the gripper pose: O = G at the grasp).
        primitives_3d_W: 3D primitives reconstructed at this frame (frame W).
        primitives_2d_left/right: 2D primitives extracted at this frame.
        stereo: calibration of the head.
        X_WG, opening: gripper pose and jaw width for the gripper elimination (X_WG defaults to
            X_WO); ``jaw_offset`` = (q_left - q_right)/2 shifts the finger boxes along y.
    """
    X_WO = _check_pose(X_WO, "X_WO")
    X_WG = X_WO if X_WG is None else _check_pose(X_WG, "X_WG")
    if primitives_3d_W.frame != "W":
        raise InputError(f"accumulate_frame: primitives_3d_W must be in frame W, got "
                         f"'{primitives_3d_W.frame}'")
    R, t = X_WO[:3, :3], X_WO[:3, 3]
    frame = state.frame + 1
    s = state
    # ---- 1-2: predict, project, verify -------------------------------------------------
    if len(s):
        # Π^t = RBM(Π): the accumulated primitives (in O) moved by the hand's pose X_WO(t)
        pred = rbm_predict(s.primitives(), X_WO, "W")
        mus, vis = [], []
        uvL = None
        for cam, obs in ((stereo.left, primitives_2d_left), (stereo.right, primitives_2d_right)):
            uv, th, z = _project(pred, cam)
            v = _visible(uv, z, cam, params.image_margin_px)
            mu = np.zeros(len(s), bool)
            if v.any():
                mu[v] = match_predictions(uv[v], th[v], s.color[v], obs, params)
            mus.append(mu)
            vis.append(v)
            if uvL is None:
                uvL = uv
        if params.require_both_cameras:
            testable = vis[0] & vis[1]
            mu = mus[0] & mus[1]
        else:
            testable = vis[0] | vis[1]
            mu = (mus[0] | ~vis[0]) & (mus[1] | ~vis[1]) & testable
        upd = testable & ~s.fixed
        n = s.n + upd
        m = s.m + (upd & mu)
        conf = s.confidence.copy()
        conf[upd] = bayes_confidence(m[upd], n[upd], params.alpha, params.beta, params.gamma)
        newly_fixed = upd & (n >= params.n_fix)
        fixed = s.fixed | newly_fixed
        forget = newly_fixed & (conf < params.keep_confidence)
        report_tested = (s.ids[upd], mu[upd])
        report_all = (s.ids[testable], mu[testable])
        pred_uv, pred_mu = uvL[vis[0]], mus[0][vis[0]]
        s = replace(s, n=n, m=m, confidence=conf, fixed=fixed)
        forgotten = s.ids[forget]
        s = s.subset(np.flatnonzero(~forget))
    else:
        report_tested = report_all = (np.zeros(0, int), np.zeros(0, bool))
        pred_uv, pred_mu = np.zeros((0, 2)), np.zeros(0, bool)
        forgotten = np.zeros(0, int)
    # ---- 4: new primitives: crop near the hand, gripper elimination, into O ----------
    P = primitives_3d_W
    near = np.linalg.norm(P.X - X_WG[:3, 3], axis=1) <= params.crop_radius
    grip = gripper_mask_W(P.X, X_WG, opening, params.gripper_margin, jaw_offset)
    if params.eliminate_behind_flange:
        # Fig. 7 removes the gripper's boxes; the wrist and forearm behind the flange follow the
        # same motion, so everything on the arm side of the flange plane is removed as well
        z_G = (P.X - X_WG[:3, 3]) @ X_WG[:3, 2]
        grip |= z_G < -pg70.FLANGE_TO_GRASP + params.gripper_margin
    in_grip = near & grip
    keep = near & ~in_grip
    Xo = (P.X[keep] - t) @ R
    do = P.direction[keep] @ R
    merged = 0
    new_mask = np.ones(len(Xo), bool)
    if len(s) and len(Xo):
        dist, j = cKDTree(s.X).query(Xo, k=1, distance_upper_bound=params.merge_distance)
        hit = np.isfinite(dist)
        jj = np.where(hit, j, 0)
        cosang = np.abs(np.sum(do * s.direction[jj], axis=1))
        hit &= cosang >= np.cos(params.merge_angle)
        if hit.any():
            jh = jj[hit]
            # align the signs of the directions before averaging (Θ ~ -Θ)
            sgn = np.sign(np.sum(do[hit] * s.direction[jh], axis=1))
            sgn[sgn == 0] = 1
            cnt = s.n_obs.astype(float).copy()
            sumX = s.X * cnt[:, None]
            sumD = s.direction * cnt[:, None]
            np.add.at(sumX, jh, Xo[hit])
            np.add.at(sumD, jh, do[hit] * sgn[:, None])
            np.add.at(cnt, jh, 1.0)
            newX = sumX / cnt[:, None]
            newD = sumD / np.maximum(np.linalg.norm(sumD, axis=1, keepdims=True), 1e-12)
            s = replace(s, X=newX, direction=newD, n_obs=cnt.astype(int))
            merged = int(hit.sum())
        new_mask = ~hit
    sel = np.flatnonzero(keep)[new_mask]
    k = len(sel)
    ids_new = state.next_id + np.arange(k)
    if k:
        add = AccumulationState(Xo[new_mask], do[new_mask], P.phase[sel], P.color[sel],
                                P.length[sel], np.zeros(k, int), np.zeros(k, int),
                                np.full(k, params.alpha), np.zeros(k, bool), np.ones(k, int),
                                ids_new, np.full(k, frame))
        s = replace(s, **{a: np.concatenate([getattr(s, a), getattr(add, a)]) for a in _ARRAYS})
    s = replace(s, frame=frame, next_id=int(state.next_id + k))
    rep = FrameReport(frame, report_tested[0], report_tested[1], report_all[0], report_all[1],
                      ids_new, Xo[new_mask], forgotten, merged, int(in_grip.sum()),
                      int((~near).sum()), len(s), int(s.model_mask(params.keep_confidence).sum()),
                      pred_uv, pred_mu)
    return s, rep
