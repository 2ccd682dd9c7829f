"""``TaskPlanner``: plans (and re-plans) a task from the robot's belief when asked.

Input port
  ``planning_request``  a :class:`~oac_drake.cognition.task_planning.PlanningRequest` (serial,
                        belief :class:`~oac_drake.cognition.task_state.TaskState`, PDDL goal,
                        failures to exclude, reason, mode) or None (nothing asked yet)
Output port
  ``plan``              the :class:`~oac_drake.cognition.task_planning.Plan` of the newest
                        request: ``plan.serial`` echoes the request's serial (0 before any), its
                        executable steps, PDDL texts, validation and reason

The planner is a pure function of the request (:func:`~oac_drake.cognition.task_planning.
plan_request`); the system computes it once per new serial, in a periodic (and a forced)
unrestricted update, and holds the answer in its abstract state — so a request held on the
input for many steps is planned once, and a sequencer waits until ``plan.serial`` equals the
serial it sent. A request whose serial is < 1 or equals the held plan's is ignored; a value
that is not a request is an InputError. No files are written and no logging is configured.
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from oac_drake.cognition.task_planning import Plan, PlanningRequest, no_plan, plan_request
from oac_drake.errors import InputError


class TaskPlanner(LeafSystem):
    """See the module docstring. ``period`` (s) of the check for a new request, ``offset`` of
    its first tick (after the sequencer's tick at the same instant, so it sees that tick's
    request)."""

    def __init__(self, period: float = 0.05, offset: float = 0.001):
        super().__init__()
        if not period > 0:
            raise InputError(f"TaskPlanner: period must be > 0 s, got {period}")
        self.set_name("task_planner")
        self._request = self.DeclareAbstractInputPort("planning_request",
                                                      AbstractValue.Make(None))
        self._state = self.DeclareAbstractState(AbstractValue.Make(no_plan(0)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(float(period), float(offset), self._update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._update)
        self.DeclareAbstractOutputPort("plan", lambda: AbstractValue.Make(no_plan(0)),
                                       self._calc_plan,
                                       prerequisites_of_calc={self.all_state_ticket()})

    def get_planning_request_input_port(self):
        return self._request

    def get_plan_output_port(self):
        return self.GetOutputPort("plan")

    def plan(self, context) -> Plan:
        """The plan held in ``context`` (the output's value)."""
        return context.get_abstract_state(int(self._state)).get_value()

    def _update(self, context, state):
        if not self._request.HasValue(context):
            return EventStatus.DidNothing()
        req = self._request.Eval(context)
        if req is None:
            return EventStatus.DidNothing()
        if not isinstance(req, PlanningRequest):
            raise InputError(f"task_planner: planning_request: expected a PlanningRequest or "
                             f"None, got {type(req).__name__}")
        held = self.plan(context)
        if req.serial < 1 or req.serial == held.serial:
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(int(self._state)).set_value(plan_request(req))
        return EventStatus.Succeeded()

    def _calc_plan(self, context, output):
        output.set_value(self.plan(context))
