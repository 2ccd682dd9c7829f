"""The sweep executor (oac_drake.sweep): same results for any worker count, a dead worker's task
retried, errors re-raised, seeds per (seed, index), argument checking."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

import sweep_tasks as st
from oac_drake.sweep import (add_sweep_arguments, check_task_function, last_sweep_info,
                             run_tasks, sweep_options, task_rng, task_seed)


def test_task_seed_is_seedsequence_of_seed_and_index():
    """Task k of seed S draws from SeedSequence([S, k]): reproducible, distinct per task."""
    a = task_rng(3, 1).random(4)
    assert np.array_equal(a, np.random.default_rng(np.random.SeedSequence([3, 1])).random(4))
    assert np.array_equal(a, task_rng(3, 1).random(4))
    assert not np.array_equal(a, task_rng(3, 2).random(4))
    assert not np.array_equal(a, task_rng(4, 1).random(4))
    assert task_seed(3, 1).entropy == task_seed(3, 1).entropy
    with pytest.raises(ValueError):
        task_seed(-1, 0)


def test_in_process_keeps_task_order_and_records_how_it_ran():
    """workers=1 runs in this process (one pid), results in task order."""
    import os

    tasks = [{"seed": 7, "index": i} for i in range(5)]
    out = run_tasks(st.seeded_draw, tasks, progress=False)
    assert [r["index"] for r in out] == list(range(5))
    assert {r["pid"] for r in out} == {os.getpid()}
    info = last_sweep_info()
    assert info.engine == "in-process" and info.workers == 1 and info.tasks == 5


def test_two_worker_local_cluster_gives_the_results_of_one_worker():
    """A 2-process Dask cluster returns exactly the in-process results, in task order, computed
    in two other processes."""
    import os

    tasks = [{"seed": 11, "index": i} for i in range(4)]
    one = run_tasks(st.seeded_draw, tasks, progress=False)
    two = run_tasks(st.seeded_draw, tasks, workers=2, progress=False)
    assert [r["draws"] for r in two] == [r["draws"] for r in one]
    pids = {r["pid"] for r in two}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    assert last_sweep_info().engine == "dask-local" and last_sweep_info().workers == 2


def test_a_task_that_kills_its_worker_is_retried_not_lost(tmp_path):
    """The first run of task 1 kills its worker process (os._exit); the nanny restarts it, the
    scheduler reruns the task and every result arrives, equal to the undisturbed run."""
    marker = tmp_path / "killed"
    tasks = [{"seed": 5, "index": i, "marker": str(marker), "kill": i == 1} for i in range(4)]
    out = run_tasks(st.die_once, tasks, workers=2, progress=False)
    assert marker.exists()                         # the worker really died once
    killed_pid = int(marker.read_text())
    assert out[1]["pid"] != killed_pid             # task 1's result came from another process
    ref = run_tasks(st.seeded_draw, [{"seed": 5, "index": i} for i in range(4)], progress=False)
    assert [r["draws"] for r in out] == [r["draws"] for r in ref]


def test_a_raising_task_stops_the_sweep_with_its_exception():
    """A task's exception is re-raised (its type and message), in-process and on a cluster."""
    tasks = [{"seed": 1, "index": i, "bad": 2} for i in range(4)]
    with pytest.raises(ValueError, match="task 2 is bad"):
        run_tasks(st.fail, tasks, progress=False)
    with pytest.raises(ValueError, match="task 2 is bad"):
        run_tasks(st.fail, tasks, workers=2, progress=False)


def test_task_functions_must_be_importable_by_name():
    """Lambdas and closures are refused before anything runs (workers could not import them)."""
    def local(task):
        return task

    for fn in (lambda t: t, local):
        with pytest.raises(TypeError, match="module-level"):
            run_tasks(fn, [1, 2])
    check_task_function(st.seeded_draw)
    with pytest.raises(ValueError, match="workers"):
        run_tasks(st.seeded_draw, [], workers=0)


def test_sweep_arguments():
    """--workers/--address parse into run_tasks options; --workers 0 is a usage error."""
    ap = argparse.ArgumentParser()
    add_sweep_arguments(ap)
    ap.add_argument("--quiet", action="store_true")
    assert sweep_options(ap.parse_args([])) == {"workers": 1, "address": None, "progress": True}
    assert sweep_options(ap.parse_args(["--workers", "3", "--address", "tcp://h:1",
                                        "--quiet"])) == {"workers": 3, "address": "tcp://h:1",
                                                         "progress": False}
    with pytest.raises(SystemExit):
        ap.parse_args(["--workers", "0"])


@pytest.mark.slow
def test_grasp_trials_through_the_sweep_match_in_process():
    """station.physics_sweep.simulate_grasps (the executor grasp-boxes --simulate can call)
    returns the same trial outcomes, in order, in-process and on 2 workers."""
    from oac_drake.grasping.mvbb_pipeline import best_box_grasp
    from oac_drake.station.physics_sweep import simulate_grasps
    from oac_drake.grasping.shapes import object_surface_points
    from oac_drake.objects import get_object

    spec = get_object("block")
    pts = object_surface_points("block", 800, seed=0, physical=True)
    g = best_box_grasp(pts)
    X = [g.X_WG, g.X_WG.copy()]
    X[1][:3, 3] += [0.0, 0.0, 0.2]                 # 20 cm too high: closes on nothing
    one = simulate_grasps(spec, X, [g.opening] * 2, np.eye(4), progress=False)
    two = simulate_grasps(spec, X, [g.opening] * 2, np.eye(4), workers=2, progress=False)
    assert [r.success for r in one] == [True, False]
    assert [(r.success, r.reason, round(r.final_width, 6)) for r in one] == \
        [(r.success, r.reason, round(r.final_width, 6)) for r in two]


def test_an_existing_cluster_by_address_gives_the_same_results():
    """--address: run_tasks joins a running Dask scheduler (here a local one started by the
    test), uses its workers and leaves the cluster running."""
    import logging

    from distributed import LocalCluster

    tasks = [{"seed": 2, "index": i} for i in range(3)]
    ref = run_tasks(st.seeded_draw, tasks, progress=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.CRITICAL) as cluster:
        out = run_tasks(st.seeded_draw, tasks, address=cluster.scheduler_address,
                        progress=False)
        info = last_sweep_info()
        assert info.engine == "dask-address" and info.workers == 1
        assert info.address == cluster.scheduler_address
        assert len(cluster.scheduler.workers) == 1         # still up after the sweep
    assert [r["draws"] for r in out] == [r["draws"] for r in ref]
