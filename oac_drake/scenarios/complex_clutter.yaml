# Paper E's complex scene: several objects touching each other.
seed: 0
objects:
  - {name: box, model: box, position: [-0.06, 0.02, 0.0], rpy_deg: [0, 0, 90]}
  - {name: can, model: can, position: [0.025, 0.08, 0.0]}
  - {name: block, model: block, position: [0.03, -0.02, 0.0], rpy_deg: [0, 0, 10]}
  - {name: bottle, model: bottle, position: [0.10, 0.05, 0.0]}
  - {name: book, model: book, position: [0.0, -0.19, 0.0], rpy_deg: [0, 0, 90]}
  - {name: mug, model: mug, position: [-0.07, 0.13, 0.0], rpy_deg: [0, 0, 200]}
  - {name: ball, model: ball, position: [0.105, -0.03, 0.0]}
