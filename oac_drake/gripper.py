"""The Schunk PG 70 parallel-jaw gripper: dimensions, bounding boxes and its SDF (no pydrake).

Frames
------
* B (``pg70_body``): the flange frame. +z points out of the arm's flange, through the housing,
  towards the fingers.
* G (``grasp_frame``): the grasp centre, midway between the two finger pads at the pads' centre.
  +z is the approach direction (same as B's +z), +y is the closing axis (the jaws move along ±y),
  x = y × z. ``X_BG`` is a pure translation along z by :data:`FLANGE_TO_GRASP`.

The jaws are two prismatic joints (``left_jaw_joint`` on +y, ``right_jaw_joint`` on -y), each
0…35 mm, q = 0 closed. The jaw width (opening between the pads) is ``q_left + q_right`` and ranges
over 0…70 mm as the real PG 70. Closing is force-limited: each jaw actuator has an effort limit
(:data:`GRIP_FORCE_N`) that Drake's SAP solver enforces on the PD-controlled actuator, so a closing
jaw pushes with at most that force and stops at the object surface; the measured width then equals
the object width (to within the contact compliance).

The bounding boxes (:func:`gripper_boxes_G`) are the three boxes of paper E, Fig. 7 (housing and two
fingers), used to eliminate primitives that belong to the gripper and to check grasp hypotheses for
collisions with the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.sdf_util import proximity_xml, write_text
from oac_drake.resources import model_path

MAX_OPENING = 0.070          # m, full jaw width
JAW_TRAVEL = MAX_OPENING / 2  # m, per jaw
GRIP_FORCE_N = 40.0           # N, effort limit per jaw (force-limited closing)
HOUSING_SIZE = np.array([0.060, 0.100, 0.095])   # x, y, z (m)
FINGER_SIZE = np.array([0.020, 0.012, 0.060])    # x, y (thickness), z (length)
PAD_DEPTH = 0.030            # m, the finger pad is the last 30 mm of the finger
PAD_SPHERE_RADIUS = 0.001   # m, contact points at the pad corners (see pg70_sdf_string)
FLANGE_TO_GRASP = float(HOUSING_SIZE[2] + FINGER_SIZE[2] - PAD_DEPTH / 2)  # B→G along z
HOUSING_MASS = 1.2
FINGER_MASS = 0.05

PG70_SDF_PATH = model_path("pg70", "pg70.sdf")


@dataclass(frozen=True)
class GripperBox:
    """An axis-aligned box in the gripper frame G: centre, half extents and a name."""

    center_G: np.ndarray
    half_extents: np.ndarray
    name: str


def X_BG() -> np.ndarray:
    """Pose of the grasp frame G in the flange frame B (4×4)."""
    T = np.eye(4)
    T[2, 3] = FLANGE_TO_GRASP
    return T


def gripper_boxes_G(opening: float = MAX_OPENING, margin: float = 0.0) -> list[GripperBox]:
    """Bounding boxes (in G) of the housing and both fingers at jaw width ``opening`` (m).

    ``margin`` inflates every box on all sides (m), e.g. to eliminate primitives near the gripper.
    """
    w = float(np.clip(opening, 0.0, MAX_OPENING))
    m = float(margin)
    zb = -FLANGE_TO_GRASP  # flange plane in G
    housing = GripperBox(np.array([0.0, 0.0, zb + HOUSING_SIZE[2] / 2]),
                         HOUSING_SIZE / 2 + m, "housing")
    fz = zb + HOUSING_SIZE[2] + FINGER_SIZE[2] / 2
    fy = w / 2 + FINGER_SIZE[1] / 2
    left = GripperBox(np.array([0.0, fy, fz]), FINGER_SIZE / 2 + m, "left_finger")
    right = GripperBox(np.array([0.0, -fy, fz]), FINGER_SIZE / 2 + m, "right_finger")
    return [housing, left, right]


def points_in_gripper_boxes(p_G: np.ndarray, opening: float = MAX_OPENING,
                            margin: float = 0.0) -> np.ndarray:
    """Boolean mask (N,) of points (N, 3) given in G that lie inside any gripper box."""
    p = np.asarray(p_G, float).reshape(-1, 3)
    inside = np.zeros(len(p), bool)
    for b in gripper_boxes_G(opening, margin):
        inside |= np.all(np.abs(p - b.center_G) <= b.half_extents, axis=1)
    return inside


def _box_inertia(m, s):
    x, y, z = s
    return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)


def pg70_sdf_string() -> str:
    """The SDF of the PG 70 (model ``pg70``) as written to :data:`PG70_SDF_PATH`."""
    hx, hy, hz = HOUSING_SIZE
    fx, fy, fz = FINGER_SIZE
    ih = _box_inertia(HOUSING_MASS, HOUSING_SIZE)
    i_f = _box_inertia(FINGER_MASS, FINGER_SIZE)
    finger_z = hz + fz / 2
    pad_z = hz + fz - PAD_DEPTH / 2

    def pad_points(sign):
        # Small spheres flush with the pad's inner face at its four corners: point contact between
        # the pad box and a box object is one point, about which a held object would pivot; the
        # corner points give the pad a contact area (torsional friction), as a real pad has.
        r = PAD_SPHERE_RADIUS
        out = []
        for k, (sx, sz) in enumerate([(-1, -1), (-1, 1), (1, -1), (1, 1)]):
            x = sx * (fx / 2 - r)
            z = pad_z + sz * (PAD_DEPTH / 2 - r)
            out.append(f"""
      <collision name="pad_point_{k}">
        <pose>{x:.4f} {sign * r:.4f} {z:.4f} 0 0 0</pose>
        <geometry><sphere><radius>{r}</radius></sphere></geometry>
{proximity_xml(1.0)}
      </collision>""")
        return "".join(out)

    def finger(name, sign):
        # link frame coincides with B at q = 0; the finger's inner face sits at y = 0 when closed
        cy = sign * fy / 2
        return f"""
    <link name="{name}">
      <pose relative_to="pg70_body">0 0 0 0 0 0</pose>
      <inertial>
        <pose>0 {cy:.4f} {finger_z:.4f} 0 0 0</pose>
        <mass>{FINGER_MASS}</mass>
        <inertia><ixx>{i_f[0]:.3e}</ixx><iyy>{i_f[1]:.3e}</iyy><izz>{i_f[2]:.3e}</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <visual name="visual">
        <pose>0 {cy:.4f} {finger_z:.4f} 0 0 0</pose>
        <geometry><box><size>{fx} {fy} {fz}</size></box></geometry>
        <material><diffuse>0.25 0.25 0.28 1</diffuse></material>
      </visual>
      <collision name="finger_collision">
        <pose>0 {cy:.4f} {finger_z - PAD_DEPTH / 2:.4f} 0 0 0</pose>
        <geometry><box><size>{fx} {fy} {fz - PAD_DEPTH}</size></box></geometry>
      </collision>
      <collision name="pad_collision">
        <pose>0 {cy:.4f} {pad_z:.4f} 0 0 0</pose>
        <geometry><box><size>{fx} {fy} {PAD_DEPTH}</size></box></geometry>
{proximity_xml(1.0)}
      </collision>{pad_points(sign)}
    </link>
    <joint name="{name}_joint" type="prismatic">
      <parent>pg70_body</parent>
      <child>{name}</child>
      <axis>
        <xyz expressed_in="pg70_body">0 {sign} 0</xyz>
        <limit><lower>0</lower><upper>{JAW_TRAVEL}</upper><effort>{GRIP_FORCE_N}</effort>
          <velocity>0.2</velocity></limit>
        <dynamics><damping>2.0</damping></dynamics>
      </axis>
    </joint>"""

    return f"""<?xml version="1.0"?>
