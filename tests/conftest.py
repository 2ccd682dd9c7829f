"""Shared pytest fixtures and helpers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MPLBACKEND", "Agg")

# CI draws the same property-test examples on every run (a failure there is reproducible);
# elsewhere Hypothesis explores new ones
if os.environ.get("CI"):
    from hypothesis import settings as _hyp_settings

    _hyp_settings.register_profile("ci", derandomize=True, print_blob=True)
    _hyp_settings.load_profile("ci")


def run_notebook(name: str, timeout: int = 600) -> None:
    """Execute ``notebooks/<name>`` top to bottom with nbclient; any cell error fails the test."""
    import nbformat
    from nbclient import NotebookClient

    path = REPO_ROOT / "notebooks" / name
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}})
    client.execute()


@pytest.fixture
def notebook_runner():
    return run_notebook


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT
