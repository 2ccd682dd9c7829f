# Household scene of user-style mesh files, loaded through the `mesh:` path (see
# oac_drake/geometry/mesh_import.py): each file is in a format users bring, made reproducibly by
# oac_drake/models/generate_models.py (write_household):
#   mug.obj    quads and n-gons, no vertex normals, two groups (body, handle), colour in mug.mtl
#   bowl.stl   binary STL in millimetres (scale 0.001), a shell with a rolled rim, no colour
#   bottle.glb two parts (body, cap) with PBR colours, y up as glTF has it (roll 90 deg)
#   toy.ply    vertex colours, open underneath (not closed)
# Collision: convex pieces (CoACD), so the mug's rim and handle and the bowl's rim can be pinched.
# Masses come from the mesh volume at 600 kg/m^3 unless given.
seed: 0
objects:
  - {name: mug, mesh: ../models/household/mug.obj, position: [0.13, 0.08, 0.0], rpy_deg: [0, 0, 150]}
  - {name: bowl, mesh: ../models/household/bowl.stl, scale: 0.001, position: [-0.13, 0.06, 0.0], color: [0.2, 0.6, 0.55]}
  - {name: bottle, mesh: ../models/household/bottle.glb, position: [0.0, -0.05, 0.0], rpy_deg: [90, 0, 0], mass: 0.3}
  - {name: toy, mesh: ../models/household/toy.ply, position: [0.02, 0.16, 0.0], rpy_deg: [0, 0, 30]}
