"""What a benchmark result depends on, and which committed results are stale.

A result in ``benchmarks/results/NAME.json`` is only as good as the code and data it was made
with. :func:`benchmark_sources` lists them for ``oac-drake bench NAME``, each with the SHA-256 of
its contents; :class:`~oac_drake.benchmarks._common.Run` records them when the run starts
(``provenance.sources``), and ``oac-drake bench --check`` recomputes them now and reports every
result whose sources differ (:func:`stale_results`).

* **Modules**: the import graph of ``oac_drake.benchmarks.NAME`` inside the package, found
  statically (:mod:`ast`; every ``import``/``from ... import`` anywhere in a module, also inside
  functions -- the benchmarks import lazily), transitively, with the package ``__init__``
  modules an import runs. A string argument of a call naming a package module
  (``optional_module("oac_drake.grasping._kernels")``, ``importlib.import_module(
  "oac_drake...")``) counts as an import, one ending in ``*`` (``"oac_drake.benchmarks._speed_*"``)
  as an import of every matching module (plug-ins loaded by name), and ``from oac_drake import
  NAME`` of a lazy attribute (the package's ``_LAZY`` table) as an import of its module.
* **Models and scenarios**: the package data that modules of that graph locate through
  :mod:`oac_drake.resources`: ``model_path("objects", ...)`` -> everything under
  ``models/objects/``; ``models_dir()`` (or a ``model_path`` whose first part is not a literal)
  -> all of ``models/``; ``scenario_path(...)``/``scenarios_dir()`` -> all of ``scenarios/``;
  ``package_dir()`` -> both. Model files are hashed per folder (``oac_drake/models/objects/``
  stands for the folder's files and their hashes), scenarios per file.

Paths are relative to the directory holding the ``oac_drake`` package (``oac_drake/...``), so a
result made in one checkout can be checked in another. The check does not re-run anything: a
result is *stale* when a recorded source changed or disappeared, when the benchmark now depends
on a source the result did not record (a new import, a new model folder), or when the result
records no sources at all (made before this bookkeeping).
"""

from __future__ import annotations

import ast
import fnmatch
import hashlib
import json
from functools import lru_cache
from pathlib import Path

PACKAGE = "oac_drake"
#: the functions of oac_drake.resources that locate package data
_DATA_FUNCTIONS = {"model_path", "models_dir", "scenario_path", "scenarios_dir", "package_dir"}
_SKIP_PARTS = {"__pycache__"}
_SKIP_SUFFIXES = {".pyc", ".pyo", ".nbi", ".nbc"}


def package_root() -> Path:
    """The ``oac_drake`` package directory this code runs from."""
    return Path(__file__).resolve().parents[1]


def _base() -> Path:
    return package_root().parent


