"""Writing the JSON reports of commands and benchmarks: one writer, strict JSON.

numpy scalars and arrays become numbers and lists, tuples lists, and non-finite floats (NaN,
±inf) ``null``; ``json.dumps(..., allow_nan=False)`` then guarantees the file parses as strict
JSON (no ``NaN``/``Infinity`` tokens)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def to_jsonable(obj):
    """``obj`` with numpy types converted and non-finite floats replaced by None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"to_jsonable: cannot write a {type(obj).__name__} as JSON")


def dumps(obj, indent: int | None = 1) -> str:
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False)


def write_json(path: str | Path, obj, indent: int = 1) -> Path:
    """Write ``obj`` as strict JSON to ``path``, creating its folder; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(dumps(obj, indent))
    return p
