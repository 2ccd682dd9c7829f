"""The project's structure: the layers of docs/architecture.md hold (imports only run downward,
no cycles, no pydrake in the cores or the cognition layer), checked by import-linter with the
contracts in pyproject.toml."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT), "--config", str(root / "pyproject.toml"), "--no-cache"],
                          cwd=root, capture_output=True, text=True,
                          env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"})


def test_the_layer_contracts_hold():
    r = _lint(REPO)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "3 kept, 0 broken" in r.stdout


def test_an_import_that_runs_back_up_breaks_the_contract(tmp_path):
    """The same contracts on a copy of the package in which the cognition layer imports a
    system (a lower layer importing a higher one): lint-imports fails and names it."""
    shutil.copytree(REPO / "oac_drake", tmp_path / "oac_drake",
                    ignore=shutil.ignore_patterns("__pycache__", "models", "*.npz"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    rec = tmp_path / "oac_drake" / "cognition" / "records.py"
    rec.write_text(rec.read_text() + "\n\ndef _up():\n    from oac_drake.systems import "
                                     "mode_machine  # noqa: F401\n")
    r = _lint(tmp_path)
    assert r.returncode != 0
    assert "oac_drake.cognition.records -> oac_drake.systems.mode_machine" in r.stdout
