"""The ``oac-drake`` command.

Sub-commands are discovered from the modules of :mod:`oac_drake.commands`: each module defines
``register(subparsers)`` which adds its parser(s) and sets ``func`` (a callable taking the parsed
namespace and returning an exit code). This keeps one file per command and lets modules be added
without editing this file.

``oac-drake bench NAME [ARGS...]`` runs ``benchmarks/NAME.py`` (its ``main(argv)``).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import runpy
import sys
from pathlib import Path

from oac_drake.errors import OacError

REPO_ROOT = Path(__file__).resolve().parents[1]
BENCH_DIR = REPO_ROOT / "benchmarks"


def available_benchmarks() -> list[str]:
    if not BENCH_DIR.is_dir():
        return []
    return sorted(p.stem for p in BENCH_DIR.glob("*.py") if not p.stem.startswith("_"))


def _bench(args: argparse.Namespace) -> int:
    names = available_benchmarks()
    if args.name not in names:
        print(f"oac-drake bench: unknown benchmark '{args.name}'; available: {', '.join(names)}",
              file=sys.stderr)
        return 2
    path = BENCH_DIR / f"{args.name}.py"
    module = runpy.run_path(str(path), run_name=f"oac_drake_bench_{args.name}")
    if "main" not in module:
        print(f"oac-drake bench: {path} defines no main(argv)", file=sys.stderr)
        return 2
    rc = module["main"](list(args.bench_args))
    return int(rc or 0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="oac-drake",
        description="Object-Action Complexes (PACO-PLUS) as a Drake systems diagram.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    bench = sub.add_parser("bench", help="run a benchmark from benchmarks/ (prints figures, --json)")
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
