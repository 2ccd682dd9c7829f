"""The one command-line convention of ``oac-drake`` (see docs/cli.md).

Every command has

* ``--out DIR``   where its files go (default ``out/COMMAND``),
* ``--json FILE`` write the command's report as strict JSON (``-``: standard output),
* ``--seed N``    seed of every random choice (default 0),
* ``--quiet``     no progress or summary on standard output (errors still go to stderr),

shows its defaults in ``--help`` (:class:`HelpFormatter`) and returns one of the exit codes
below. A command module uses it like this::

    from oac_drake.commands._common import add_common_arguments, finish, say

    def register(subparsers):
        p = subparsers.add_parser("thing", help="...", description="...")
        p.add_argument("--size", type=int, default=3, help="size of the thing")
        add_common_arguments(p, "thing")
        p.set_defaults(func=handler)

    def handler(args) -> int:
        report = {...}
        say(args, f"made {n} things in {args.out}")
        return finish(args, report, ok=n > 0, reason="no thing was made")

Bad input is reported by raising an :class:`oac_drake.errors.OacError` subclass whose message
names the input and what was expected; :func:`oac_drake.cli.main` prints it (no traceback) and
returns :data:`EXIT_BAD_INPUT`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from oac_drake.jsonio import write_json

__all__ = ["EXIT_OK", "EXIT_BAD_INPUT", "EXIT_USAGE", "EXIT_NOT_ACHIEVED", "EXIT_INTERNAL",
           "EXIT_CODES", "exit_codes_epilog", "HelpFormatter", "OacArgumentParser",
           "add_common_arguments", "finish", "say", "default_out"]

#: the command did its job
EXIT_OK = 0
#: an input (file, directory, value of an option) is missing or wrong; the message names it
EXIT_BAD_INPUT = 1
#: the command line was not understood (unknown option, missing argument): argparse's code
EXIT_USAGE = 2
#: the command ran to the end but did not achieve its goal (nothing born, no 3D primitive,
#: every trial failed, no pose found...); the report says why (``"ok": false``, ``"reason"``)
EXIT_NOT_ACHIEVED = 3
#: an unexpected error inside oac-drake (a bug): please report it with ``--traceback`` output
EXIT_INTERNAL = 4

EXIT_CODES = {
    EXIT_OK: "ok: the command did its job",
    EXIT_BAD_INPUT: "bad input: a file, directory or option value is missing or wrong "
                    "(the message names it and says what was expected)",
    EXIT_USAGE: "usage error: the command line was not understood",
    EXIT_NOT_ACHIEVED: "ran but did not achieve its goal (the JSON report has \"ok\": false "
                       "and a \"reason\")",
    EXIT_INTERNAL: "internal error (a bug; rerun with --traceback and report it)",
}


def exit_codes_epilog() -> str:
    """The exit-code table for ``--help`` epilogs."""
    return "exit codes:\n" + "\n".join(f"  {k}  {v}" for k, v in EXIT_CODES.items())


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps descriptions as written and appends ``(default: X)`` to every option's help unless
    the default is None/False/suppressed or the help text already states a default."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "%(default)" in text or "default" in text.lower():
            return text
        d = action.default
        if d is None or d is False or d is argparse.SUPPRESS or (isinstance(d, list) and not d):
            return text
        if not action.option_strings and action.nargs not in ("?", "*"):
            return text
        return f"{text} (default: %(default)s)" if text else "(default: %(default)s)"


class OacArgumentParser(argparse.ArgumentParser):
    """ArgumentParser whose help shows defaults (:class:`HelpFormatter`)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def default_out(command: str) -> str:
    """The default output directory of a command: ``out/COMMAND`` (spaces become ``_``)."""
    return str(Path("out") / command.replace(" ", "_"))


def _has(parser: argparse.ArgumentParser, option: str) -> bool:
    return option in parser._option_string_actions


def add_common_arguments(parser: argparse.ArgumentParser, command: str, *, out: bool = True,
                         json: bool = True, seed: bool = True, quiet: bool = True,
                         out_default: str | None = None, seed_default: int = 0) -> None:
    """Add ``--out/--json/--seed/--quiet`` (those the parser does not have yet) and record the
    command name (``args.oac_command``, used by :func:`finish`)."""
    g = parser.add_argument_group("common options (every oac-drake command)")
    if out and not _has(parser, "--out"):
        g.add_argument("--out", metavar="DIR", default=out_default or default_out(command),
                       help="output directory (created if missing)")
    if json and not _has(parser, "--json"):
        g.add_argument("--json", metavar="FILE", default=None,
                       help="also write the report as strict JSON to FILE ('-' for standard "
                            "output); no NaN/Infinity: missing values are null")
    if seed and not _has(parser, "--seed"):
        g.add_argument("--seed", type=int, default=seed_default,
                       help="seed of every random choice (same seed, same result)")
    if quiet and not _has(parser, "--quiet"):
        g.add_argument("--quiet", action="store_true",
                       help="print nothing but errors")
    parser.set_defaults(oac_command=command)


def say(args, *parts, **kwargs) -> None:
    """``print`` unless ``--quiet`` (or the JSON report goes to standard output)."""
    if getattr(args, "quiet", False) or getattr(args, "json", None) == "-":
        return
    print(*parts, **kwargs)


def finish(args, report: dict, ok: bool = True, reason: str | None = None) -> int:
    """End a command: add ``command``, ``ok`` (and ``reason`` when not ok) to the report, write
    it to ``--json`` through the one strict JSON writer, say why it failed on stderr, and
    return :data:`EXIT_OK` or :data:`EXIT_NOT_ACHIEVED`."""
    command = getattr(args, "oac_command", None) or getattr(args, "command", "?")
    rep = {"command": command, "ok": bool(ok)}
    if not ok:
        rep["reason"] = reason or "the command did not achieve its goal"
    rep.update({k: v for k, v in report.items() if k not in ("command", "ok", "reason")})
    if getattr(args, "json", None):
        p = write_json(args.json, rep)
        if str(p) != "-":
            say(args, f"report -> {p}")
    if not ok:
        print(f"oac-drake {command}: did not achieve its goal: {rep['reason']}",
              file=sys.stderr)
        return EXIT_NOT_ACHIEVED
    return EXIT_OK
