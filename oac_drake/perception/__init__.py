"""Paper E §2: 2D/3D multi-modal primitives, stereo, perceptual relations (no pydrake)."""
