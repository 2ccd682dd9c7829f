# Paper E's "simple plane" scene: one flat object alone on the table.
seed: 0
objects:
  - {name: book, model: book, position: [0.0, 0.0, 0.0], rpy_deg: [0, 0, 15]}
