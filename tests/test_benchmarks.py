"""The benchmarks a reviewer can rerun: evaluation seeds, provenance, the committed results in
benchmarks/results/, the docs tables generated from them, and per-benchmark bookkeeping."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from oac_drake.benchmarks import _tables
from oac_drake.benchmarks._common import (DEVELOPMENT_SEED, EVALUATION_SEED, Run,
                                          add_bench_arguments, repo_root)
from oac_drake.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
#: the benchmarks this repository publishes results for (speed and lifecycle: other owners)
PUBLISHED = ("reflex", "birth", "station", "primitives", "mvbb", "gng", "nim", "pose", "pose6d",
             "sweep_speedup", "recognition", "physics")
#: published benchmarks whose evaluation seed 1000 was retired (its failures were looked at
#: for a change), with the new evaluation seed they are published on and where docs say why
RETIRED_TO = {"reflex": 1020}     # docs/birth.md, "Measured": the thin-extent rule


def _args(argv):
    ap = argparse.ArgumentParser()
    add_bench_arguments(ap)
    return ap.parse_args(argv)


def test_default_seed_is_the_evaluation_seed():
    """Every benchmark's --seed defaults to the evaluation seed, not the development seed."""
    import importlib

    from oac_drake.cli import available_benchmarks

    assert EVALUATION_SEED != DEVELOPMENT_SEED
    for name in set(available_benchmarks()) & set(PUBLISHED):
        mod = importlib.import_module(f"oac_drake.benchmarks.{name}")
        src = Path(mod.__file__).read_text()
        assert "add_bench_arguments(ap" in src, name
        assert not re.search(r'"--seed", type=int, default=0', src), name
    assert _args([]).seed == EVALUATION_SEED


def test_provenance_records_commit_machine_command_and_seeds(tmp_path):
    """A report carries the checkout's commit, the machine (cores, CPU model from
    /proc/cpuinfo, load), the command line, the seeds and the worker count."""
    args = _args(["--json", str(tmp_path / "r.json"), "--workers", "2", "--seed", "7"])
    run = Run("demo", ["--seed", "7", "--workers", "2"], args)
    rep = run.finish({"x": 1}, seeds=[[7, 0], [7, 1]])
    p = json.loads((tmp_path / "r.json").read_text())["provenance"]
    assert p == json.loads(json.dumps(rep["provenance"]))
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip()
    assert p["git"]["commit"] == head and isinstance(p["git"]["dirty"], bool)
    assert p["machine"]["cores"] == os.cpu_count()
    cpu = [ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
           if ln.lower().startswith("model name")][0]
    assert p["machine"]["cpu_model"] == cpu and len(p["machine"]["load_average_start"]) == 3
    assert p["command"] == "oac-drake bench demo --seed 7 --workers 2"
    assert p["seeds"] == [[7, 0], [7, 1]] and p["base_seed"] == 7 and p["workers"] == 2
    assert p["evaluation_seed"] is True and p["quick"] is False


def test_only_code_changes_make_a_run_dirty():
    """Uncommitted changes to docs/, README.md or benchmarks/results/ do not mark a run dirty;
    any other changed path does (git's porcelain lines keep their leading blank)."""
    from oac_drake.benchmarks._common import changes_code

    assert not changes_code(" M docs/nim.md\n M README.md\nM  benchmarks/results/nim.json\n")
    assert changes_code(" M docs/nim.md\n M oac_drake/benchmarks/nim.py\n")
    assert changes_code(" M pyproject.toml\n")
    assert changes_code("R  docs/a.md -> oac_drake/a.py\n")
    assert not changes_code("")


def test_publish_refuses_a_quick_run():
    """A --quick (development) run cannot be published as the benchmark's result."""
    with pytest.raises(InputError, match="quick"):
        Run("demo", ["--quick", "--publish"], _args(["--quick", "--publish"]))
    assert repo_root() == ROOT


