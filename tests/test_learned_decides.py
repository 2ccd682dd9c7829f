"""What the robot learned decides (issue 21), simulation-free: the re-grasp's candidates come from
the object's grasp density and move with every try; the object memory's feedback adds each try
once; both arms of the re-grasp comparison are scored by one rule; the paired test; the
recognition rules' ablation on the same evidence; a user's memory's identities file."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from oac_drake.cognition.knowledge import GraspRecord, KnowledgeBase, ObjectRecord
from oac_drake.cognition.plan_execution import DENSITY_ID0, pick_candidates
from oac_drake.errors import DataError, InputError
from oac_drake.perception.types import Primitives3D
from test_grasp_density import side_grasp, theta_of   # a side grasp of a 5 cm circle

def record(grasps) -> ObjectRecord:
    rng = np.random.default_rng(0)
    n = 30
    # an irregular model: no yaw symmetry, so transfer_grasp leaves the grasps as they are
    model = Primitives3D(rng.uniform(-0.02, 0.02, (n, 3)) * [1.0, 0.4, 1.0],
                         np.tile([1.0, 0, 0], (n, 1)), np.zeros(n), np.full((n, 3, 3), 0.5),
                         np.ones(n), np.full(n, 0.01), "O")
    return ObjectRecord("object_1", model, np.eye(4), np.zeros((0, 128, 128, 3), np.uint8), (),
                        tuple(grasps))


def two_sided_record(fail_a: int, succeed_b: int) -> ObjectRecord:
    """Grasp A (from 0°) tried ``fail_a`` times, all failed; grasp B (from 180°) tried
    ``succeed_b`` times, all held."""
    return record([GraspRecord(side_grasp(0.0), 1, 0.05, "reflex", fail_a, 0),
                   GraspRecord(side_grasp(180.0), 1, 0.05, "reflex", succeed_b, succeed_b)])


def near(theta, centre, tol=30.0) -> bool:
    return abs((theta - centre + 180.0) % 360.0 - 180.0) < tol


def test_density_candidates_rank_what_worked_first():
    """Property: drawn from the density, the best-ranked candidates are near the grasp that
    held, not near the one that failed; ids are the density's, apart per pick."""
    rec = two_sided_record(fail_a=5, succeed_b=3)
    X_WO = np.eye(4)
    c = pick_candidates(rec, X_WO, planned=0, choice="density", n_samples=64, seed=1,
                        id_offset=2000)
    assert len(c) == 64 and c.ids[0] == DENSITY_ID0 + 2000
    assert np.all(np.diff(c.scores) <= 1e-12)                  # best first
    top = [theta_of(X) for X in c.X_OG[:8]]
    assert all(near(t, 180.0) for t in top), top
    # in W with the object moved: X_WG = X_WO · X_OG
    X_WO2 = np.eye(4)
    X_WO2[:3, 3] = [0.1, -0.05, 0.0]
    c2 = pick_candidates(rec, X_WO2, planned=0, choice="density", n_samples=64, seed=1)
    np.testing.assert_allclose(c2.X_WG[0], X_WO2 @ c2.X_OG[0], atol=1e-12)


def test_density_moves_with_failures_of_the_best():
    """Property: when the grasp that worked starts failing, the density's ranking leaves it."""
    rec = two_sided_record(fail_a=0, succeed_b=1)
    kb = KnowledgeBase((rec,))
    c0 = pick_candidates(rec, np.eye(4), 0, choice="density", n_samples=64, seed=3)
    assert near(theta_of(c0.X_OG[0]), 180.0)
    for k in range(8):
        kb = kb.with_grasp_try("object_1", side_grasp(180.0), False, None, 1, 0.05)
    kb = kb.with_grasp_try("object_1", side_grasp(0.0), True, None, 1, 0.05)
    c1 = pick_candidates(kb.get("object_1"), np.eye(4), 0, choice="density", n_samples=64,
                         seed=3)
    assert near(theta_of(c1.X_OG[0]), 0.0)


def test_record_choice_is_the_stored_grasps_in_order_minus_excluded():
    rec = two_sided_record(fail_a=5, succeed_b=3)
    c = pick_candidates(rec, np.eye(4), planned=0, choice="record")
    assert c.ids.tolist() == [0, 1]                            # the planned one first
    c = pick_candidates(rec, np.eye(4), planned=0, excluded=[0], choice="record")
    assert c.ids.tolist() == [1] and np.isnan(c.log_q).all()
    with pytest.raises(InputError, match="grasp_choice"):
        pick_candidates(rec, np.eye(4), 0, choice="best")