@lru_cache(maxsize=1)
def module_index() -> dict[str, Path]:
    """Module name -> file for every module of the package (packages by their __init__)."""
    root = package_root()
    out = {}
    for f in sorted(root.rglob("*.py")):
        rel = f.relative_to(root.parent)
        if _SKIP_PARTS & set(rel.parts):
            continue
        parts = list(rel.with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _is_package(name: str) -> bool:
    f = module_index().get(name)
    return f is not None and f.name == "__init__.py"


def _with_parents(name: str) -> list[str]:
    """``a.b.c`` -> [a, a.b, a.b.c] (those that are modules of the package): importing a module
    runs its packages' ``__init__``."""
    parts = name.split(".")
    return [n for n in (".".join(parts[:i]) for i in range(1, len(parts) + 1))
            if n in module_index()]


@lru_cache(maxsize=None)
def _parse(name: str) -> ast.Module:
    f = module_index()[name]
    return ast.parse(f.read_text(encoding="utf-8"), filename=str(f))


@lru_cache(maxsize=None)
def module_imports(name: str) -> frozenset[str]:
    """The package modules that module ``name`` imports (directly), see the module docstring."""
    index = module_index()
    pkg = name if _is_package(name) else name.rpartition(".")[0]
    found: set[str] = set()

    def add(mod: str) -> None:
        found.update(_with_parents(mod))

    for node in ast.walk(_parse(name)):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == PACKAGE:
                    add(a.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != PACKAGE:
                continue
            add(mod)
            lazy = _lazy_attributes(mod)
            for a in node.names:
                if f"{mod}.{a.name}" in index:            # from pkg import submodule
                    add(f"{mod}.{a.name}")
                elif a.name in lazy:                      # a package's lazy attribute
                    add(lazy[a.name])
        elif isinstance(node, ast.Call):
            # a module named by a string argument: optional_module("oac_drake.x"),
            # importlib.import_module("oac_drake.x"), plug-in patterns "oac_drake.x_*"
            for arg in node.args:
                if not (isinstance(arg, ast.Constant) and isinstance(arg.value, str)):
                    continue
                s = arg.value
                if not s.startswith(PACKAGE + ".") or " " in s:
                    continue
                if s.endswith("*"):
                    for m in index:
                        if fnmatch.fnmatchcase(m, s):
                            add(m)
                elif s in index:
                    add(s)
    found.discard(name)
    return frozenset(found)


@lru_cache(maxsize=None)
def _lazy_attributes(pkg: str) -> dict[str, str]:
    """A package's lazily imported attributes: its module-level ``_LAZY = {"name": "module"}``
    (``from oac_drake import build_oac_diagram`` imports oac_drake.oac.diagram)."""
    if not _is_package(pkg):
        return {}
    for node in _parse(pkg).body:
        if (isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "_LAZY"
                                                  for t in node.targets)
                and isinstance(node.value, ast.Dict)):
            return {k.value: v.value for k, v in zip(node.value.keys, node.value.values)
                    if isinstance(k, ast.Constant) and isinstance(v, ast.Constant)}
    return {}


def module_closure(roots) -> list[str]:
    """Every package module reachable from ``roots`` through :func:`module_imports`."""
    seen: set[str] = set()
    todo = [m for r in roots for m in _with_parents(r)]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(module_imports(m) - seen)
    return sorted(seen)


@lru_cache(maxsize=None)
def module_data(name: str) -> frozenset[str]:
    """The package data module ``name`` locates: 'models/', 'models/SUB/' or 'scenarios/'."""
    if name in (f"{PACKAGE}.resources", __name__):  # where they are defined; this bookkeeping
        return frozenset()
    out: set[str] = set()
    for node in ast.walk(_parse(name)):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        fname = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) \
            else None
        if fname not in _DATA_FUNCTIONS:
            continue
        if fname == "model_path":
            first = node.args[0] if node.args else None
            if isinstance(first, ast.Constant) and isinstance(first.value, str) \
                    and "/" not in first.value:
                out.add(f"models/{first.value}/")
            else:
                out.add("models/")
        elif fname == "models_dir":
            out.add("models/")
        elif fname in ("scenario_path", "scenarios_dir"):
            out.add("scenarios/")
        else:  # package_dir
            out.update(("models/", "scenarios/"))
    if "models/" in out:
        out = {d for d in out if not d.startswith("models/") or d == "models/"}
    return frozenset(out)


def _files(folder: Path) -> list[Path]:
    if not folder.exists():
        return []
    if folder.is_file():
        return [folder]
    return sorted(f for f in folder.rglob("*") if f.is_file()
                  and not (_SKIP_PARTS & set(f.parts)) and f.suffix not in _SKIP_SUFFIXES)


def _sha(path: Path) -> str:
    st = path.stat()
    return _sha_cached(str(path), st.st_mtime_ns, st.st_size)


