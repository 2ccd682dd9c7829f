"""Task planning from the robot's belief (oac_drake/cognition: task_state, pddl, task_planning,
plan_check): the domain's choices (blocking, capacity, stacking) change the plan where they
should — where the old sorted pick-and-place loop goes wrong —, goals are checked, re-planning
excludes what failed, a second planner and a validator agree, and the outcome does not flip
with small pose noise or another process's string hashing."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import tempfile
from dataclasses import replace

import numpy as np
import pytest

from oac_drake.cognition import pddl
from oac_drake.cognition.plan_check import second_planner, validate_plan
from oac_drake.cognition.task_planning import (PlanningRequest, fixed_order_steps, plan_request,
                                               replan)
from oac_drake.cognition.task_state import (BIN_REGIONS, BIN_SPOTS, Box, Destination, Failure,
                                            GraspBelief, ObjectBelief, START_AREA, TaskState,
                                            can_stand_on, check_destinations,
                                            default_destinations, fits_spot, grasp_check,
                                            locate, place_pose, footprint)
from oac_drake.errors import InputError

BLOCK = (0.05, 0.05, 0.05)
BOOK = (0.05, 0.092, 0.04)
BIG = (0.06, 0.12, 0.10)        # too long for the tray's 7 cm compartments


def top_grasps(dims):
    """Two learned top grasps of a box standing in O (bottom centre at O): jaws closing along
    O's x (grasp 0) and along O's y (grasp 1), if the side fits the 7 cm opening."""
    out = []
    for k, ang in enumerate((0.0, np.pi / 2)):
        R = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]], float)
        Rz = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0],
                       [0, 0, 1]])
        X = np.eye(4)
        X[:3, :3] = Rz @ R
        X[:3, 3] = [0, 0, max(dims[2] - 0.02, dims[2] / 2)]
        width = dims[0] if ang == 0 else dims[1]
        if width < 0.065:
            out.append(GraspBelief(k, X, min(0.07, width + 0.02)))
    return tuple(out)


def obj(oid, xy, dims=BLOCK, yaw_deg=0.0, z=0.0):
    a = np.deg2rad(yaw_deg)
    X = np.eye(4)
    X[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    X[:3, 3] = [xy[0], xy[1], z]
    box = Box(np.array([0, 0, dims[2] / 2]), np.eye(3), np.array(dims, float) / 2)
    return ObjectBelief(oid, X, (box,), top_grasps(dims))


def ring_state(target="a_target", gap=0.008, **kw):
    """A block whose two grasps each collide with two opposite neighbours (a ring of four);
    the target's id sorts first, so a sorted loop picks it first."""
    c = np.array([0.0, 0.05])
    d = 0.05 + gap
    objs = [obj(target, c)] + [obj(f"n{i}", c + v) for i, v in
                              enumerate(([d, 0], [-d, 0], [0, d], [0, -d]))]
    return TaskState(tuple(objs), default_destinations(**kw))


def picks(plan):
    return [s.object_id for s in plan.steps if s.action == "pick"]


# ------------------------------------------------------------------------------ geometry
def test_blocking_comes_from_the_gripper_boxes_against_the_neighbours_boxes():
    """Each of the ring's target grasps is blocked exactly by the two neighbours its fingers
    would hit; with a 3 cm gap nothing is blocked; a neighbour's outward grasp is free."""
    st = ring_state()
    t = st.get("a_target")
    assert grasp_check(st, t, t.grasps[0]).blockers == ("n0", "n1")   # jaws along x
    assert grasp_check(st, t, t.grasps[1]).blockers == ("n2", "n3")   # jaws along y
    assert grasp_check(st, st.get("n0"), st.get("n0").grasps[1]).free
    far = ring_state(gap=0.03)
    assert all(grasp_check(far, far.get("a_target"), g).free for g in far.get("a_target").grasps)


def test_grasps_from_below_into_the_table_or_out_of_reach_are_not_reachable():
    st = ring_state()
    t = st.get("a_target")
    up = replace(t.grasps[0], X_OG=np.diag([1.0, -1.0, -1.0, 1.0]) @ t.grasps[0].X_OG)
    assert not grasp_check(st, t, up).reachable                        # approaches upwards
    low = t.grasps[0].X_OG.copy()
    low[2, 3] = -0.01
    assert grasp_check(st, t, replace(t.grasps[0], X_OG=low)).why.startswith("the gripper")
    X = np.eye(4)
    X[:3, 3] = [0.0, 1.2, 0.0]
    assert grasp_check(st, t.moved_to(X), t.grasps[0]).why == "out of reach"


