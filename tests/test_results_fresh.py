"""Results that cannot go stale (issue 23): every committed result records the hash of each
source it depends on, and `oac-drake bench --check` fails when one changed since the run.

``test_committed_results_are_fresh`` is the CI gate: it fails on any committed result whose
modules, models or scenarios changed since it was run (or that records no hashes). Re-run such a
benchmark with its recorded command (``provenance.command``, with ``--publish``) and commit the
new result (then ``oac-drake bench --tables``)."""

from __future__ import annotations

import json
from pathlib import Path

from oac_drake.benchmarks import _sources

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def _fresh_result(tmp_path, name="pose"):
    """A result of benchmark ``name`` written through the provenance code now."""
    import argparse

    from oac_drake.benchmarks._common import Run, add_bench_arguments

    ap = argparse.ArgumentParser()
    add_bench_arguments(ap)
    out = tmp_path / "fresh" / f"{name}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    Run(name, [], ap.parse_args(["--json", str(out)])).finish({"x": 1}, seeds=[1000])
    return out


def test_bench_check_fails_on_a_stale_result_and_passes_on_a_fresh_one(tmp_path, capsys):
    """A result written now passes `bench --check`; a copy with one dependency's hash altered,
    one without hashes and one missing a source it now has each fail it, naming the file and
    the source."""
    from oac_drake.cli import main

    fresh = _fresh_result(tmp_path)
    rec = json.loads(fresh.read_text())["provenance"]["sources"]
    assert "oac_drake/pose/model.py" in rec and "oac_drake/benchmarks/pose.py" in rec
    assert rec == _sources.benchmark_sources("pose")
    assert main(["bench", "--check", "--results", str(fresh.parent)]) == 0
    assert "fresh" in capsys.readouterr().out

    def variant(tag, edit):
        d = tmp_path / tag
        d.mkdir()
        r = json.loads(fresh.read_text())
        edit(r["provenance"])
        (d / "pose.json").write_text(json.dumps(r))
        rc = main(["bench", "--check", "--results", str(d)])
        return rc, capsys.readouterr().out

    def alter(p):
        p["sources"]["oac_drake/pose/model.py"] = "0" * 64

    rc, out = variant("altered", alter)
    assert rc == 1 and "stale:" in out and "pose.json" in out
    assert "oac_drake/pose/model.py: changed" in out
    rc, out = variant("nohashes", lambda p: p.pop("sources"))
    assert rc == 1 and "records no source hashes" in out
    rc, out = variant("missing", lambda p: p["sources"].pop("oac_drake/pose/model.py"))
    assert rc == 1 and "oac_drake/pose/model.py: a source now" in out
    rc, out = variant("extra", lambda p: p["sources"].update({"oac_drake/gone.py": "1" * 64}))
    assert rc == 1 and "oac_drake/gone.py: no longer a source" in out


def test_sources_follow_the_import_graph_and_the_data_the_modules_locate():
    """A benchmark's sources are its modules by the import graph (imports inside functions, a
    kernel named by string, plug-ins named by a pattern) and the models/scenarios they locate;
    modules it never imports are not among them."""
    mvbb = _sources.benchmark_modules("mvbb")
    assert {"oac_drake.grasping.mvbb", "oac_drake.grasping.fit_split",
            "oac_drake.grasping._kernels",        # optional_module("...") by string
            "oac_drake.benchmarks._common", "oac_drake", "oac_drake.grasping"} <= set(mvbb)
    assert "oac_drake.pose.model" not in mvbb and "oac_drake.memory.gng" not in mvbb
    speed = _sources.benchmark_modules("speed")
    assert {"oac_drake.benchmarks._speed_meshes",
            "oac_drake.benchmarks._speed_station"} <= set(speed)   # "..._speed_*" plug-ins
    pose = _sources.benchmark_sources("pose")
    assert not any(k.startswith("oac_drake/models/") for k in pose)   # synthetic scenes
    assert "oac_drake/scenarios/default.yaml" in pose       # _common.jittered_scenario
    birth = _sources.benchmark_sources("birth")
    assert {"oac_drake/models/objects/", "oac_drake/models/arm/",
            "oac_drake/models/pg70/"} <= set(birth)
    # a folder digest changes with any file in the folder
    objs = _sources.package_root() / "models" / "objects"
    d0 = _sources.data_sources({"models/objects/"})
    assert set(d0) == {"oac_drake/models/objects/"} and len(d0["oac_drake/models/objects/"]) == 64
    assert _sources.sources_digest(birth) != _sources.sources_digest(pose)
    assert sorted(objs.glob("*.obj"))


def test_stale_reasons_compare_recorded_and_current_sources():
    """Changed, removed and new sources are each reported; equal mappings are fresh."""
    now = {"oac_drake/a.py": "1", "oac_drake/models/x/": "2"}
    assert _sources.stale_reasons({"provenance": {"sources": dict(now)}}, "x", now) == []
    r = _sources.stale_reasons({"provenance": {"sources": {"oac_drake/a.py": "9",
                                                           "oac_drake/b.py": "3"}}}, "x", now)
    assert r == ["oac_drake/a.py: changed", "oac_drake/b.py: no longer a source (removed or no "
                 "longer imported)", "oac_drake/models/x/: a source now, not when the result "
                 "was made"]


def test_committed_results_are_fresh():
    """CI gate: no committed result's sources changed since it was run (`oac-drake bench
    --check`), and every generated docs block has its result. Fails after a change to a module,
    model or scenario a result depends on until that benchmark is re-run with --publish (see
    the module docstring)."""
    from oac_drake.benchmarks._tables import missing_results

    stale = _sources.stale_results(RESULTS)
    for page, name in missing_results(ROOT / "docs", RESULTS):
        stale[f"{name}.json"] = [f"not published (a block in docs/{page} needs it)"]
    assert stale == {}, "stale results (re-run them: `oac-drake bench --check` lists why): " + \
        ", ".join(f"{k} ({v[0]}{' ...' if len(v) > 1 else ''})" for k, v in stale.items())
