"""The robot mode of the task families (oac_drake/oac/task_robot.py, benchmarks/tasks_robot.py):
which scenes the robot runs, the goal in the robot's ids, the paired scoring and the report.
The episodes themselves are the OAC diagram's (tests/test_lifecycle.py); ``bench tasks_robot``
runs them."""

from __future__ import annotations

import pytest

from oac_drake.benchmarks.tasks import scene_seed
from oac_drake.benchmarks.tasks_robot import markdown, paired, summarise
from oac_drake.errors import InputError
from oac_drake.oac.task_families import FAMILIES, task_scene
from oac_drake.oac.task_robot import (ROBOT_FAMILIES, models_of, robot_goal, robot_scene_ok,
                                      robot_scenes)


def test_robot_scenes_have_every_model_once_and_follow_the_symbolic_seeds():
    """The robot's scenes are the symbolic mode's scenes at the same seed (draw j), keeping only
    those whose models are all different; a family the robot cannot run is refused."""
    f = "capacity"
    seed_of = lambda j: scene_seed(0, FAMILIES.index(f), j)      # noqa: E731
    got = robot_scenes(f, seed_of, 4)
    assert len(got) == 4
    for j, sc in got:
        models = [o.model for o in sc.scenario.objects]
        assert len(set(models)) == len(models)
        assert sc.seed == task_scene(f, seed_of(j)).seed
    skipped = [j for j in range(got[-1][0]) if j not in {k for k, _ in got}]
    assert skipped, "capacity draws small objects with repetition: some scenes are skipped"
    assert all(not robot_scene_ok(task_scene(f, seed_of(j))) for j in skipped)
    with pytest.raises(InputError, match="blocked"):
        robot_scenes("blocked", seed_of, 1)
    assert set(ROBOT_FAMILIES) <= set(FAMILIES)


def test_goal_translated_to_the_ids_learned_from_each_model():
    """A stack goal names the scene's objects; the robot gets the ids learned from their
    models. A goal naming an object whose model was not learned is an InputError naming it;
    the default goal stays the default."""
    sc = task_scene("stack", scene_seed(0, FAMILIES.index("stack"), 0))
    models = {o.name: o.model for o in sc.scenario.objects}
    ids = {f"object_{k + 1}": m for k, m in enumerate(sorted(set(models.values())))}
    g = robot_goal(sc, ids)
    for name, m in models.items():
        assert name not in g
        oid = next(i for i, mm in ids.items() if mm == m)
        assert oid in g
    assert g.count("(on ") == sc.goal.count("(on ")
    missing = dict(list(ids.items())[1:])
    with pytest.raises(InputError, match="did not learn"):
        robot_goal(sc, missing)
    cap = task_scene("capacity", 0)
    assert cap.goal == "" and robot_goal(cap, ids) == "all-in:bin"
    assert models_of([sc, cap]) == sorted(set(models.values()) | {o.model for o in
                                                                   cap.scenario.objects})


def _row(family, planner, loop, picks=(2, 1)):
    arm = lambda ok: dict(reached=ok, picks=picks[0], picks_ok=picks[1], replans=1,  # noqa: E731
                          plans_validated=True if ok else None, plans_unsolved=0 if ok else 1,
                          effect_checks_failed=0, wall_seconds=10.0, sim_seconds=20.0)
    return dict(family=family, planner=arm(planner), fixed_order=arm(loop))


def test_paired_scoring_counts_discordant_scenes_and_tests_them():
    """McNemar on the discordant scenes: 6 planner-only and none loop-only is p = 2/64;
    equal arms give p = 1; the summary's rates and the table follow the rows."""
    rows = [_row("capacity", True, False)] * 6 + [_row("stack", True, True)] * 3 \
        + [_row("stack", False, False)]
    p = paired(rows)
    assert (p["planner_only"], p["loop_only"], p["both"], p["neither"]) == (6, 0, 3, 1)
    assert p["mcnemar_p"] == pytest.approx(2 / 64)
    assert paired([_row("stack", True, True)])["mcnemar_p"] == 1.0
    s = summarise(rows)
    assert s["capacity"]["planner_goal_reached"] == 1.0
    assert s["capacity"]["fixed_order_goal_reached"] == 0.0
    assert s["all"]["planner_goal_reached"] == pytest.approx(0.9)
    assert s["all"]["planner_pick_success"] == pytest.approx(0.5)
    # plans validated counts only the solved problems; the unsolved ones are counted apart
    assert s["stack"]["planner_plans_validated"] == 1.0
    assert s["stack"]["planner_plans_unsolved"] == 1
    assert s["capacity"]["fixed_order_plans_validated"] is None
    table = markdown(dict(summary=s))
    assert "| capacity | 6 | 1.00 | 0.00 | 6 / 0 |" in table
    assert "| stack | 4 | 0.75 | 0.75 | 0 / 0 | 1 | 4/8 | 4 | 1.00 | 1 | 0 |" in table