def test_what_can_stand_on_what_follows_from_the_learned_faces():
    """A block fits a book's top, not the other way round; a tilted support is not flat."""
    block, book, big = obj("block", (0, 0)), obj("book", (0.2, 0), BOOK), obj("big", (0, 0), BIG)
    assert can_stand_on(block, book) and not can_stand_on(book, block)
    assert can_stand_on(book, big) and not can_stand_on(big, book)
    X = np.eye(4)
    a = np.deg2rad(25)
    X[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    assert not can_stand_on(block, book.moved_to(X))
    tray = default_destinations()[1]
    assert fits_spot(block, tray) and not fits_spot(big, tray)


def test_place_pose_turns_the_long_side_along_the_spot_and_centres_it():
    """A 6 × 12 cm object at 30° yaw is turned to lie along the bin spot's 13 cm side."""
    bin_ = default_destinations()[0]
    o = obj("big", (0.0, 0.0), BIG, yaw_deg=30.0)
    X = place_pose(o, bin_.spots[1], bin_.spot_size)
    placed = o.moved_to(X)
    assert np.allclose(footprint(placed), [0.06, 0.12], atol=1e-3)
    assert locate(replace(ring_state(), objects=(placed,)))["big"].spot == 1
    assert abs(X[2, 3]) < 1e-9


def test_destinations_are_disjoint_from_where_objects_start():
    """The default destinations pass the check; the old bin rectangle (from x = 0.22) and a
    tray in the start area fail it; every bin spot and every explore parking spot lie in the
    bin's regions."""
    from oac_drake.systems.explore_sequencer import PARKING

    check_destinations(default_destinations())
    old = Destination("bin", ((0.34, -0.25),), (0.1, 0.1), (((0.22, -0.36), (0.48, 0.16)),))
    with pytest.raises(InputError, match="overlaps the area"):
        check_destinations([old])
    with pytest.raises(InputError, match="overlaps"):
        check_destinations([Destination("tray", ((0.0, 0.0),), (0.07, 0.07),
                                         (((-0.05, -0.05), (0.05, 0.05)),))])
    b = default_destinations()[0]
    assert all(b.contains(s) for s in tuple(BIN_SPOTS) + tuple(PARKING))
    assert START_AREA == ((-0.25, -0.15), (0.25, 0.22))


def test_station_free_spots_never_start_an_object_in_a_destination():
    """The station's free-spot sampler (station.builder.placements, over 40 scenario seeds)
    puts every object's centre (of its footprint on the table, where the sampler draws it; the
    frame origin may lie off it, e.g. the mug's beside its handle) in the start area and outside
    every destination region."""
    from oac_drake.scenario import ObjectEntry, Scenario
    from oac_drake.station.builder import placements
    from oac_drake.station.placement import object_footprint, spec_of_entry

    dests = default_destinations()
    for seed in range(40):
        objs = [ObjectEntry(name=f"o{k}", model=m) for k, m in
                enumerate(("block", "can", "box", "mug"))]
        sc = Scenario(objects=objs, seed=seed)
        for o, (name, X) in zip(objs, placements(sc).items()):
            fp = object_footprint(spec_of_entry(o), o.scale, o.rpy_deg)
            p = X.translation().copy()
            p[:2] += fp.centre_xy
            (x0, y0), (x1, y1) = START_AREA
            assert x0 <= p[0] <= x1 and y0 <= p[1] <= y1
            assert not any(d.contains(p) for d in dests), (seed, name, p)


def test_old_bin_rectangle_counted_objects_that_start_there():
    """plan_success's ground truth: an object left at x = 0.24 (a start position inside the old
    rectangle) is not in the bin; one at a bin spot is; PDDL goals are checked too."""
    from oac_drake.oac.lifecycle import goal_reached_truth

    X0, X1 = np.eye(4), np.eye(4)
    X0[:3, 3] = [0.24, 0.0, 0.0]
    X1[:3, 3] = [0.34, -0.12, 0.0]
    ids = {"object_1": "can", "object_2": "box"}
    assert not goal_reached_truth("all-in:bin", {"can": X0, "box": X1}, ids, list(ids), None)
    assert goal_reached_truth("all-in:bin", {"can": X1, "box": X1}, ids, list(ids), None)
    assert goal_reached_truth("(and (in object_2 bin))", {"can": X0, "box": X1}, ids, [], None)
    assert not goal_reached_truth("(in object_1 bin)", {"can": X0, "box": X1}, ids, [], None)


# ------------------------------------------------------------------------------ choices
def test_blocked_object_waits_for_its_neighbours_where_the_sorted_loop_fails():
    """The target sorts first; the sorted loop picks it first with a grasp the validator
    rejects (it collides); the planner moves two opposite neighbours first, its plan is valid,
    and the target's pick names them."""
    st = ring_state()
    plan = plan_request(PlanningRequest(1, st, "(and (in a_target bin))"))
    assert plan.solved and plan.validated, plan.validation
    order = picks(plan)
    assert order[-1] == "a_target" and len(order) == 3
    last = [s for s in plan.steps if s.action == "pick"][-1]
    assert set(last.blockers) in ({"n0", "n1"}, {"n2", "n3"})
    assert set(order[:2]) == set(last.blockers)
    loop = plan_request(PlanningRequest(2, st, "(and (in a_target bin))", mode="fixed-order"))
    assert picks(loop) == ["a_target"] and not loop.validated
    assert "inapplicable" in loop.validation


def test_capacity_puts_the_objects_that_fit_only_the_bin_there():
    """Bin of capacity 1, a small block (sorts first) and a big one that fits no tray
    compartment: the default goal fills the bin with the big one and the block goes to the
    tray; the sorted loop puts the block in the bin and the plan it makes is invalid."""
    st = TaskState((obj("a_block", (-0.1, 0.0)), obj("b_big", (0.1, 0.0), BIG)),
                   default_destinations(bin_capacity=1))
    plan = plan_request(PlanningRequest(1, st))
    assert plan.solved and plan.validated, plan.validation
    to = {s.object_id: s.destination for s in plan.steps if s.action == "place"}
    assert to == {"a_block": "tray", "b_big": "bin"}
    loop = fixed_order_steps(st)
    assert [(s.object_id, s.destination) for s in loop if s.action == "place"][0] == \
        ("a_block", "bin")
    assert not plan_request(PlanningRequest(2, st, mode="fixed-order")).validated
    assert "capacity 1" in plan.reason


def test_stacking_order_bottom_up_where_the_list_order_stacks_top_first():
    """Goal a on b on c with ids in list order a, b, c: the plan puts b on c first; a loop
    in the list's order would stack a on b and then could not move b."""
    st = TaskState((obj("a", (-0.15, 0.0)), obj("b", (0.0, 0.0), BOOK),
                    obj("c", (0.15, 0.0), BIG)), default_destinations())
    plan = plan_request(PlanningRequest(1, st, "(and (on a b) (on b c))"))
    assert plan.solved and plan.validated
    stacks = [(s.object_id, s.on_object) for s in plan.steps if s.action == "stack"]
    assert stacks == [("b", "c"), ("a", "b")]
    top_c = 0.10
    assert abs(plan.steps[-1].target_W[2] - (top_c + BOOK[2])) < 1e-6
    loop = plan_request(PlanningRequest(2, st, "(and (on a b) (on b c))", mode="fixed-order"))
    assert [s.object_id for s in loop.steps if s.action == "stack"] == ["a", "b"]
    assert not loop.validated


def test_an_impossible_stack_has_no_plan_for_both_planners_and_says_why():
    st = TaskState((obj("big", (-0.1, 0.0), BIG), obj("block", (0.1, 0.0))),
                   default_destinations())
    plan = plan_request(PlanningRequest(1, st, "(and (on big block))"))
    assert not plan.solved and "cannot stand on block" in plan.reason
    found, _, _ = second_planner(plan.domain_pddl, plan.problem_pddl)
    assert found is False


def test_both_planners_agree_whether_a_plan_exists_and_the_validator_accepts_ours():
    """On solvable problems (ring, capacity, stack) and unsolvable ones (an object every grasp
    of which hits an obstacle; a goal spot too small) pyperplan and Fast Downward agree; Fast
    Downward's plans pass the same validator."""
    wall = Box(np.array([0.0, 0.05, 0.05]), np.eye(3), np.array([0.1, 0.1, 0.1]))
    cases = [(ring_state(), ""), (ring_state(bin_capacity=2), ""),
             (TaskState((obj("a", (-0.15, 0)), obj("b", (0.15, 0), BOOK)),
                        default_destinations()), "(and (on a b))"),
             (replace(ring_state(), obstacles=(wall,)), "(and (in a_target bin))"),
             (TaskState((obj("big", (0.0, 0.0), BIG),), default_destinations()),
              "(and (in big tray))")]
    for st, goal in cases:
        plan = plan_request(PlanningRequest(1, st, goal))
        found, msg, acts = second_planner(plan.domain_pddl, plan.problem_pddl)
        assert found == plan.solved, (goal, msg, plan.reason)
        if found:
            ok, why = validate_plan(plan.domain_pddl, plan.problem_pddl, acts)
            assert ok and plan.validated, why


def test_the_validator_rejects_a_broken_plan():
    st = ring_state()
    plan = plan_request(PlanningRequest(1, st, ""))
    acts = list(plan.actions)
    assert validate_plan(plan.domain_pddl, plan.problem_pddl, acts)[0]
    ok, why = validate_plan(plan.domain_pddl, plan.problem_pddl, acts[:-1])
    assert not ok and why.startswith("invalid")
    ok, why = validate_plan(plan.domain_pddl, plan.problem_pddl, acts[2:])
    assert not ok and "inapplicable" in why


# ------------------------------------------------------------------------------ goals
@pytest.mark.parametrize("goal,names", [
    ("(in cup bin)", "'cup' is not a known object"),
    ("(in n0 kitchen)", "'kitchen' is not a destination"),
    ("(inside n0 bin)", "unknown predicate 'inside'"),
    ("(not (in n0 bin))", "'not' is not allowed"),
    ("(and (in n0 bin)", "unbalanced"),
    ("(on n0)", "takes 2 argument"),
    ("(in n0 n1)", "'n1' is an object, not a destination"),
    ("(on n0 bin)", "'bin' is a destination"),
    ("(in n0 workspace)", "where objects start"),
    ("", "empty"),
])
def test_goal_errors_name_what_is_wrong(goal, names):
    st = ring_state()
    with pytest.raises(InputError, match=names.replace("(", r"\(").replace(")", r"\)")):
        pddl.parse_goal(goal, st)
    if goal:
        plan = plan_request(PlanningRequest(1, st, goal))
        assert not plan.solved and "goal not plannable" in plan.reason


def test_goal_names_in_any_spelling_and_the_default_goal():
    st = ring_state()
    assert pddl.parse_goal("(AND (in A_Target bin) (on n0 n1))", st) == (
        ("in", "a_target", "bin"), ("on", "n0", "n1"))
    assert pddl.parse_goal("(in a-target tray)", st) == (("in", "a_target", "tray"),)
    g = pddl.default_goal(ring_state(bin_capacity=2))
    assert g.count("(stored ") == 5 and g.count("(filled bin-") == 2


def test_scenario_accepts_a_pddl_goal_and_names_a_bad_one():
    from oac_drake.errors import ScenarioError
    from oac_drake.scenario import scenario_from_string

    text = "objects:\n  - {name: a, model: block}\nrecognise:\n  goal: '%s'\n"
    sc = scenario_from_string(text % "(and (in object_1 bin) (on object_2 object_1))", "<t>")
    assert sc.recognise.goal.startswith("(and")
    with pytest.raises(ScenarioError, match="recognise.goal.*unknown or unsupported predicate"):
        scenario_from_string(text % "(near object_1 bin)", "<t>")


# ------------------------------------------------------------------------------ re-planning
def test_replanning_excludes_the_failed_grasp_and_placement():
    st = ring_state()
    first = plan_request(PlanningRequest(1, st, "(and (in a_target bin))"))
    g = [s for s in first.steps if s.object_id == "a_target" and s.action == "pick"][0]
    spot = [s for s in first.steps if s.object_id == "a_target" and s.action == "place"][0]
    fail = Failure("grasp", "a_target", g.grasp_index, note="slipped")
    plan, reason = replan(st, "(and (in a_target bin))", fail, serial=2)
    assert plan.serial == 2 and plan.solved and plan.validated
    assert "slipped" in reason and reason in plan.reason
    p2 = [s for s in plan.steps if s.object_id == "a_target" and s.action == "pick"][0]
    assert p2.grasp_index != g.grasp_index
    fail2 = Failure("placement", "a_target", destination="bin", spot=spot.spot)
    plan3, _ = replan(st, "(and (in a_target bin))", fail2, excluded=(fail,), serial=3)
    put = [s for s in plan3.steps if s.object_id == "a_target" and s.action == "place"][0]
    assert (put.destination, put.spot) != ("bin", spot.spot)
    assert all(s.grasp_index != g.grasp_index for s in plan3.steps if s.object_id == "a_target")
    only, _ = replan(st, "(and (in a_target bin))", Failure("placement", "a_target",
                                                            destination="bin"), serial=4)
    assert not only.solved and "fits no spot of bin" in only.reason


def test_replanning_from_a_new_belief_holding_an_object():
    """After a pick the belief says the hand holds the object: the new plan starts with its
    put-down."""
    st = replace(ring_state(), holding="n0")
    plan = plan_request(PlanningRequest(1, st, "(and (in n0 tray))"))
    assert plan.solved and plan.validated and plan.steps[0].action == "place"


def _perturbed(state, rng):
    objs = []
    for o in state.objects:
        X = o.X_WO.copy()
        a = np.deg2rad(rng.uniform(-0.5, 0.5))
        X[:2, :2] = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ X[:2, :2]
        X[:2, 3] += rng.uniform(-0.001, 0.001, 2)
        objs.append(o.moved_to(X))
    return replace(state, objects=tuple(objs))


def test_plans_do_not_flip_with_small_pose_noise():
    """Ten perturbations of every pose (±1 mm, ±0.5°): the same decisions (who is moved before
    the target, which object goes to the bin)."""
    rng = np.random.default_rng(0)
    ring = ring_state()
    ref = picks(plan_request(PlanningRequest(1, ring, "(and (in a_target bin))",
                                             validate=False)))
    cap = TaskState((obj("a_block", (-0.1, 0.0)), obj("b_big", (0.1, 0.0), BIG)),
                    default_destinations(bin_capacity=1))
    for _ in range(10):
        p = plan_request(PlanningRequest(1, _perturbed(ring, rng), "(and (in a_target bin))",
                                         validate=False))
        assert picks(p) == ref
        cp = plan_request(PlanningRequest(1, _perturbed(cap, rng), validate=False))
        assert {s.object_id: s.destination for s in cp.steps if s.action == "place"} == \
            {"a_block": "tray", "b_big": "bin"}


def test_same_plan_in_another_process_with_other_string_hashing():
    code = ("import sys; sys.path.insert(0, %r); import test_task_planning as t; "
            "from oac_drake.cognition.task_planning import PlanningRequest, plan_request; "
            "print(plan_request(PlanningRequest(1, t.ring_state(), '', validate=False)).actions)"
            % os.path.dirname(__file__))
    outs = set()
    for seed in ("1", "2", "3"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        outs.add(r.stdout.strip())
    assert len(outs) == 1


def test_planning_leaves_no_files_and_no_logging_changes():
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    before = set(os.listdir(tempfile.gettempdir()))
    plan = plan_request(PlanningRequest(1, ring_state(), ""))
    second_planner(plan.domain_pddl, plan.problem_pddl)
    assert set(os.listdir(tempfile.gettempdir())) - before == set()
    assert root.handlers == handlers and root.level == level


def test_plan_text_names_steps_reason_and_validation():
    plan = plan_request(PlanningRequest(7, ring_state(), "(and (in a_target bin))",
                                        reason="initial plan"))
    txt = plan.as_text()
    assert txt.startswith("plan 7 (pyperplan") and "initial plan" in txt and "valid (" in txt
    assert "pick a_target with grasp" in txt and "after moving" in txt
    d = plan.as_dict()
    assert d["serial"] == 7 and len(d["steps"]) == len(plan.steps)
    assert np.asarray(d["steps"][0]["X_WG"]).shape == (4, 4)
