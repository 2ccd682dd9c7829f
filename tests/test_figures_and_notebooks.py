"""Plots that work in notebooks: library figure functions return Figure objects without ever
calling matplotlib.use, and notebooks 01-06 are committed executed (figures included) without
switching the backend."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure

ROOT = Path(__file__).resolve().parents[1]
#: files allowed to switch the backend: none
ELSEWHERE: set[str] = set()


def test_library_code_never_switches_the_backend():
    offenders = []
    for p in sorted((ROOT / "oac_drake").rglob("*.py")):
        rel = p.relative_to(ROOT).as_posix()
        if rel in ELSEWHERE:
            continue
        if re.search(r"matplotlib\.use\(|plt\.switch_backend\(", p.read_text()):
            offenders.append(rel)
    assert offenders == []


@pytest.fixture
def no_backend_switch(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("matplotlib.use called by library code")
    monkeypatch.setattr(matplotlib, "use", refuse)
    import matplotlib.pyplot as plt
    monkeypatch.setattr(plt, "switch_backend", refuse)


def test_figure_functions_return_figures(no_backend_switch, tmp_path):
    from oac_drake.grasping.mvbb_plot import decomposition_figure
    from oac_drake.perception.figures import overview_figure
    from oac_drake.perception.stereo import extract_primitives_3d
    from oac_drake.perception.synthetic import box_polygons, render_polygons, stereo_head

    rng = np.random.default_rng(0)
    fig = decomposition_figure({"slab": rng.uniform(-1, 1, (300, 3)) * [0.1, 0.05, 0.01]},
                               gains=(0.9,), path=tmp_path / "d.png")
    assert isinstance(fig, Figure) and (tmp_path / "d.png").stat().st_size > 1000
    st = stereo_head()
    polys = box_polygons((0, 0, 0.04), (0.08, 0.06, 0.08), 0.3)
    cols = [(200, 60, 60), (150, 50, 50), (180, 70, 70), (120, 40, 40), (210, 90, 90),
            (160, 60, 60)]
    L_img, R_img = render_polygons(st.left, polys, cols), render_polygons(st.right, polys, cols)
    L, _, P = extract_primitives_3d(L_img, R_img, st)
    fig = overview_figure(L_img, L, P, st, np.zeros(len(P)))
    assert isinstance(fig, Figure) and len(fig.axes) == 4


@pytest.mark.parametrize("name", ["00_oac_diagram", "01_station", "02_primitives", "03_mvbb",
                                  "04_gng", "05_pose", "06_nim", "07_birth"])
def test_notebooks_are_committed_executed_with_figures(name):
    import nbformat

    nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.get("execution_count") for c in code if c.source.strip()), "not executed"
    outputs = [o for c in code for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs), "no figure stored"
    src = "\n".join(c.source for c in code)
    assert "matplotlib.use(" not in src and "%matplotlib inline" in src
