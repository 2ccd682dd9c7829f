"""Module-level task functions for tests/test_sweep.py (workers import them by name)."""

from __future__ import annotations

import os
from pathlib import Path

from oac_drake.sweep import task_rng


def seeded_draw(task: dict) -> dict:
    """Three numbers drawn from the task's own stream, and the process that drew them."""
    rng = task_rng(task["seed"], task["index"])
    return {"index": task["index"], "draws": rng.random(3).tolist(), "pid": os.getpid()}


def die_once(task: dict) -> dict:
    """Kill the worker process the first time (no marker file yet), return normally after."""
    marker = Path(task["marker"])
    if task.get("kill") and not marker.exists():
        marker.write_text(str(os.getpid()))
        os._exit(17)
    return seeded_draw(task)


def fail(task: dict) -> dict:
    """Raise a ValueError naming the task."""
    if task["index"] == task.get("bad", 1):
        raise ValueError(f"task {task['index']} is bad")
    return seeded_draw(task)
