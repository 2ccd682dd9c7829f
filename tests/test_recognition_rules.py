"""The recognition rules of oac_drake.cognition.recognition (shape alone, appearance alone,
fused; open set) on hand-made evidence: what each rule can and cannot tell apart."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from oac_drake.cognition.recognition import (Appearance, FusionParams, Hypothesis,
                                             appearance_evidence, decide, fuse)
from oac_drake.errors import InputError
from oac_drake.memory.nim_class import NimEvidence
from oac_drake.memory.view_memory import Candidates

IDS = ["block", "block_blue", "can"]
SHAPES = [SimpleNamespace(height=0.05, footprint=0.07), SimpleNamespace(height=0.05,
                                                                        footprint=0.07),
          SimpleNamespace(height=0.10, footprint=0.052)]
SMALL = Hypothesis(0, np.arange(5), np.zeros(3), height=0.051, footprint=0.06)


def _app(gng, nim, gng_thr=100.0, nim_thr=0.3):
    return Appearance(np.asarray(gng, float), gng_thr, np.zeros(3), np.asarray(nim, float),
                      nim_thr, np.full(3, 1 / 3), 20, float(np.min(gng)))


def _all(app, hyp=SMALL):
    return {m: decide(IDS, SHAPES, hyp, app, m).object_id for m in
            ("shape", "appearance", "fused")}


def test_equal_size_objects_need_appearance_and_sizes_need_shape():
    """A 5 cm hypothesis that looks most like the (10 cm) can, then like the yellow block:
    shape alone cannot tell the two 5 cm blocks apart (takes the first), appearance alone takes
    the can, fused takes the yellow block."""
    app = _app([10.0, 90.0, 5.0], [0.10, 0.25, 0.05])
    assert _all(app) == {"shape": "block", "appearance": "can", "fused": "block"}
    app = _app([90.0, 10.0, 5.0], [0.25, 0.10, 0.05])        # now it looks like the blue one
    assert _all(app) == {"shape": "block", "appearance": "can", "fused": "block_blue"}


def test_look_alike_is_unknown_by_appearance_but_known_by_shape():
    """A 5 cm object farther than the thresholds from every known object's views (a look-alike
    of another colour): shape alone takes it for a block; the appearance rules answer unknown."""
    app = _app([150.0, 300.0, 400.0], [0.20, 0.5, 0.6])
    r = decide(IDS, SHAPES, SMALL, app, "fused")
    assert r.object_id is None and r.accepted == () and "threshold" in r.reason
    assert _all(app) == {"shape": "block", "appearance": None, "fused": None}
    # one channel above its threshold is enough to reject (the NIM agrees, the GNG does not)
    app = _app([150.0, 300.0, 400.0], [0.05, 0.5, 0.6])
    assert decide(IDS, SHAPES, SMALL, app, "fused").object_id is None
    # a size no known object has: unknown for shape and fused, whatever the appearance
    big = Hypothesis(1, np.arange(5), np.zeros(3), height=0.2, footprint=0.1)
    app = _app([1.0, 90.0, 50.0], [0.01, 0.25, 0.2])
    assert _all(app, big) == {"shape": None, "appearance": "block", "fused": None}


def test_scores_are_higher_is_better_and_distances_normalised():
    app = _app([10.0, 50.0, 5.0], [0.10, 0.15, 0.05])
    r = decide(IDS, SHAPES, SMALL, app, "fused")
    assert set(r.scores) == {"block", "block_blue"} and r.shape_ok == ("block", "block_blue")
    assert r.distances["block"] == pytest.approx({"gng": 0.1, "nim": 0.1 / 0.3})
    assert r.scores["block"] == pytest.approx(np.exp(-(0.1 + 0.1 / 0.3) / 2))
    assert r.scores["block"] > r.scores["block_blue"]
    w = decide(IDS, SHAPES, SMALL, app, "fused", FusionParams(nim_weight=0.0))
    assert w.distances["block"] == {"gng": 0.1} and w.object_id == "block"


def test_channel_without_a_sample_of_an_object_does_not_reject_it():
    """The NIM memory holds no study image of the blue block (inf): its GNG distance alone
    decides, and it is accepted."""
    app = _app([90.0, 10.0, 5.0], [0.25, np.inf, 0.05])
    r = decide(IDS, SHAPES, SMALL, app, "fused")
    assert r.object_id == "block_blue" and r.distances["block_blue"] == {"gng": 0.1}


def test_without_thresholds_the_memories_votes_decide():
    """Memories without a calibrated threshold: no open set; the largest GNG activation +
    NIM vote share among the compatible objects (the behaviour before the open set)."""
    app = Appearance(np.array([10.0, 90.0, 5.0]), None, np.array([0.0, 0.3, 0.7]), None, None,
                     np.array([0.6, 0.1, 0.3]), 20)
    assert decide(IDS, SHAPES, SMALL, app, "fused").object_id == "block"     # 0.6 > 0.4
    assert decide(IDS, SHAPES, SMALL, app, "appearance").object_id == "can"  # 1.0
    none = Appearance(None, None, np.zeros(3), None, None, np.zeros(3), 0)
    assert decide(IDS, SHAPES, SMALL, none, "fused").object_id is None


@pytest.mark.parametrize("seed", range(5))
def test_decisions_survive_small_perturbations(seed):
    """Evidence changed by ±1 % (rounding, another CPU) gives the same decisions when it is
    not at a boundary."""
    rng = np.random.default_rng(seed)
    cases = [([10.0, 90.0, 5.0], [0.10, 0.25, 0.05]), ([150.0, 300.0, 400.0], [0.2, 0.5, 0.6]),
             ([90.0, 10.0, 5.0], [0.25, 0.10, 0.05])]
    for g, n in cases:
        base = _all(_app(g, n))
        jit = _all(_app(np.asarray(g) * rng.uniform(0.99, 1.01, 3),
                        np.asarray(n) * rng.uniform(0.99, 1.01, 3)))
        assert jit == base


def test_fuse_reads_the_memories_outputs_through_a_knowledge_base():
    """fuse(kb, Candidates, NIM probabilities, evidence) is decide() over the records: the
    Candidates' per-object distances and threshold, the NIM classes mapped to object ids."""
    recs = dict(zip(IDS, SHAPES))
    kb = SimpleNamespace(ids=IDS, get=recs.__getitem__, nim_class_ids=("can", "block"))
    cand = Candidates(3, np.array([2]), ("can",), np.array([1.0]), 5.0,
                      np.array([10.0, 90.0, 5.0]), tuple(IDS), 100.0)
    ev = NimEvidence(np.array([0.05, 0.10]), 20, 0.3)
    r = fuse(kb, cand, [0.7, 0.3], 20, SMALL, nim_evidence=ev)
    assert r.object_id == "block" and r.gng_object == "can" and r.fixations == 20
    assert r.distances["block"] == pytest.approx({"gng": 0.1, "nim": 0.1 / 0.3})
    assert r.distances["block_blue"] == pytest.approx({"gng": 0.9})   # not a NIM class
    app = appearance_evidence(IDS, cand, ev, ("can", "block"), [0.7, 0.3])
    np.testing.assert_allclose(app.nim_sq_distances, [0.10, np.inf, 0.05])
    np.testing.assert_allclose(app.nim_probabilities, [0.3, 0.0, 0.7])
    assert fuse(kb, cand, [0.7, 0.3], 20, SMALL, nim_evidence=ev, mode="shape").object_id \
        == "block"
    with pytest.raises(InputError, match="mode"):
        decide(IDS, SHAPES, SMALL, app, "vote")
    with pytest.raises(InputError, match="classes"):
        appearance_evidence(IDS, cand, NimEvidence(np.zeros(3), 1, 0.3), ("can", "block"))
    with pytest.raises(InputError, match="nim_weight"):
        FusionParams(nim_weight=-1.0)
