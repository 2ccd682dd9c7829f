"""``Accumulator``: the accumulation OAC as a LeafSystem (paper E §4.1; thin wrapper over
:func:`oac_drake.accumulation.accumulator.accumulate_frame`).

Ports:
    input ``primitives_3d_W`` (abstract Primitives3D), ``primitives_2d_left``,
    ``primitives_2d_right`` (abstract Primitives2D), ``X_WG`` (abstract RigidTransform: O = G
    at the grasp, so X_WO = X_WG), ``gripper.width_measured`` (vector, 1),
    ``jaw_offset`` (vector, 1; (q_left - q_right)/2; optional: 0 when unconnected),
    ``frame_id`` (vector, 1; optional: with it, a frame is accumulated once, when the id grows),
    ``session`` (vector, 1; optional: 0 = idle; a new positive value starts a new object from
    an empty state).
    output ``object_model_O`` (abstract Primitives3D, frame "O"): primitives whose Eq. 7
    confidence is fixed and >= keep_confidence.
    output ``accumulation_state`` (abstract AccumulationState), ``reports`` (abstract tuple of
    FrameReport, one per accumulated frame), ``num_frames`` (vector, 1).

One accumulation step per ``frame_period`` (periodic unrestricted update) whose inputs are new;
``frame_period=None`` declares only a forced update (drive it with ``ExecuteForcedEvents`` once
per new stereo frame). In the OAC diagram the inputs are the frame grabber's held frame (pose and
jaw width at the instant of the image) and the stereo extractor's primitives of that frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from oac_drake.accumulation.accumulator import (AccumulationParams, AccumulationState,
                                                accumulate_frame)
from oac_drake.perception.types import Primitives2D, Primitives3D, StereoCalibration


@dataclass(frozen=True)
class _AccState:
    acc: AccumulationState
    reports: tuple
    session: int
    last_frame: int

    def __deepcopy__(self, memo):   # immutable: shared, never copied
        return self


_EMPTY = _AccState(AccumulationState.empty(), (), 0, 0)


class Accumulator(LeafSystem):
    def __init__(self, stereo: StereoCalibration, params: AccumulationParams = AccumulationParams(),
                 frame_period: float | None = None, min_observations: int = 1,
                 offset: float = 0.0):
        super().__init__()
        self._stereo = stereo
        self._params = params
        self._min_obs = int(min_observations)
        self._p3 = self.DeclareAbstractInputPort("primitives_3d_W",
                                                 AbstractValue.Make(Primitives3D.empty()))
        self._p2l = self.DeclareAbstractInputPort("primitives_2d_left",
                                                  AbstractValue.Make(Primitives2D.empty()))
        self._p2r = self.DeclareAbstractInputPort("primitives_2d_right",
                                                  AbstractValue.Make(Primitives2D.empty()))
        self._X = self.DeclareAbstractInputPort("X_WG", AbstractValue.Make(RigidTransform()))
        self._w = self.DeclareVectorInputPort("gripper.width_measured", 1)
        self._off = self.DeclareVectorInputPort("jaw_offset", 1)
        self._frame = self.DeclareVectorInputPort("frame_id", 1)
        self._session = self.DeclareVectorInputPort("session", 1)
        self._state = self.DeclareAbstractState(AbstractValue.Make(_EMPTY))
        if frame_period is not None:
            self.DeclarePeriodicUnrestrictedUpdateEvent(float(frame_period), offset, self._step)
        self.DeclareForcedUnrestrictedUpdateEvent(self._step)
        state_only = {self.all_state_ticket()}
        self.DeclareAbstractOutputPort("object_model_O",
                                       lambda: AbstractValue.Make(Primitives3D.empty("O")),
                                       self._calc_model, prerequisites_of_calc=state_only)
        self.DeclareAbstractOutputPort("accumulation_state",
                                       lambda: AbstractValue.Make(AccumulationState.empty()),
                                       lambda c, o: o.set_value(self.accumulation_state(c)),
                                       prerequisites_of_calc=state_only)
        self.DeclareAbstractOutputPort("reports", lambda: AbstractValue.Make(()),
                                       lambda c, o: o.set_value(self.reports(c)),
                                       prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("num_frames", 1, self._calc_frames,
                                     prerequisites_of_calc=state_only)

    def accumulation_state(self, context) -> AccumulationState:
        return context.get_abstract_state(int(self._state)).get_value().acc

    def reports(self, context) -> tuple:
        return context.get_abstract_state(int(self._state)).get_value().reports

    def _step(self, context, state):
        s: _AccState = context.get_abstract_state(int(self._state)).get_value()
        session = int(round(self._session.Eval(context)[0])) if self._session.HasValue(context) \
            else 1
        if session <= 0:
            return EventStatus.DidNothing()
        if session != s.session:
            s = _AccState(AccumulationState.empty(), (), session, s.last_frame)
        frame = None
        if self._frame.HasValue(context):
            frame = int(round(self._frame.Eval(context)[0]))
            if frame <= s.last_frame:
                if s is not context.get_abstract_state(int(self._state)).get_value():
                    state.get_mutable_abstract_state(int(self._state)).set_value(s)
                    return EventStatus.Succeeded()
                return EventStatus.DidNothing()
        X = self._X.Eval(context).GetAsMatrix4()
        off = float(self._off.Eval(context)[0]) if self._off.HasValue(context) else 0.0
        acc, rep = accumulate_frame(s.acc, X, self._p3.Eval(context), self._p2l.Eval(context),
                                    self._p2r.Eval(context), self._stereo, X,
                                    float(self._w.Eval(context)[0]), self._params, off)
        state.get_mutable_abstract_state(int(self._state)).set_value(
            _AccState(acc, s.reports + (rep,), session, s.last_frame if frame is None else frame))
        return EventStatus.Succeeded()

    def _calc_model(self, context, output):
        output.set_value(self.accumulation_state(context).model(
            self._params.keep_confidence, min_observations=self._min_obs))

    def _calc_frames(self, context, output: BasicVector):
        output.SetAtIndex(0, float(self.accumulation_state(context).frame))
