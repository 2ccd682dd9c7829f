"""SE(3) helpers, point-cloud I/O, quaternion math (numpy only)."""
