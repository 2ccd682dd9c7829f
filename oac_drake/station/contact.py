"""The station's physics settings from a scenario: the plant config and the finger pads' contact.

:func:`plant_config` turns a :class:`~oac_drake.scenario.Scenario`'s physics fields into Drake's
``MultibodyPlantConfig`` (``time_step``, ``contact_model``, ``discrete_contact_approximation``;
``sap_near_rigid_threshold`` is always 0, see docs/station.md "Contact"). With
``finger_contact.model: hydroelastic``, :func:`apply_finger_contact` makes the PG 70's pads
compliant hydroelastic boxes (modulus, Hunt–Crossley dissipation, margin, resolution hint from the
scenario), removes their four 1 mm corner spheres (a pressure patch already resists torsion) and
gives the objects' collision shapes (not their 1 mm support spheres) rigid hydroelastic
representations, so pad–object pairs are hydroelastic and every other pair stays point contact
(``hydroelastic_with_fallback``). Which setting the station uses by default, and why, is measured
by ``oac-drake bench physics`` (docs/speed.md).
"""

from __future__ import annotations

from pydrake.geometry import (AddCompliantHydroelasticProperties, AddRigidHydroelasticProperties,
                              ProximityProperties, Role, RoleAssign, SceneGraph)
from pydrake.multibody.plant import MultibodyPlant, MultibodyPlantConfig

from oac_drake.scenario import Scenario

__all__ = ["plant_config", "apply_finger_contact", "PAD_GEOMETRY", "PAD_POINT_PREFIX"]

#: names of the pad geometry and the pad's corner spheres in models/pg70/pg70.sdf
PAD_GEOMETRY = "pad_collision"
PAD_POINT_PREFIX = "pad_point_"
#: object collision geometries (support spheres are named support_*)
OBJECT_COLLISION_PREFIX = "collision_"


def plant_config(scenario: Scenario) -> MultibodyPlantConfig:
    """The ``MultibodyPlantConfig`` of ``scenario`` (its physics fields, validated on load)."""
    return MultibodyPlantConfig(time_step=float(scenario.time_step),
                                discrete_contact_approximation=
                                scenario.discrete_contact_approximation,
                                contact_model=scenario.contact_model,
                                sap_near_rigid_threshold=0.0)


def _geometries(plant: MultibodyPlant, scene_graph: SceneGraph, instances):
    inspector = scene_graph.model_inspector()
    for inst in instances:
        for b in plant.GetBodyIndices(inst):
            for gid in plant.GetCollisionGeometriesForBody(plant.get_body(b)):
                yield gid, inspector.GetName(gid).split("::")[-1]


def apply_finger_contact(plant: MultibodyPlant, scene_graph: SceneGraph, gripper_instance,
                         object_instances, scenario: Scenario) -> dict:
    """Give the pads and objects the contact of ``scenario.finger_contact`` (module docstring).
    Call after ``plant.Finalize()`` and before the diagram is built. Returns counts of the
    geometries changed (``pads``, ``pad_points_removed``, ``objects``); nothing is changed for
    ``model: point``."""
    fc = scenario.finger_contact
    out = dict(pads=0, pad_points_removed=0, objects=0)
    if fc.model != "hydroelastic":
        return out
    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    for gid, name in list(_geometries(plant, scene_graph, [gripper_instance])):
        if name == PAD_GEOMETRY:
            props = ProximityProperties(inspector.GetProximityProperties(gid))
            AddCompliantHydroelasticProperties(fc.resolution_hint, fc.hydroelastic_modulus, props)
            props.UpdateProperty("material", "hunt_crossley_dissipation",
                                 float(fc.hunt_crossley_dissipation))
            props.AddProperty("hydroelastic", "margin", float(fc.margin))
            scene_graph.AssignRole(source, gid, props, RoleAssign.kReplace)
            out["pads"] += 1
        elif name.startswith(PAD_POINT_PREFIX):
            scene_graph.RemoveRole(source, gid, Role.kProximity)
            out["pad_points_removed"] += 1
    for gid, name in list(_geometries(plant, scene_graph, object_instances)):
        if name.startswith(OBJECT_COLLISION_PREFIX):
            props = ProximityProperties(inspector.GetProximityProperties(gid))
            AddRigidHydroelasticProperties(fc.resolution_hint, props)
            props.AddProperty("hydroelastic", "margin", float(fc.margin))
            scene_graph.AssignRole(source, gid, props, RoleAssign.kReplace)
            out["objects"] += 1
    return out
