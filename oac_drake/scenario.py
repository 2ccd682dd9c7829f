"""Scenarios: YAML files loaded into dataclasses with Drake's ``yaml_load_typed``.

Every field has a default, so a file holding only an ``objects:`` list is a valid scenario::

    objects:
      - {name: red_box, model: box, position: [0.05, 0.0, 0.0]}
      - {name: my_part, mesh: parts/bracket.stl, scale: 0.001, color: [0.2, 0.4, 0.9]}
      - {name: can, model: can}            # no position: the station finds a free spot

World frame W: origin at the centre of the table top, z up; the **table top is at z = 0**
(1.2 m × 0.8 m), the floor at z = -0.75. ``position`` x, y is where the object frame O goes
(a built-in's O is the centre of its bottom face; a mesh's O is the file's origin); z is the
height of the object's **lowest point** above the table top, so z = 0 puts any object on the
table, whatever its origin (:mod:`oac_drake.station.placement`). ``rpy_deg`` turns the object
about its own frame (roll, pitch, yaw in degrees, Drake's RollPitchYaw convention).

Wrong files or fields raise :class:`~oac_drake.errors.ScenarioError` naming the file, the field
and what was expected.
"""


import dataclasses
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional

from oac_drake.errors import OacError, ScenarioError
from oac_drake.geometry.mesh_import import MESH_SUFFIXES, MeshUnitsWarning, import_mesh
from oac_drake.resources import scenarios_dir

SCENARIOS_DIR = scenarios_dir()
TABLE_TOP_Z = 0.0
TABLE_SIZE = (1.2, 0.8)


@dataclass
class ObjectEntry:
    """One object on the table: a built-in ``model`` or a user ``mesh`` (path of an OBJ, PLY,
    STL, OFF, GLB or glTF file, relative to the scenario file; used in its own frame, ``scale``
    converts its units to metres, e.g. 0.001 for millimetres). ``mass`` (kg) None: from the
    mesh volume at a density of 600 kg/m³."""

    name: str = ""
    model: Optional[str] = None
    mesh: Optional[str] = None
    scale: float = 1.0
    position: Optional[list[float]] = None
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    color: Optional[list[float]] = None
    mass: Optional[float] = None


@dataclass
class CameraConfig:
    """A pinhole camera looking from ``position`` at ``look_at`` (world frame, metres)."""

    width: int = 640
    height: int = 480
    fov_y_deg: float = 40.0
    position: list[float] = field(default_factory=lambda: [0.0, 0.6, 0.55])
    look_at: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.05])
    up: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    near: float = 0.05
    far: float = 5.0


