"""Sequencing helpers (no simulation): rotation schedule, scene-change test, records, JSON."""

import json

import numpy as np

from oac_drake.jsonio import dumps
from oac_drake.oac.episode import EpisodeResult, birth_summary
from oac_drake.cognition.records import AttemptRecord, OacRecord
from oac_drake.station.planning import rotation_schedule
from oac_drake.systems.grasp_executor import scene_changed


def test_rotation_schedule_5deg_steps_about_two_axes():
    R0 = np.diag([1.0, -1.0, -1.0])            # top-down gripper
    Rs = rotation_schedule(R0, frames=10, step_deg=5.0, yaw_fraction=0.6)
    assert len(Rs) == 10
    np.testing.assert_allclose(Rs[0], R0)
    for a, b in zip(Rs, Rs[1:]):
        ang = np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)))
        assert abs(ang - 5.0) < 1e-6
        np.testing.assert_allclose(b.T @ b, np.eye(3), atol=1e-12)
    # the first 6 frames turn about the vertical axis: the approach stays vertical
    for R in Rs[:6]:
        np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)
    # then about the gripper's x axis, which stays horizontal: gravity's torque about the
    # closing axis y_G is ∝ g·x_G = 0, so the held object does not pivot between the pads
    for R in Rs[6:]:
        assert abs(R[2, 0]) < 1e-12 and abs(R[2, 2]) < 1.0 - 1e-6


def test_scene_changed():
    a = np.full((48, 64, 3), 100, np.uint8)
    b = a.copy()
    assert not scene_changed(a, b, 0.002)
    b[10:14, 10:14] = 200
    assert scene_changed(a, b, 0.002)
    assert not scene_changed(a, b, 0.01)


def test_records_and_summary_are_json():
    att = AttemptRecord(0, 0, 4, [0.0] * 7, True, "holding", 0.05, [0.07, 0.05], ["block"], 1.0)
    rec = OacRecord("grasp_reflex", "pair", "EGA4", "width", "holding", True)
    res = EpisodeResult(False, "every EGA failed (1 attempts)", "failed", attempts=[att],
                        oac_records=[rec])
    s = birth_summary(res, dict(alpha=float("nan")))
    text = dumps(s)
    json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))  # strict
    assert '"alpha": null' in text and s["num_attempts"] == 1 and s["born"] is False
