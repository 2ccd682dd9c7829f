"""The models as a ROS/Drake package: ``oac_drake/models/package.xml`` (package ``oac_drake``),
registered in the station's parser, shipped in the wheel, and usable from a user's own
``LoadModelDirectives`` file through ``package://oac_drake/...`` URIs."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import LoadModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import MultibodyPlant

from oac_drake import arm as arm_model
from oac_drake.station.models import PACKAGE_XML, add_oac_drake_package

REPO = Path(__file__).resolve().parents[1]

DIRECTIVES = """\
# my_cell.dmd.yaml: a user's own cell with the oac-drake arm and gripper
directives:
- add_model:
    name: my_arm
    file: package://oac_drake/arm/rx60_like.sdf
- add_weld:
    parent: world
    child: my_arm::base
    X_PC:
      translation: [1.0, 2.0, 0.5]
- add_model:
    name: my_gripper
    file: package://oac_drake/pg70/pg70.sdf
- add_weld:
    parent: my_arm::flange
    child: my_gripper::pg70_body
- add_model:
    name: my_table
    file: package://oac_drake/station/table.sdf
"""


def test_package_xml_names_the_package_oac_drake():
    root = ET.parse(PACKAGE_XML).getroot()
    assert root.tag == "package" and root.findtext("name") == "oac_drake"
    assert PACKAGE_XML.parent.name == "models"


def test_user_directives_load_the_arm_and_the_gripper_by_package_uri(tmp_path):
    """A user's directives file names the models as package://oac_drake/...: with the package
    registered, Drake loads the 6-joint arm, the PG 70 welded to its flange and the table."""
    f = tmp_path / "my_cell.dmd.yaml"
    f.write_text(DIRECTIVES)
    plant = MultibodyPlant(0.001)
    parser = Parser(plant)
    add_oac_drake_package(parser)
    added = ProcessModelDirectives(LoadModelDirectives(str(f)), plant, parser)
    assert [m.model_name for m in added] == ["my_arm", "my_gripper", "my_table"]
    plant.Finalize()
    arm = plant.GetModelInstanceByName("my_arm")
    grip = plant.GetModelInstanceByName("my_gripper")
    assert [plant.GetJointByName(n, arm).num_positions() for n in arm_model.JOINT_NAMES] == [1] * 6
    for n in ("left_jaw_joint", "right_jaw_joint"):
        plant.GetJointByName(n, grip)
    ctx = plant.CreateDefaultContext()
    X_WB = plant.GetFrameByName("base", arm).CalcPoseInWorld(ctx)
    np.testing.assert_allclose(X_WB.translation(), [1.0, 2.0, 0.5])
    X_WF = plant.GetFrameByName("flange", arm).CalcPoseInWorld(ctx)
    X_WG = plant.GetFrameByName("pg70_body", grip).CalcPoseInWorld(ctx)
    np.testing.assert_allclose(X_WG.GetAsMatrix4(), X_WF.GetAsMatrix4(), atol=1e-12)


def test_without_the_package_the_uris_do_not_resolve(tmp_path):
    """The registration is what makes the URIs work (so the test above can fail)."""
    import pytest

    f = tmp_path / "my_cell.dmd.yaml"
    f.write_text(DIRECTIVES)
    plant = MultibodyPlant(0.001)
    with pytest.raises(RuntimeError, match="oac_drake"):
        ProcessModelDirectives(LoadModelDirectives(str(f)), plant, Parser(plant))


def test_the_station_parser_has_the_package():
    """The station loads its robot through package://oac_drake/ (add_robot registers the
    package on the station's parser)."""
    from oac_drake.station.ik import add_robot

    plant = MultibodyPlant(0.001)
    parser = Parser(plant)
    arm, grip = add_robot(plant, parser)
    assert parser.package_map().Contains("oac_drake")
    assert Path(parser.package_map().GetPath("oac_drake")) == PACKAGE_XML.parent
    assert plant.num_model_instances() >= 4


def test_wheel_ships_package_xml(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(tmp_path), str(REPO)], check=True)
    (whl,) = tmp_path.glob("oac_drake-*.whl")
    z = zipfile.ZipFile(whl)
    assert "oac_drake/models/package.xml" in z.namelist()
    assert ET.fromstring(z.read("oac_drake/models/package.xml")).findtext("name") == "oac_drake"
