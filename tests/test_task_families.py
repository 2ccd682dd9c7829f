"""Task families, the symbolic execution of both arms and ``bench tasks --symbolic``
(oac_drake/oac/task_families.py, task_sim.py, benchmarks/tasks.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oac_drake.cognition.task_state import START_AREA, default_destinations
from oac_drake.oac.task_families import (FAMILIES, goal_holds, scene_belief, scene_world,
                                         task_scene)
from oac_drake.oac.task_sim import run_fixed_order, run_planner


@pytest.mark.parametrize("family", FAMILIES)
def test_scenes_are_valid_scenarios_starting_away_from_destinations(family):
    """Two seeds per family: a valid Scenario, the same scene from the same seed, objects in
    the start area and in no destination, the goal not yet reached, the belief not the truth."""
    dests = default_destinations()
    for seed in (0, 1):
        sc = task_scene(family, seed)
        assert task_scene(family, seed).poses.keys() == sc.poses.keys()
        assert all(np.allclose(sc.poses[n], task_scene(family, seed).poses[n]) for n in sc.poses)
        assert [o.name for o in sc.scenario.objects] == sc.names
        (x0, y0), (x1, y1) = START_AREA
        for n, X in sc.poses.items():
            assert x0 <= X[0, 3] <= x1 and y0 <= X[1, 3] <= y1, (family, seed, n)
            assert not any(d.contains(X[:2, 3]) for d in dests)
        assert goal_holds(sc, scene_world(sc))[0] is False
        b = scene_belief(sc, np.random.default_rng(0))
        assert any(not np.allclose(o.X_WO, sc.poses[o.id]) for o in b.objects)


def test_blocked_scene_the_planner_reaches_the_goal_where_the_loop_does_not():
    """Development scene 2 of the blocked family: the loop reaches the target while both
    neighbours of each of its grasps stand, and every grasp hits one; the planner clears the
    neighbours first."""
    sc = task_scene("blocked", 2)
    p = run_planner(sc, np.random.default_rng([2, 1]))
    f = run_fixed_order(sc, np.random.default_rng([2, 1]))
    assert p.reached and not f.reached and "target" in f.why
    assert any("the gripper hits" in line for line in f.log)
    assert all(pl.validated for pl in p.plans)


def test_every_blocked_scene_has_a_plan_the_target_needs_its_neighbours_moved():
    """The blocked family is solvable: on each development scene the first problem has a plan,
    and in it some neighbour is picked before the target (its every grasp collides with a
    neighbour). Fails when the learned grasps are cut so short that a neighbour is blocked by
    the target in turn (a cycle no planner breaks: 10 of 15 scenes at seed 1000 with 12
    grasps per object)."""
    from oac_drake.cognition.task_planning import PlanningRequest, plan_request
    from oac_drake.cognition.task_state import grasp_check

    for k in range(8):
        sc = task_scene("blocked", k)
        b = scene_belief(sc, np.random.default_rng([k, 1]))
        target = b.get("target")
        checks = [grasp_check(b, target, g) for g in target.grasps]
        assert all(c.blockers or not c.reachable for c in checks), k
        plan = plan_request(PlanningRequest(1, b, sc.goal))
        assert plan.solved, (k, plan.reason)
        picks = [s.object_id for s in plan.steps if s.action == "pick"]
        assert picks.index("target") > 0, (k, picks)


def test_failure_scene_is_replanned_with_the_failure_excluded():
    """Development scene 1 of the failure family: the knock-over is seen (an object moved) and
    the slipped grasp is excluded in the next plan; the goal is reached."""
    sc = task_scene("failure", 1)
    p = run_planner(sc, np.random.default_rng([1, 1]))
    assert p.reached and p.knocked and len(p.plans) >= 3
    reasons = [pl.reason for pl in p.plans[1:]]
    assert any("moved since the last look" in r for r in reasons)
    slip = next(r for r in reasons if "slipped" in r)
    obj, g = sc.slips[0]
    assert f"grasp {g} of {obj}" in slip
    later = p.plans[[pl.reason for pl in p.plans].index(slip):]
    assert all(not (s.object_id == obj and s.grasp_index == g) for pl in later for s in pl.steps)


def test_bench_tasks_symbolic_writes_figures(tmp_path, capsys):
    """One scene per family: the printed table and the strict JSON with the per-family goal
    figures, every plan validated, Fast Downward agreeing."""
    from oac_drake.benchmarks.tasks import main
    from oac_drake.jsonio import strict_loads

    out = tmp_path / "tasks.json"
    assert main(["--symbolic", "--scenes", "1", "--seed", "0", "--quiet", "--json",
                 str(out)]) == 0
    rep = strict_loads(out.read_text())
    s = rep["summary"]
    assert set(s) == set(FAMILIES) | {"all"} and s["all"]["scenes"] == len(FAMILIES)
    assert s["all"]["plans_validated"] == 1.0 and s["all"]["second_planner_agrees"] == 1.0
    assert rep["provenance"]["seeds"][0] == [0, 0]
    assert main(["--scenes", "1"]) == 2
    assert "--symbolic" in capsys.readouterr().err
    json.dumps(rep)


def test_blocked_goal_names_only_the_target_so_the_loop_never_frees_it():
    """The blocked family asks only for the target (``(in target bin)``): the fixed-order loop
    does the goal's objects in list order and never moves a neighbour, so on the development
    scenes it reaches no goal while the planner, from the learned boxes alone, moves neighbours
    first and reaches every one. ``blocked_all`` (the same ring, every object stored) is the
    variant where the list order can free the target by chance. Fails if the goal names the
    neighbours, or the planner stops clearing them."""
    from oac_drake.oac.task_sim import run_fixed_order, run_planner

    for k in range(4):
        sc = task_scene("blocked", k)
        assert sc.goal == "(in target bin)"
        assert run_planner(sc, np.random.default_rng([k, 1])).reached, k
        assert not run_fixed_order(sc, np.random.default_rng([k, 1])).reached, k
    assert task_scene("blocked_all", 0).goal == ""
