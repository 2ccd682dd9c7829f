"""``Recogniser``: what each object hypothesis of a scene is, and where the known ones are.

On a :class:`~oac_drake.systems.messages.RecognitionRequest` (``kind="scene"``) it takes the
scene segmenter's hypotheses of the requested frame and, for each, attends to it (its
``attention`` command masks the hypothesis's image region for the ``gaze_controller`` —
NIM-CLASS^TD saccades, paper B §5 — and the ``gng_memory`` — paper D's view memory), waits for
the gaze controller's beliefs **about that request** (``gaze_state.serial`` must echo the
attention serial, so one hypothesis's fixations are never fused into another's), and fuses
appearance and shape (:func:`oac_drake.cognition.recognition.fuse`: a known object or
unknown). Then it localises each known object found in its best hypothesis: the attention
command names the object, the ``pose_estimator`` (paper A) answers ``X_WO`` and its spread.
``kind="relocalise"``: the same for one object, in the hypothesis of a fresh frame nearest to
where it was. The answer is a :class:`~oac_drake.systems.messages.SceneBelief` on
``scene_belief``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform

from oac_drake.errors import InputError
from oac_drake.cognition.recognition import FusionParams, fuse, localised_hypotheses
from oac_drake.systems.attention import AttentionCommand
from oac_drake.systems.messages import RecognitionRequest, SceneBelief, SceneHypotheses
from oac_drake.systems.mode_machine import ModeMachine


class Mode(str, Enum):
    IDLE = "idle"
    WAIT_SCENE = "wait_scene"
    ATTEND = "attend"
    LOCALISE = "localise"


@dataclass(frozen=True)
class RecogniserConfig:
    saccades: int = 12                    # NIM-CLASS^TD fixations per hypothesis
    saccade_period: float = 0.05          # (the gaze controller's period)
    period: float = 0.02
    # the recognition rule (cognition.recognition.decide): "fused" (size, then appearance with
    # the open-set test), "appearance" or "shape" (the ablations of bench lifecycle)
    fusion: str = "fused"
    # only GNG's threshold rejects in the live loop (NIM ranks): cognition.recognition docstring
    fusion_params: FusionParams = FusionParams(reject_channels=("gng",))

    def __post_init__(self):
        from oac_drake.cognition.recognition import MODES

        if self.fusion not in MODES:
            raise InputError(f"recogniser.fusion: expected one of {', '.join(MODES)}, got "
                             f"{self.fusion!r}")


@dataclass(frozen=True)
class _Job:
    request: RecognitionRequest = RecognitionRequest()
    scene: SceneHypotheses = SceneHypotheses()
    k: int = 0                            # hypothesis being attended
    attention: AttentionCommand = AttentionCommand()
    mode_start: float = 0.0
    recognitions: tuple = ()
    to_localise: tuple = ()               # (object id, hypothesis index)
    localising: str = ""
    poses: tuple = ()
    log: tuple = ()
    result: SceneBelief = SceneBelief()

    def __deepcopy__(self, memo):
        return self


class Recogniser(ModeMachine):
    """See the module docstring. Inputs ``recognition_request``, ``scene_hypotheses``,
    ``knowledge``, ``gaze_state``, ``gng_candidates``, ``X_WO``, ``pose_spread``; outputs
    ``attention``, ``scene_belief``, ``mode``."""

    def __init__(self, config: RecogniserConfig = RecogniserConfig(), offset: float = 0.0028):
        super().__init__(Mode.IDLE, (_Job(),), config.period, offset)
        self._cfg = config
        self._req = self.DeclareAbstractInputPort("recognition_request",
                                                  AbstractValue.Make(RecognitionRequest()))
        self._scene = self.DeclareAbstractInputPort("scene_hypotheses",
                                                    AbstractValue.Make(SceneHypotheses()))
        self._kb = self.DeclareAbstractInputPort("knowledge", AbstractValue.Make(None))
        self._gaze = self.DeclareAbstractInputPort("gaze_state", AbstractValue.Make(None))
        self._gng = self.DeclareAbstractInputPort("gng_candidates", AbstractValue.Make(None))
        self._X = self.DeclareAbstractInputPort("X_WO", AbstractValue.Make(RigidTransform()))
        self._spread = self.DeclareVectorInputPort("pose_spread", 3)
        job = lambda c: self.part(c, 0)
        self.declare_state_output("attention", AttentionCommand(), lambda c: job(c).attention)
        self.declare_state_output("scene_belief", SceneBelief(), lambda c: job(c).result)
        self.declare_state_output("mode", "", lambda c: self.mode(c).value)

    def _opt(self, port, context):
        return port.Eval(context) if port.HasValue(context) else None

    # ------------------------------------------------------------------ the update
    def _do_idle(self, context, t, j):
        req = self._opt(self._req, context) or RecognitionRequest()
        if req.serial <= j.request.serial:
            return None
        return Mode.WAIT_SCENE, _Job(request=req, attention=replace(
            AttentionCommand(), serial=j.attention.serial), result=SceneBelief(req.serial))

    def _attend(self, j: _Job, t, k: int, object_id: str = "", mode=Mode.ATTEND):
        h = j.scene.hypotheses[k]
        cmd = AttentionCommand(h.primitives, object_id, j.attention.serial + 1, h.points)
        return mode, replace(j, attention=cmd, k=k, mode_start=t, localising=object_id)

    def _say(self, j, t, msg):
        return replace(j, log=j.log + ((round(t, 3), msg),))

    def _do_wait_scene(self, context, t, j):
        scene = self._opt(self._scene, context)
        if scene is None or scene.frame_id < j.request.frame_id:
            return None
        j = replace(j, scene=scene)
        j = self._say(j, t, f"{len(scene.primitives) if scene.primitives is not None else 0} "
                            f"3D primitives → {len(scene.hypotheses)} object hypotheses")
        req = j.request
        if req.kind == "relocalise":
            d = [float(np.linalg.norm(h.centroid_W[:2] - np.asarray(req.near_xy, float)))
                 for h in scene.hypotheses]
            if not d or min(d) > req.radius:
                return self._done(self._say(j, t, f"{req.object_id}: no hypothesis within "
                                                  f"{req.radius * 100:.0f} cm of where it was"))
            return self._attend(j, t, int(np.argmin(d)), req.object_id, Mode.LOCALISE)
        kb = self._opt(self._kb, context)
        if not scene.hypotheses or kb is None or not len(kb):
            return self._done(j)
        return self._attend(j, t, 0)

    def _do_attend(self, context, t, j):
        cfg = self._cfg
        kb = self._opt(self._kb, context)
        gaze = self._opt(self._gaze, context)
        need_nim = kb.nim_memory is not None
        fresh = gaze is not None and getattr(gaze, "serial", 0) == j.attention.serial
        fix = gaze.n_fixations if fresh else 0
        if need_nim and fix < cfg.saccades and t - j.mode_start < \
                cfg.saccades * cfg.saccade_period * 3:
            return None                               # the eyes are still looking
        gng = self._opt(self._gng, context)
        probs = gaze.probabilities if (need_nim and fresh and fix) else []
        ev = getattr(gaze, "evidence", None) if (need_nim and fresh and fix) else None
        rec = fuse(kb, gng, probs, fix, j.scene.hypotheses[j.k], nim_evidence=ev,
                   mode=cfg.fusion, params=cfg.fusion_params, alternatives=True)
        h = j.scene.hypotheses[j.k]
        j = self._say(j, t, f"hypothesis {j.k} (centroid {np.round(h.centroid_W, 3).tolist()}): "
                            f"{rec.object_id or 'unknown'} (GNG {rec.gng_object}, d²="
                            f"{rec.gng_sq_distance:.0f}; NIM {rec.nim_object} after {fix} "
                            f"fixations)")
        j = replace(j, recognitions=j.recognitions + (rec,))
        if j.k + 1 < len(j.scene.hypotheses):
            return self._attend(j, t, j.k + 1)
        best = localised_hypotheses(j.recognitions)   # one hypothesis per known object
        j = replace(j, to_localise=tuple(sorted(best.items())))
        return self._next_localise(j, t)

    def _next_localise(self, j, t):
        if not j.to_localise:
            return self._done(j)
        (oid, k), rest = j.to_localise[0], j.to_localise[1:]
        return self._attend(replace(j, to_localise=rest), t, k, oid, Mode.LOCALISE)

    def _do_localise(self, context, t, j):
        X = self._X.Eval(context).GetAsMatrix4()
        spread = np.asarray(self._spread.Eval(context), float)
        ok = bool(np.isfinite(spread[0]) and spread[2] > 0)
        j = self._say(j, t, f"{j.localising}: X_WO at {np.round(X[:3, 3], 3).tolist()}"
                            + (f" (δt {spread[0] * 1000:.1f} mm, {spread[1]:.1f}°, "
                               f"{spread[2]:.2f} explained)" if ok else " (no estimate)"))
        if ok:
            j = replace(j, poses=j.poses + ((j.localising, X, spread),))
        if j.request.kind == "relocalise":
            return self._done(j)
        return self._next_localise(j, t)

    def _done(self, j):
        res = SceneBelief(j.request.serial, True, j.scene.frame_id, j.scene.primitives,
                          j.scene.hypotheses, j.recognitions, j.poses, j.log)
        return Mode.IDLE, replace(j, result=res, attention=replace(
            AttentionCommand(), serial=j.attention.serial))
