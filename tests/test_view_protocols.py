"""Evaluation view sets: procedural objects, held-out angle sectors with crops from training
views only, and the ar13 session whose test views all change pose and scale."""

from __future__ import annotations

import json

import numpy as np

from oac_drake.object_sets import procedural_object, procedural_objects


def test_procedural_objects_are_seeded_and_distinct():
    """(seed, i) always gives the same object; the development (0) and evaluation (1000) sets
    share no object; every object is a composite of 2-4 parts of table-top size."""
    a, b = procedural_objects(1000, 10), procedural_objects(1000, 10)
    assert a == b
    dev = procedural_objects(0, 10)
    assert not {o.parts for o in a} & {o.parts for o in dev}
    assert len({o.name for o in a}) == 10
    for o in a:
        assert 2 <= len(o.parts) <= 4
        assert np.all(o.size > 0.01) and np.all(o.size < 0.35)
    assert procedural_object(1000, 3) == a[3]


def test_sector_view_set_holds_out_a_contiguous_sector_cropped_from_training(monkeypatch):
    """render_aloi_sectors holds out one contiguous 90° run of views per object and computes
    each object's crop from its training silhouettes only (the held-out masks never reach
    crop_box)."""
    import oac_drake.views as views
    from oac_drake.view_protocols import render_aloi_sectors

    seen = []
    real = views.crop_box

    def spy(masks, margin=0.06):
        seen.append(len(masks))
        return real(masks, margin)

    monkeypatch.setattr(views, "crop_box", spy)
    vs = render_aloi_sectors(["block", "can"], seed=1000, n_views=12, image_size=48)
    assert vs.images.shape == (24, 48, 48, 3)
    assert seen == [9, 9]                      # 12 views, 3 held out: 9 training masks each
    for c in (0, 1):
        held = np.flatnonzero(~vs.train[vs.labels == c])
        assert len(held) == 3
        gaps = np.diff(np.concatenate([held, [held[0] + 12]]))
        assert (gaps == 1).sum() == 2
    assert set(vs.sectors) == {"block", "can"}
    assert vs.images[~vs.train].max() > 0       # held-out views are rendered, with the crop


def test_ar13_session_changes_pose_and_scale_of_every_test_view(tmp_path):
    """Every test view of the session protocol is turned 10-25° from the study yaw and zoomed
    by a factor other than 1, besides its light or occlusion; the study view is the same in
    any session; the result loads as an ar13 data set."""
    from oac_drake.memory.ar13 import load_ar13
    from oac_drake.view_protocols import AR13_TEST_RANGES, render_ar13_session

    idx = render_ar13_session(["block", "can"], tmp_path / "s1", seed=1000, image_size=64)
    idx2 = render_ar13_session(["block", "can"], tmp_path / "s2", seed=1001, image_size=64)
    lo, hi = AR13_TEST_RANGES["yaw_offset_deg"]
    zlo, zhi = AR13_TEST_RANGES["zoom"]
    study = {v["class"]: v for v in idx["views"] if v["view"] == 1}
    for v in idx["views"]:
        if v["view"] == 1:
            assert v["zoom"] == 1.0 and v["yaw_deg"] == 20.0
            continue
        dyaw = abs(v["yaw_deg"] - study[v["class"]]["yaw_deg"])
        assert lo <= dyaw <= hi and zlo <= v["zoom"] <= zhi and v["zoom"] != 1.0
    ds, ds2 = load_ar13(tmp_path / "s1"), load_ar13(tmp_path / "s2")
    assert len(ds.test) == 24 and sum(v.occluded for v in ds.test) == 12
    for a, b in zip(ds.study, ds2.study):
        assert np.array_equal(ds.image(a), ds2.image(b))       # one study view per object
    changed = [v for v in idx["views"] if v["view"] > 1]
    other = [v for v in idx2["views"] if v["view"] > 1]
    assert [v["yaw_deg"] for v in changed] != [v["yaw_deg"] for v in other]
    json.dumps(idx)
