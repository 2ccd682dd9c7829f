"""The ``unseen_tables`` row of ``oac-drake bench speed`` (issue 23): how many never-seen tables
``bench unseen`` gets through per hour with 2 workers, and the time that makes for its 100
evaluation tables (goal ≤ 30 min).

It runs ``bench unseen``'s own sweep task (:func:`oac_drake.benchmarks.unseen.unseen_table_task`:
generate the table, the explore phase, score every object) on development tables 0–3 (0–1 with
``--quick``) on a local Dask cluster of 2 workers, as ``bench unseen --tables N --workers 2``
does, and times the whole sweep (cluster start included). The figure is a projection from those
few tables: a table's time depends on its objects (1–5) and on how many attempts they take, so
the evaluation run's own wall time (``benchmarks/results/unseen.json``, provenance) is the
measurement to compare with; the row measures the same work on the same code in the same run
as the other rows. Beside it: births and objects born on those tables, which must not change
when the row gets faster."""

from __future__ import annotations

import time

from oac_drake.benchmarks.speed import SpeedContext, make_row, register_row

#: the development tables the row runs (``--quick``: the first two)
TABLES = (0, 1, 2, 3)
WORKERS = 2


@register_row("unseen_tables")
def row_unseen_tables(ctx: SpeedContext) -> dict:
    from oac_drake.benchmarks.unseen import unseen_table_task
    from oac_drake.geometry.mesh_import import cache_dir
    from oac_drake.sweep import run_tasks

    tables = TABLES[:2] if ctx.quick else TABLES
    d = cache_dir() / "unseen_tables"
    tasks = [dict(table=t, dir=str(d), max_objects=6, t_max=900.0, recordings="",
                  seen_collision=True, lift=True) for t in tables]
    t0 = time.perf_counter()
    rows = run_tasks(unseen_table_task, tasks, workers=WORKERS, progress=False,
                     desc="unseen tables (speed)")
    wall = time.perf_counter() - t0
    per_hour = len(tables) / wall * 3600.0
    minutes_100 = 100.0 / per_hour * 60.0
    objs = [o for r in rows for o in r.get("objects", ())]
    born = sum(bool(o.get("born")) for o in objs)
    errors = [r["table"] for r in rows if r.get("error")]
    return make_row(f"bench unseen, development tables {tables[0]}-{tables[-1]}, "
                    f"{WORKERS} workers (100 tables projected)", wall,
                    "100 tables <= 30 min with 2 workers", bool(minutes_100 <= 30.0),
                    accuracy="tables per hour", accuracy_value=per_hour,
                    details=dict(tables=list(tables), workers=WORKERS,
                                 minutes_for_100_tables=minutes_100, objects=len(objs),
                                 born=born, births=sum(len(r.get("births", ())) for r in rows),
                                 table_errors=errors))
