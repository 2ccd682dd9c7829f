"""Small SDF-writing helpers shared by the model generators (arm, gripper, table, objects)."""

from __future__ import annotations

from pathlib import Path

CONTACT_STIFFNESS = 2e5      # N/m, point-contact stiffness of every collision geometry
HUNT_CROSSLEY = 5.0          # s/m


def proximity_xml(mu: float, indent: int = 8) -> str:
    """``<drake:proximity_properties>`` with friction ``mu`` and the project's contact stiffness."""
    pad = " " * indent
    return (f"{pad}<drake:proximity_properties>\n"
            f"{pad}  <drake:mu_dynamic>{mu}</drake:mu_dynamic>\n"
            f"{pad}  <drake:mu_static>{mu}</drake:mu_static>\n"
            f"{pad}  <drake:point_contact_stiffness>{CONTACT_STIFFNESS:g}</drake:point_contact_stiffness>\n"
            f"{pad}  <drake:hunt_crossley_dissipation>{HUNT_CROSSLEY}</drake:hunt_crossley_dissipation>\n"
            f"{pad}</drake:proximity_properties>")


def write_text(path: Path, text: str) -> Path:
    """Write a generated model file, creating its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path
