"""NIM-CLASS / NIM-CLASS^TD cores (paper B): fixations, features, storage, NN histogram, TD."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from oac_drake.errors import DataError, InputError
from oac_drake.memory.ar13 import load_ar13, make_synthetic_ar13
from oac_drake.memory.nim_class import NimParams, NimSession, classify, evaluate, store
from oac_drake.memory.nim_features import (FeatureParams, ImageFeatures, contour_locations,
                                           extract_image_features, local_features)

SMALL = FeatureParams(patch_size=32, n_scales=3)


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    root = tmp_path_factory.mktemp("ar13syn")
    ds = make_synthetic_ar13(root, n_classes=5, size=128, seed=3)
    study = [extract_image_features(ds.image(v), SMALL) for v in ds.study]
    test = [extract_image_features(ds.image(v), SMALL) for v in ds.test]
    return ds, study, [v.label for v in ds.study], test, [v.label for v in ds.test]


def _feat(xy, raw, gist=None):
    xy = np.asarray(xy, float)
    raw = np.asarray(raw, float)
    if gist is None:
        gist = np.zeros(4)
    return ImageFeatures(xy=xy, raw=raw.astype(np.float32), gist=np.asarray(gist, float),
                         shape=(64, 64))


# ---------------------------------------------------------------------------------------------
# §2: fixations along contours, features
# ---------------------------------------------------------------------------------------------

def test_fixations_lie_on_contours():
    img = np.zeros((120, 160, 3), np.uint8)
    cv2.rectangle(img, (30, 25), (110, 90), (200, 180, 160), -1)
    cv2.circle(img, (130, 60), 15, (90, 200, 90), -1)
    xy = contour_locations(img)
    assert len(xy) > 50
    # distance of every candidate to the true outlines (drawn 1 px wide)
    outline = np.zeros(img.shape[:2], np.uint8)
    cv2.rectangle(outline, (30, 25), (110, 90), 255, 1)
    cv2.circle(outline, (130, 60), 15, 255, 1)
    dist = cv2.distanceTransform(255 - outline, cv2.DIST_L2, 5)
    d = dist[xy[:, 1].astype(int), xy[:, 0].astype(int)]
    assert d.max() <= 2.0
    # spacing and border are honoured
    p = FeatureParams()
    cells = (xy[:, 1] // p.spacing) * 1000 + xy[:, 0] // p.spacing
    assert np.unique(cells).size == len(xy)
    assert xy.min() >= p.border and xy[:, 0].max() < 160 - p.border


def test_image_without_contours():
    flat = np.full((64, 64, 3), 128, np.uint8)
    f = extract_image_features(flat, SMALL)
    assert len(f) == 0 and f.raw.shape == (0, SMALL.dim)
    with pytest.raises(InputError, match="no contour locations"):
        NimSession(_dummy_memory(), _feat(np.zeros((0, 2)), np.zeros((0, 3))), top_down=False)


def test_features_invariant_to_brightness_and_contrast(synth):
    ds = synth[0]
    img = ds.image(ds.study[1])
    xy = contour_locations(img, SMALL)
    a = local_features(img, xy, SMALL)
    brighter = np.clip(img.astype(np.float64) * 0.8 + 25.0, 0, 255)   # no clipping at 0.8x+25
    b = local_features(brighter, xy, SMALL)
    rel_same = np.linalg.norm(a - b, axis=1) / np.linalg.norm(a, axis=1)
    # the same comparison between *different* locations is large: the test can fail
    rel_other = np.linalg.norm(a - np.roll(a, 7, axis=0), axis=1) / np.linalg.norm(a, axis=1)
    assert np.median(rel_same) < 0.05
    assert np.median(rel_other) > 5 * np.median(rel_same)
    # unit norm, finite
    assert np.allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-5)
    assert np.isfinite(a).all()


def test_feature_params_validated():
    with pytest.raises(InputError, match="patch_size"):
        FeatureParams(patch_size=0)
    with pytest.raises(InputError, match="n_scales"):
        extract_image_features(np.random.default_rng(0).integers(0, 255, (32, 32, 3)),
                               FeatureParams(n_scales=5))
    with pytest.raises(InputError, match="image"):
        extract_image_features(np.zeros((10, 10, 2)))


# ---------------------------------------------------------------------------------------------
# §2.1–2.2: storage and nearest-neighbour label histogram
# ---------------------------------------------------------------------------------------------

def _toy(n_classes=3, n=40, dim=6, seed=0, noise=0.05):
    rng = np.random.default_rng(seed)
    centres = np.eye(n_classes, dim) * 3.0

    def img(c):
        raw = centres[c] + noise * rng.standard_normal((n, dim))
        xy = rng.uniform(5, 60, (n, 2))
        gist = np.eye(n_classes, 4)[c] + 0.01 * rng.standard_normal(4)
        return _feat(xy, raw, gist)

    study = [img(c) for c in range(n_classes)]
    test = [img(c) for c in range(n_classes) for _ in range(3)]
    return study, list(range(n_classes)), test, [c for c in range(n_classes) for _ in range(3)]


def _dummy_memory():
    study, sl, _, _ = _toy(n_classes=2, dim=3)
    return store(study, sl, 10, rng=0)


def test_nn_histogram_classifies_toy_set():
    study, sl, test, tl = _toy()
    mem = store(study, sl, 20, rng=1)
    assert mem.vectors.shape[0] == 60 and list(mem.s_per_class) == [20, 20, 20]
    for f, lab in zip(test, tl):
        res = classify(mem, f, t=15, top_down=False, rng=2)
        assert res.label == lab
        assert res.beliefs.sum() == 15                     # one vote per fixation
        assert res.beliefs[lab] == 15
        assert res.fixations_xy.shape == (15, 2)


def test_nn_histogram_votes_by_nearest_label():
    # two classes whose clusters overlap: the vote must follow the nearest stored vector
    a = _feat([[10, 10], [20, 10]], [[0.0, 0.0], [1.0, 0.0]])
    b = _feat([[10, 10], [20, 10]], [[3.0, 0.0], [4.0, 0.0]])
    mem = store([a, b], [0, 1], 2, rng=0, params=NimParams(pca_dim=2))
    t = _feat([[15, 15], [16, 16], [17, 17]], [[1.4, 0.0], [2.1, 0.0], [2.6, 0.0]])
    s = NimSession(mem, t, top_down=False, rng=0, bu_order=np.array([0, 1, 2]))
    s.run(3)
    assert s.beliefs.tolist() == [1.0, 2.0]                 # 1.4 → a; 2.1, 2.6 → b
    assert s.decision == 1


def test_bayes_rule_toy_set():
    study, sl, test, tl = _toy(seed=4)
    mem = store(study, sl, 20, rng=1, params=NimParams(rule="bayes"))
    assert mem.sigma > 0
    for f, lab in zip(test, tl):
        s = NimSession(mem, f, top_down=False, rng=0)
        s.run(5)
        p = s.probabilities
        assert abs(p.sum() - 1) < 1e-12 and s.decision == lab and p[lab] > 0.99


def test_storage_errors():
    study, sl, test, _ = _toy(n=12)
    with pytest.raises(InputError, match=r"s=13: study image 0 .* only 12 contour locations"):
        store(study, sl, 13)
    with pytest.raises(InputError, match="at least 2 classes"):
        store(study[:1], [0], 5)
    with pytest.raises(InputError, match="labels"):
        store(study, [0, 1], 5)
    with pytest.raises(InputError, match="no study image"):
        store(study[:2], [0, 2], 5)
    mem = store(study, sl, 5)
    with pytest.raises(InputError, match=r"t=13: the test image has only 12"):
        classify(mem, test[0], t=13)
    with pytest.raises(InputError, match="rule"):
        NimParams(rule="vote")


# ---------------------------------------------------------------------------------------------
# §5: NIM-CLASS^TD
# ---------------------------------------------------------------------------------------------

def _td_case():
    """Two classes, hand-built so the highest-ratio pair is known: P=0 and Q=1 share the spot
    (30, 30) with very different features; every other pair is far apart or alike."""
    p_xy = [[30, 30], [50, 10], [10, 50]]
    q_xy = [[31, 30], [10, 10], [55, 55]]
    p_raw = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    q_raw = [[0.0, 0.0, 5.0], [1.1, 0.0, 0.0], [0.0, 1.1, 0.1]]
    a = _feat(p_xy, p_raw, gist=[1, 0, 0, 0])
    b = _feat(q_xy, q_raw, gist=[0, 1, 0, 0])
    c = _feat([[50, 50], [5, 30], [40, 5]], [[9, 9, 9], [8, 8, 8], [7, 9, 8]], gist=[0, 0, 1, 0])
    return a, b, c


def test_td_picks_pair_with_highest_ratio():
    a, b, c = _td_case()
    mem = store([a, b, c], [0, 1, 2], 3, picks=[np.arange(3)] * 3,
                params=NimParams(pca_dim=3, inhibition_radius=0.0))
    plan = mem.pair_plan(0, 1)
    # brute force over the 9 pairs, in the memory's own (PCA) feature space
    ip, iq = np.nonzero(mem.labels == 0)[0], np.nonzero(mem.labels == 1)[0]
    best = max(((i, j) for i in ip for j in iq),
               key=lambda ij: np.linalg.norm(mem.vectors[ij[0]] - mem.vectors[ij[1]])
               / np.linalg.norm(mem.xy[ij[0]] - mem.xy[ij[1]]))
    assert (plan.ip[0], plan.iq[0]) == best
    assert np.allclose(mem.xy[best[0]], [30, 30]) and np.allclose(mem.xy[best[1]], [31, 30])
    assert np.all(np.diff(plan.ratio) <= 1e-12)            # non-increasing ratios
    # step (iv): target = contour location of P/Q nearest to the midpoint (30.5, 30)
    assert np.allclose(plan.target[0], [30, 30]) or np.allclose(plan.target[0], [31, 30])
    # the test image (gist like class 0, then class 1) fixates its contour nearest the target
    test = _feat([[5, 5], [29, 31], [60, 5], [45, 45]], [[0, 0, 4.0], [0, 0, 4.5], [1, 0, 0],
                                                         [0, 1, 0]], gist=[1, 1, 0, 0])
    s = NimSession(mem, test, top_down=True, rng=0)
    assert sorted(s.gist_classes.tolist()) == [0, 1]        # gist step: two nearest classes
    assert s.beliefs.tolist() == [1.0, 1.0, 0.0]
    first = s.step()
    assert first == 1                                      # (29, 31) is nearest to (30.5, 30)
    assert s.pairs[0] == best
    assert s.beliefs[1] == 2.0                              # its feature votes for class 1


def test_td_never_revisits_and_falls_back_to_random(synth):
    _, study, sl, test, _ = synth
    for radius in (0.0, 6.0):
        mem = store(study, sl, 20, rng=0, params=NimParams(inhibition_radius=radius))
        f = test[7]
        s = NimSession(mem, f, top_down=True, rng=1)
        s.run(len(f))                                       # every contour location once
        assert len(set(s.fixations)) == len(f) == len(s.fixations)
        assert any(p is None for p in s.pairs)              # the random fallback was used
        with pytest.raises(InputError, match="all .* contour locations"):
            s.step()


def test_td_inhibition_spreads_fixations(synth):
    _, study, sl, test, _ = synth
    mem = store(study, sl, 30, rng=0, params=NimParams(inhibition_radius=8.0))
    s = NimSession(mem, test[3], top_down=True, rng=0)
    s.run(10)
    xy = s.fixation_xy
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(10) * 1e9
    assert d.min() > 8.0


def test_restore_continues_the_same_sequence(synth):
    _, study, sl, test, _ = synth
    mem = store(study, sl, 30, rng=0)
    for td in (False, True):
        a = NimSession(mem, test[5], top_down=td, rng=np.random.default_rng(9))
        a.run(6)
        b = NimSession.restore(mem, test[5], td, np.random.default_rng(9), a.beliefs,
                               a.fixations)
        assert a.step() == b.step()
        assert np.array_equal(a.beliefs, b.beliefs)


def test_evaluate_on_synthetic_protocol(synth):
    """On 5 classes whose 60 test views all change pose and scale, s = t = 40 classifies at
    least 85 % right (chance 20 %) with both variants; more stored fixations do not hurt; the
    result is a function of the seed."""
    _, study, sl, test, tl = synth
    bu = evaluate(study, sl, test, tl, [10, 40], 40, top_down=False, seed=0)
    td = evaluate(study, sl, test, tl, [10, 40], 40, top_down=True, seed=0)
    assert bu.shape == td.shape == (2, len(test), 40)
    assert bu[1, :, -1].mean() >= 0.85 and td[1, :, -1].mean() >= 0.85
    assert bu[1].mean() >= bu[0].mean() and td[1].mean() >= td[0].mean()
    # same seed → same result; another seed → other fixations
    assert np.array_equal(bu, evaluate(study, sl, test, tl, [10, 40], 40, False, seed=0))
    assert not np.array_equal(bu, evaluate(study, sl, test, tl, [10, 40], 40, False, seed=1))


# ---------------------------------------------------------------------------------------------
# the ar13 layout
# ---------------------------------------------------------------------------------------------

def test_synthetic_test_views_all_change_pose_and_scale(synth):
    """Every synthetic test view (2..13) differs from its study view in pose and scale, not only
    in light/occlusion, so a test view is never the training image under another light."""
    ds = synth[0]
    index = json.loads((ds.root / "index.json").read_text())
    for v in index["views"]:
        if v["view"] == 1:
            assert v["zoom"] == 1.0 and v["yaw_deg"] == 0.0 and v["shift"] == [0.0, 0.0]
        else:
            assert abs(v["yaw_deg"]) >= 3.0 and abs(v["zoom"] - 1.0) > 0 and v["zoom"] != 1.0
    study = {v.label: ds.image(v).astype(float) for v in ds.study}
    for v in ds.test:
        if v.condition == "expression":        # no light/occlusion change: pose/scale alone
            assert np.abs(ds.image(v).astype(float) - study[v.label]).mean() > 2.0


def test_ar13_layout_and_errors(synth, tmp_path):
    ds = synth[0]
    assert ds.n_classes == 5 and len(ds.study) == 5 and len(ds.test) == 60
    assert sum(v.occluded for v in ds.test) == 30
    assert {v.view for v in ds.test if v.occluded} == set(range(8, 14))
    index = json.loads((ds.root / "index.json").read_text())

    def broken(mutate, match):
        d = tmp_path / f"b{abs(hash(match)) % 10 ** 6}"
        d.mkdir()
        idx = json.loads(json.dumps(index))
        mutate(idx)
        for v in idx["views"]:
            v["file"] = str(ds.root / v["file"])
        (d / "index.json").write_text(json.dumps(idx))
        with pytest.raises(DataError, match=match):
            load_ar13(d)

    broken(lambda i: i.update(protocol="aloi"), "expected 'ar13'")
    broken(lambda i: i["views"][3].pop("view"), r"views\[3\]: missing field 'view'")
    broken(lambda i: i["views"][2].update(view=14), "outside 1..13")
    broken(lambda i: i["views"][0].update({"class": 2}), "does not match object")
    broken(lambda i: i["views"][1].update(file="nope.png"), "does not exist")
    broken(lambda i: i.update(views=[v for v in i["views"] if v["view"] != 1
                                     or v["class"] != 1]), "no study view")
    broken(lambda i: i.update(objects=i["objects"][:1],
                              views=[v for v in i["views"] if v["class"] == 0]),
           "at least 2")
    with pytest.raises(DataError, match="does not exist"):
        load_ar13(tmp_path / "missing")
    (tmp_path / "nojson").mkdir()
    (tmp_path / "nojson" / "index.json").write_text("{not json")
    with pytest.raises(DataError, match="not valid JSON"):
        load_ar13(tmp_path / "nojson")


def test_min_spatial_distance_makes_ratios_finite():
    a, b, c = _td_case()
    exact = store([a, b, c], [0, 1, 2], 3, picks=[np.arange(3)] * 3,
                  params=NimParams(pca_dim=3))
    floored = store([a, b, c], [0, 1, 2], 3, picks=[np.arange(3)] * 3,
                    params=NimParams(pca_dim=3, min_spatial_distance=2.0))
    # (30,30)-(31,30) is 1 px apart: ratio d/1 exactly, d/2 with the 2 px floor
    r1, r2 = exact.pair_plan(0, 1).ratio[0], floored.pair_plan(0, 1).ratio[0]
    assert np.isfinite(r1) and np.isclose(r2, r1 / 2)