def test_robot_scoring_needs_the_object_to_fit_its_compartment():
    """The station's destinations are table areas: a book (5 × 9.2 cm) standing in the tray's
    area is stored only by the lenient rule; with ``spot_fit`` (the robot mode's rule, the
    symbolic simulation's physics) it must fit a 7 × 7 cm compartment, so only the book in the
    bin and the block in the tray reach the capacity goal."""
    import numpy as np

    from oac_drake.cognition.task_state import BIN_SPOTS, TRAY_SPOTS
    from oac_drake.oac.task_families import TrueWorld, goal_holds, pose

    sc = next(s for _, s in robot_scenes("capacity", lambda j: scene_seed(
        0, FAMILIES.index("capacity"), j), 3) if sorted(o.model for o in s.scenario.objects)
        == ["block", "book"])
    assert sc.bin_capacity == 1
    book = next(o.name for o in sc.scenario.objects if o.model == "book")
    block = next(o.name for o in sc.scenario.objects if o.model == "block")

    def world(where):
        return TrueWorld({o.name: o.model for o in sc.scenario.objects},
                         {n: pose(xy) for n, xy in where.items()}, sc.destinations())

    wrong = world({block: BIN_SPOTS[0], book: TRAY_SPOTS[0]})
    assert goal_holds(sc, wrong)[0] is True
    ok, why = goal_holds(sc, wrong, spot_fit=True)
    assert ok is False and book in why
    right = world({book: BIN_SPOTS[0], block: TRAY_SPOTS[0]})
    assert goal_holds(sc, right, spot_fit=True) == (True, "ok")
    assert np.allclose(right.poses[book][:2, 3], BIN_SPOTS[0])


def test_a_run_that_raises_is_an_error_row_not_the_end_of_the_sweep(monkeypatch):
    """A scene whose simulation diverges (PhysicsDiverged) gives that arm a row with the error,
    counted as not reached; the summary and the docs table count it (before, it ended the
    whole sweep)."""
    import oac_drake.cognition.knowledge as knowledge
    import oac_drake.oac.lifecycle as lifecycle
    from oac_drake.errors import PhysicsDiverged
    from oac_drake.oac.task_robot import TaskMemory, run_task

    sc = task_scene("stack", scene_seed(0, FAMILIES.index("stack"), 0))
    ids = {f"object_{k + 1}": m for k, m in
           enumerate(sorted({o.model for o in sc.scenario.objects}))}

    def diverge(*a, **k):
        raise PhysicsDiverged("non-finite state at t = 3.2 s (bodies: book)")

    monkeypatch.setattr(knowledge, "load_knowledge", lambda d: None)
    monkeypatch.setattr(lifecycle, "run_lifecycle", diverge)
    row = run_task(sc, TaskMemory("unused", ids, {}), "planner")
    assert row["reached"] is False
    assert row["error"].startswith("PhysicsDiverged") and "t = 3.2 s" in row["why"]
    ok = _row("stack", True, True)
    bad = dict(family="stack", planner=dict(ok["planner"], reached=False, error=row["error"]),
               fixed_order=ok["fixed_order"])
    s = summarise([ok, bad])
    assert (s["stack"]["planner_errors"], s["stack"]["fixed_order_errors"]) == (1, 0)
    assert s["stack"]["planner_goal_reached"] == 0.5
    assert markdown(dict(summary=s)).splitlines()[2].endswith("| 1 / 0 |")


def test_shared_statistics_rate_and_mcnemar():
    """rate: the share of true values, None for none; McNemar's exact test: 6 discordant pairs
    all one way is p = 2/64, one each way p = 1, no discordant pair p = 1; unpaired arms are
    refused."""
    from oac_drake.benchmarks._stats import mcnemar_exact, rate

    assert rate([]) is None and rate([True, False, 1, 0]) == 0.5
    t = mcnemar_exact([1] * 6 + [1, 0], [0] * 6 + [1, 0])
    assert (t["first_only"], t["second_only"], t["both"], t["neither"], t["pairs"]) == \
        (6, 0, 1, 1, 8)
    assert t["p"] == pytest.approx(2 / 64)
    assert mcnemar_exact([1, 0], [0, 1])["p"] == 1.0
    assert mcnemar_exact([1, 1], [1, 1])["p"] == 1.0
    with pytest.raises(ValueError, match="paired"):
        mcnemar_exact([1, 0], [1])
