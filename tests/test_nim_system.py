"""GazeController LeafSystem and the ``oac-drake nim`` command (paper B)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oac_drake.errors import InputError
from oac_drake.memory.ar13 import make_synthetic_ar13
from oac_drake.memory.nim_class import NimParams, store
from oac_drake.memory.nim_features import FeatureParams, extract_image_features

SMALL = FeatureParams(patch_size=32, n_scales=3)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("ar13sys")
    ds = make_synthetic_ar13(root, n_classes=4, size=128, seed=5)
    study = [extract_image_features(ds.image(v), SMALL) for v in ds.study]
    mem = store(study, [v.label for v in ds.study], 40, rng=0, params=NimParams())
    return ds, mem


def _drake_image(rgb):
    from pydrake.systems.sensors import ImageRgba8U

    h, w = rgb.shape[:2]
    img = ImageRgba8U(w, h)
    img.mutable_data[:, :, :3] = rgb
    img.mutable_data[:, :, 3] = 255
    return img


@pytest.mark.parametrize("top_down", [True, False])
def test_gaze_controller_saccades(setup, top_down):
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator

    from oac_drake.systems.gaze_controller import GazeController

    ds, mem = setup
    view = next(v for v in ds.test if v.view == 2)
    rgb = ds.image(view)
    sys_ = GazeController(mem, SMALL, top_down=top_down, period=0.2, seed=1,
                          camera_intrinsics=(100.0, 100.0, 64.0, 64.0))
    ctx = sys_.CreateDefaultContext()
    sys_.get_input_port(0).FixValue(ctx, AbstractValue.Make(_drake_image(rgb)))
    sim = Simulator(sys_, ctx)
    sim.Initialize()                                    # first saccade at initialisation
    gs = sys_.GetOutputPort("gaze_state").Eval(ctx)
    assert gs.n_fixations == 1
    sim.AdvanceTo(1.01)                                  # + 5 periodic saccades
    gs = sys_.GetOutputPort("gaze_state").Eval(ctx)
    assert gs.n_fixations == 6
    assert len(set(gs.fixations.tolist())) == 6           # never revisits
    feats = extract_image_features(rgb, SMALL)
    assert np.allclose(feats.xy[gs.fixations], gs.fixations_px)   # fixations on contours
    fix = sys_.GetOutputPort("fixation_px").Eval(ctx)
    assert np.allclose(fix, gs.fixations_px[-1])
    beliefs = sys_.GetOutputPort("class_beliefs").Eval(ctx)
    assert beliefs.shape == (4,) and abs(beliefs.sum() - 1) < 1e-9
    expected_votes = 6 + (2 if top_down else 0)          # gist step adds two
    assert gs.beliefs.sum() == expected_votes
    pan, tilt = sys_.GetOutputPort("head_pan_tilt").Eval(ctx)
    assert np.isclose(pan, np.arctan((fix[0] - 64.0) / 100.0))
    assert np.isclose(tilt, np.arctan((fix[1] - 64.0) / 100.0))
    # a new image starts a new episode
    other = ds.image(next(v for v in ds.test if v.label != view.label and v.view == 2))
    sys_.get_input_port(0).FixValue(ctx, AbstractValue.Make(_drake_image(other)))
    sim.AdvanceTo(1.21)
    assert sys_.GetOutputPort("gaze_state").Eval(ctx).n_fixations == 1


def test_gaze_controller_errors(setup):
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator

    from oac_drake.systems.gaze_controller import GazeController

    _, mem = setup
    with pytest.raises(InputError, match="feature_params"):
        GazeController(mem, FeatureParams())              # 4 scales: another feature length
    with pytest.raises(InputError, match="period"):
        GazeController(mem, SMALL, period=0.0)
    # an image without contour locations is a hard case, not an error: no saccade, uniform
    # beliefs, no decision, counted
    sys_ = GazeController(mem, SMALL)
    ctx = sys_.CreateDefaultContext()
    flat = np.full((64, 64, 3), 90, np.uint8)
    sys_.get_input_port(0).FixValue(ctx, AbstractValue.Make(_drake_image(flat)))
    sim = Simulator(sys_, ctx)
    sim.Initialize()
    sim.AdvanceTo(0.5)
    gs = sys_.GetOutputPort("gaze_state").Eval(ctx)
    assert gs.no_contours and gs.n_fixations == 0 and gs.decision == -1
    assert gs.hard_images == 1                          # counted once, not per period
    assert np.allclose(sys_.GetOutputPort("class_beliefs").Eval(ctx), 0.25)
    assert np.allclose(sys_.GetOutputPort("fixation_px").Eval(ctx), [-1, -1])


def test_nim_command(tmp_path, capsys):
    from oac_drake.cli import main

    ds_dir = tmp_path / "ds"
    make_synthetic_ar13(ds_dir, n_classes=4, size=128, seed=2)
    out = tmp_path / "r.json"
    png = tmp_path / "r.png"
    rc = main(["nim", "--dataset", str(ds_dir), "--top-down", "--s", "30", "--t", "20",
               "--patch-size", "32", "--scales", "3", "--json", str(out), "--plot", str(png),
               "--no-progress", "--out", str(tmp_path / "o")])
    assert rc == 0
    res = json.loads(out.read_text())
    for key in ("accuracy", "accuracy_occluded", "accuracy_unoccluded", "seconds"):
        assert key in res
    assert res["accuracy"] >= 0.8 and res["n_test"] == 48        # 4 classes: chance 0.25
    assert png.stat().st_size > 1000
    assert "NIM-CLASS^TD" in capsys.readouterr().out
    # bad inputs: clean errors, exit code 1
    assert main(["nim", "--dataset", str(tmp_path / "nope"), "--no-progress"]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert main(["nim", "--dataset", str(ds_dir), "--s", "100000", "--patch-size", "32",
                 "--scales", "3", "--no-progress", "--out", str(tmp_path / "o")]) == 1
    assert "contour locations" in capsys.readouterr().err


def test_nim_benchmark_chooses_parameters_on_the_validation_set_only(tmp_path, capsys,
                                                                     monkeypatch):
    """bench nim scores its grid on the validation set, runs only the winner on the test set
    (the test set's features are computed with one parameter set, after the validation), and
    reports accuracies well above chance on an easy synthetic test set."""
    import oac_drake.benchmarks.nim as bench_nim

    test_dir, val_dir = tmp_path / "test", tmp_path / "val"
    make_synthetic_ar13(test_dir, n_classes=4, size=128, seed=4)
    make_synthetic_ar13(val_dir, n_classes=4, size=128, seed=9)
    calls = []
    real = bench_nim.features_of

    def spy(root, fp):
        calls.append((str(root), fp["patch_size"]))
        return real(root, fp)

    monkeypatch.setattr(bench_nim, "features_of", spy)
    out = tmp_path / "b.json"
    rc = bench_nim.main(["--dataset", str(test_dir), "--validation", str(val_dir),
                         "--grid", "patch_size=24,32;inhibition_radius=0,16",
                         "--select-cells", "10,20", "--s-values", "10,20",
                         "--t-values", "5,10,20", "--repeats", "1", "--scales", "3",
                         "--json", str(out), "--plots", str(tmp_path / "plots"),
                         "--no-progress", "--seed", "3"])
    assert rc == 0
    res = json.loads(out.read_text())
    v = res["validation"]
    assert v["dataset"] == str(val_dir) and len(v["points"]) == 4
    best = max(v["points"], key=lambda p: p["score"])
    assert v["chosen"] == best["point"]
    assert res["params"]["features"]["patch_size"] == best["point"]["patch_size"]
    assert res["params"]["memory"]["inhibition_radius"] == best["point"]["inhibition_radius"]
    first_test = next(i for i, c in enumerate(calls) if c[0] == str(test_dir))
    assert all(c[0] == str(val_dir) for c in calls[:first_test])
    assert {c[1] for c in calls if c[0] == str(test_dir)} == {best["point"]["patch_size"]}
    t1 = np.array(res["table1_bottom_up"])
    t2 = np.array(res["table2_top_down"])
    assert t1.shape == t2.shape == (2, 3)
    assert t1[-1, -1] >= 70 and t2[-1, -1] >= 70                 # chance 25 %
    assert res["provenance"]["base_seed"] == 3 and res["provenance"]["command"].startswith(
        "oac-drake bench nim")
    assert len(list((tmp_path / "plots").glob("nim_*.png"))) == 3
    assert "paper, other data" in capsys.readouterr().out