def test_feedback_adds_each_try_once():
    """Property: one feedback entry is one try — in the stored grasp's record and in the
    density (a density made from the record does not count the same try twice)."""
    from oac_drake.systems.object_memory import _with_feedback

    rec = two_sided_record(fail_a=2, succeed_b=1)
    kb = KnowledgeBase((rec,))
    assert len(rec.density()) == 3
    kb1 = _with_feedback(kb, "object_1", 1, True)                # a stored grasp, record mode
    assert kb1.get("object_1").grasps[1].tries == 2
    assert len(kb1.get("object_1").grasp_density) == 4
    c = pick_candidates(kb1.get("object_1"), np.eye(4), 0, choice="density", n_samples=8,
                        seed=0)
    kb2 = _with_feedback(kb1, *c.feedback("object_1", int(c.ids[0]), False))
    d = kb2.get("object_1").grasp_density
    assert len(d) == 5 and not d.successes[-1]
    assert [g.tries for g in kb2.get("object_1").grasps] == [2, 2]   # no stored grasp counted
    assert _with_feedback(kb2, "object_9", 0, True) is kb2          # an unknown id: nothing


class _Log:
    def __init__(self, z):           # name -> (z at t_start, z at t_end)
        self.z = z

    def positions_at(self, t):
        return {n: np.array([0.0, 0.0, v[0] if t < 1.0 else v[1]]) for n, v in self.z.items()}


def _attempt(success=True, false_success=False):
    return SimpleNamespace(success=success, false_success=false_success, t_start=0.0,
                           t_end=2.0)


def test_one_scoring_rule_for_both_arms():
    """attempt_lifted: judged held AND the intended true object rose >= 5 cm during the
    attempt; a held verdict on another object, a false success or a small rise do not count."""
    from oac_drake.oac.lifecycle import attempt_lifted

    log = _Log({"can": (0.0, 0.12), "box": (0.0, 0.01)})
    assert attempt_lifted(log, _attempt(), "can")
    assert not attempt_lifted(log, _attempt(), "box")           # it did not rise
    assert not attempt_lifted(log, _attempt(success=False), "can")
    assert not attempt_lifted(log, _attempt(false_success=True), "can")
    assert not attempt_lifted(log, _attempt(), None)
    assert not attempt_lifted(log, _attempt(), "duck")           # not in the log


def test_pick_first_attempts_segments_the_attempts_by_pick():
    from oac_drake.oac.lifecycle import pick_first_attempts

    atts = ["a0", "a1", "a2", "a3"]
    got = pick_first_attempts([("x", False, 2), ("y", True, 1), ("z", False, 0),
                               ("w", True, 1)], atts)
    assert got == [("x", "a0"), ("y", "a2"), ("z", None), ("w", "a3")]


def test_paired_comparison_mcnemar():
    """Pairs are (scene, object) tried by both arms; McNemar's exact test on the discordant
    pairs: 10 re-grasp-only wins and none the other way is significant, 3 vs 2 is not."""
    from oac_drake.benchmarks.lifecycle import paired_comparison

    def rows(n10, n01, n11):
        out = []
        spec = [(True, False)] * n10 + [(False, True)] * n01 + [(True, True)] * n11
        for e, (r, f) in enumerate(spec):
            out.append(dict(episode=e,
                            regrasp_attempts=[dict(object_id="a", first_attempt_lifted=r),
                                              dict(object_id="a", first_attempt_lifted=False)],
                            reflex_baseline=[dict(object_id="a", first_attempt_lifted=f),
                                             dict(object_id="b", first_attempt_lifted=True)]))
        return out

    p = paired_comparison(rows(10, 0, 20))
    assert p["pairs"] == 30 and p["regrasp_only"] == 10 and p["reflex_only"] == 0
    assert p["mcnemar_p"] < 0.01 and p["regrasp"] == 1.0
    q = paired_comparison(rows(3, 2, 25))
    assert q["mcnemar_p"] > 0.5


def test_recognition_rules_scored_on_the_same_hypotheses():
    from oac_drake.oac.lifecycle import recognition_rule_summary

    recs = [dict(hypothesis=0, true_id="object_1", said="object_1", correct=True,
                 rules=dict(shape=dict(said="object_2", correct=False),
                            appearance=dict(said="object_1", correct=True),
                            fused=dict(said="object_1", correct=True))),
            dict(hypothesis=1, true_id=None, said=None, correct=True,
                 rules=dict(shape=dict(said="object_1", correct=False),
                            appearance=dict(said=None, correct=True),
                            fused=dict(said=None, correct=True))),
            dict(hypothesis=None, true_id="object_2", said=None, correct=False)]
    s = recognition_rule_summary(recs)
    assert s["recognition_accuracy_fused"] == pytest.approx(2 / 3)
    assert s["recognition_accuracy_shape"] == 0.0
    assert s["unknown_false_accept_shape"] == 1.0 and s["unknown_false_accept_fused"] == 0.0
    assert s["unknown_hypotheses"] == 1


