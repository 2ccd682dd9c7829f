"""A 6-DOF industrial arm in the class of the Stäubli RX60 (paper E's robot), as SDF (no pydrake).

Kinematics (zero configuration: arm straight up, every joint frame aligned with the base frame):

=====  ============  =====================================  ==============
joint  axis          offset from previous joint (m)          limits (deg)
=====  ============  =====================================  ==============
j1     z (base yaw)  base at z = 0                           ±160
j2     y (shoulder)  (0, 0, SHOULDER_HEIGHT)                 ±127.5
j3     y (elbow)     (0, 0, UPPER_ARM)                       ±142.5
j4     z (forearm)   (0, 0, FOREARM/2)                       ±270
j5     y (wrist)     (0, 0, FOREARM/2) = wrist centre        -121 … +132
j6     z (flange)    (0, 0, 0) ; flange at WRIST_TO_FLANGE   ±270
=====  ============  =====================================  ==============

The RX60 has 0.29 m / 0.31 m links and 0.6 m reach; this arm is scaled up slightly (0.35 m /
0.35 m, shoulder–flange 0.78 m) so that, with the PG 70 mounted, it reaches the whole workspace
in front of the stereo head (the architecture's 0.6–0.9 m class). Collision geometry: one
cylinder per link; collisions among the arm's own links are filtered (adjacent links overlap at
the joints by construction) except wrist/flange vs base and shoulder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from oac_drake.sdf_util import write_text
from oac_drake.resources import model_path

SHOULDER_HEIGHT = 0.35
UPPER_ARM = 0.35
FOREARM = 0.35
WRIST_TO_FLANGE = 0.08
REACH = UPPER_ARM + FOREARM + WRIST_TO_FLANGE
JOINT_LIMITS_DEG = np.array([[-160, 160], [-127.5, 127.5], [-142.5, 142.5], [-270, 270],
                             [-121, 132], [-270, 270]], float)
EFFORT_LIMITS = np.array([250.0, 250.0, 120.0, 40.0, 40.0, 20.0])
VELOCITY_LIMITS = np.deg2rad([287, 287, 319, 576, 461, 1074])  # RX60 datasheet, deg/s
LINK_MASSES = np.array([9.0, 7.0, 3.5, 1.5, 1.0, 0.3])
ARM_SDF_PATH = model_path("arm", "rx60_like.sdf")
JOINT_NAMES = [f"j{i}" for i in range(1, 7)]
LINK_NAMES = ["base"] + [f"link{i}" for i in range(1, 7)]


def _cyl_inertia(m, r, h):
    ixx = m * (3 * r * r + h * h) / 12
    return ixx, ixx, m * r * r / 2


def arm_sdf_string() -> str:
    # per link: (parent joint offset in parent link frame, axis, collision/visual cylinder
    # (radius, length, z-centre in link frame), colour)
    orange = "0.95 0.55 0.1 1"
    grey = "0.35 0.35 0.38 1"
    links = [
        ("link1", (0, 0, 0), (0, 0, 1), (0.085, SHOULDER_HEIGHT - 0.12, (SHOULDER_HEIGHT + 0.12) / 2), orange),
        ("link2", (0, 0, SHOULDER_HEIGHT), (0, 1, 0), (0.06, UPPER_ARM, UPPER_ARM / 2), orange),
        ("link3", (0, 0, UPPER_ARM), (0, 1, 0), (0.05, FOREARM / 2, FOREARM / 4), orange),
        ("link4", (0, 0, FOREARM / 2), (0, 0, 1), (0.042, FOREARM / 2 - 0.03, FOREARM / 4 - 0.015), orange),
        ("link5", (0, 0, FOREARM / 2), (0, 1, 0), (0.038, 0.06, 0.02), grey),
        ("link6", (0, 0, 0), (0, 0, 1), (0.032, 0.02, WRIST_TO_FLANGE - 0.01), grey),
    ]
    out = []
    out.append(f"""    <link name="base">
      <inertial><mass>20</mass><inertia><ixx>0.2</ixx><iyy>0.2</iyy><izz>0.2</izz>
        <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
      <visual name="visual"><pose>0 0 0.06 0 0 0</pose>
        <geometry><cylinder><radius>0.11</radius><length>0.12</length></cylinder></geometry>
        <material><diffuse>{grey}</diffuse></material></visual>
      <collision name="collision"><pose>0 0 0.06 0 0 0</pose>
        <geometry><cylinder><radius>0.11</radius><length>0.12</length></cylinder></geometry></collision>
    </link>""")
    parent = "base"
    z_acc = 0.0
    for i, (name, off, axis, (r, h, zc), col) in enumerate(links):
        z_acc += off[2]
        m = LINK_MASSES[i]
        ix, iy, iz = _cyl_inertia(m, r, h)
        lo, hi = np.deg2rad(JOINT_LIMITS_DEG[i])
        out.append(f"""    <link name="{name}">
      <pose relative_to="base">0 0 {z_acc:.4f} 0 0 0</pose>
      <inertial><pose>0 0 {zc:.4f} 0 0 0</pose><mass>{m}</mass>
        <inertia><ixx>{ix:.4e}</ixx><iyy>{iy:.4e}</iyy><izz>{iz:.4e}</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
      <visual name="visual"><pose>0 0 {zc:.4f} 0 0 0</pose>
        <geometry><cylinder><radius>{r}</radius><length>{h:.4f}</length></cylinder></geometry>
        <material><diffuse>{col}</diffuse></material></visual>
      <collision name="collision"><pose>0 0 {zc:.4f} 0 0 0</pose>
        <geometry><cylinder><radius>{r}</radius><length>{h:.4f}</length></cylinder></geometry></collision>""")
        if axis == (0, 1, 0):  # a joint housing across the pitch axis
            out.append(f"""      <visual name="joint_housing"><pose>0 0 0 1.5708 0 0</pose>
        <geometry><cylinder><radius>{r + 0.01:.3f}</radius><length>{2 * r + 0.03:.3f}</length></cylinder></geometry>
        <material><diffuse>{grey}</diffuse></material></visual>""")
        out.append("    </link>")
        out.append(f"""    <joint name="j{i + 1}" type="revolute">
      <parent>{parent}</parent><child>{name}</child>
      <axis><xyz>{axis[0]} {axis[1]} {axis[2]}</xyz>
        <limit><lower>{lo:.5f}</lower><upper>{hi:.5f}</upper><effort>{EFFORT_LIMITS[i]}</effort>
          <velocity>{VELOCITY_LIMITS[i]:.3f}</velocity></limit>
        <dynamics><damping>0.5</damping></dynamics></axis>
    </joint>""")
        parent = name
    body = "\n".join(out)
    return f"""<?xml version="1.0"?>
<!-- 6-DOF arm in the class of the Staubli RX60; written by oac_drake/arm.py (regenerate with
     `python -m oac_drake.arm`). -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="arm">
{body}
    <frame name="flange" attached_to="link6">
      <pose>0 0 {WRIST_TO_FLANGE} 0 0 0</pose>
    </frame>
  </model>
</sdf>
"""


def write_sdf(path: Path = ARM_SDF_PATH) -> Path:
    return write_text(path, arm_sdf_string())


if __name__ == "__main__":
    print(write_sdf())
