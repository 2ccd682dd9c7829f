"""The optional compiled kernels of the cores (numba): one loader for all of them.

A core that has a compiled fast path keeps its numpy code and asks :func:`optional_module` for
the kernels; without numba installed (or when the kernel module fails to import) it gets None
and runs the numpy code, which gives the same results (tested in tests/test_speed.py)."""

from __future__ import annotations

import importlib
from functools import lru_cache


@lru_cache(maxsize=None)
def optional_module(name: str):
    """The module ``name`` (e.g. ``"oac_drake.pose._kernels"``), or None if it cannot be
    imported (numba missing)."""
    try:
        return importlib.import_module(name)
    except ImportError:  # pragma: no cover - numba missing: numpy code
        return None
