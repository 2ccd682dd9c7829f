"""`oac-drake primitives` and `oac-drake bench primitives` on the default scenario."""

import json

import pytest

from oac_drake.cli import main

KEYS = ["num_primitives_2d_left", "num_primitives_3d", "seconds_per_frame",
        "median_position_error_m", "p90_position_error_m", "fraction_within_5mm",
        "median_orientation_error_deg"]


def test_primitives_command_writes_outputs_and_accurate_json(tmp_path, repo_root, capsys):
    out = tmp_path / "out"
    js = tmp_path / "r.json"
    rc = main(["primitives", "--scenario", "default",
               "--out", str(out), "--json", str(js), "--repeat", "1"])
    assert rc == 0
    r = json.loads(js.read_text())
    for k in KEYS:
        assert k in r
    assert r["num_primitives_2d_left"] > 200 and r["num_primitives_3d"] > 80
    # accuracy against the simulator's meshes (goals of the issue: <= 3 mm median, >= 90 %)
    assert r["median_position_error_m"] < 0.003
    assert r["fraction_within_5mm"] > 0.9
    assert r["median_orientation_error_deg"] < 15
    for f in ("primitives_2d_left.png", "primitives_2d_right.png", "primitives_3d_W.ply",
              "primitives_3d_W_segments.ply", "primitives_3d_W.npz", "primitives_3d.html"):
        assert (out / f).stat().st_size > 1000
    ply = (out / "primitives_3d_W_segments.ply").read_text().splitlines()
    assert f"element edge {r['num_primitives_3d']}" in ply
    from oac_drake.perception.io import load_primitives_ply
    assert len(load_primitives_ply(out / "primitives_3d_W.ply")) == r["num_primitives_3d"]
    assert "3D primitives" in capsys.readouterr().out


def test_primitives_command_bad_scenario(tmp_path, capsys):
    rc = main(["primitives", "--scenario", str(tmp_path / "missing.yaml"), "--out", str(tmp_path)])
    assert rc == 1
    assert "error" in capsys.readouterr().err


def test_bench_quick(tmp_path):
    """bench primitives on one jittered default scene (evaluation seed): most 3D primitives lie
    within 5 mm of a true crease or silhouette, the median error to the surface is under 3 mm,
    and the report says which scene, seed and commit it came from."""
    js = tmp_path / "b.json"
    assert main(["bench", "primitives", "--quick", "--repeat", "1", "--json", str(js)]) == 0
    r = json.loads(js.read_text())
    a = r["summary"]["default"]
    assert r["results"][0]["num_primitives_3d"] > 50
    assert a["fraction_within_5mm_of_true_edge"] >= 0.6
    assert a["median_position_error_m"] <= 0.003 and a["fraction_within_5mm"] >= 0.85
    assert a["median_true_edge_orientation_error_deg"] <= 20.0
    assert "seed:" in r["results"][0]["scene_yaml"] and r["provenance"]["base_seed"] == 1000
    assert r["provenance"]["git"]["commit"]
