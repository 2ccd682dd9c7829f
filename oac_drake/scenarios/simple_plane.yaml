# Paper E's "simple plane" scene (§3.3, Fig. 4a): one flat object alone, its edges free to be
# pinched. The board (160 x 120 x 8 mm) stands on a stem 7 cm above the table so that a finger of
# the PG 70 fits under its edge; a board lying flat on the table cannot be picked up by a
# parallel-jaw gripper at all.
seed: 0
objects:
  - {name: plate, model: plate, position: [0.0, 0.02, 0.0], rpy_deg: [0, 0, 15]}
