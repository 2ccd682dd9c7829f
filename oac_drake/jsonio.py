"""The one JSON writer of oac-drake: strict JSON for every command, benchmark and saved header.

Python's :mod:`json` writes ``NaN``, ``Infinity`` and ``-Infinity`` by default, which are not
JSON: ``jq``, JavaScript's ``JSON.parse``, Go, Rust's serde and many other readers refuse such a
file. Everything oac-drake writes goes through :func:`to_jsonable` first, which

* turns numpy scalars into Python numbers and numpy arrays into (nested) lists,
* turns every non-finite float (NaN, ±inf) into ``null`` ("no value": e.g. a median over zero
  primitives),
* turns tuples and sets into lists, :class:`pathlib.Path` into strings, dataclasses into dicts,
  and mapping keys into strings,

and then :func:`dumps` serialises with ``allow_nan=False``, so a stray NaN can never reach a file.
Objects it does not know raise :class:`TypeError` (naming the type and where it was met) instead
of being written as their ``repr``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path, PurePath

import numpy as np

__all__ = ["to_jsonable", "dumps", "write_json", "strict_loads", "data_stdout",
           "set_data_stdout"]

#: where ``write_json("-")`` writes: the process's standard output as it was when a command
#: started with ``--json -`` (:func:`oac_drake.commands._common.command_streams` then sends every
#: other print to standard error), else None (= whatever ``sys.stdout`` is now)
_DATA_STDOUT = None


def data_stdout():
    """The stream that carries data on standard output (see :func:`set_data_stdout`)."""
    return _DATA_STDOUT if _DATA_STDOUT is not None else sys.stdout


def set_data_stdout(stream) -> None:
    """Make ``stream`` the one :func:`write_json` writes ``"-"`` to (None: ``sys.stdout``)."""
    global _DATA_STDOUT
    _DATA_STDOUT = stream


def to_jsonable(obj, _where: str = "$"):
    """A copy of ``obj`` made only of dict/list/str/int/float/bool/None, with non-finite floats
    as ``None`` (see the module docstring). Raises ``TypeError`` for unknown objects."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biufUSO":
            raise TypeError(f"{_where}: cannot write a numpy array of dtype {obj.dtype} as JSON")
        return to_jsonable(obj.tolist(), _where)
    if isinstance(obj, dict):
        return {_key(k, _where): to_jsonable(v, f"{_where}.{k}") for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, f"{_where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, (set, frozenset)):
        return [to_jsonable(v, f"{_where}[]") for v in sorted(obj, key=str)]
    if isinstance(obj, PurePath):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)},
                           _where)
    if hasattr(obj, "as_dict") and callable(obj.as_dict):
        return to_jsonable(obj.as_dict(), _where)
    raise TypeError(f"{_where}: cannot write an object of type {type(obj).__name__} as JSON")


def _key(k, where: str) -> str:
    if isinstance(k, str):
        return k
    if isinstance(k, (bool, int, float, np.integer, np.floating, np.bool_)) or k is None:
        return str(to_jsonable(k)).lower() if isinstance(k, (bool, np.bool_)) else str(
            to_jsonable(k))
    raise TypeError(f"{where}: cannot use a key of type {type(k).__name__} in a JSON object")


def dumps(obj, indent: int | None = 1, **dump_kwargs) -> str:
    """Strict JSON text of ``obj`` (cleaned by :func:`to_jsonable`, ``allow_nan=False``)."""
    dump_kwargs.pop("allow_nan", None)
    dump_kwargs.pop("default", None)
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False, **dump_kwargs)


def write_json(path: str | Path, obj, indent: int = 1, **dump_kwargs) -> Path:
    """Write ``obj`` as strict JSON to ``path`` (``"-"``: standard output), creating its folder;
    returns the path. Non-finite floats become ``null``; numpy values become plain numbers."""
    text = dumps(obj, indent=indent, **dump_kwargs) + "\n"
    if str(path) == "-":
        out = data_stdout()
        out.write(text)
        out.flush()
        return Path("-")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def _refuse_constant(name: str):
    raise ValueError(f"non-standard JSON constant {name} (NaN/Infinity are not JSON)")


def strict_loads(text: str):
    """Parse JSON text, refusing ``NaN``/``Infinity``/``-Infinity`` (which :mod:`json` accepts
    by default); for tests and for reading files other tools wrote."""
    return json.loads(text, parse_constant=_refuse_constant)
