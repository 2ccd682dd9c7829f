"""Paper E §3 (EGAs) and paper C (MVBB, fit-and-split, box grasps, grasp quality) (no pydrake)."""
