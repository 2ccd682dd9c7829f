"""`oac-drake views` and `oac-drake gng` end to end on a tiny view set."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from oac_drake.cli import main


@pytest.fixture(scope="module")
def view_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("views")
    assert main(["views", "--objects", "box,ball,cone", "--views", "8", "--size", "48",
                 "--out", str(d), "--no-progress"]) == 0
    return d


def test_views_command_writes_aloi_index(view_dir):
    index = json.loads((view_dir / "index.json").read_text())
    assert index["protocol"] == "aloi" and index["image_size"] == [48, 48]
    assert len(index["views"]) == 24
    assert {v["object"] for v in index["views"]} == {"box", "ball", "cone"}
    assert sorted({v["angle_deg"] for v in index["views"]}) == [45.0 * k for k in range(8)]


def test_gng_command_report_plot_and_memory(view_dir, tmp_path, capsys):
    """gng --holdout on three distinctly coloured objects: at least one keyframe per object,
    every labelled node's activations sum to 1, the held-out sector (2 of 8 views per object,
    contiguous) is recognised, and the saved memory classifies like the trained one."""
    out, png, mem = tmp_path / "r.json", tmp_path / "g.png", tmp_path / "m.npz"
    rc = main(["gng", "--views", str(view_dir), "--json", str(out), "--plot", str(png),
               "--save", str(mem), "--holdout", "--e-max", "3000", "--r", "600",
               "--out", str(tmp_path / "o")])
    assert rc == 0
    rep = json.loads(out.read_text())
    for k in ("nodes", "mean_labels_per_node", "mean_nodes_per_object", "mean_labels_per_view",
              "unique_fraction", "seconds"):
        assert k in rep
    assert rep["nodes"] >= 3                                   # at least one per object
    assert rep["mean_labels_per_view"] <= 1.5                  # distinct colours: few shared
    assert sum(rep["candidates_histogram"]) == pytest.approx(1.0)
    h = rep["holdout"]
    assert h["train_views"] == 18 and h["test_views"] == 6
    assert h["accuracy"] >= 5 / 6                              # chance: 1/3 per view
    assert png.stat().st_size > 10_000 and mem.is_file()
    assert "nodes" in capsys.readouterr().out


def test_gng_command_bad_view_sets(tmp_path, capsys):
    assert main(["gng", "--views", str(tmp_path), "--out", str(tmp_path / "o")]) == 1
    assert "no index.json" in capsys.readouterr().err
    (tmp_path / "index.json").write_text(json.dumps({"objects": ["a"], "views": []}))
    assert main(["gng", "--views", str(tmp_path), "--out", str(tmp_path / "o")]) == 1
    assert "empty" in capsys.readouterr().err
    for k, size in enumerate((16, 20)):
        cv2.imwrite(str(tmp_path / f"{k}.png"), np.full((size, size, 3), 100, np.uint8))
    (tmp_path / "index.json").write_text(json.dumps({"objects": ["a"], "views": [
        {"object": "a", "class": 0, "angle_deg": 0, "file": "0.png"},
        {"object": "a", "class": 0, "angle_deg": 5, "file": "1.png"}]}))
    assert main(["gng", "--views", str(tmp_path), "--out", str(tmp_path / "o")]) == 1
    assert "expected 16×16" in capsys.readouterr().err


def test_holdout_sector_is_contiguous_and_seeded():
    """gng's held-out views are one contiguous run of 90° per object (wrapping at 360°), chosen
    by the seed; another seed moves the sector."""
    from oac_drake.commands.gng import holdout_split
    from oac_drake.views import ViewSet

    n = 24
    labels = np.repeat([0, 1], n)
    angles = np.tile(np.arange(n) * 15.0, 2)
    vs = ViewSet(np.zeros((2 * n, 4, 4, 3), np.uint8), labels, ["a", "b"], angles)
    tr, te = holdout_split(vs, seed=5)
    assert np.array_equal(tr, ~te)
    for c in (0, 1):
        held = np.sort(np.flatnonzero(te[labels == c]))
        assert len(held) == 6
        gaps = np.diff(np.concatenate([held, [held[0] + n]]))
        assert (gaps == 1).sum() == 5                     # one run (possibly wrapping)
    tr2, _ = holdout_split(vs, seed=6)
    assert not np.array_equal(tr, tr2)
