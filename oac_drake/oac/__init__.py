"""The OAC diagram: its builder, its configuration, running and evaluating episodes, the life cycle."""
