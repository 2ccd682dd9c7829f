"""``Accumulator``: the accumulation OAC as a LeafSystem (paper E §4.1; thin wrapper over
:func:`oac_drake.accumulation.accumulator.accumulate_frame`).

Ports:
    input ``primitives_3d_W`` (abstract Primitives3D), ``primitives_2d_left``,
    ``primitives_2d_right`` (abstract Primitives2D), ``X_WG`` (abstract RigidTransform: O = G
    at the grasp, so X_WO = X_WG), ``gripper.width_measured`` (vector, 1),
    ``jaw_offset`` (vector, 1; (q_left - q_right)/2, optional: 0 when unconnected).
    output ``object_model_O`` (abstract Primitives3D, frame "O"): primitives whose Eq. 7
    confidence is fixed and >= keep_confidence.
    output ``num_frames`` (vector, 1).

One accumulation step per ``frame_period`` (periodic unrestricted update); ``frame_period=None``
declares only a forced update (drive it with ``ExecuteForcedEvents`` once per new stereo frame).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from oac_drake.accumulation.accumulator import (AccumulationParams, AccumulationState,
                                                accumulate_frame)
from oac_drake.perception.types import Primitives2D, Primitives3D, StereoCalibration


class Accumulator(LeafSystem):
    def __init__(self, stereo: StereoCalibration, params: AccumulationParams = AccumulationParams(),
                 frame_period: float | None = None, min_observations: int = 1):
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
        self._state = self.DeclareAbstractState(AbstractValue.Make(AccumulationState.empty()))
        if frame_period is not None:
            self.DeclarePeriodicUnrestrictedUpdateEvent(float(frame_period), 0.0, self._step)
        self.DeclareForcedUnrestrictedUpdateEvent(self._step)
        self.DeclareAbstractOutputPort("object_model_O",
                                       lambda: AbstractValue.Make(Primitives3D.empty("O")),
                                       self._calc_model,
                                       prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareVectorOutputPort("num_frames", 1, self._calc_frames,
                                     prerequisites_of_calc={self.all_state_ticket()})

    def accumulation_state(self, context) -> AccumulationState:
        return context.get_abstract_state(int(self._state)).get_value()

    def _step(self, context, state):
        s = self.accumulation_state(context)
        X = self._X.Eval(context).GetAsMatrix4()
        off = float(self._off.Eval(context)[0]) if self._off.HasValue(context) else 0.0
        s2, _ = accumulate_frame(s, X, self._p3.Eval(context), self._p2l.Eval(context),
                                 self._p2r.Eval(context), self._stereo, X,
                                 float(self._w.Eval(context)[0]), self._params, off)
        state.get_mutable_abstract_state(int(self._state)).set_value(s2)

    def _calc_model(self, context, output):
        output.set_value(self.accumulation_state(context).model(
            self._params.keep_confidence, min_observations=self._min_obs))

    def _calc_frames(self, context, output: BasicVector):
        output.SetAtIndex(0, float(self.accumulation_state(context).frame))