def test_an_object_born_twice_is_recognised_by_either_memory():
    """Scoring (ground truth): when explore gave the can two births (object_2, object_5),
    naming either memory is a correct recognition of the can; naming the block's memory is
    wrong; "unknown" is right only for an object never learned."""
    from oac_drake.oac.lifecycle import born_from, said_correctly

    ids = {"object_1": "block", "object_2": "can", "object_5": "can"}
    assert born_from("can", ids) == ["object_2", "object_5"]
    assert said_correctly("object_2", "can", ids) and said_correctly("object_5", "can", ids)
    assert not said_correctly("object_1", "can", ids)
    assert not said_correctly(None, "can", ids)
    assert said_correctly(None, "duck", ids) and not said_correctly("object_1", "duck", ids)


def test_fuse_alternatives_are_the_other_rules_on_the_same_evidence():
    """Two known objects of one size, told apart by appearance only: shape alone takes the
    first in memory order, the fused and appearance rules the one whose views match."""
    from oac_drake.cognition.recognition import Hypothesis, fuse

    a = SimpleNamespace(id="object_1", height=0.05, footprint=0.05)
    b = SimpleNamespace(id="object_2", height=0.05, footprint=0.05)
    kb = SimpleNamespace(ids=("object_1", "object_2"), get=lambda k: {"object_1": a,
                                                                      "object_2": b}[k],
                         nim_class_ids=())
    gng = SimpleNamespace(objects=("object_2",), activations=(1.0,), sq_distance=2.0,
                          object_sq_distances=True, threshold=10.0,
                          object_sq_distance=lambda k: {"object_1": 40.0, "object_2": 2.0}[k])
    h = Hypothesis(0, np.zeros(0, int), np.zeros(3), height=0.05, footprint=0.04)
    r = fuse(kb, gng, hypothesis=h, alternatives=True)
    assert r.object_id == "object_2"
    assert r.alternatives == dict(shape="object_1", appearance="object_2", fused="object_2")
    assert fuse(kb, gng, hypothesis=h).alternatives == {}


def test_identities_file_round_trip_and_errors(tmp_path):
    from oac_drake.oac.lifecycle import IDENTITIES_FILE, load_identities, save_identities

    assert load_identities(tmp_path) == ({}, {})
    X = np.eye(4)
    X[:3, 3] = [0.1, 0.2, 0.0]
    save_identities(tmp_path, {"object_1": "can"}, {"object_1": X})
    ids, Xs = load_identities(tmp_path)
    assert ids == {"object_1": "can"}
    np.testing.assert_allclose(Xs["object_1"], X)
    (tmp_path / IDENTITIES_FILE).write_text('{"identities": 3}')
    with pytest.raises(DataError, match=IDENTITIES_FILE):
        load_identities(tmp_path)


def test_reject_channels_rank_without_rejecting():
    """A channel outside ``reject_channels`` ranks but cannot reject: NIM far (r = 1.6) but GNG
    near (r = 0.2) is unknown when both may reject and the object when only GNG may; between
    two accepted objects the NIM distances still decide."""
    from oac_drake.cognition.recognition import Appearance, FusionParams, decide

    ids = ["object_1", "object_2"]
    shapes = [SimpleNamespace(height=0.05, footprint=0.05)] * 2
    app = Appearance(gng_sq_distances=np.array([2.0, 2.5]), gng_threshold=10.0,
                     gng_activations=np.array([0.0, 1.0]),
                     nim_sq_distances=np.array([1.6, 3.0]), nim_threshold=1.0)
    assert decide(ids, shapes, None, app).object_id is None
    r = decide(ids, shapes, None, app, params=FusionParams(reject_channels=("gng",)))
    assert r.object_id == "object_1"          # NIM (1.6 vs 3.0) outweighs GNG (0.20 vs 0.25)
    with pytest.raises(InputError, match="reject_channels"):
        FusionParams(reject_channels=("sift",))


