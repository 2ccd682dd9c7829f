"""Where output goes (docs/cli.md): with ``--json -`` standard output holds the JSON report and
nothing else, on every command; ``--quiet`` prints nothing but errors (not even Drake's
``INFO:drake:Meshcat listening ...`` line); progress goes to standard error; ``bench`` has
``--out``; ``--serve`` keeps the Meshcat server up after the command's work.

The commands run as a user runs them: ``oac-drake`` in a subprocess (C-level writes and logging
handlers included), in a scratch directory."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from oac_drake.cli import build_parser, main

EXE = str(Path(sys.executable).with_name("oac-drake"))


def _oac(argv, cwd, timeout=900, **kw):
    env = dict(os.environ, PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    return subprocess.run([EXE, *argv], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env, **kw)


def _commands() -> set[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    names = set(sub.choices)
    for name in ("gng", "nim"):
        nested = next(a for a in sub.choices[name]._actions if a.dest.endswith("_action"))
        names |= {f"{name} {n}" for n in nested.choices}
    return names


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Small inputs every command can run on."""
    from oac_drake.memory.ar13 import make_synthetic_ar13

    d = tmp_path_factory.mktemp("streams")
    assert main(["views", "--objects", "box,ball", "--views", "6", "--size", "48", "--out",
                 str(d / "views"), "--quiet"]) == 0
    make_synthetic_ar13(d / "ar13", n_classes=3, size=128, seed=1)
    rng = np.random.default_rng(0)
    np.save(d / "pts.npy", rng.uniform(-0.05, 0.05, (400, 3)) * [1, 0.5, 0.3])
    views = json.loads((d / "views" / "index.json").read_text())
    return d, d / "views" / views["views"][0]["file"], next((d / "ar13").rglob("*.png"))


def _cases(d: Path, img: Path, ar_img: Path) -> dict[str, list[list[str]]]:
    """Each command's argument lists, in order (a later one may read an earlier one's files)."""
    o = str(d / "o")
    return {
        "views": [["views", "--objects", "box", "--views", "2", "--size", "48", "--out",
                   f"{o}/views"]],
        "gng": [["gng", "--views", str(d / "views"), "--e-max", "3000", "--r", "600", "--out",
                 f"{o}/gng"]],
        "gng classify": [["gng", "classify", str(img), "--memory",
                          f"{o}/gng/view_memory.npz", "--out", f"{o}/gngc"]],
        "nim": [["nim", "--dataset", str(d / "ar13"), "--s", "20", "--t", "10",
                 "--patch-size", "32", "--scales", "3", "--out", f"{o}/nim"]],
        "nim classify": [["nim", "classify", str(ar_img), "--memory",
                          f"{o}/nim/nim_memory.npz", "--t", "10", "--out", f"{o}/nimc"]],
        "pose": [["pose", "--experiment", "blobs", "--levels", "1", "--particles", "64",
                  "--out", f"{o}/pose"]],
        "mvbb": [["mvbb", str(d / "pts.npy"), "--out", f"{o}/mvbb"]],
        "grasp-boxes": [["grasp-boxes", "--object", "box", "--out", f"{o}/gb"]],
        "grasps": [["grasps", f"{o}/gb/grasps.json", "--out", f"{o}/grasps"]],
        "primitives": [["primitives", "--scenario", "default", "--repeat", "1", "--out",
                        f"{o}/prim"]],
        "station": [["station", "--no-meshcat", "--out", f"{o}/station"]],
        "birth": [["birth", "--frames", "3", "--max-attempts", "1", "--out", f"{o}/birth"]],
        "run": [["run", "--pipeline", "station", "--out", f"{o}/run"]],
        "bench": [["bench", "primitives", "--quick", "--repeat", "1", "--out", f"{o}/bench"],
                  ["bench", "--list"]],
    }


@pytest.mark.slow
def test_json_dash_gives_only_json_on_stdout_for_every_command(inputs):
    """Every command (the parser's list: a new command without a case here fails), run with
    ``--json -``: standard output parses as one strict JSON document whose ``command`` is the
    command, whatever the command prints as summary or progress (that goes to stderr)."""
    d, img, ar_img = inputs
    cases = _cases(d, img, ar_img)
    assert set(cases) | {"gng classify", "nim classify"} >= _commands(), \
        sorted(_commands() - set(cases))
    for name, runs in cases.items():
        for argv in runs:
            if argv == ["bench", "--list"]:
                continue       # prints names (its data), no report
            r = _oac(argv + ["--json", "-"], d)
            assert r.returncode in (0, 3), (name, r.returncode, r.stderr[-2000:])
            try:
                doc = json.loads(r.stdout, parse_constant=lambda c: 1 / 0)
            except ValueError as e:
                raise AssertionError(f"{name}: stdout is not JSON ({e}): {r.stdout[:600]!r}")
            if name == "bench":
                assert doc["benchmark"] == "primitives"
                assert (d / "o" / "bench" / "primitives.json").is_file()   # --out
            else:
                assert doc["command"] == name, (name, doc.get("command"))


