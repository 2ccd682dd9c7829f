"""Open-set appearance recognition: the view memory (paper D) and NIM-CLASS^TD (paper B) say
"unknown" when an image is far from everything they learned, with a threshold calibrated on
their own training data (issue 21 item 1, issue 24 item 7)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from oac_drake import modelio
from oac_drake.cli import main
from oac_drake.errors import InputError
from oac_drake.memory.gng import GrowingNeuralGas
from oac_drake.memory.view_memory import ViewMemory


@pytest.fixture(scope="module")
def aloi(tmp_path_factory):
    """A tiny rendered view set (3 built-ins x 8 views, 48 px), a trained memory, and a whole
    table scene (the left image of docs/img/station_cameras.png, a rendered station)."""
    from conftest import REPO_ROOT

    d = tmp_path_factory.mktemp("open_set")
    views = d / "views"
    assert main(["views", "--objects", "box,ball,cone", "--views", "8", "--size", "48",
                 "--out", str(views), "--no-progress", "--quiet"]) == 0
    assert main(["gng", "--views", str(views), "--e-max", "3000", "--r", "600",
                 "--out", str(d / "gng"), "--quiet"]) == 0
    table = d / "table.png"
    img = cv2.imread(str(REPO_ROOT / "docs" / "img" / "station_cameras.png"))
    cv2.imwrite(str(table), img[:, :320])
    return d, views, d / "gng" / "view_memory.npz", table


def test_gng_classify_says_unknown_for_a_whole_table_scene(aloi, capsys):
    """The report of issue 24 item 7, reproduced: a whole table scene was printed as a
    confident label. Now its verdict is "unknown", with its distance above the memory's
    threshold, while the training objects' own views stay known."""
    d, views, mem, table = aloi
    out = d / "c.json"
    capsys.readouterr()
    assert main(["gng", "classify", str(table), str(views / "box" / "003.png"),
                 str(views / "cone" / "005.png"), "--memory", str(mem),
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "unknown" in text.splitlines()[0] and "threshold" in text.splitlines()[0]
    r = json.loads(out.read_text())["results"]
    assert r[0]["verdict"] == "unknown" and r[0]["known"] is False
    assert r[0]["sq_distance"] > r[0]["threshold"] > 0
    assert [x["verdict"] for x in r[1:]] == ["box", "cone"]
    assert all(x["known"] and x["sq_distance"] <= x["threshold"] for x in r[1:])


def test_gng_classify_warns_for_a_memory_without_threshold(aloi, tmp_path, capsys):
    """A memory saved before the open set (no threshold in its header) still loads and
    classifies, with a warning on stderr that names the fix."""
    _, views, mem, table = aloi
    m = modelio.load_view_memory(mem)
    assert m.unknown_threshold is not None and m.unknown_rule["distances"] == "held-out"
    m.unknown_threshold, m.unknown_rule = None, None
    old = modelio.save_view_memory(tmp_path / "old.npz", m)
    assert json.loads(str(np.load(old)["header"]))["meta"]["unknown_threshold"] is None
    capsys.readouterr()
    assert main(["gng", "classify", str(table), "--memory", str(old), "--json",
                 str(tmp_path / "o.json")]) == 0
    err = capsys.readouterr().err
    assert "no 'unknown' threshold" in err and "oac-drake gng --views" in err
    r = json.loads((tmp_path / "o.json").read_text())["results"][0]
    assert r["known"] is None and r["threshold"] is None


def _blobs(seed=0, n=40, sigma=0.3):
    rng = np.random.default_rng(seed)
    C = np.array([[0, 0], [8, 0], [0, 8]], float)
    X = np.concatenate([c + sigma * rng.normal(size=(n, 2)) for c in C])
    return X, np.repeat(np.arange(len(C)), n)


def test_view_memory_threshold_rule_from_held_out_views():
    """The threshold is margin x the quantile of held-out distances to the nearest keyframe of
    the view's own object (re-computed here by hand from the rule); far points are unknown,
    the training clusters known; per-object distances are the nearest labelled keyframe's."""
    X, y = _blobs()
    gng = dict(e_max=50.0, r=10.0, random_state=3)
    mem = ViewMemory(gng=GrowingNeuralGas(**gng)).fit_features(X, y, ["a", "b", "c"])
    held = []
    for j in range(5):
        te = np.zeros(len(y), bool)
        for c in range(3):
            te[np.array_split(np.flatnonzero(y == c), 5)[j]] = True
        m = ViewMemory(gng=GrowingNeuralGas(**gng)).fit_features(X[~te], y[~te],
                                                                 ["a", "b", "c"],
                                                                 calibrate=False)
        held.append(m.object_sq_distances(X[te])[np.arange(te.sum()), y[te]])
    expect = ViewMemory.UNKNOWN_MARGIN * np.quantile(np.concatenate(held), 0.95)
    assert mem.unknown_threshold == pytest.approx(expect)
    assert mem.unknown_rule == {"folds": 5, "quantile": 0.95, "margin": 4.5,
                                "distances": "held-out", "n": len(y)}
    assert np.mean([c.known for c in mem.classify_many(X)]) >= 0.97   # the tail may not
    far = mem.classify_features([30.0, 30.0])
    assert far.known is False and far.sq_distance > mem.unknown_threshold
    d = mem.object_sq_distances(X[:1])[0]
    assert far.object_sq_distance("b") == far.object_sq_distances[1]
    assert far.object_sq_distance("nope") == np.inf
    assert np.argmin(d) == 0 and np.all(d[1:] > 40)          # blob a: far from b's, c's nodes
    # a memory trained without calibration has no verdict; bad rule arguments are refused
    raw = ViewMemory(gng=GrowingNeuralGas(**gng)).fit_features(X, y, calibrate=False)
    assert raw.unknown_threshold is None and raw.classify_features(X[0]).known is None
    with pytest.raises(InputError, match="quantile"):
        raw.calibrate_unknown(X, y, quantile=1.5)


def test_view_memory_threshold_survives_save_and_load(tmp_path):
    X, y = _blobs(1)
    mem = ViewMemory(gng=GrowingNeuralGas(e_max=50.0, r=10.0)).fit_features(X, y)
    back = modelio.load_view_memory(modelio.save_view_memory(tmp_path / "m.npz", mem))
    assert back.unknown_threshold == pytest.approx(mem.unknown_threshold)
    assert back.classify_features([30.0, 30.0]).known is False


@pytest.fixture(scope="module")
def nim_dataset(tmp_path_factory):
    from oac_drake.memory.ar13 import make_synthetic_ar13

    d = tmp_path_factory.mktemp("nim_open")
    make_synthetic_ar13(d / "ds", n_classes=4, size=128, seed=2)
    assert main(["nim", "--dataset", str(d / "ds"), "--top-down", "--s", "30", "--t", "20",
                 "--patch-size", "32", "--scales", "3", "--no-progress", "--quiet",
                 "--out", str(d / "nim")]) == 0
    return d, d / "nim" / "nim_memory.npz"


def test_nim_classify_says_unknown_for_a_whole_table_scene(nim_dataset, aloi, capsys):
    """`nim classify` on the table scene: "unknown" with its evidence above the memory's
    threshold (calibrated on perturbed study views when `nim` stored it); the test views of
    the learned classes (unoccluded ones) are known and correctly named."""
    d, mem = nim_dataset
    table = aloi[3]
    tests = [d / "ds" / f"shape0{c}" / f"{v:02d}.png" for c in range(4) for v in (2, 5)]
    out = d / "c.json"
    capsys.readouterr()
    assert main(["nim", "classify", str(table), *map(str, tests), "--memory", str(mem),
                 "--top-down", "--t", "20", "--json", str(out)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "unknown" in first and "threshold" in first
    r = json.loads(out.read_text())["results"]
    assert r[0]["verdict"] == "unknown" and r[0]["min_evidence"] > r[0]["threshold"]
    assert all(x["known"] for x in r[1:])
    assert [x["verdict"] for x in r[1:]] == [f"shape0{c}" for c in range(4) for _ in (2, 5)]


def test_nim_threshold_rule_and_round_trip(nim_dataset, tmp_path):
    """calibrate_unknown's threshold is margin x the quantile of the own-class evidence of the
    perturbed study images (recomputed by hand); it is saved and loaded; evidence of a session's
    fixations equals the mean of the per-fixation class distances."""
    from oac_drake.memory import nim_class as nc
    from oac_drake.memory.ar13 import load_ar13
    from oac_drake.memory.nim_features import FeatureParams, extract_image_features

    d, path = nim_dataset
    model = modelio.load_nim_memory(path)
    assert model.memory.unknown_threshold is not None
    ds = load_ar13(d / "ds")
    fp = FeatureParams(patch_size=32, n_scales=3)
    imgs = [ds.image(v) for v in ds.study]
    lab = [v.label for v in ds.study]
    mem = nc.calibrate_unknown(model.memory, imgs, lab, fp, t=10, n_aug=2, seed=4)
    ev = []
    for i, img in enumerate(imgs):
        for k, view in enumerate(nc.perturbed_views(img, 2, np.random.default_rng([4, 7, i]))):
            f = extract_image_features(view, fp)
            c = nc.classify(model.memory, f, 10, top_down=True,
                            rng=np.random.default_rng([4, 8, i, k]))
            X = model.memory.project(f.raw[np.asarray(
                [int(np.argmin(np.linalg.norm(f.xy - xy, axis=1))) for xy in c.fixations_xy])])
            per = model.memory.class_sq_distances(X)
            np.testing.assert_allclose(per.mean(0), c.evidence.class_mean_sq_distance)
            ev.append(per.mean(0)[lab[i]])
    assert mem.unknown_threshold == pytest.approx(nc.UNKNOWN_MARGIN * np.quantile(ev, 0.95))
    back = modelio.load_nim_memory(modelio.save_nim_memory(tmp_path / "n.npz", mem, fp))
    assert back.memory.unknown_threshold == pytest.approx(mem.unknown_threshold)
    with pytest.raises(InputError, match="quantile"):
        nc.calibrate_unknown(model.memory, imgs, lab, fp, quantile=0.0)
