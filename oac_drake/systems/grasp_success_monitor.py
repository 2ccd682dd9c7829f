"""``GraspSuccessMonitor``: the jaw width → success of the EGA being tried (paper E §3.1).

Ports:
    input ``gripper.width_measured`` (vector, 1): jaw width (m).
    input ``ega_type`` (vector, 1): type 1–4 of the EGA being executed while it closes (opens,
        for EGA2); 0 = not monitoring (clears the trace).
    output ``grasp_outcome`` (abstract :class:`~oac_drake.grasping.ega.GraspOutcome`):
        :func:`~oac_drake.grasping.ega.judge_grasp` on the recorded trace; while nothing is
        recorded, ``success=False, reason="not monitoring"``.
    output ``width_settled`` (vector, 1): 1 once the jaws have stopped moving
        (:func:`~oac_drake.grasping.ega.closing_settled` on the trace), else 0.
    output ``width_trace`` (abstract tuple of the sampled widths, oldest first).

The width is sampled by a periodic unrestricted update (``period`` s) into an abstract state
holding the trace, so the monitor works inside a simulated diagram; it can also be driven by
``ExecuteForcedEvents`` after fixing its inputs.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from oac_drake.grasping.ega import GraspOutcome, SuccessRules, closing_settled, judge_grasp


class GraspSuccessMonitor(LeafSystem):
    def __init__(self, rules: SuccessRules = SuccessRules(), period: float = 0.04,
                 max_samples: int = 400):
        super().__init__()
        self._rules = rules
        self._max = int(max_samples)
        self._w = self.DeclareVectorInputPort("gripper.width_measured", 1)
        self._t = self.DeclareVectorInputPort("ega_type", 1)
        self._trace = self.DeclareAbstractState(AbstractValue.Make(()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._sample)
        self.DeclareForcedUnrestrictedUpdateEvent(self._sample)
        self.DeclareAbstractOutputPort(
            "grasp_outcome",
            lambda: AbstractValue.Make(GraspOutcome(False, "not monitoring", float("nan"), 0,
                                                    False)),
            self._calc, prerequisites_of_calc={self.all_state_ticket(),
                                               self.input_port_ticket(self._t.get_index())})
        self.DeclareVectorOutputPort(
            "width_settled", 1,
            lambda c, o: o.SetAtIndex(0, float(closing_settled(self.trace(c), self._rules))),
            prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareAbstractOutputPort(
            "width_trace", lambda: AbstractValue.Make(()),
            lambda c, o: o.set_value(tuple(self.trace(c).tolist())),
            prerequisites_of_calc={self.all_state_ticket()})

    def _sample(self, context, state):
        t = int(round(self._t.Eval(context)[0]))
        trace = state.get_mutable_abstract_state(int(self._trace))
        if t == 0:
            if not context.get_abstract_state(int(self._trace)).get_value():
                return EventStatus.DidNothing()
            trace.set_value(())
            return EventStatus.Succeeded()
        w = float(self._w.Eval(context)[0])
        trace.set_value((tuple(context.get_abstract_state(int(self._trace)).get_value())
                         + (w,))[-self._max:])

    def trace(self, context) -> np.ndarray:
        return np.asarray(context.get_abstract_state(int(self._trace)).get_value(), float)

    def _calc(self, context, output):
        t = int(round(self._t.Eval(context)[0]))
        tr = self.trace(context)
        if t == 0 or len(tr) == 0:
            output.set_value(GraspOutcome(False, "not monitoring", float("nan"), t, False))
            return
        output.set_value(judge_grasp(t, tr, self._rules))