def test_segment_objects_indices_are_positions_after_dropping():
    """Regression (a recogniser crash on a development scene): a point group without enough
    primitives is dropped, and the hypotheses after it are indexed by their position in the
    list, as the recogniser and the evaluation index them."""
    from oac_drake.cognition.recognition import segment_objects

    rng = np.random.default_rng(0)

    def blob(x, y, n):
        return np.c_[rng.uniform(x - 0.02, x + 0.02, n), rng.uniform(y - 0.02, y + 0.02, n),
                     rng.uniform(0.01, 0.05, n)]

    cloud = np.vstack([blob(0.0, 0.0, 600), blob(0.2, 0.0, 400), blob(-0.2, 0.1, 300)])
    X = np.vstack([blob(0.0, 0.0, 5), blob(-0.2, 0.1, 5)])      # none on the middle group
    n = len(X)
    P = Primitives3D(X, np.tile([1.0, 0, 0], (n, 1)), np.zeros(n), np.full((n, 3, 3), 0.5),
                     np.ones(n), np.full(n, 0.01), "W")
    hyps = segment_objects(P, cloud)
    assert len(hyps) == 2 and [h.index for h in hyps] == [0, 1]
    assert hyps[1].centroid_W[0] < -0.1          # the third group, now at position 1


def test_lifecycle_pose_error_takes_the_nearest_symmetric_turn():
    """Regression (bench lifecycle reported a 90° median on a block localised well): with the
    grasp frame O near the vertical axis, a block's estimate a 90° turn away from the truth is
    the same pose (order 4): error ~0° and the axis point's offset, not 90°; a 30° turn is
    30° off; a cylinder (order 0) is never off in yaw."""
    from oac_drake.oac.lifecycle import pose_error

    def Rz(deg, p=(0.0, 0.0, 0.0)):
        X = np.eye(4)
        a = np.deg2rad(deg)
        X[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        X[:3, 3] = p
        return X

    X_WT = Rz(20.0, (0.1, 0.05, 0.0))
    X_TO = np.eye(4)
    X_TO[:3, 3] = [0.0003, -0.0002, 0.09]             # G at the grasp: 0.36 mm off the axis
    X_est = X_WT @ Rz(90.0) @ X_TO
    X_est[:3, 3] += [0.002, 0.0, 0.0]
    t, r = pose_error(X_est, X_WT, X_TO, 4)
    assert r < 1e-6 and abs(t - 0.002) < 1e-3
    t, r = pose_error(X_WT @ Rz(30.0) @ X_TO, X_WT, X_TO, 4)
    assert r == pytest.approx(30.0, abs=1e-6)
    assert pose_error(X_WT @ Rz(33.3) @ X_TO, X_WT, X_TO, 0)[1] < 0.6


def test_recognise_settings_that_cannot_work_are_refused_by_name():
    """A recognise task with an unknown grasp choice or planner, a zero attempt budget or a
    negative tolerance is refused when the settings are made, naming the field; the defaults
    and both grasp choices are accepted."""
    from oac_drake.errors import InputError
    from oac_drake.systems.recognise_sequencer import RecogniseConfig

    RecogniseConfig()
    RecogniseConfig(grasp_choice="record", planner="fixed-order", bin_capacity=2)
    for bad, field in ((dict(grasp_choice="best"), "grasp_choice"),
                       (dict(planner="greedy"), "planner"),
                       (dict(max_attempts=0), "max_attempts"),
                       (dict(density_samples=2.5), "density_samples"),
                       (dict(bin_capacity=0), "bin_capacity"),
                       (dict(effect_tolerance=-0.01), "effect_tolerance"),
                       (dict(relocalise_radius=float("nan")), "relocalise_radius"),
                       (dict(period=0.0), "period")):
        with pytest.raises(InputError, match=f"recognise.{field}"):
            RecogniseConfig(**bad)


def test_a_pose_in_a_look_alikes_hypothesis_is_a_recognition_error_not_a_pose():
    """Two hypotheses are both recognised as object_1 (the block and its blue look-alike);
    the recogniser localises the one with the better score, here the look-alike's (hyp 1).
    That estimate is not scored as a pose of the block (it is a recognition error), even
    though hypothesis 0 was recognised correctly; when the better-scored one is the block's,
    it is scored."""
    from oac_drake.cognition.recognition import Recognition, localised_hypotheses
    from oac_drake.oac.lifecycle import pose_scored

    def rec(h, oid, score):
        return Recognition(h, oid, {oid: score} if oid else {}, None, 0.0, None, 0)

    recs = [rec(0, "object_1", 0.4), rec(1, "object_1", 0.7), rec(2, None, 0.0)]
    where = localised_hypotheses(recs)
    assert where == {"object_1": 1}
    by_hyp = {0: dict(said="object_1", correct=True), 1: dict(said="object_1", correct=False),
              2: dict(said=None, correct=True)}
    assert not pose_scored("object_1", where, by_hyp)
    recs[0] = rec(0, "object_1", 0.9)
    assert pose_scored("object_1", localised_hypotheses(recs), by_hyp)
    assert not pose_scored("object_2", where, by_hyp)