@pytest.mark.slow
def test_quiet_prints_nothing_not_even_drake_log_lines(inputs, tmp_path):
    """--quiet: empty stdout and no Drake INFO line on stderr, on commands that start a
    Meshcat server (mvbb --html, primitives with its HTML page, birth)."""
    d, _, _ = inputs
    for argv in (["mvbb", str(d / "pts.npy"), "--html", str(tmp_path / "m.html")],
                 ["primitives", "--scenario", "default", "--repeat", "1"],
                 ["birth", "--frames", "2", "--max-attempts", "1"]):
        r = _oac(argv + ["--out", str(tmp_path / argv[0]), "--quiet"], tmp_path)
        assert r.returncode in (0, 3), (argv, r.stderr[-2000:])
        assert r.stdout == "", (argv, r.stdout[:500])
        assert "INFO:drake" not in r.stderr and "Meshcat listening" not in r.stderr, \
            (argv, r.stderr[-800:])
        bad = [ln for ln in r.stderr.splitlines() if ln.strip()
               and "did not achieve its goal" not in ln]
        assert bad == [], (argv, bad[:5])
    # without --quiet the same line is there (so the check above can fail)
    r = _oac(["mvbb", str(d / "pts.npy"), "--html", str(tmp_path / "m.html"), "--out",
              str(tmp_path / "mv")], tmp_path)
    assert "Meshcat listening" in r.stderr


@pytest.mark.slow
def test_progress_goes_to_stderr_and_the_summary_to_stdout(tmp_path):
    """The station episode's progress (the supervisor's decisions, the progress line) is on
    stderr; stdout holds the summary only. With --json - the summary moves to stderr too."""
    r = _oac(["station", "--no-meshcat", "--out", str(tmp_path / "s")], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "attempt 0" in r.stderr and "station [" in r.stderr     # decisions + progress line
    assert "attempt 0" not in r.stdout and "station [" not in r.stdout
    assert "lifted" in r.stdout and "outcome" in r.stdout
    r = _oac(["station", "--no-meshcat", "--out", str(tmp_path / "s"), "--json", "-"],
             tmp_path)
    assert json.loads(r.stdout)["command"] == "station"
    assert "outcome" in r.stderr


def test_json_dash_in_process_keeps_stdout_for_the_report(tmp_path, capsys):
    """In-process too (cli.main): a command that prints its summary with print() (mvbb) has
    only the JSON on stdout with --json -, and its summary on stderr."""
    pts = tmp_path / "p.npy"
    np.save(pts, np.random.default_rng(1).uniform(-0.05, 0.05, (300, 3)))
    assert main(["mvbb", str(pts), "--out", str(tmp_path / "o"), "--json", "-"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["command"] == "mvbb"
    assert "leaf boxes" in cap.err
    assert main(["mvbb", str(pts), "--out", str(tmp_path / "o")]) == 0
    cap = capsys.readouterr()
    assert "leaf boxes" in cap.out and cap.err == ""
    assert sys.stdout is not None and main(["mvbb", str(pts), "--out", str(tmp_path / "o"),
                                            "--quiet"]) == 0
    assert capsys.readouterr().out == ""


def test_bench_has_out(tmp_path):
    """`oac-drake bench NAME --out DIR` writes DIR/NAME.json (README: every command takes
    --out); the default is out/bench."""
    import argparse

    from oac_drake.benchmarks._common import add_bench_arguments

    ap = argparse.ArgumentParser()
    add_bench_arguments(ap)
    assert ap.parse_args([]).out == str(Path("out") / "bench")
    assert ap.parse_args(["--out", "x"]).out == "x"


@pytest.mark.slow
def test_serve_keeps_meshcat_up_until_ctrl_c(tmp_path):
    """--serve: after the command's work (its JSON written) the Meshcat URL is printed and the
    server still answers HTTP; Ctrl-C (SIGINT) ends the command with exit code 0."""
    pts = tmp_path / "p.npy"
    np.save(pts, np.random.default_rng(1).uniform(-0.05, 0.05, (300, 3)))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([EXE, "mvbb", str(pts), "--serve", "--out", str(tmp_path / "o"),
                             "--json", str(tmp_path / "r.json")], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        t0 = time.monotonic()
        while url is None and time.monotonic() - t0 < 300:
            line = proc.stderr.readline()
            if not line:
                break
            if "serving Meshcat at" in line:
                url = line.split("serving Meshcat at", 1)[1].split()[0].rstrip(",")
        assert url, "no 'serving Meshcat at URL' line"
        assert json.loads((tmp_path / "r.json").read_text())["command"] == "mvbb"
        time.sleep(1.0)
        assert proc.poll() is None, "the command exited instead of serving"
        with urllib.request.urlopen(url, timeout=30) as resp:
            assert resp.status == 200 and b"<html" in resp.read(4000).lower()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_help_texts_show_no_rest_markup(capsys):
    """`--help` of every command and benchmark reads as plain text: no ``literal`` double
    backticks and no :func:/:mod:/:class: roles from the docstrings it is made of."""
    import argparse
    import re

    from oac_drake.cli import available_benchmarks

    markup = re.compile(r"``|:(func|mod|class|meth|data|attr):`")

    def walk(p, name):
        yield name, p
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for n, sp in a.choices.items():
                    yield from walk(sp, f"{name} {n}")

    bad = [n for n, p in walk(build_parser(), "oac-drake") if markup.search(p.format_help())]
    for b in available_benchmarks():
        assert main(["bench", b, "--help"]) == 0
        if markup.search(capsys.readouterr().out):
            bad.append(f"bench {b}")
    assert bad == [], bad
