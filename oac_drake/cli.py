"""The ``oac-drake`` command.

Sub-commands are discovered from the modules of :mod:`oac_drake.commands`: each module defines
``register(subparsers)`` which adds its parser(s) and sets ``func`` (a callable taking the parsed
namespace and returning an exit code). This keeps one file per command and lets modules be added
without editing this file.

``oac-drake bench NAME [ARGS...]`` runs the benchmark module ``oac_drake.benchmarks.NAME`` (its
``main(argv)``); the benchmarks ship inside the package. ``oac-drake bench --tables [--check]``
regenerates (checks) the tables of docs/ from ``benchmarks/results/*.json``
(:mod:`oac_drake.benchmarks._tables`); ``oac-drake bench --check [--results DIR]`` lists the
results whose sources changed since they were run (:mod:`oac_drake.benchmarks._sources`).

The convention every command follows (``--out``, ``--json``, ``--seed``, ``--quiet``, defaults
in ``--help``, exit codes) is :mod:`oac_drake.commands._common`; docs/cli.md describes it.
:func:`main` applies the output rule (:func:`~oac_drake.commands._common.command_streams`:
with ``--json -`` standard output holds the JSON only; ``--quiet`` prints nothing but errors)
and turns errors into exit codes: an :class:`~oac_drake.errors.OacError` (bad input) or
an unreadable/unwritable file → 1 with a one-line message naming it; an unexpected exception →
4 with its type and message (``--traceback`` or ``OAC_DRAKE_TRACEBACK=1`` shows the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from oac_drake import __version__
from oac_drake.commands._common import (EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_USAGE,
                                        OacArgumentParser, clean_help, command_streams,
                                        exit_codes_epilog)
from oac_drake.errors import OacError


def available_benchmarks() -> list[str]:
    import oac_drake.benchmarks as benchmarks

    return sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__)
                  if not m.name.startswith("_"))


def _bench(args: argparse.Namespace) -> int:
    names = available_benchmarks()
    if args.tables:
        from oac_drake.benchmarks._tables import main as tables_main

        return tables_main(["--check"] if args.check else [])
    if args.check:
        return _bench_check(args.results)
    if args.list:
        print("\n".join(names))
        return 0
    if args.name is None:
        print("oac-drake bench: give a benchmark NAME (or --list); available: "
              f"{', '.join(names)}", file=sys.stderr)
        return EXIT_USAGE
    if args.name not in names:
        print(f"oac-drake bench: unknown benchmark '{args.name}'; available: {', '.join(names)}",
              file=sys.stderr)
        return EXIT_USAGE
    module = importlib.import_module(f"oac_drake.benchmarks.{args.name}")
    if not hasattr(module, "main"):
        print(f"oac-drake bench: {module.__name__} defines no main(argv)", file=sys.stderr)
        return EXIT_INTERNAL
    try:
        rc = module.main(list(args.bench_args))
    except SystemExit as e:         # the benchmark's own argparse: --help (0) or a usage error
        return int(e.code or 0) if not isinstance(e.code, str) else EXIT_USAGE
    return int(rc or 0)


def _bench_check(results: str | None) -> int:
    """``oac-drake bench --check``: every result's sources unchanged since it was run
    (:mod:`oac_drake.benchmarks._sources`) and the docs tables equal to what the results make
    (:mod:`oac_drake.benchmarks._tables`); 1 if either is not so."""
    from pathlib import Path

    from oac_drake.benchmarks import _sources, _tables
    from oac_drake.benchmarks._common import repo_root

    root = repo_root()
    if results is None and root is not None:
        results_dir = root / "benchmarks" / "results"
    else:
        results_dir = Path(results) if results else None
    rc = _sources.main(results_dir)
    if results is None and root is not None:  # the checkout's docs against its results
        rc = max(rc, _tables.main(["--check"]))
        for page, name in _tables.missing_results(root / "docs", results_dir):
            print(f"stale: docs/{page}: block bench:{name} has no benchmarks/results/{name}"
                  f".json (run `oac-drake bench {name} --publish`)")
            rc = 1
    return rc


def build_parser() -> argparse.ArgumentParser:
    parser = OacArgumentParser(
        prog="oac-drake",
        description="Object-Action Complexes (PACO-PLUS) as a Drake systems diagram. Every "
                    "command takes --out DIR (default out/COMMAND), --json FILE, --seed N and "
                    "--quiet; `oac-drake COMMAND --help` shows its options and defaults "
                    "(docs/cli.md).",
        epilog=exit_codes_epilog())
    parser.add_argument("--version", action="version", version=f"oac-drake {__version__}")
    parser.add_argument("--traceback", action="store_true",
                        help="on an unexpected error show the Python traceback (also: "
                             "OAC_DRAKE_TRACEBACK=1)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OacArgumentParser)
    sub.required = True
    bench = sub.add_parser(
        "bench", help="run a benchmark (oac_drake/benchmarks/NAME.py; prints figures, --json)",
        description="Run the benchmark module oac_drake.benchmarks.NAME with the arguments "
                    "that follow NAME (each benchmark has its own --help, --json and --seed). "
                    "Available: " + ", ".join(available_benchmarks()) + ".",
        epilog=exit_codes_epilog())
    bench.add_argument("name", nargs="?", help="benchmark name: " + ", ".join(available_benchmarks()))
    bench.add_argument("--list", action="store_true", help="print the benchmark names and exit")
    bench.add_argument("--tables", action="store_true",
                       help="rewrite the generated tables of docs/*.md (blocks <!-- bench:NAME "
                            "-->) from benchmarks/results/NAME.json")
    bench.add_argument("--check", action="store_true",
                       help="list the stale results of benchmarks/results (a source -- module, "
                            "model or scenario -- changed since the result was run) and check "
                            "the docs tables; exit 1 if any; with --tables: only the docs "
                            "tables")
    bench.add_argument("--results", metavar="DIR", default=None,
                       help="with --check: the results folder to check (default the "
                            "checkout's benchmarks/results)")
    bench.add_argument("bench_args", nargs=argparse.REMAINDER,
                       help="arguments passed to the benchmark (e.g. --json OUT)")
    bench.set_defaults(func=_bench)
    import oac_drake.commands as commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"oac_drake.commands.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    # every command has a description (its one-line help when its module gave none) and the
    # exit-code table in its --help
    helps = {a.dest: a.help for a in sub._choices_actions}
    for name, p in sub.choices.items():
        if not p.description:
            p.description = helps.get(name)
        if not p.epilog:
            p.epilog = exit_codes_epilog()
    clean_help(parser)          # docstrings as descriptions: no reST markup in --help
    return parser


def _filename_of(e: OSError) -> str:
    name = e.filename if e.filename is not None else ""
    return f"{name}: " if name else ""


def _streams_of(args: argparse.Namespace) -> tuple[bool, bool]:
    """(JSON to standard output, quiet) of a parsed command line; for ``bench`` read from the
    arguments passed to the benchmark."""
    if args.command == "bench":
        rest = list(getattr(args, "bench_args", None) or [])
        json_stdout = "--json=-" in rest or any(a == "--json" and b == "-"
                                                for a, b in zip(rest, rest[1:]))
        return json_stdout, "--quiet" in rest
    return getattr(args, "json", None) == "-", bool(getattr(args, "quiet", False))


def main(argv: list[str] | None = None) -> int:
    """Run ``oac-drake`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:          # --help, --version (0) or a usage error (2)
        return int(e.code or 0) if not isinstance(e.code, str) else EXIT_USAGE
    name = getattr(args, "oac_command", None) or args.command
    show_tb = args.traceback or os.environ.get("OAC_DRAKE_TRACEBACK", "") not in ("", "0")
    json_stdout, quiet = _streams_of(args)
    try:
        with command_streams(json_stdout, quiet):   # the output rule of docs/cli.md
            return int(args.func(args) or 0)
    except OacError as e:
        print(f"oac-drake {name}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as e:
        if show_tb:
            raise
        print(f"oac-drake {name}: error: {_filename_of(e)}{e.strerror or e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"oac-drake {name}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - the last line of defence: an exit code, not a trace
        if show_tb:
            raise
        print(f"oac-drake {name}: internal error: {type(e).__name__}: {e}\n"
              f"  (a bug in oac-drake; rerun with `oac-drake --traceback {name} ...` and report "
              "it)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
