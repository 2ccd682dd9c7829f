"""``GraspSuccessMonitor``: the jaw width → success of the EGA being tried (paper E §3.1), and
whether a held object is still held — the one place the grasp-success and slip rules live.

Ports:
    input ``gripper.width_measured`` (vector, 1): jaw width (m).
    input ``ega_type`` (vector, 1): type 1–4 of the EGA being executed while it closes (opens,
        for EGA2); 0 = not monitoring (clears the trace).
    input ``held_ega_type`` (vector, 1; optional, 0 when unconnected): the type of the EGA whose
        object the hand holds now (0 = holding nothing). When it turns non-zero the monitor
        latches the reference width: the settled width of the closing just judged (the width
        now if no trace was recorded).
    output ``grasp_outcome`` (abstract :class:`~oac_drake.grasping.ega.GraspOutcome`):
        :func:`~oac_drake.grasping.ega.judge_grasp` on the recorded trace; while nothing is
        recorded, ``success=False, reason="not monitoring"``.
    output ``width_settled`` (vector, 1): 1 once the jaws have stopped moving
        (:func:`~oac_drake.grasping.ega.closing_settled` on the trace), else 0.
    output ``width_trace`` (abstract tuple of the sampled widths, oldest first).
    output ``holding`` (vector, 1): while ``held_ega_type`` > 0, 1 if the object is still held
        by :func:`~oac_drake.grasping.ega.still_holding` (the width within ``slip_tolerance``
        of the reference and not at the fully closed/open limit), else 0; 0 when nothing is
        held. Lift checks and the slip check while turning both read it.

The width is sampled by a periodic unrestricted update (``period`` s) into an abstract state
holding the trace and the latched hold, so the monitor works inside a simulated diagram; it can
also be driven by ``ExecuteForcedEvents`` after fixing its inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from oac_drake.grasping.ega import (GraspOutcome, SuccessRules, closing_settled, judge_grasp,
                                    still_holding)


@dataclass(frozen=True)
class _Hold:
    ega_type: int = 0
    width: float = 0.0          # the reference width latched when the hold began


class GraspSuccessMonitor(LeafSystem):
    """See the module docstring. ``slip_tolerance`` (m): how far the jaw width may drift from
    the width at the grasp before the object counts as slipped."""

    def __init__(self, rules: SuccessRules = SuccessRules(), period: float = 0.04,
                 max_samples: int = 400, slip_tolerance: float = 0.004):
        super().__init__()
        self._rules = rules
        self._max = int(max_samples)
        self._slip = float(slip_tolerance)
        self._w = self.DeclareVectorInputPort("gripper.width_measured", 1)
        self._t = self.DeclareVectorInputPort("ega_type", 1)
        self._h = self.DeclareVectorInputPort("held_ega_type", 1)
        self._trace = self.DeclareAbstractState(AbstractValue.Make(()))
        self._hold = self.DeclareAbstractState(AbstractValue.Make(_Hold()))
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
        self.DeclareVectorOutputPort(
            "holding", 1, self._calc_holding,
            prerequisites_of_calc={self.all_state_ticket(), self._w.ticket(), self._h.ticket()})

    def _held_type(self, context) -> int:
        return int(round(self._h.Eval(context)[0])) if self._h.HasValue(context) else 0

    def _sample(self, context, state):
        changed = False
        held = self._held_type(context)
        hold = context.get_abstract_state(int(self._hold)).get_value()
        w = float(self._w.Eval(context)[0])
        old_trace = context.get_abstract_state(int(self._trace)).get_value()
        if held != hold.ega_type:
            ref = w
            if held and old_trace:
                ref = float(np.median(np.asarray(old_trace)[-self._rules.settle_samples:]))
            state.get_mutable_abstract_state(int(self._hold)).set_value(
                _Hold(held, ref if held else 0.0))
            changed = True
        t = int(round(self._t.Eval(context)[0]))
        trace = state.get_mutable_abstract_state(int(self._trace))
        if t == 0:
            if old_trace:
                trace.set_value(())
                changed = True
            return EventStatus.Succeeded() if changed else EventStatus.DidNothing()
        trace.set_value((tuple(old_trace) + (w,))[-self._max:])
        return EventStatus.Succeeded()

    def trace(self, context) -> np.ndarray:
        return np.asarray(context.get_abstract_state(int(self._trace)).get_value(), float)

    def hold_reference(self, context) -> tuple[int, float]:
        """(held EGA type, reference width) as latched (0, 0.0 when nothing is held)."""
        h = context.get_abstract_state(int(self._hold)).get_value()
        return h.ega_type, h.width

    def _calc(self, context, output):
        t = int(round(self._t.Eval(context)[0]))
        tr = self.trace(context)
        if t == 0 or len(tr) == 0:
            output.set_value(GraspOutcome(False, "not monitoring", float("nan"), t, False))
            return
        output.set_value(judge_grasp(t, tr, self._rules))

    def _calc_holding(self, context, output: BasicVector):
        held = self._held_type(context)
        typ, ref = self.hold_reference(context)
        if held == 0:
            output.SetAtIndex(0, 0.0)
            return
        if typ != held:              # not latched yet (until the next sample): the width now
            ref = float(self._w.Eval(context)[0])
        w = float(self._w.Eval(context)[0])
        output.SetAtIndex(0, float(still_holding(held, ref, w, self._rules, self._slip)))
