"""Writing the JSON reports of commands and benchmarks."""

from __future__ import annotations

import json
from pathlib import Path


def write_json(path: str | Path, obj, indent: int = 1, **dump_kwargs) -> Path:
    """Write ``obj`` as JSON to ``path``, creating its folder; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(obj, indent=indent, **dump_kwargs))
    return p
