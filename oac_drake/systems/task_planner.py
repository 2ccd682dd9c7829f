"""``TaskPlanner``: the planner hand-off as a system of its own (the LDEC link of paper E).

Input ``planning_request`` (:class:`PlanningRequest`: a serial, the known objects the robot
recognised and localised with their number of usable grasps, the goal); output ``plan``
(:class:`Plan`: the serial echoed, the steps, the PDDL problem). The plan is computed by an
unrestricted update when a request with a new serial arrives (:func:`oac_drake.cognition.pddl.
solve`: pyperplan on the exported domain and problem).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from oac_drake.cognition import pddl
from oac_drake.errors import InputError


@dataclass(frozen=True)
class PlanningRequest:
    serial: int = 0
    objects: tuple = ()            # (object id, number of ranked grasps)
    goal: str = "all-in:bin"
    reason: str = ""

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class Plan:
    serial: int = 0
    done: bool = False
    steps: tuple = ()
    domain: str = ""
    problem: str = ""
    message: str = ""
    reason: str = ""

    def __deepcopy__(self, memo):
        return self


class TaskPlanner(LeafSystem):
    def __init__(self, period: float = 0.02, offset: float = 0.0029):
        super().__init__()
        self._req = self.DeclareAbstractInputPort("planning_request",
                                                  AbstractValue.Make(PlanningRequest()))
        self._plan = self.DeclareAbstractState(AbstractValue.Make(Plan()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._update)
        self.DeclareAbstractOutputPort(
            "plan", lambda: AbstractValue.Make(Plan()),
            lambda c, o: o.set_value(c.get_abstract_state(self._plan).get_value()),
            {self.all_state_ticket()})

    def _update(self, context, state):
        req = self._req.Eval(context) if self._req.HasValue(context) else PlanningRequest()
        old = context.get_abstract_state(self._plan).get_value()
        if req.serial <= old.serial:
            return EventStatus.DidNothing()
        objects = dict(req.objects)
        try:
            problem = pddl.problem_pddl(objects, req.goal)
        except InputError as e:
            new = Plan(req.serial, True, (), pddl.DOMAIN, "", f"goal not plannable: {e}",
                       req.reason)
        else:
            steps = tuple(pddl.solve(pddl.DOMAIN, problem))
            new = Plan(req.serial, True, steps, pddl.DOMAIN, problem,
                       f"{len(steps)} steps" if steps else "the planner found no plan",
                       req.reason)
        state.get_mutable_abstract_state(self._plan).set_value(new)
        return EventStatus.Succeeded()
