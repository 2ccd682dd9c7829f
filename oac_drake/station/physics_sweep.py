"""Grasp trials in Drake physics as a sweep (:mod:`oac_drake.sweep`): many grasps of one object,
or many (object, pose) trials, over ``--workers`` processes or a Dask cluster.

Each trial is :func:`oac_drake.station.grasp_physics.simulate_grasp` (approach, close, lift,
shake with the free-floating PG 70) run by the module-level task :func:`grasp_trial`; the
arguments are plain data (the object's :class:`~oac_drake.objects.ObjectSpec` or built-in name,
4×4 poses as arrays), so they pickle to any worker. A trial is deterministic, so the results
do not depend on the worker count.

``oac-drake grasp-boxes --simulate`` can run its hypotheses through :func:`simulate_grasps`::

    from oac_drake.station.physics_sweep import simulate_grasps
    results = simulate_grasps(spec, hyps.X_WG[idx], hyps.opening[idx], X_WO,
                              workers=args.workers, address=args.address)
    # -> list of GraspTrialResult, in the order of idx
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["grasp_trial", "simulate_grasps"]


def grasp_trial(task: dict):
    """Task: one physics trial. ``task``: ``object`` (ObjectSpec or built-in name), ``X_WG``
    (4×4), ``opening`` (m), ``X_WO`` (4×4 or None), optional ``params`` (TrialParams).
    Returns the :class:`~oac_drake.station.grasp_physics.GraspTrialResult`."""
    from oac_drake.station.grasp_physics import simulate_grasp

    return simulate_grasp(task["object"], np.asarray(task["X_WG"], float),
                          float(task["opening"]),
                          X_WO=None if task.get("X_WO") is None else np.asarray(task["X_WO"],
                                                                                 float),
                          params=task.get("params"))


def simulate_grasps(obj, X_WG: Sequence, openings: Sequence[float], X_WO=None, *,
                    params=None, workers: int = 1, address: str | None = None,
                    progress: bool = True, desc: str = "physics") -> list:
    """Simulate every grasp ``X_WG[i]`` (opening ``openings[i]``) on ``obj`` resting at
    ``X_WO``; returns the GraspTrialResults in the order of the grasps. ``workers``/``address``
    as :func:`oac_drake.sweep.run_tasks`."""
    from oac_drake.sweep import run_tasks

    X_WG = [np.asarray(x, float) for x in X_WG]
    openings = [float(o) for o in openings]
    if len(X_WG) != len(openings):
        from oac_drake.errors import InputError

        raise InputError(f"simulate_grasps: {len(X_WG)} poses but {len(openings)} openings")
    tasks = [dict(object=obj, X_WG=x, opening=o,
                  X_WO=None if X_WO is None else np.asarray(X_WO, float), params=params)
             for x, o in zip(X_WG, openings)]
    return run_tasks(grasp_trial, tasks, workers=workers, address=address, desc=desc,
                     progress=progress)
