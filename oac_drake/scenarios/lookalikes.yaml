# Recognition that needs appearance (issue 21): two known objects of one size that differ only
# in colour (block, block_blue), beside the can and the box. The recognise scene of this
# scenario (oac_drake.oac.lifecycle.lookalike_scene) adds look-alikes of the known objects'
# sizes (block_striped, can_red or can_label, box_blue or box_handle: oac_drake.objects.LOOKALIKES)
# and the duck, an object of another size never seen before.
seed: 0
objects:
  - {name: block, model: block, position: [0.0, -0.05, 0.0], rpy_deg: [0, 0, 20]}
  - {name: block_blue, model: block_blue, position: [0.08, 0.15, 0.0], rpy_deg: [0, 0, -15]}
  - {name: can, model: can, position: [0.16, 0.05, 0.0]}
  - {name: box, model: box, position: [-0.17, 0.05, 0.0], rpy_deg: [0, 0, 90]}
recognise:
  seed: 100
  goal: all-in:bin
  objects:
    - {name: duck, model: duck}