@dataclass
class StereoConfig:
    """The stereo head: two parallel cameras ``baseline`` apart along the head's x axis."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    baseline: float = 0.1


def _default_rgbd() -> CameraConfig:
    # high over the table's far edge, looking down at its centre: it sees the workspace and the
    # destinations (bin, tray, table spots), so the robot can check where it put an object
    return CameraConfig(position=[0.0, 0.35, 1.0], look_at=[0.0, -0.05, 0.0])


@dataclass
class RecognisePart:
    """The life cycle's new scene (``oac-drake run``): the experiment re-places the scenario's
    objects at random free spots with random yaw (seeded by ``seed``, without telling the
    robot), adds ``objects`` never seen before as distractors, and the robot must reach ``goal``
    (a PDDL goal such as ``(and (in object_1 bin) (on object_2 object_1))`` for the task
    planner, see :mod:`oac_drake.cognition.pddl`; or the short forms ``all-in:bin`` and
    ``on:OBJECT_ID:LOCATION``)."""

    objects: list[ObjectEntry] = field(default_factory=list)
    seed: int = 100
    goal: str = "all-in:bin"


#: the plant's discrete contact approximations this station supports (all solved by SAP, which
#: the PG 70's coupler constraint and the implicit PD actuators need; "tamsi" does not have them)
CONTACT_APPROXIMATIONS = ("sap", "similar", "lagged")
CONTACT_MODELS = ("point", "hydroelastic_with_fallback")
FINGER_CONTACT_MODELS = ("point", "hydroelastic")


@dataclass
class FingerContact:
    """How the PG 70's finger pads touch what they grasp (docs/station.md "Contact").

    ``model: point`` (default): the pads are boxes with four 1 mm corner spheres, point contact
    with the project's stiffness. ``model: hydroelastic``: the pads are compliant hydroelastic
    boxes (``hydroelastic_modulus`` Pa, ``hunt_crossley_dissipation`` s/m, ``margin`` m, the
    tessellation's ``resolution_hint`` m) without the corner spheres, and the objects' collision
    shapes get rigid hydroelastic representations, so pad–object contact is a pressure patch;
    every other pair (objects on the table, on each other, the arm) stays point contact. Needs
    the plant's ``contact_model: hydroelastic_with_fallback``."""

    model: str = "point"
    hydroelastic_modulus: float = 1.0e7
    hunt_crossley_dissipation: float = 50.0
    margin: float = 1.0e-4
    resolution_hint: float = 0.005


@dataclass
class Scenario:
    """A whole station set-up. ``source`` (not in YAML) is the file it came from.

    Physics (``MultibodyPlantConfig``): ``time_step`` (s), ``contact_model`` (``point`` or
    ``hydroelastic_with_fallback``), ``discrete_contact_approximation`` (``sap``, ``similar`` or
    ``lagged``), ``finger_contact`` (:class:`FingerContact`); see
    :func:`oac_drake.station.contact.plant_config`."""

    objects: list[ObjectEntry] = field(default_factory=list)
    stereo: StereoConfig = field(default_factory=StereoConfig)
    rgbd: CameraConfig = field(default_factory=_default_rgbd)
    time_step: float = 0.002
    seed: int = 0
    contact_model: str = "point"
    discrete_contact_approximation: str = "sap"
    finger_contact: FingerContact = field(default_factory=FingerContact)
    arm_home_deg: list[float] = field(default_factory=lambda: [0.0, -20.0, 110.0, 0.0, 80.0, 0.0])
    recognise: Optional[RecognisePart] = None
    source: str = "<default>"


def _loc(source: str, fieldname: str) -> str:
    return f"{source}: {fieldname}"


def _check_vec(v, n, source, fieldname, lo=None, hi=None):
    if v is None:
        return
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ScenarioError(f"{_loc(source, fieldname)}: expected a list of {n} numbers, got {v!r}")
    for x in v:
        if not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ScenarioError(f"{_loc(source, fieldname)}: expected finite numbers, got {v!r}")
        if (lo is not None and x < lo) or (hi is not None and x > hi):
            raise ScenarioError(f"{_loc(source, fieldname)}: expected values in [{lo}, {hi}], got {v!r}")


def _check_objects(objects, src: str, base_dir, field_name: str, taken=()) -> None:
    """Check a list of ObjectEntry (names unique, also against ``taken``); resolve mesh paths."""
    from oac_drake.objects import BUILTIN_OBJECTS

    names = set(taken)
    for i, o in enumerate(objects):
        where = f"{field_name}[{i}]"
        if not isinstance(o.name, str) or not o.name:
            raise ScenarioError(f"{_loc(src, where + '.name')}: every object needs a non-empty name")
        if not o.name.replace("_", "a").isalnum():
            raise ScenarioError(f"{_loc(src, where + '.name')}: use letters, digits and '_' only, got {o.name!r}")
        if o.name in names:
            raise ScenarioError(f"{_loc(src, where + '.name')}: duplicate object name {o.name!r}")
        names.add(o.name)
        if (o.model is None) == (o.mesh is None):
            raise ScenarioError(f"{_loc(src, where)} ({o.name}): give exactly one of 'model' "
                                f"(a built-in object) or 'mesh' (path to a mesh file)")
        if o.model is not None and o.model not in BUILTIN_OBJECTS:
            raise ScenarioError(f"{_loc(src, where + '.model')}: unknown built-in object "
                                f"{o.model!r}; expected one of {', '.join(sorted(BUILTIN_OBJECTS))}")
        if o.mesh is not None:
            p = Path(o.mesh)
            if not p.is_absolute() and base_dir is not None:
                p = (base_dir / p)
            if not p.is_file():
                raise ScenarioError(f"{_loc(src, where + '.mesh')}: mesh file '{p}' does not exist")
            if p.suffix.lower() not in MESH_SUFFIXES:
                raise ScenarioError(f"{_loc(src, where + '.mesh')}: expected a mesh file "
                                    f"({', '.join(MESH_SUFFIXES)}), got '{p.name}'")
            o.mesh = str(p.resolve())
            if isinstance(o.scale, (int, float)) and o.scale > 0:
                try:   # read now: a broken file is reported with its field; units checked
                    with warnings.catch_warnings(record=True) as caught:
                        warnings.simplefilter("always", MeshUnitsWarning)
                        import_mesh(p, scale=float(o.scale))
                except OacError as e:
                    raise ScenarioError(f"{_loc(src, where + '.mesh')}: {e}") from None
                for w in caught:      # each with its own category (units, materials)
                    warnings.warn(f"{_loc(src, where)} ({o.name}): {w.message}",
                                  w.category, stacklevel=2)
        if not (isinstance(o.scale, (int, float)) and o.scale > 0 and math.isfinite(o.scale)):
            raise ScenarioError(f"{_loc(src, where + '.scale')}: expected a positive number, got {o.scale!r}")
        _check_vec(o.position, 3, src, where + ".position")
        _check_vec(o.rpy_deg, 3, src, where + ".rpy_deg")
        _check_vec(o.color, 3, src, where + ".color", 0.0, 1.0)
        if o.mass is not None and not (isinstance(o.mass, (int, float)) and o.mass > 0):
            raise ScenarioError(f"{_loc(src, where + '.mass')}: expected a positive number (kg), got {o.mass!r}")


def _check_finger_contact(sc: Scenario) -> None:
    src, fc = sc.source, sc.finger_contact
    if fc.model not in FINGER_CONTACT_MODELS:
        raise ScenarioError(f"{_loc(src, 'finger_contact.model')}: expected 'point' or "
                            f"'hydroelastic', got {fc.model!r}")
    for name, lo, hi in (("hydroelastic_modulus", 1e4, 1e10),
                         ("hunt_crossley_dissipation", 0.0, 1e3), ("margin", 0.0, 0.005),
                         ("resolution_hint", 1e-4, 0.05)):
        v = getattr(fc, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi) or (
                name in ("hydroelastic_modulus", "resolution_hint") and v <= 0):
            raise ScenarioError(f"{_loc(src, 'finger_contact.' + name)}: expected a number in "
                                f"[{lo:g}, {hi:g}], got {v!r}")
    if fc.model == "hydroelastic" and sc.contact_model != "hydroelastic_with_fallback":
        raise ScenarioError(f"{_loc(src, 'finger_contact.model')}: 'hydroelastic' fingers need "
                            f"contact_model: hydroelastic_with_fallback (point contact for every "
                            f"other pair), got contact_model: {sc.contact_model!r}")


def validate(sc: Scenario, base_dir: Path | None = None) -> Scenario:
    """Check every field; resolve mesh paths relative to ``base_dir``. Returns ``sc``."""
    src = sc.source
    if not (isinstance(sc.time_step, (int, float)) and 0 < sc.time_step <= 0.02):
        raise ScenarioError(f"{_loc(src, 'time_step')}: expected a number in (0, 0.02] s, got {sc.time_step!r}")
    if sc.contact_model not in CONTACT_MODELS:
        raise ScenarioError(f"{_loc(src, 'contact_model')}: expected 'point' or "
                            f"'hydroelastic_with_fallback', got {sc.contact_model!r}")
    if sc.discrete_contact_approximation not in CONTACT_APPROXIMATIONS:
        raise ScenarioError(f"{_loc(src, 'discrete_contact_approximation')}: expected one of "
                            f"{', '.join(CONTACT_APPROXIMATIONS)} (the gripper's coupler "
                            f"constraint needs a SAP-solved approximation), got "
                            f"{sc.discrete_contact_approximation!r}")
    _check_finger_contact(sc)
    _check_vec(sc.arm_home_deg, 6, src, "arm_home_deg")
    _check_objects(sc.objects, src, base_dir, "objects")
    if sc.recognise is not None:
        r = sc.recognise
        _check_objects(r.objects, src, base_dir, "recognise.objects",
                       taken={o.name for o in sc.objects})
        parts = str(r.goal).split(":")
        if str(r.goal).strip().startswith("("):
            from oac_drake.cognition.pddl import check_goal_syntax

            try:      # a PDDL goal; its names are checked when the robot knows its objects
                check_goal_syntax(r.goal)
            except OacError as e:
                raise ScenarioError(f"{_loc(src, 'recognise.goal')}: {e}") from None
        elif not ((len(parts) == 2 and parts[0] == "all-in") or (len(parts) == 3 and
                                                                  parts[0] == "on")):
            raise ScenarioError(f"{_loc(src, 'recognise.goal')}: expected 'all-in:LOCATION', "
                                f"'on:OBJECT_ID:LOCATION' or a PDDL goal such as "
                                f"'(and (in object_1 bin))', got {r.goal!r}")
    for cname, cam in (("stereo.camera", sc.stereo.camera), ("rgbd", sc.rgbd)):
        if not (isinstance(cam.width, int) and isinstance(cam.height, int) and cam.width >= 16
                and cam.height >= 16):
            raise ScenarioError(f"{_loc(src, cname)}: width/height must be integers >= 16")
        if not (5.0 <= cam.fov_y_deg <= 150.0):
            raise ScenarioError(f"{_loc(src, cname + '.fov_y_deg')}: expected 5..150 degrees, got {cam.fov_y_deg}")
        _check_vec(cam.position, 3, src, cname + ".position")
        _check_vec(cam.look_at, 3, src, cname + ".look_at")
        _check_vec(cam.up, 3, src, cname + ".up")
        d = [a - b for a, b in zip(cam.look_at, cam.position)]
        if math.sqrt(sum(x * x for x in d)) < 1e-6:
            raise ScenarioError(f"{_loc(src, cname)}: look_at equals position")
        if not (0 < cam.near < cam.far):
            raise ScenarioError(f"{_loc(src, cname)}: expected 0 < near < far")
    if not (0.01 <= sc.stereo.baseline <= 1.0):
        raise ScenarioError(f"{_loc(src, 'stereo.baseline')}: expected 0.01..1.0 m, got {sc.stereo.baseline}")
    return sc


def _type_name(tp) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


_EXPONENT_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def _typecheck(value, tp, source: str, path: str):
    """Check a raw YAML value against a dataclass field type; raise naming the field."""
    import typing

    origin = typing.get_origin(tp)
    if origin is typing.Union:  # Optional[X]
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return value
        return _typecheck(value, args[0], source, path)
    if origin is list:
        (item,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ScenarioError(f"{source}: {path}: expected a list of {_type_name(item)}, got {value!r}")
        return [_typecheck(v, item, source, f"{path}[{i}]") for i, v in enumerate(value)]
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ScenarioError(f"{source}: {path}: expected a mapping, got {value!r}")
        fields = {f.name: f for f in dataclasses.fields(tp) if f.name != "source"}
        hints = typing.get_type_hints(tp)
        out = {}
        for k, v in value.items():
            if k not in fields:
                raise ScenarioError(f"{source}: {path + '.' if path else ''}{k}: unknown field; "
                                    f"expected some of {', '.join(sorted(fields))}")
            out[k] = _typecheck(v, hints[k], source, f"{path + '.' if path else ''}{k}")
        return out
    if tp is float:
        if isinstance(value, str) and _EXPONENT_NUMBER.fullmatch(value.strip()):
            return float(value)       # PyYAML (YAML 1.1) reads 1e7 or 2.0e6 as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{source}: {path}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{source}: {path}: expected an integer, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{source}: {path}: expected a string, got {value!r}")
        return value
    return value


def _translate_yaml_error(e: Exception, source: str) -> ScenarioError:
    msg = str(e).strip().splitlines()
    text = msg[-1] if msg else repr(e)
    return ScenarioError(f"{source}: {text}")


def scenario_from_string(text: str, source: str = "<string>", base_dir: Path | None = None) -> Scenario:
    """Parse a scenario from YAML text (mesh paths relative to ``base_dir``)."""
    from pydrake.common.yaml import yaml_load_typed
    import yaml

    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: not valid YAML: {e}") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: expected a mapping at the top level (e.g. 'objects: [...]'), "
                            f"got {type(raw).__name__}")
    objs = raw.get("objects")
    if objs is not None and not isinstance(objs, list):
        raise ScenarioError(f"{source}: objects: expected a list of mappings, got {type(objs).__name__}")
    for i, o in enumerate(objs or []):
        if not isinstance(o, dict):
            raise ScenarioError(f"{source}: objects[{i}]: expected a mapping with 'name' and "
                                f"'model' or 'mesh', got {o!r}")
    if objs is None and "objects" in raw:
        raw["objects"] = []
    raw = _typecheck(raw, Scenario, source, "")
    try:
        sc = yaml_load_typed(schema=Scenario, data=yaml.safe_dump(raw))
    except Exception as e:  # drake raises RuntimeError with the offending key path
        raise _translate_yaml_error(e, source) from None
    sc.source = source
    return validate(sc, base_dir)


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario YAML file. A bare name (``default``) means ``scenarios/<name>.yaml``."""
    p = Path(path)
    if not p.suffix and not p.exists():
        p = SCENARIOS_DIR / f"{p.name}.yaml"
    if not p.is_file():
        raise ScenarioError(f"scenario file '{path}' does not exist")
    return scenario_from_string(p.read_text(), source=str(p), base_dir=p.parent.resolve())


def list_scenarios() -> list[Path]:
    return sorted(SCENARIOS_DIR.glob("*.yaml"))
