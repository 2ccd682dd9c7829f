"""``BirthSequencer``: the accumulation OAC's sequence (paper E §4.1, "the birth of the object").

Triggered by a successful grasp (B1), B2 turns the grasped object 5° per frame in front of the
stereo head; at each frame the accumulator matches the primitives it predicted from the hand's
motion against the newly extracted ones, so what moves with the hand is confirmed (Eq. 7). This
system runs that sequence on a :class:`~oac_drake.systems.messages.BirthRequest`:

    present (move to the first pose) → capture → (rotate → capture) × (frames − 1) → result

For each frame it asks the grasp executor to move G (``motion_request``; a pose unreachable
turning one way is tried turning the other), checks the monitor's ``holding`` (the slip rule is
the monitor's), asks the frame grabber for a frame (``grab_request``) and waits for the
accumulator to have taken it. The accumulator session (``accumulation_session``) is the
request's while it runs and 0 after, so the accumulator keeps the model. The result
(:class:`~oac_drake.systems.messages.BirthResult`) carries the accumulator's own
``object_model_O``: ``BORN`` when enough frames and features were confirmed, ``NOT_BORN``,
``SLIPPED`` (at frame k), ``FALSE_SUCCESS`` (no prediction confirmed in the first
``false_success_frames`` frames: the jaws held nothing that moved with the hand), or with
``verify`` ``VERIFIED``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
from pydrake.common.value import AbstractValue

from oac_drake.accumulation.accumulator import AccumulationState
from oac_drake.cognition.records import AccumulationFrame
from oac_drake.perception.types import Primitives3D
from oac_drake.station import planning as plan
from oac_drake.systems.mode_machine import ModeMachine
from oac_drake.systems.messages import (BirthRequest, BirthResult, BirthStatus, MotionRequest,
                                        MotionResult)


class Mode(str, Enum):
    IDLE = "idle"
    MOVE = "rotate"          # waiting for the executor's motion
    CAPTURE = "capture"      # waiting for the frame and the accumulator


@dataclass(frozen=True)
class BirthConfig:
    """Paper E §4.1's rotation and the judgement of a birth."""

    frames: int = 36                      # accumulation frames (incl. the first)
    step_deg: float = 5.0
    yaw_fraction: float = 0.67            # part of the frames turning about the vertical axis
    present_position: tuple = (0.0, 0.02, 0.26)
    frame_move_seconds: float | None = None   # None: planning.move_duration
    frame_settle_seconds: float = 0.25
    min_model_primitives: int = 5         # fewer confirmed features: nothing was born
    n_fix: int = 5                        # Eq. 7's n: frames before a confidence is fixed
    # a grasp judged a success whose first this-many frames confirm fewer than
    # ``min_confirmed`` predictions: a false success (nothing moved with the hand)
    false_success_frames: int = 8
    min_confirmed: int = 3
    keep_images: int = 4                  # frames kept for the figures
    period: float = 0.02


@dataclass(frozen=True)
class _Run:
    request: BirthRequest = BirthRequest()
    schedule: tuple = ()                  # orientations of G, one per frame
    schedule_alt: tuple = ()              # ... turning the other way
    k: int = 0                            # the frame being taken
    motion_serial: int = 0
    grab_request: int = 0
    awaited_frame: int = 0
    frames: tuple = ()
    images: tuple = ()
    result: BirthResult = BirthResult()

    def __deepcopy__(self, memo):
        return self


def confirmed(reports) -> int:
    """Predictions confirmed (μ = 1) in the accumulation frames so far."""
    return int(sum(int(np.sum(r.all_tested_mu)) for r in reports))


