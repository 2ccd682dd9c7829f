"""The ``oac-drake`` command.

Sub-commands are discovered from the modules of :mod:`oac_drake.commands`: each module defines
``register(subparsers)`` which adds its parser(s) and sets ``func`` (a callable taking the parsed
namespace and returning an exit code). This keeps one file per command and lets modules be added
without editing this file.

``oac-drake bench NAME [ARGS...]`` runs the benchmark module ``oac_drake.benchmarks.NAME`` (its
``main(argv)``); the benchmarks ship inside the package.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from oac_drake.errors import OacError


def available_benchmarks() -> list[str]:
    import oac_drake.benchmarks as benchmarks

    return sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__)
                  if not m.name.startswith("_"))


def _bench(args: argparse.Namespace) -> int:
    names = available_benchmarks()
    if args.name not in names:
        print(f"oac-drake bench: unknown benchmark '{args.name}'; available: {', '.join(names)}",
              file=sys.stderr)
        return 2
    module = importlib.import_module(f"oac_drake.benchmarks.{args.name}")
    if not hasattr(module, "main"):
        print(f"oac-drake bench: {module.__name__} defines no main(argv)", file=sys.stderr)
        return 2
    rc = module.main(list(args.bench_args))
    return int(rc or 0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="oac-drake",
        description="Object-Action Complexes (PACO-PLUS) as a Drake systems diagram.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    bench = sub.add_parser("bench", help="run a benchmark (oac_drake/benchmarks/NAME.py; prints figures, --json)")
    bench.add_argument("name", help="benchmark name: " + ", ".join(available_benchmarks()))
    bench.add_argument("bench_args", nargs=argparse.REMAINDER,
                       help="arguments passed to the benchmark (e.g. --json OUT)")
    bench.set_defaults(func=_bench)
    import oac_drake.commands as commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"oac_drake.commands.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except OacError as e:
        print(f"oac-drake {args.command}: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