<!-- Schunk PG 70 parallel-jaw gripper, written by oac_drake/gripper.py (do not edit by hand:
     regenerate with `python -m oac_drake.gripper`). Frames: see oac_drake/gripper.py. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="pg70">
    <link name="pg70_body">
      <inertial>
        <pose>0 0 {hz / 2:.4f} 0 0 0</pose>
        <mass>{HOUSING_MASS}</mass>
        <inertia><ixx>{ih[0]:.3e}</ixx><iyy>{ih[1]:.3e}</iyy><izz>{ih[2]:.3e}</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <visual name="housing">
        <pose>0 0 {hz / 2:.4f} 0 0 0</pose>
        <geometry><box><size>{hx} {hy} {hz}</size></box></geometry>
        <material><diffuse>0.55 0.6 0.65 1</diffuse></material>
      </visual>
      <collision name="housing_collision">
        <pose>0 0 {hz / 2:.4f} 0 0 0</pose>
        <geometry><box><size>{hx} {hy} {hz}</size></box></geometry>
      </collision>
    </link>
    <frame name="grasp_frame" attached_to="pg70_body">
      <pose>0 0 {FLANGE_TO_GRASP:.4f} 0 0 0</pose>
    </frame>{finger("left_jaw", 1)}{finger("right_jaw", -1)}
  </model>
</sdf>
"""


def write_sdf(path: Path = PG70_SDF_PATH) -> Path:
    return write_text(path, pg70_sdf_string())


if __name__ == "__main__":
    print(write_sdf())