def test_tables_generator_rewrites_stale_blocks(tmp_path, monkeypatch):
    """A docs block is replaced by markdown(result[, part]) of the benchmark module plus the
    provenance line; --check reports stale pages without writing; text outside blocks is
    kept."""
    import sys
    import types

    mod = types.ModuleType("oac_drake.benchmarks.fakebench")
    mod.markdown = lambda result, part=None: f"| v |\n|---|\n| {result['v']}{part or ''} |"
    monkeypatch.setitem(sys.modules, "oac_drake.benchmarks.fakebench", mod)
    res = tmp_path / "results"
    res.mkdir()
    (res / "fakebench.json").write_text(json.dumps({"v": 42, "provenance": {
        "benchmark": "fakebench", "command": "oac-drake bench fakebench", "base_seed": 1000,
        "workers": 2, "git": {"commit": "abcdef1234567", "dirty": False},
        "date_start": "2026-12-15T10:00:00", "machine": {"cores": 2, "cpu_model": "X",
                                                         "load_average_start": [1.5, 1, 1]},
        "wall_seconds": 12.0}}))
    docs = tmp_path / "docs"
    docs.mkdir()
    page = docs / "p.md"
    page.write_text("intro\n<!-- bench:fakebench -->\nold typed table\n<!-- /bench -->\n"
                    "middle\n<!-- bench:fakebench/x -->\n<!-- /bench -->\nend\n")
    assert _tables.update_docs(docs, res, check=True) == [page]
    assert "old typed table" in page.read_text()
    _tables.update_docs(docs, res)
    text = page.read_text()
    assert "old typed table" not in text and "| 42 |" in text and "| 42x |" in text
    assert text.startswith("intro\n") and "\nmiddle\n" in text and text.endswith("end\n")
    assert "commit abcdef1234, 2026-12-15, 2 × X, load 1.5" in text
    assert _tables.update_docs(docs, res, check=True) == []
    # a block whose result is not published says so, and `bench --check` lists it
    assert _tables.missing_results(docs, res) == []
    (res / "fakebench.json").unlink()
    _tables.update_docs(docs, res)
    assert _tables.MISSING in page.read_text() and "| 42 |" not in page.read_text()
    assert _tables.missing_results(docs, res) == [("p.md", "fakebench")] * 2


def test_committed_results_are_full_evaluation_runs_with_provenance():
    """benchmarks/results/NAME.json exists for every published benchmark, and every result
    there (lifecycle, household and speed too) is from a committed tree (no uncommitted
    changes), on an evaluation seed (the published benchmarks: the evaluation seed 1000, or the
    new evaluation seed of RETIRED_TO where 1000 was retired), not a --quick run. (Whether its sources changed since: tests/test_results_fresh.py.)"""
    for name in PUBLISHED:
        assert (RESULTS / f"{name}.json").is_file(), f"no published result for {name}"
    for path in sorted(RESULTS.glob("*.json")):
        name = path.stem
        p = json.loads(path.read_text())["provenance"]
        assert p["benchmark"] == name
        assert re.fullmatch(r"[0-9a-f]{40}", p["git"]["commit"]), name
        assert p["git"]["dirty"] is False, name
        assert p["base_seed"] != DEVELOPMENT_SEED and p["quick"] is False, name
        if name in PUBLISHED:
            assert p["base_seed"] == RETIRED_TO.get(name, EVALUATION_SEED), name
            assert p["base_seed"] >= EVALUATION_SEED, name
        assert p["machine"]["cores"] >= 1 and p["machine"]["cpu_model"], name
        assert p["command"].startswith(f"oac-drake bench {name}"), name


def test_docs_tables_equal_what_the_generator_makes_of_the_committed_results():
    """Every generated block in docs/*.md is exactly what `oac-drake bench --tables` makes
    from benchmarks/results/ (nobody typed or edited a number), and every published benchmark
    has at least one table in the docs."""
    stale = _tables.update_docs(ROOT / "docs", RESULTS, check=True)
    assert stale == [], f"run `oac-drake bench --tables`: stale {stale}"
    text = "\n".join(p.read_text() for p in (ROOT / "docs").glob("*.md"))
    for name in PUBLISHED:
        assert f"<!-- bench:{name}" in text, name


def test_bench_tables_cli_check():
    """`oac-drake bench --tables --check` exits 0 on the committed tree."""
    from oac_drake.cli import main

    assert main(["bench", "--tables", "--check"]) == 0


def test_benchmark_list_hides_helper_modules(capsys):
    """bench --list shows benchmarks, not the helper modules _common and _tables."""
    from oac_drake.cli import main

    assert main(["bench", "--list"]) == 0
    names = capsys.readouterr().out.split()
    assert set(PUBLISHED) <= set(names) and not any(n.startswith("_") for n in names)


# ---------------------------------------------------------------------------------------------
# per-benchmark bookkeeping
# ---------------------------------------------------------------------------------------------

