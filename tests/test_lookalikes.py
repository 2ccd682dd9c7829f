"""Look-alikes for the recognise phase (issue 21 item 1): built-ins of a known object's size with
another appearance, the recognise scene that adds them, and the recognition benchmark's
scoring."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.objects import BUILTIN_OBJECTS, EVERYDAY_OBJECTS, LOOKALIKES, get_object, object_mesh


def _colours(spec):
    return {tuple(np.round(p.color, 2)) for p in spec.parts if p.visual and p.color}


def test_look_alikes_have_their_twins_size_and_another_appearance():
    """Every look-alike's extents lie within ±10 % of its twin's, its collision parts equal the
    twin's (it behaves alike in the hand), and it looks different: other colours or more
    visual parts (stripes, a label, a handle)."""
    assert EVERYDAY_OBJECTS == ("box", "can", "mug", "bottle", "book", "block", "ball", "bowl",
                                "duck", "cone")              # the existing built-ins unchanged
    for base, names in LOOKALIKES.items():
        b = get_object(base)
        size_b = object_mesh(b).extents
        for n in names:
            s = BUILTIN_OBJECTS[n]
            ratio = object_mesh(s).extents / size_b
            assert np.all(np.abs(ratio - 1) <= 0.10), (n, ratio)
            coll = lambda spec: [(p.kind, p.size, p.xyz) for p in spec.parts  # noqa: E731
                                 if p.collision]
            assert coll(s) == coll(b), n
            assert _colours(s) != _colours(b) or len(s.parts) > len(b.parts), n


def test_lookalike_scene_adds_distractors_of_the_known_sizes():
    """The look-alike scene keeps the recognise scene (every object re-placed, the recognise
    distractors), adds one look-alike per known object that has one not already in the scene,
    is the same for the same seed, and its objects fit on the table (free spots found)."""
    from oac_drake.oac.lifecycle import lookalike_scene, recognise_scene
    from oac_drake.scenario import load_scenario
    from oac_drake.station.builder import placements

    sc = load_scenario("lookalikes")
    known = [o.model for o in sc.objects]
    assert {"block", "block_blue"} <= set(known)                # equal size, colour apart
    seen = set()
    for seed in range(6):
        s = lookalike_scene(sc, seed)
        base = recognise_scene(sc, seed)
        assert [(o.name, o.rpy_deg) for o in s.objects[:len(base.objects)]] == \
            [(o.name, o.rpy_deg) for o in base.objects]
        extra = [o.model for o in s.objects[len(base.objects):]]
        assert extra[0] == "block_striped"                      # block_blue is known already
        assert extra[1] in LOOKALIKES["can"] and extra[2] in LOOKALIKES["box"]
        assert len(extra) == 3 and len({o.name for o in s.objects}) == len(s.objects)
        assert all(o.position is None for o in s.objects)
        seen.add(tuple(extra))
        assert len(placements(s)) == len(s.objects)
        assert lookalike_scene(sc, seed) == s                   # pure
    assert len(seen) > 1                                        # the seed chooses
    assert [o.model for o in lookalike_scene(sc, 0, per_object=0).objects] == \
        [o.model for o in recognise_scene(sc, 0).objects]
    two = lookalike_scene(sc, 0, per_object=2)
    assert sorted(o.model for o in two.objects if o.model in LOOKALIKES["box"]) == \
        sorted(LOOKALIKES["box"])


def _row(obj, kind, gng, nim, height, footprint=0.06):
    from oac_drake.benchmarks.recognition import KNOWN

    return {"object": obj, "kind": kind, "truth": obj if obj in KNOWN else None,
            "height": height, "footprint": footprint, "gng_sq_distances": gng,
            "gng_threshold": 100.0, "gng_activations": [0.0] * 4, "nim_sq_distances": nim,
            "nim_threshold": 0.3, "nim_probabilities": [0.25] * 4, "fixations": 30,
            "gng_sq_distance": min(gng)}


def test_recognition_benchmark_scores_each_rule():
    """The benchmark's scoring re-decides every stored hypothesis with each rule and counts:
    the blue block (equal size) is told from the yellow one only with appearance, the
    look-alike is accepted by shape alone and rejected by the appearance rules."""
    from oac_drake.benchmarks.recognition import score

    rows = [_row("block_blue", "known", [90.0, 10.0, 50.0, 80.0], [0.25, 0.05, 0.2, 0.3], 0.05),
            _row("block_striped", "lookalike", [150.0, 300.0, 400.0, 400.0],
                 [0.4, 0.5, 0.6, 0.6], 0.05),
            _row("duck", "other", [300.0] * 4, [0.9] * 4, 0.076)]
    s = score(rows)
    assert s["shape"]["accuracy"] == pytest.approx(1 / 3)       # only the duck (no size)
    assert s["shape"]["false_accept_lookalike"] == 1.0
    assert s["fused"]["accuracy"] == 1.0 and s["fused"]["false_accept"] == 0.0
    assert s["appearance"]["accuracy_known"] == 1.0
    assert s["fused"]["confusions"] == {"block_blue -> block_blue": 1,
                                        "block_striped -> unknown": 1, "duck -> unknown": 1}
