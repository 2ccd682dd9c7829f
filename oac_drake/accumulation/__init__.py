"""Paper E §4: RBM prediction, Bayesian confidence (Eq. 7), gripper elimination (no pydrake)."""