def test_reflex_scenes_come_from_seed_and_episode():
    """Episode k's scene is a function of (seed, k) alone: the same for any order or worker
    count, different across episodes, and the evaluation scenes are not the development ones."""
    from oac_drake.benchmarks.reflex import SIMPLE_OBJECTS, scene_text
    from oac_drake.sweep import task_rng

    def scene(seed, k, kind="clutter"):
        return scene_text(kind, k, task_rng(seed, k), SIMPLE_OBJECTS)

    assert scene(1000, 3) == scene(1000, 3)
    assert len({scene(1000, k) for k in range(6)}) == 6
    assert not {scene(1000, k) for k in range(6)} & {scene(0, k) for k in range(6)}
    import yaml

    a = yaml.safe_load(scene(1000, 0, "simple"))
    (o,) = a["objects"]
    assert o["model"] == "plate" and abs(o["position"][0]) <= 0.04 + 1e-9


def test_reflex_summary_separates_judged_from_truly_lifted():
    """The truly-lifted rate (ground truth) is what is compared with the paper; an episode
    judged a success that lifted nothing counts against it."""
    from oac_drake.benchmarks.reflex import episode_identity, summarise

    rows = [dict(scene="clutter", episode=k, success=s, truly_lifted=t, attempts=2,
                 successes=int(s), seconds=1.0 + k)
            for k, (s, t) in enumerate([(True, True), (True, False), (False, False),
                                        (True, True)])]
    r = summarise(rows)["clutter"]
    assert r["success_rate"] == 0.75 and r["truly_lifted_rate"] == 0.5
    assert r["judged_but_not_lifted"] == 1 and r["per_attempt_success"] == 3 / 8
    assert r["paper"] == 0.25
    assert "seconds" not in episode_identity(rows[0]) and "success" in episode_identity(rows[0])


def test_birth_pools_rates_weighted_by_their_counts():
    """Pooled α is the entered-count-weighted mean over born objects (not a plain mean), and
    objects not born do not count."""
    from oac_drake.benchmarks.birth import pooled_rates

    rows = [dict(born=True, alpha=0.2, beta=0.5, gamma=0.1,
                 rate_counts=dict(entered=10, tests_correct=10, tests_erroneous=10)),
            dict(born=True, alpha=0.8, beta=1.0, gamma=0.4,
                 rate_counts=dict(entered=30, tests_correct=10, tests_erroneous=30)),
            dict(born=False, alpha=0.0, beta=0.0, gamma=0.0,
                 rate_counts=dict(entered=1000, tests_correct=1000, tests_erroneous=1000))]
    p = pooled_rates(rows)
    assert p["alpha"] == pytest.approx((0.2 * 10 + 0.8 * 30) / 40)
    assert p["beta"] == pytest.approx(0.75) and p["gamma"] == pytest.approx(0.325)


def test_pose_runs_never_use_the_development_scenes():
    """Pose run j of seed 1000 uses a scene seed derived from (1000, j), none of the development
    scene seeds 0-4; the scene is reproducible."""
    from oac_drake.benchmarks.pose import make_scene, run_seed

    seeds = [run_seed(EVALUATION_SEED, j) for j in range(5)]
    assert len(set(seeds)) == 5 and not set(seeds) & set(range(5))
    a, b = make_scene("hook", seeds[0]), make_scene("hook", seeds[0])
    assert np.array_equal(a.noisy.positions, b.noisy.positions)


@pytest.mark.slow
def test_reflex_episodes_are_identical_on_one_and_two_workers(tmp_path):
    """bench reflex gives the same per-episode results (all but timings) in-process and on a
    2-worker local cluster (two simple-plane episodes)."""
    from oac_drake.benchmarks import reflex

    out = {}
    for w in (1, 2):
        js = tmp_path / f"w{w}.json"
        assert reflex.main(["--scenes", "simple", "--episodes", "2", "--workers", str(w),
                            "--quiet", "--json", str(js)]) == 0
        out[w] = json.loads(js.read_text())
    runs = {w: [reflex.episode_identity(r) for r in out[w]["scenes"]["simple"]["runs"]]
            for w in out}
    assert runs[1] == runs[2] and len(runs[1]) == 2
    assert out[2]["provenance"]["sweeps"][0]["engine"] == "dask-local"
    assert out[1]["provenance"]["sweeps"][0]["engine"] == "in-process"
