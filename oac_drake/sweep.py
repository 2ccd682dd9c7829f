"""One executor for every sweep of oac-drake: in-process, on a local Dask cluster, or on yours.

A sweep is a list of independent *tasks* (one episode, one object, one seed, one cell of a
table) and one *task function* applied to each. :func:`run_tasks` runs them

* in this process, one after the other (``workers=1``, the default: no cluster, nothing to set
  up),
* on a local Dask cluster of ``workers`` processes started on this machine and closed at the
  end (``workers=N``), or
* on an existing Dask cluster (``address="tcp://host:8786"``; start one with
  ``dask scheduler`` and ``dask worker tcp://host:8786 --nworkers N --nthreads 1`` on every
  machine that has oac-drake installed in the same version),

and returns the results **in the order of the tasks**, whatever order they finished in. A
progress bar advances as tasks finish.

Rules that make the results identical for any number of workers:

* A task function is a module-level function (workers import it by name) taking one picklable
  argument (scenario YAML text, numbers, strings, frozen config dataclasses, numpy arrays) and
  returning a picklable result (plain dicts and lists: they go into the JSON reports).
* Randomness inside a task comes only from its argument: derive generators with
  :func:`task_rng` ``(seed, index)`` (``np.random.SeedSequence([seed, index])``), never from a
  global or shared stream, so episode ``k`` is the same episode on any worker.
* Each task runs with its BLAS/OpenMP thread pools limited to ``threads`` (default 1) both
  in-process and on the workers, so floating-point reductions are ordered the same way.

A worker process that dies (killed, out of memory, a crash in native code) is restarted by its
Dask nanny and the scheduler runs its task again elsewhere — up to ``lost_worker_retries``
times before the sweep fails with the task's name. A task that *raises* is not retried (the
same inputs would raise again): the sweep stops and the exception is re-raised here, with the
other tasks cancelled.

Why Dask (``distributed``) and not Ray: both are on PyPI, but ``distributed`` is pure Python
(two ~1 MB wheels) and a 2-process ``LocalCluster`` starts in about a second with no extra
daemons, while Ray brings a ~60 MB native wheel, a GCS server, raylets, a dashboard and a shared
object store, which on a 2-core machine cost a noticeable share of the cores the sweep needs.
Dask's scheduler reschedules the tasks of a lost worker by itself (``allowed-failures``), and
the same ``Client(address)`` call joins clusters started by ``dask scheduler``/``dask worker``,
dask-jobqueue (SLURM, PBS) or dask-kubernetes. See docs/benchmarks.md.

Example (a new sweep, e.g. a lifecycle benchmark)::

    from oac_drake.sweep import add_sweep_arguments, run_tasks, sweep_options, task_rng

    def one_episode(task: dict) -> dict:          # module level, one picklable argument
        rng = task_rng(task["seed"], task["index"])
        ...
        return {"index": task["index"], "success": ok}

    def main(argv):
        ap = argparse.ArgumentParser(...)
        add_sweep_arguments(ap)
        args = ap.parse_args(argv)
        tasks = [{"seed": args.seed, "index": k} for k in range(args.episodes)]
        rows = run_tasks(one_episode, tasks, desc="lifecycle", **sweep_options(args))
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
import uuid
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["run_tasks", "task_seed", "task_rng", "add_sweep_arguments", "sweep_options",
           "SweepInfo", "last_sweep_info", "check_task_function"]

#: environment of local worker processes: one BLAS/OpenMP thread each
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass(frozen=True)
class SweepInfo:
    """How the last :func:`run_tasks` call ran (for the benchmarks' provenance)."""

    engine: str            # "in-process", "dask-local" or "dask-address"
    workers: int           # worker processes used (1 in-process)
    address: str | None    # scheduler address (None in-process)
    tasks: int
    wall_seconds: float
    threads_per_task: int

    def as_dict(self) -> dict:
        return dict(engine=self.engine, workers=self.workers, address=self.address,
                    tasks=self.tasks, wall_seconds=round(self.wall_seconds, 3),
                    threads_per_task=self.threads_per_task)


_LAST: list[SweepInfo] = []


def last_sweep_info() -> SweepInfo | None:
    """The :class:`SweepInfo` of the most recent :func:`run_tasks` call in this process."""
    return _LAST[-1] if _LAST else None


def task_seed(seed: int, index: int) -> np.random.SeedSequence:
    """The seed sequence of task ``index`` of a sweep seeded with ``seed``:
    ``np.random.SeedSequence([seed, index])`` — independent streams per task, the same on any
    worker and for any worker count."""
    seed, index = int(seed), int(index)
    if seed < 0 or index < 0:
        raise ValueError(f"task_seed: seed and index must be >= 0, got {seed}, {index}")
    return np.random.SeedSequence([seed, index])


def task_rng(seed: int, index: int) -> np.random.Generator:
    """A generator for task ``index`` of a sweep seeded with ``seed`` (see :func:`task_seed`)."""
    return np.random.default_rng(task_seed(seed, index))


def check_task_function(fn: Callable) -> None:
    """Raise ``TypeError`` unless ``fn`` is a module-level function a worker can import by
    name (not a lambda, a closure, a bound method or something defined in ``__main__``)."""
    if not callable(fn):
        raise TypeError(f"run_tasks: the task function must be callable, got {fn!r}")
    qual = getattr(fn, "__qualname__", "")
    mod = getattr(fn, "__module__", None)
    if "<lambda>" in qual or "<locals>" in qual or "." in qual or not mod:
        raise TypeError(f"run_tasks: the task function must be a module-level function (workers "
                        f"import it by name), got {mod}.{qual}")
    if mod == "__main__":
        raise TypeError(f"run_tasks: the task function {qual} is defined in __main__; put it in "
                        "an importable module so that workers can import it")


def _run_one(fn: Callable, task: Any, threads: int):
    """Run one task with the thread pools limited to ``threads`` (module level: picklable).

    The task's garbage is collected here, in the thread that ran it: a Drake diagram holds
    reference cycles, and a ``RenderEngineVtk`` destroyed by a collection that happens to run in
    another thread (a Dask worker's event loop) cannot make its EGL context current there and
    floods stderr with ``vtkEGLRenderWindow: Unable to eglMakeCurrent`` warnings."""
    import gc

    try:
        if threads and threads > 0:
            from threadpoolctl import threadpool_limits

            with threadpool_limits(limits=int(threads)):
                return fn(task)
        return fn(task)
    finally:
        gc.collect()


def _progress(total: int, desc: str | None, show: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc or "tasks", unit="task", disable=not show,
                file=sys.stderr, leave=False)


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], *, workers: int = 1,
              address: str | None = None, desc: str | None = None, progress: bool = True,
              threads: int = 1, lost_worker_retries: int = 3) -> list:
    """Apply the module-level function ``fn`` to every item of ``tasks``; results in task order.

    Args:
        fn: ``fn(task) -> result``, a module-level function; ``task`` and ``result`` must be
            picklable (see the module docstring).
        tasks: the tasks (each one picklable argument of ``fn``).
        workers: 1 (default): run in this process, no cluster. N > 1: start a local Dask
            cluster of N single-threaded worker processes, use it, close it.
        address: the scheduler address of an existing Dask cluster (``tcp://host:8786``); then
            ``workers`` is ignored (the cluster has its own).
        desc: label of the progress bar.
        progress: show a progress bar (on stderr) that advances as tasks finish.
        threads: BLAS/OpenMP threads per task (1: reproducible reductions; 0: no limit).
        lost_worker_retries: times a task is rerun after its worker died.

    Raises:
        TypeError: ``fn`` is not a module-level function.
        ValueError: ``workers`` < 1.
        Exception: the first exception a task raised (the others are cancelled).
    """
    check_task_function(fn)
    tasks = list(tasks)
    workers = int(workers)
    if workers < 1:
        raise ValueError(f"run_tasks: workers must be >= 1, got {workers}")
    t0 = time.perf_counter()
    if address is None and (workers == 1 or len(tasks) <= 1):
        results = []
        with _progress(len(tasks), desc, progress) as bar:
            for task in tasks:
                results.append(_run_one(fn, task, threads))
                bar.update(1)
        _LAST.append(SweepInfo("in-process", 1, None, len(tasks), time.perf_counter() - t0,
                               threads))
        return results
    with _client(workers, address, lost_worker_retries) as (client, n):
        results = _run_on(client, fn, tasks, desc, progress, threads)
    _LAST.append(SweepInfo("dask-address" if address else "dask-local", n, address, len(tasks),
                           time.perf_counter() - t0, threads))
    return results


