"""SDF of the table with the arm's pedestal and the floor, and the models package (no pydrake).

``oac_drake/models`` is a ROS/Drake package named ``oac_drake`` (its ``package.xml``):
:func:`add_oac_drake_package` registers it in a parser's ``PackageMap``, so your own SDF, URDF
or ``LoadModelDirectives`` files can use ``package://oac_drake/arm/rx60_like.sdf``,
``package://oac_drake/pg70/pg70.sdf`` and ``package://oac_drake/station/table.sdf``. The
station's parser has it (:func:`oac_drake.station.ik.add_robot` loads the robot that way).
"""

from __future__ import annotations

from pathlib import Path

from oac_drake.resources import model_path, models_dir
from oac_drake.scenario import TABLE_SIZE
from oac_drake.sdf_util import proximity_xml

PACKAGE_NAME = "oac_drake"
PACKAGE_XML = models_dir() / "package.xml"
STATION_DIR = model_path("station")
TABLE_SDF_PATH = STATION_DIR / "table.sdf"
TABLE_THICKNESS = 0.04
TABLE_HEIGHT = 0.75          # floor at z = -TABLE_HEIGHT
ARM_BASE_XY = (0.0, -0.45)   # the arm's pedestal top is flush with the table top


def package_uri(*parts: str) -> str:
    """``package://oac_drake/PARTS`` of a file under ``oac_drake/models``."""
    return f"package://{PACKAGE_NAME}/" + "/".join(parts)


def add_oac_drake_package(parser_or_package_map):
    """Register ``oac_drake/models`` (as package ``oac_drake``, from its ``package.xml``) in a
    ``pydrake.multibody.parsing.Parser``'s or a ``PackageMap``'s package map, once; returns the
    package map. Then ``parser.AddModels(url=package_uri("pg70", "pg70.sdf"))`` and directives
    with ``package://oac_drake/...`` load the shipped models."""
    pm = (parser_or_package_map.package_map() if hasattr(parser_or_package_map, "package_map")
          else parser_or_package_map)
    if not pm.Contains(PACKAGE_NAME):
        pm.AddPackageXml(str(PACKAGE_XML))
    return pm


def table_sdf_string() -> str:
    lx, ly = TABLE_SIZE
    t, H = TABLE_THICKNESS, TABLE_HEIGHT
    legs = []
    for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        x, y = sx * (lx / 2 - 0.05), sy * (ly / 2 - 0.05)
        legs.append(f"""      <visual name="leg{i}"><pose>{x} {y} {-(H + t) / 2 - 0.0:.4f} 0 0 0</pose>
        <geometry><box><size>0.05 0.05 {H - t:.3f}</size></box></geometry>
        <material><diffuse>0.45 0.32 0.2 1</diffuse></material></visual>""")
    px, py = ARM_BASE_XY
    return f"""<?xml version="1.0"?>
<!-- Table (top at z = 0), floor and the arm's pedestal; written by oac_drake/station/models.py -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="table">
    <static>true</static>
    <link name="table_top">
      <visual name="top"><pose>0 0 {-t / 2} 0 0 0</pose>
        <geometry><box><size>{lx} {ly} {t}</size></box></geometry>
        <material><diffuse>0.72 0.66 0.56 1</diffuse></material></visual>
      <collision name="top"><pose>0 0 {-t / 2} 0 0 0</pose>
        <geometry><box><size>{lx} {ly} {t}</size></box></geometry>
{proximity_xml(0.6)}</collision>
{chr(10).join(legs)}
      <visual name="pedestal"><pose>{px} {py} {-H / 2 - 0.001} 0 0 0</pose>
        <geometry><box><size>0.3 0.3 {H - 0.002}</size></box></geometry>
        <material><diffuse>0.3 0.3 0.32 1</diffuse></material></visual>
      <collision name="pedestal"><pose>{px} {py} {-H / 2} 0 0 0</pose>
        <geometry><box><size>0.3 0.3 {H}</size></box></geometry></collision>
      <visual name="floor"><pose>0 0 {-H - 0.01} 0 0 0</pose>
        <geometry><box><size>4 4 0.02</size></box></geometry>
        <material><diffuse>0.5 0.5 0.52 1</diffuse></material></visual>
      <collision name="floor"><pose>0 0 {-H - 0.01} 0 0 0</pose>
        <geometry><box><size>4 4 0.02</size></box></geometry></collision>
    </link>
  </model>
</sdf>
"""


def write_sdfs() -> list[Path]:
    STATION_DIR.mkdir(parents=True, exist_ok=True)
    TABLE_SDF_PATH.write_text(table_sdf_string())
    return [TABLE_SDF_PATH]