class BirthSequencer(ModeMachine):
    """See the module docstring."""

    def __init__(self, config: BirthConfig = BirthConfig(), offset: float = 0.0025):
        from oac_drake.systems.frame_grabber import CapturedFrame

        super().__init__(Mode.IDLE, (_Run(),), config.period, offset)
        self._cfg = config
        blank = CapturedFrame.blank(2, 2)
        self._req = self.DeclareAbstractInputPort("birth_request",
                                                  AbstractValue.Make(BirthRequest()))
        self._mres = self.DeclareAbstractInputPort("motion_result",
                                                   AbstractValue.Make(MotionResult()))
        self._holding = self.DeclareVectorInputPort("holding", 1)
        self._frame = self.DeclareAbstractInputPort("frame", AbstractValue.Make(blank))
        self._acc = self.DeclareAbstractInputPort("accumulation_state",
                                                  AbstractValue.Make(AccumulationState.empty()))
        self._reports = self.DeclareAbstractInputPort("accumulation_reports",
                                                      AbstractValue.Make(()))
        self._model = self.DeclareAbstractInputPort("object_model_O",
                                                    AbstractValue.Make(Primitives3D.empty("O")))
        run = lambda c: self.part(c, 0)
        self.declare_state_output("motion_request", MotionRequest(), self._motion_request)
        self.declare_state_output("grab_request", None, lambda c: run(c).grab_request, 1)
        self.declare_state_output("accumulation_session", None, lambda c: run(
            c).request.session if self.mode(c) != Mode.IDLE else 0, 1)
        self.declare_state_output("birth_result", BirthResult(), lambda c: run(c).result)
        self.declare_state_output("mode", "", lambda c: self.mode(c).value)

    @property
    def config(self) -> BirthConfig:
        return self._cfg

    def _pose(self, r: _Run, k: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = r.schedule[k]
        T[:3, 3] = self._cfg.present_position
        return T

    def _motion_request(self, context) -> MotionRequest:
        r = self.part(context, 0)
        if r.motion_serial == 0 or not r.schedule:
            return MotionRequest()
        return MotionRequest(r.motion_serial, self._pose(r, r.k), self._cfg.frame_move_seconds,
                             self._cfg.frame_settle_seconds)

    # ------------------------------------------------------------------ the update
    def _do_idle(self, context, t, r: _Run):
        req = self._req.Eval(context) if self._req.HasValue(context) else BirthRequest()
        return self._start(req, r) if req.serial > r.request.serial else None

    def _start(self, req: BirthRequest, r: _Run):
        cfg = self._cfg
        R0 = np.asarray(req.X_WG, float)[:3, :3]
        n = int(req.frames)
        sched = [tuple(plan.rotation_schedule(R0, n, sgn * cfg.step_deg, cfg.yaw_fraction))
                 for sgn in (1.0, -1.0)]
        r = _Run(req, sched[0], sched[1], 0, r.motion_serial + 1, r.grab_request,
                 result=BirthResult(req.serial))
        return Mode.MOVE, r

    def _do_rotate(self, context, t, r: _Run):
        res = self._mres.Eval(context) if self._mres.HasValue(context) else MotionResult()
        if res.serial != r.motion_serial or not res.done:
            return None
        if not res.ok:
            if r.k > 0 and r.schedule_alt:        # not in the paper: turn the other way instead
                return Mode.MOVE, replace(r, schedule=r.schedule_alt, schedule_alt=(),
                                          motion_serial=r.motion_serial + 1)
            return self._end(context, r, f"rotation stopped at frame {r.k}: pose unreachable "
                                         f"({res.message[:80]})")
        if self._holding.Eval(context)[0] < 0.5:
            return self._slipped(context, r)
        frame = self._frame.Eval(context)
        return Mode.CAPTURE, replace(r, grab_request=r.grab_request + 1,
                                     awaited_frame=frame.frame_id + 1)

    def _do_capture(self, context, t, r: _Run):
        cfg = self._cfg
        frame = self._frame.Eval(context)
        acc = self._acc.Eval(context)
        if frame.frame_id < r.awaited_frame or acc.frame < r.k + 1:
            return None          # the grabber and then the accumulator have not caught up yet
        reports = self._reports.Eval(context)
        rep = reports[-1]
        k = r.k
        rec = AccumulationFrame(k, t, frame.X_WG, frame.width, frame.jaw_offset,
                                rep.num_accumulated, rep.num_model, rep.eliminated_gripper)
        n = int(r.request.frames)
        keep = set(np.linspace(0, n - 1, cfg.keep_images).round().astype(int).tolist())
        images = r.images + ((k, frame.left_rgb, rep.predicted_uv_left,
                              rep.predicted_mu_left),) if k in keep else r.images
        r = replace(r, frames=r.frames + (rec,), images=images)
        c = confirmed(reports)
        if (k + 1 == cfg.false_success_frames or (r.request.verify and k + 1 >= n)) \
                and c < cfg.min_confirmed:
            return self._done(r, BirthStatus.FALSE_SUCCESS, f"false success: "
                              f"{c} predictions confirmed in {k + 1} accumulation frames (the "
                              f"object did not move with the hand)", c)
        if r.request.verify and k + 1 >= n:
            return self._done(r, BirthStatus.VERIFIED, f"grasped, lifted and verified: {c} "
                              f"predictions confirmed moving with the hand in {k + 1} frames", c)
        if k + 1 >= n:
            return self._end(context, r, "completed")
        return Mode.MOVE, replace(r, k=k + 1, motion_serial=r.motion_serial + 1)

    def _slipped(self, context, r: _Run):
        why = f"object slipped at frame {r.k} (the monitor: no longer held)"
        return self._done(replace(r, result=replace(r.result, stop_reason=why)),
                          BirthStatus.SLIPPED, why, confirmed(self._reports.Eval(context)))

    def _end(self, context, r: _Run, stop_reason: str):
        cfg = self._cfg
        c = confirmed(self._reports.Eval(context))
        if r.request.verify:                  # the verify frames ended early (unreachable)
            st = BirthStatus.VERIFIED if c >= cfg.min_confirmed else BirthStatus.FALSE_SUCCESS
            return self._done(r, st, f"{c} predictions confirmed in {len(r.frames)} frames "
                                     f"({stop_reason})", c, stop_reason)
        model = self._model.Eval(context)
        used = len(r.frames)
        ok = used >= max(2, cfg.n_fix + 1) and len(model) >= cfg.min_model_primitives
        msg = (f"accumulation: {used} frames, {len(self._acc.Eval(context))} accumulated, "
               f"{len(model)} in the model ({stop_reason})")
        return self._done(r, BirthStatus.BORN if ok else BirthStatus.NOT_BORN, msg, c,
                          stop_reason, model)

    def _done(self, r: _Run, status, message, c, stop_reason=None, model=None):
        res = BirthResult(r.request.serial, True, status, model, r.frames, r.images,
                          stop_reason if stop_reason is not None else r.result.stop_reason,
                          int(c), message)
        return Mode.IDLE, replace(r, result=res)
