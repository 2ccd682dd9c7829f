"""Docs tables generated from the committed benchmark results, never typed.

A page in docs/ marks a generated block like this (each marker alone on its line)::

    <!-- bench:reflex -->
    (anything: replaced by the generator)
    <!-- /bench -->

``bench:NAME`` takes ``benchmarks/results/NAME.json`` and calls ``markdown(result)`` of the
benchmark module ``oac_drake.benchmarks.NAME``; ``bench:NAME/PART`` calls
``markdown(result, "PART")`` (one benchmark can feed several tables). Every block ends with a
provenance line (command, seed, commit, date, machine and its load), so a table says where its
numbers come from.

    oac-drake bench --tables            # rewrite the blocks of docs/*.md from the results
    oac-drake bench --tables --check    # exit 1 if a block differs from what it would be

(also ``python -m oac_drake.benchmarks._tables [--check]``). A test checks that the committed
docs equal what the generator makes of the committed results.
"""

from __future__ import annotations

import importlib
import json
import re
import sys
from pathlib import Path

from oac_drake.errors import DataError

#: a block: the opening and the closing marker each alone on its line
BLOCK = re.compile(r"^(<!-- bench:(?P<name>[A-Za-z0-9_]+)(?:/(?P<part>[A-Za-z0-9_.-]+))? -->)$"
                   r"(?P<body>.*?)^(<!-- /bench -->)$", re.S | re.M)


def provenance_line(result: dict) -> str:
    """One line saying how a result was made (command, seed, commit, date, machine, load)."""
    p = result.get("provenance") or {}
    g = p.get("git") or {}
    m = p.get("machine") or {}
    commit = (g.get("commit") or "?")[:10] + (" + uncommitted changes" if g.get("dirty") else "")
    load = m.get("load_average_start")
    load_s = f", load {load[0]:.1f} at the start" if load else ""
    workers = p.get("workers", 1)
    return (f"*Generated from `benchmarks/results/{p.get('benchmark', '?')}.json`: "
            f"`{p.get('command', '?')}` (seed {p.get('base_seed')}, {workers} worker"
            f"{'s' if workers != 1 else ''}), commit {commit}, {str(p.get('date_start', '?'))[:10]}"
            f", {m.get('cores', '?')} × {m.get('cpu_model', '?')}{load_s}; "
            f"{p.get('wall_seconds', '?')} s wall.*")


def load_result(name: str, results: Path) -> dict:
    path = results / f"{name}.json"
    if not path.is_file():
        raise DataError(f"{path}: no published result for benchmark '{name}' (run `oac-drake "
                        f"bench {name} --publish`)")
    return json.loads(path.read_text())


def render(name: str, part: str | None, results: Path) -> str:
    """The generated text of block ``bench:name[/part]`` (a line saying how to publish the
    result when there is none yet: ``oac-drake bench --check`` reports such blocks)."""
    module = importlib.import_module(f"oac_drake.benchmarks.{name}")
    fn = getattr(module, "markdown", None)
    if fn is None:
        raise DataError(f"benchmark '{name}' has no markdown(result, part) table function")
    if not (results / f"{name}.json").is_file():
        return (f"\n*{MISSING} `benchmarks/results/{name}.json`: run `oac-drake bench {name} "
                f"--publish`, then `oac-drake bench --tables`.*\n")
    result = load_result(name, results)
    body = fn(result, part) if part else fn(result)
    return f"\n{body.rstrip()}\n\n{provenance_line(result)}\n"


#: the text of a block whose result is not published
MISSING = "No published result yet:"


def missing_results(docs: Path, results: Path) -> list[tuple[str, str]]:
    """(page, benchmark) for every generated block of ``docs/*.md`` whose
    ``benchmarks/results/NAME.json`` does not exist."""
    out = []
    for page in sorted(Path(docs).glob("*.md")):
        for m in BLOCK.finditer(page.read_text()):
            if not (Path(results) / f"{m.group('name')}.json").is_file():
                out.append((page.name, m.group("name")))
    return out


def update_text(text: str, results: Path) -> str:
    """``text`` with every generated block re-rendered."""
    def sub(m):
        return m.group(1) + render(m.group("name"), m.group("part"), results) + "<!-- /bench -->"
    return BLOCK.sub(sub, text)


def update_docs(docs: Path, results: Path, check: bool = False) -> list[Path]:
    """Rewrite (or with ``check`` only compare) the blocks of ``docs/*.md``; returns the pages
    that changed (or would change)."""
    changed = []
    for page in sorted(Path(docs).glob("*.md")):
        old = page.read_text()
        if "<!-- bench:" not in old:
            continue
        new = update_text(old, results)
        if new != old:
            changed.append(page)
            if not check:
                page.write_text(new)
    return changed


def main(argv: list[str] | None = None) -> int:
    """``--check``: report the pages whose blocks are stale (exit 1); else rewrite them."""
    from oac_drake.benchmarks._common import repo_root

    argv = list(sys.argv[1:] if argv is None else argv)
    check = "--check" in argv
    root = repo_root()
    if root is None:
        print("oac-drake bench --tables: not running from a git checkout (no docs/ and "
              "benchmarks/results/ here)", file=sys.stderr)
        return 1
    changed = update_docs(root / "docs", root / "benchmarks" / "results", check=check)
    for p in changed:
        print(f"{'stale' if check else 'updated'}: {p.relative_to(root)}")
    if check and changed:
        print("docs tables differ from benchmarks/results: run `oac-drake bench --tables`",
              file=sys.stderr)
        return 1
    if not changed:
        print("docs tables are up to date with benchmarks/results")
    return 0


if __name__ == "__main__":
    sys.exit(main())
