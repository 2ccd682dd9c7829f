"""Where the package's own data lives: models, scenarios and benchmarks.

Everything is found through :mod:`importlib.resources` relative to the installed ``oac_drake``
package, so a plain ``pip install .`` or a wheel works from any directory (nothing is looked up
relative to a source checkout).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def package_dir() -> Path:
    """The installed ``oac_drake`` package directory (a real directory: Drake reads its files)."""
    return Path(str(files("oac_drake")))


def models_dir() -> Path:
    """``oac_drake/models``: every SDF/OBJ/PLY the project uses."""
    return package_dir() / "models"


def scenarios_dir() -> Path:
    """``oac_drake/scenarios``: the built-in scenario YAML files."""
    return package_dir() / "scenarios"


def model_path(*parts: str) -> Path:
    """A file under ``models/``, e.g. ``model_path("pg70", "pg70.sdf")``."""
    return models_dir().joinpath(*parts)


def scenario_path(name: str) -> Path:
    """The built-in scenario ``name`` (``default`` → ``scenarios/default.yaml``)."""
    return scenarios_dir() / f"{name}.yaml"
