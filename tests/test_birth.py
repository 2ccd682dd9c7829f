"""End-to-end birth episode through the OAC diagram (small: an EGA attempt budget of 2, 9 frames)
and the bad situations (nothing on the table)."""

import json

import numpy as np

BLOCK = """seed: 0
objects:
  - {name: block, model: block, position: [0.0, 0.0, 0.0], rpy_deg: [0, 0, 20]}
"""


def test_birth_cli_block_episode(tmp_path):
    from oac_drake.cli import main

    scen = tmp_path / "block.yaml"
    scen.write_text(BLOCK)
    out = tmp_path / "out"
    rc = main(["birth", "--scenario", str(scen), "--out", str(out), "--json",
               str(tmp_path / "b.json"), "--frames", "9", "--max-attempts", "2", "--no-meshcat",
               "--quiet"])
    assert rc == 0
    d = json.loads((tmp_path / "b.json").read_text())
    for k in ("born", "attempts", "successful_ega_type", "reduction_table",
              "model_num_primitives", "model_within_5mm_fraction", "coverage", "alpha", "beta",
              "gamma", "wall_seconds"):
        assert k in d
    # the reflex grasps the block (a top-down wide grasp), the model is born from 9 frames
    assert d["born"] is True, d["outcome"]
    assert d["successful_ega_type"] == 4
    assert d["frames_used"] == 9 and d["model_num_primitives"] > 0
    assert d["model_within_5mm_fraction"] >= 0.8
    assert d["attempts"][-1]["success"] and d["attempts"][-1]["final_width"] > 0.04
    rows = d["reduction_table"]
    # every reduction removes; the one gain row (fitted wide grasps) only adds
    assert all((r["remaining"] >= r["initial"]) if r["stage"].endswith("(added)")
               else (r["remaining"] <= r["initial"]) for r in rows)
    assert rows[0]["initial"] > rows[-1]["remaining"] > 0
    for f in ("model.ply", "egas.png", "accumulation.png", "model.png", "reduction_table.txt",
              "attempts.json", "birth.json"):
        assert (out / f).is_file(), f


def test_birth_on_an_empty_table_ends_cleanly():
    """Nothing to grasp: the task sequencer relaxes the reductions, looks again, and within its
    budget ends in 'failed' with the stage it failed at (no primitives), the JSON is strict."""
    from oac_drake.jsonio import dumps
    from oac_drake.oac.episode import birth_summary, run_episode
    from oac_drake.scenario import scenario_from_string
    from oac_drake.oac.config import OacConfig

    run = run_episode(scenario_from_string("seed: 0\nobjects: []\n"),
                      OacConfig().with_(explore__frames=2, explore__max_attempts=2,
                                        explore__max_observations=2), t_max=60.0)
    s = birth_summary(run.result, run.evaluation)
    assert s["born"] is False and s["mode"] == "failed" and s["successful_ega_type"] is None
    assert s["outcome"] and "t_max" not in s["outcome"]
    assert s["model_num_primitives"] == 0
    # it says where it failed; for "no EGA", which reduction removed the last ones
    assert s["stage"] in ("no primitives", "no co-planar pairs", "no EGA after the reductions")
    # two looks (frames), each proposed at every relaxation level of the reductions
    assert len({o.frame.frame_id for o in run.result.observations}) == 2
    assert s["num_observations"] == 6
    if s["stage"] == "no EGA after the reductions":
        assert "removed the last ones" in s["outcome"] and "?" not in s["outcome"]
    json.loads(dumps(s), parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))


def test_birth_command_exits_3_when_nothing_is_born(tmp_path):
    from oac_drake.cli import main

    scen = tmp_path / "empty.yaml"
    scen.write_text("seed: 0\nobjects: []\n")
    assert main(["birth", "--scenario", str(scen), "--out", str(tmp_path / "o"), "--frames", "2",
                 "--max-attempts", "1", "--no-meshcat", "--quiet"]) == 3
