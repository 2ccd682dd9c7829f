# The default scene: a few everyday objects on the table in front of the arm, seen by the stereo
# head. World frame: table top at z = 0, arm base at (0, -0.45, 0). See oac_drake/scenario.py.
seed: 0
objects:
  - {name: block, model: block, position: [0.0, -0.05, 0.0], rpy_deg: [0, 0, 20]}
  - {name: can, model: can, position: [0.16, 0.05, 0.0]}
  - {name: box, model: box, position: [-0.17, 0.05, 0.0], rpy_deg: [0, 0, 90]}
  - {name: mug, model: mug, position: [0.05, 0.16, 0.0], rpy_deg: [0, 0, -30]}
# The life cycle's new scene (oac-drake run): the experiment re-places the objects above at
# random free spots (seeded), adds two objects never seen before, and asks for every known
# object in the bin (the known-objects area at the table's right side).
recognise:
  seed: 100
  goal: all-in:bin
  objects:
    - {name: duck, model: duck}
    - {name: cone, model: cone}