@contextlib.contextmanager
def _client(workers: int, address: str | None, lost_worker_retries: int):
    """A Dask client: connected to ``address``, or to a local cluster we start and close."""
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError as e:  # pragma: no cover - distributed is a dependency
        raise ImportError("parallel sweeps need dask's 'distributed' package "
                          "(pip install distributed)") from e
    cfg = {"distributed.scheduler.allowed-failures": int(lost_worker_retries),
           "distributed.worker.daemon": False,
           "distributed.admin.tick.limit": "60s"}
    with dask.config.set(cfg):
        if address is not None:
            client = Client(address, timeout="30s")
            try:
                n = len(client.scheduler_info(n_workers=-1)["workers"]) if _accepts_n_workers(
                    client) else len(client.scheduler_info()["workers"])
                yield client, n
            finally:
                client.close()
            return
        env = {**WORKER_ENV, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", worker_dashboard_address=None,
                               silence_logs=logging.CRITICAL,
                               memory_limit=0, env=env, scheduler_port=0)
        client = Client(cluster)
        try:
            yield client, workers
        finally:
            client.close()
            cluster.close()


def _accepts_n_workers(client) -> bool:
    import inspect

    try:
        return "n_workers" in inspect.signature(client.scheduler_info).parameters
    except (TypeError, ValueError):
        return False