@lru_cache(maxsize=4096)
def _sha_cached(path: str, mtime_ns: int, size: int) -> str:
    """SHA-256 of a file's bytes (cached while its modification time and size stay)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _rel(path: Path) -> str:
    return path.relative_to(_base()).as_posix()


def data_sources(data: set[str]) -> dict[str, str]:
    """``oac_drake/...`` key -> hash of the package data ``data`` stands for: one digest per
    folder under models/ (over its files' relative paths and hashes), one hash per scenario."""
    root = package_root()
    out: dict[str, str] = {}
    folders = set()
    for d in data:
        if d == "models/":
            for p in sorted((root / "models").iterdir()):
                if p.is_dir() and p.name not in _SKIP_PARTS:
                    folders.add(p)
                elif p.is_file() and p.suffix not in _SKIP_SUFFIXES:
                    out[_rel(p)] = _sha(p)
        elif d.startswith("models/"):
            folders.add(root / d.rstrip("/"))
        else:
            for p in _files(root / d.rstrip("/")):
                out[_rel(p)] = _sha(p)
    for folder in sorted(folders):
        h = hashlib.sha256()
        for f in _files(folder):
            h.update(f"{f.relative_to(folder).as_posix()}\0{_sha(f)}\n".encode())
        out[_rel(folder) + "/"] = h.hexdigest()
    return out


def benchmark_modules(name: str) -> list[str]:
    """The package modules ``oac-drake bench NAME`` runs (its import closure)."""
    root = f"{PACKAGE}.benchmarks.{name}"
    if root not in module_index():
        from oac_drake.errors import InputError

        raise InputError(f"benchmark '{name}': no module {root}")
    return module_closure([root])


def benchmark_sources(name: str) -> dict[str, str]:
    """``oac_drake/...`` path -> SHA-256 of every source of benchmark ``name``: its modules and
    the models/scenarios they locate (see the module docstring). Sorted by path."""
    mods = benchmark_modules(name)
    out = {_rel(module_index()[m]): _sha(module_index()[m]) for m in mods}
    data: set[str] = set()
    for m in mods:
        data |= module_data(m)
    out.update(data_sources(data))
    return dict(sorted(out.items()))


def sources_digest(sources: dict[str, str]) -> str:
    """One SHA-256 over a sources mapping (its sorted paths and hashes)."""
    h = hashlib.sha256()
    for k in sorted(sources):
        h.update(f"{k}\0{sources[k]}\n".encode())
    return h.hexdigest()


def stale_reasons(result: dict, name: str, current: dict[str, str] | None = None) -> list[str]:
    """Why the result of benchmark ``name`` is stale (empty if it is fresh): the recorded
    ``provenance.sources`` against the sources now."""
    rec = (result.get("provenance") or {}).get("sources")
    if not isinstance(rec, dict) or not rec:
        return ["records no source hashes (made before `bench --check` existed): re-run it"]
    now = benchmark_sources(name) if current is None else current
    out = []
    for k in sorted(set(rec) | set(now)):
        if k not in now:
            out.append(f"{k}: no longer a source (removed or no longer imported)")
        elif k not in rec:
            out.append(f"{k}: a source now, not when the result was made")
        elif rec[k] != now[k]:
            out.append(f"{k}: changed")
    return out


def stale_results(results: Path) -> dict[str, list[str]]:
    """result file name -> reasons, for every ``NAME.json`` in ``results`` that is stale or
    names no benchmark of this package."""
    out = {}
    for path in sorted(Path(results).glob("*.json")):
        name = path.stem
        try:
            result = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            out[path.name] = [f"unreadable: {e}"]
            continue
        if f"{PACKAGE}.benchmarks.{name}" not in module_index():
            out[path.name] = [f"no benchmark '{name}' (oac_drake/benchmarks/{name}.py)"]
            continue
        r = stale_reasons(result, name)
        if r:
            out[path.name] = r
    return out


def main(results: Path | None) -> int:
    """``oac-drake bench --check``: list the stale results of the folder ``results`` (the cli
    passes the checkout's ``benchmarks/results``) with their changed sources; exit 1 if there
    are any."""
    import sys

    if results is None:
        print("oac-drake bench --check: not running from a git checkout (no "
              "benchmarks/results/ here); give --results DIR", file=sys.stderr)
        return 1
    results = Path(results)
    if not results.is_dir():
        print(f"oac-drake bench --check: {results}: no such folder", file=sys.stderr)
        return 1
    stale = stale_results(results)
    n = len(list(results.glob("*.json")))
    for fname, reasons in stale.items():
        print(f"stale: {results / fname}")
        for r in reasons[:12]:
            print(f"    {r}")
        if len(reasons) > 12:
            print(f"    ... and {len(reasons) - 12} more")
    if stale:
        print(f"{len(stale)} of {n} results are stale: re-run each with `oac-drake bench NAME "
              f"--publish` (its command is in provenance.command), then `oac-drake bench "
              f"--tables`", file=sys.stderr)
        return 1
    print(f"all {n} results in {results} are fresh (their sources are unchanged)")
    return 0
