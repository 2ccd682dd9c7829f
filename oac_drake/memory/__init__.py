"""Paper D (CCH, growing neural gas) and paper B (NIM-CLASS, NIM-CLASS^TD) (no pydrake)."""
