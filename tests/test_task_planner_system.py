"""The TaskPlanner LeafSystem (oac_drake/systems/task_planner.py): it plans once per new request
serial inside a Simulator and its ``plan`` output echoes that serial."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

import oac_drake.cognition.task_planning as tp
import oac_drake.systems.task_planner as tsys
from oac_drake.cognition.task_planning import PlanningRequest
from oac_drake.systems.task_planner import TaskPlanner

from test_task_planning import ring_state


def test_task_planner_plans_once_per_serial_and_echoes_it(monkeypatch):
    calls = []
    real = tp.plan_request

    def counting(req):
        calls.append(req.serial)
        return real(req)

    monkeypatch.setattr(tsys, "plan_request", counting)
    sysm = TaskPlanner(period=0.05)
    assert sysm.get_planning_request_input_port().get_name() == "planning_request"
    assert sysm.get_plan_output_port().get_name() == "plan"
    sim = Simulator(sysm)
    ctx = sim.get_mutable_context()
    port = sysm.get_planning_request_input_port()
    port.FixValue(ctx, AbstractValue.Make(None))
    sim.AdvanceTo(0.12)
    assert sysm.get_plan_output_port().Eval(ctx).serial == 0 and calls == []
    st = ring_state()
    port.FixValue(ctx, AbstractValue.Make(PlanningRequest(1, st, "(and (in a_target bin))")))
    sim.AdvanceTo(0.3)
    plan1 = sysm.get_plan_output_port().Eval(ctx)
    assert plan1.serial == 1 and plan1.solved and plan1.validated and calls == [1]
    sim.AdvanceTo(0.6)                       # the same request held: not planned again
    assert sysm.get_plan_output_port().Eval(ctx) is plan1 and calls == [1]
    port.FixValue(ctx, AbstractValue.Make(PlanningRequest(2, st, "(and (in n0 tray))",
                                                          reason="the user changed the goal")))
    sim.AdvanceTo(0.8)
    plan2 = sysm.get_plan_output_port().Eval(ctx)
    assert plan2.serial == 2 and calls == [1, 2]
    assert plan2.reason.startswith("the user changed the goal")
    assert [s.destination for s in plan2.steps if s.action == "place"] == ["tray"]


def test_task_planner_reports_a_bad_request_as_a_failed_event():
    import pytest

    sysm = TaskPlanner(period=0.05)
    sim = Simulator(sysm)
    ctx = sim.get_mutable_context()
    sysm.get_planning_request_input_port().FixValue(ctx, AbstractValue.Make({"serial": 1}))
    from oac_drake.errors import InputError

    with pytest.raises(InputError, match="expected a PlanningRequest"):
        sim.AdvanceTo(0.1)
