"""``ModeMachine``: the pattern every sequencing system of the OAC diagram shares.

Like the manipulation course's ``Planner``, a sequencing system is a mode machine inside the
simulator: its mode (an ``Enum``) and a few *parts* of its state (each a frozen dataclass owned
by one concern: the motion tracked, the request's bookkeeping, the episode so far) are abstract
states, advanced by a periodic unrestricted update. Each tick calls :meth:`ModeMachine.step`,
which by default dispatches to ``self._do_<mode value>(context, t, *parts)``; a handler returns
None (nothing changes: the tick is ``DidNothing``, so nothing downstream recomputes) or
``(mode, *parts)``. Outputs are functions of the state (:meth:`ModeMachine.declare_state_output`).
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem


class ModeMachine(LeafSystem):
    """See the module docstring. ``mode0``: the initial mode; ``parts0``: the initial value of
    each part; the update runs every ``period`` s from ``offset``."""

    def __init__(self, mode0, parts0: tuple, period: float, offset: float):
        super().__init__()
        self._mode_s = self.DeclareAbstractState(AbstractValue.Make(mode0))
        self._part_s = [self.DeclareAbstractState(AbstractValue.Make(p)) for p in parts0]
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._tick)

    def mode(self, context):
        return context.get_abstract_state(self._mode_s).get_value()

    def part(self, context, k: int):
        return context.get_abstract_state(self._part_s[k]).get_value()

    def parts(self, context) -> tuple:
        return tuple(self.part(context, k) for k in range(len(self._part_s)))

    def step(self, context, t: float, mode, *parts):
        """One tick (module docstring); override to act before or instead of the dispatch."""
        return getattr(self, "_do_" + mode.value)(context, t, *parts)

    def _tick(self, context, state):
        new = self.step(context, float(context.get_time()), self.mode(context),
                        *self.parts(context))
        if new is None:
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(self._mode_s).set_value(new[0])
        for k, v in enumerate(new[1:]):
            state.get_mutable_abstract_state(self._part_s[k]).set_value(v)
        return EventStatus.Succeeded()

    def declare_state_output(self, name: str, value, fn, size: int | None = None):
        """An output computed from the state alone: ``fn(context)``; abstract (model
        ``value``) or, with ``size``, a vector of that size (``fn`` returns a number or an
        array)."""
        st = {self.all_state_ticket()}
        if size is not None:
            return self.DeclareVectorOutputPort(
                name, size, lambda c, o: o.SetFromVector([fn(c)] if size == 1 else fn(c)), st)
        return self.DeclareAbstractOutputPort(name, lambda: AbstractValue.Make(value),
                                              lambda c, o: o.set_value(fn(c)), st)
