"""Optional dependencies: a light default install, and messages that name the real cause when
Open3D (the ``baseline`` extra) is missing or installed but unable to load."""

from __future__ import annotations

import builtins
import importlib

import numpy as np
import pytest

from oac_drake.errors import InputError


def _broken_open3d(monkeypatch, exc):
    real = builtins.__import__

    def fake(name, *a, **k):
        if name == "open3d" or name.startswith("open3d."):
            raise exc
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    real_import_module = importlib.import_module
    monkeypatch.setattr(importlib, "import_module",
                        lambda n, *a: (_ for _ in ()).throw(exc) if n == "open3d"
                        else real_import_module(n, *a))


def _baseline_call():
    from oac_drake.registration import labelled_fpfh_ransac_icp

    rng = np.random.default_rng(0)
    P = rng.normal(size=(20, 3))
    return labelled_fpfh_ransac_icp(P, np.zeros(20, int), P, np.zeros(20, int), voxel=0.1)


def test_installed_open3d_missing_libusb_names_the_system_package(monkeypatch):
    """Open3D installed but its wheel cannot load libusb-1.0 (a bare Debian): the message says
    so and gives `apt-get install libusb-1.0-0`, not "pip install open3d"."""
    import importlib.util

    if importlib.util.find_spec("open3d") is None:
        monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: object())
    _broken_open3d(monkeypatch, ImportError(
        "libusb-1.0.so.0: cannot open shared object file: No such file or directory"))
    with pytest.raises(InputError) as e:
        _baseline_call()
    msg = str(e.value)
    assert "libusb-1.0.so.0" in msg and "apt-get install libusb-1.0-0" in msg, msg
    assert "pip install" not in msg, msg


def test_open3d_not_installed_says_which_extra(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda n, *a: None if n == "open3d" else real(n, *a))
    _broken_open3d(monkeypatch, ModuleNotFoundError("No module named 'open3d'"))
    with pytest.raises(InputError, match=r"not installed: pip install 'oac-drake\[baseline\]'"):
        _baseline_call()


def test_system_package_hint():
    from oac_drake.optional import system_package_hint

    assert system_package_hint("libusb-1.0.so.0: cannot open shared object file") == \
        ("libusb-1.0.so.0", "libusb-1.0-0")
    assert system_package_hint("libGL.so.1: cannot open") == ("libGL.so.1", "libgl1")
    assert system_package_hint("undefined symbol: foo") == (None, None)


def test_default_install_needs_no_open3d():
    """The main job's dependencies (pyproject [project] dependencies) do not include Open3D;
    it is the `baseline` extra, and `dev` holds test tools only."""
    import tomllib
    from pathlib import Path

    meta = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    names = lambda reqs: {r.split(">")[0].split("=")[0].split("[")[0].strip().lower()
                          for r in reqs}
    assert "open3d" not in names(meta["dependencies"])
    extras = meta["optional-dependencies"]
    assert names(extras["baseline"]) == {"open3d"}
    assert "open3d" not in names(extras["dev"]) and "jupyterlab" not in names(extras["dev"])
    assert {"pytest", "pytest-timeout", "hypothesis"} <= names(extras["dev"])
