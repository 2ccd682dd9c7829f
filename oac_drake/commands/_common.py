"""The one command-line convention of ``oac-drake`` (see docs/cli.md).

Every command has

* ``--out DIR``   where its files go (default ``out/COMMAND``),
* ``--json FILE`` write the command's report as strict JSON (``-``: standard output),
* ``--seed N``    seed of every random choice (default 0),
* ``--quiet``     print nothing but errors (no summary, no progress, no Drake log lines),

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

**Where output goes** (:func:`command_streams`, applied by :func:`oac_drake.cli.main` around
every command): standard output carries the command's human summary, or, with ``--json -``,
the JSON report and nothing else; progress (bars, the supervisor's decisions, live Meshcat URLs,
Drake's log lines), warnings and errors always go to standard error. With ``--json -`` whatever
a command would have printed to standard output goes to standard error instead.

Bad input is reported by raising an :class:`oac_drake.errors.OacError` subclass whose message
names the input and what was expected; :func:`oac_drake.cli.main` prints it (no traceback) and
returns :data:`EXIT_BAD_INPUT`.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import re
import sys
from pathlib import Path

from oac_drake import jsonio
from oac_drake.jsonio import write_json

__all__ = ["EXIT_OK", "EXIT_BAD_INPUT", "EXIT_USAGE", "EXIT_NOT_ACHIEVED", "EXIT_INTERNAL",
           "EXIT_CODES", "exit_codes_epilog", "HelpFormatter", "OacArgumentParser",
           "add_common_arguments", "finish", "say", "default_out", "command_streams",
           "json_to_stdout", "add_serve_argument", "new_meshcat", "serve_meshcat"]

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


_ROLE = re.compile(r":(?:func|mod|class|meth|attr|data|obj|exc|ref):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")


def plain_text(text: str | None) -> str | None:
    """Help text from a docstring: reST roles (``:func:`~a.b.f```) become the name (``a.b.f``),
    double-backtick literals become single-quoted (``'x'``), so ``--help`` shows no markup."""
    if not text:
        return text
    text = _ROLE.sub(lambda m: m.group(1), text)
    return _LITERAL.sub(lambda m: f"'{m.group(1)}'", text)


def clean_help(parser: argparse.ArgumentParser) -> None:
    """:func:`plain_text` on the description, epilog and every option's help of ``parser`` and
    of its sub-commands, recursively."""
    parser.description = plain_text(parser.description)
    parser.epilog = plain_text(parser.epilog)
    for a in parser._actions:
        if isinstance(a.help, str):
            a.help = plain_text(a.help)
        if isinstance(a, argparse._SubParsersAction):
            for c in a._choices_actions:
                c.help = plain_text(c.help)
            for sp in a.choices.values():
                clean_help(sp)


def plain_help(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Make ``parser.format_help()`` (``--help``) pass through :func:`plain_text` (for parsers
    whose options are added later, e.g. a benchmark's); returns the parser."""
    fmt = parser.format_help
    parser.format_help = lambda: plain_text(fmt())
    return parser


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
    """``print`` the human summary unless ``--quiet``: to standard output, or to standard error
    when standard output carries the JSON report (``--json -``)."""
    if getattr(args, "quiet", False):
        return
    kwargs.setdefault("file", sys.stderr if json_to_stdout(args) else sys.stdout)
    print(*parts, **kwargs)


def json_to_stdout(args) -> bool:
    """True if the command's JSON report goes to standard output (``--json -``)."""
    return getattr(args, "json", None) == "-"


def _warnings_only(record: logging.LogRecord) -> bool:
    return record.levelno >= logging.WARNING


@contextlib.contextmanager
def command_streams(json_stdout: bool = False, quiet: bool = False):
    """Apply the output rule of docs/cli.md while a command runs.

    ``json_stdout`` (``--json -``): :func:`oac_drake.jsonio.write_json` keeps the real standard
    output for the report and every other ``print`` to standard output goes to standard error,
    so standard output holds only the JSON whatever a command or a library prints. ``quiet``:
    standard output is discarded (but the ``--json -`` report) and Drake's Python log
    (``INFO:drake:Meshcat listening ...``) shows only warnings and errors. Everything is put
    back on exit.
    """
    saved_out, saved_data = sys.stdout, jsonio._DATA_STDOUT
    drake_log = logging.getLogger("drake")
    sink = None
    try:
        if json_stdout:
            jsonio.set_data_stdout(saved_out)
            sys.stdout = sys.stderr
        if quiet:
            sink = open(os.devnull, "w")
            sys.stdout = sink
            # a filter, not a level: pydrake sets the level of its logger when it is imported
            drake_log.addFilter(_warnings_only)
        yield
    finally:
        sys.stdout = saved_out
        jsonio.set_data_stdout(saved_data)
        drake_log.removeFilter(_warnings_only)
        if sink is not None:
            sink.close()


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


def add_serve_argument(parser: argparse.ArgumentParser) -> None:
    """``--serve``: keep the command's Meshcat server running after it finished
    (:func:`serve_meshcat`)."""
    parser.add_argument("--serve", action="store_true",
                        help="after the command finished (files and --json written), keep its "
                             "Meshcat server running for inspection in a browser, printing "
                             "the URL, until Ctrl-C")


def new_meshcat(args, wanted: bool | None = None):
    """A new ``pydrake.geometry.Meshcat`` for a command, or None: ``wanted`` (default: no
    ``--no-meshcat``) or ``--serve`` (which needs one)."""
    if wanted is None:
        wanted = not getattr(args, "no_meshcat", False)
    if not (wanted or getattr(args, "serve", False)):
        return None
    from pydrake.geometry import Meshcat

    return Meshcat()


def serve_meshcat(args, *meshcats, wait=None) -> None:
    """With ``--serve``: print each Meshcat's URL on standard error and keep the process (and so
    the servers) alive until Ctrl-C (``wait``: what blocks; tests give their own)."""
    live = [m for m in meshcats if m is not None]
    if not getattr(args, "serve", False) or not live:
        return
    import time

    urls = ", ".join(m.web_url() for m in live)
    print(f"oac-drake {getattr(args, 'oac_command', '')}: serving Meshcat at {urls} "
          "(Ctrl-C to stop)", file=sys.stderr, flush=True)
    try:
        if wait is not None:
            wait()
        else:
            while True:
                time.sleep(0.5)
    except KeyboardInterrupt:
        print("stopped serving", file=sys.stderr, flush=True)
