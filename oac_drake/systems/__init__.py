"""Drake LeafSystems, thin wrappers over the cores."""
