"""Paper A: SE(3) kernel densities, feature hierarchy, nonparametric belief propagation (no pydrake)."""
