"""Supervisor helpers (no simulation): rotation schedule, scene-change test, records, JSON."""

import json

import numpy as np

from oac_drake.oac import birth as B
from oac_drake.oac.records import AttemptRecord, OacRecord


def test_rotation_schedule_5deg_steps_about_two_axes():
    R0 = np.diag([1.0, -1.0, -1.0])            # top-down gripper
    cfg = B.BirthConfig(frames=10, yaw_fraction=0.6)
    Rs = B.rotation_schedule(cfg, R0)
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
    assert not B.scene_changed(a, b, 0.002)
    b[10:14, 10:14] = 200
    assert B.scene_changed(a, b, 0.002)
    assert not B.scene_changed(a, b, 0.01)


def test_records_and_summary_are_json():
    att = AttemptRecord(0, 0, 4, [0.0] * 7, True, "holding", 0.05, [0.07, 0.05], ["block"], 1.0)
    rec = OacRecord("grasp_reflex", "pair", "EGA4", "width", "holding", True)
    res = B.BirthResult(False, "every EGA failed (1 attempts)", attempts=[att], oac_records=[rec])
    s = B.birth_summary(res, dict(alpha=float("nan")))
    text = json.dumps(s)
    assert '"alpha": null' in text and s["num_attempts"] == 1 and s["born"] is False