def _run_on(client, fn, tasks, desc, progress, threads) -> list:
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    name = getattr(fn, "__name__", "task")
    futures = [client.submit(_run_one, fn, task, threads, key=f"{name}-{token}-{i}",
                             pure=False) for i, task in enumerate(tasks)]
    index = {f.key: i for i, f in enumerate(futures)}
    results: list = [None] * len(tasks)
    try:
        with _progress(len(tasks), desc, progress) as bar:
            for fut in as_completed(futures):
                results[index[fut.key]] = fut.result()   # re-raises the task's exception
                bar.update(1)
                fut.release()
    except BaseException:
        client.cancel(futures)
        raise
    return results


def add_sweep_arguments(parser) -> None:
    """Add ``--workers N`` and ``--address ADDR`` (the executor's options) to ``parser``."""
    g = parser.add_argument_group("parallel sweep (oac_drake.sweep: Dask)")
    g.add_argument("--workers", type=_positive_int, default=1,
                   help="worker processes: 1 = run in this process (no cluster); N > 1 = start "
                        "a local Dask cluster of N processes (results are identical for any N)")
    g.add_argument("--address", default=None, metavar="ADDR",
                   help="use the existing Dask cluster at ADDR (e.g. tcp://host:8786) instead "
                        "of starting one; its workers need oac-drake installed")


def _positive_int(text: str) -> int:
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def sweep_options(args) -> dict:
    """``workers``/``address``/``progress`` keyword arguments of :func:`run_tasks` from parsed
    arguments (``--workers``, ``--address``, and ``--quiet``/``--no-progress`` if present)."""
    quiet = bool(getattr(args, "quiet", False) or getattr(args, "no_progress", False))
    return dict(workers=int(getattr(args, "workers", 1) or 1),
                address=getattr(args, "address", None), progress=not quiet)
