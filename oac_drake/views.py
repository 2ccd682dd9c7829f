"""View sets of single objects rendered in Drake (ALOI-like rotation sets, AR-like 13-view sets).

Two protocols:

* ``aloi`` — the protocol of the Amsterdam Library of Object Images used by paper D (§III):
  each object alone on a black background, turned about the vertical axis in equal steps
  (72 views = 5°), seen by a fixed camera, each image cropped to the object.
* ``ar13`` — 13 views per object modelled on one session of the AR face database used by
  paper B (§4): 1 study view, 3 "expression" views (small pose changes), 3 illumination views
  (light from the left, the right, both), and 6 occluded views (a dark band over the upper part —
  "sunglasses" — or over the lower part — "scarf" — under the neutral, left and right light).
  The occluders are real dark boxes in the Drake scene just in front of the object, so they are
  lit and shaded like the object.

Everything is one Drake diagram: a MultibodyPlant holding *all* objects (and, for ``ar13``,
their occluders) as free bodies, a SceneGraph with one RenderEngineVtk per lighting condition
(EGL backend, headless, black clear colour, directional lights from ``RenderEngineVtkParams``),
and one fixed RgbdSensor per render engine. A view is rendered by moving the requested object
(and occluder) in front of the camera in the context — every other body is parked far outside
the view frustum — and evaluating the colour and label ports. Objects are normalised (centred on
their bounding box and scaled to a fixed bounding-sphere radius) so any mesh, in any units,
fills the view; built-ins keep their own colours; a user mesh (any format of
:mod:`oac_drake.geometry.mesh_import`, the station's import path) without colours of its own
gets a distinct colour per object.

Layout written by :func:`render_aloi` / :func:`render_ar13` (``DIR/index.json``)::

    aloi: {"protocol": "aloi", "image_size": [W, H], "objects": [names in class order],
           "views": [{"object", "class", "angle_deg", "file"}]}
    ar13: {"protocol": "ar13", "image_size": [W, H], "objects": [...],
           "views": [{"object", "class", "view" (1..13), "condition", "occluded",
                      "file", "yaw_deg", "tilt_deg", "light"}]}

``light`` is the direction the main light travels, in the world frame (z up, camera on -y).
:func:`load_view_set` reads either layout back as arrays.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from oac_drake.errors import DataError, InputError, ModelError

#: Bounding-sphere radius (m) every object is scaled to before rendering.
TARGET_RADIUS = 0.1
#: Camera distance (m) from the rotation centre.
CAMERA_DISTANCE = 0.6

# Distinct colours (tab10-like) for user meshes that carry no material of their own.
_PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.50, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
            (0.58, 0.40, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.50, 0.50, 0.50),
            (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]

AR13_CONDITIONS = [
    # view, condition, occluder, light key, yaw offset (deg), tilt (deg)
    (1, "study", None, "neutral", 0.0, 0.0),
    (2, "expression", None, "neutral", 8.0, 0.0),
    (3, "expression", None, "neutral", -8.0, 0.0),
    (4, "expression", None, "neutral", 0.0, 6.0),
    (5, "light_left", None, "left", 0.0, 0.0),
    (6, "light_right", None, "right", 0.0, 0.0),
    (7, "light_both", None, "both", 0.0, 0.0),
    (8, "occlusion_upper", "upper", "neutral", 0.0, 0.0),
    (9, "occlusion_upper_light_left", "upper", "left", 0.0, 0.0),
    (10, "occlusion_upper_light_right", "upper", "right", 0.0, 0.0),
    (11, "occlusion_lower", "lower", "neutral", 0.0, 0.0),
    (12, "occlusion_lower_light_left", "lower", "left", 0.0, 0.0),
    (13, "occlusion_lower_light_right", "lower", "right", 0.0, 0.0),
]

# Lights in the camera frame C (+x right, +y down, +z optical axis): (direction, intensity).
# "direction" is where the light travels, so a light from the left points towards +x.
_LIGHTS_C = {
    "neutral": [((0.0, 0.35, 1.0), 1.0)],
    "left": [((1.0, 0.25, 0.45), 1.1), ((0.0, 0.35, 1.0), 0.2)],
    "right": [((-1.0, 0.25, 0.45), 1.1), ((0.0, 0.35, 1.0), 0.2)],
    "both": [((1.0, 0.25, 0.45), 0.8), ((-1.0, 0.25, 0.45), 0.8), ((0.0, 0.35, 1.0), 0.2)],
}
# ALOI-like studio lighting: a frontal key light plus fill lights from both sides and above, so
# the shading of a face changes gradually as the object turns.
_ALOI_LIGHTS = {"neutral": [((0.0, 0.35, 1.0), 0.6), ((1.0, 0.3, 0.6), 0.3),
                            ((-1.0, 0.3, 0.6), 0.3), ((0.0, 1.0, 0.3), 0.25)]}

# Occluder bands as fractions of the object's height (from the top): (from, to).
_BANDS = {"upper": (0.12, 0.42), "lower": (0.58, 0.98)}


@dataclass(frozen=True)
class ViewObject:
    """One object to render: its name, its SDF (already scaled) and its bounds centre/radius.

    ``center_O`` is the centre of the (scaled) bounding box in the model frame; the renderer
    puts it on the rotation axis. ``extent`` is the scaled bounding-box size.
    """

    name: str
    sdf: str
    center_O: np.ndarray
    extent: np.ndarray
    radius: float
    hull_O: np.ndarray  # (K, 3) convex-hull vertices (scaled), for sizing the occluder bands


def _model_name(i: int, name: str) -> str:
    safe = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in name)
    return f"view_obj_{i}_{safe}"


def resolve_objects(items: list[str] | str, color=None) -> list[ViewObject]:
    """Built-in object names or mesh paths → normalised :class:`ViewObject` list.

    ``items`` may be a list or a comma-separated string. A path is recognised by its suffix
    (OBJ, PLY, STL, OFF, GLB/glTF: read through :mod:`oac_drake.geometry.mesh_import`, like the
    station's) or as an existing file. Names must be unique (a repeated mesh file name gets a suffix).
    ``color`` (r, g, b in 0..1) paints every object in one colour (shape-only view sets).
    """
    if color is not None:
        try:
            color = tuple(float(c) for c in color)
        except (TypeError, ValueError):
            raise InputError(f"color: expected (r, g, b) in 0..1, got {color!r}") from None
        if len(color) != 3 or not all(0.0 <= c <= 1.0 for c in color):
            raise InputError(f"color: expected (r, g, b) in 0..1, got {color!r}")
    import trimesh

    from oac_drake.geometry.mesh_import import MESH_SUFFIXES, import_mesh
    from oac_drake.objects import BUILTIN_OBJECTS, mesh_object_spec, object_mesh, object_sdf

    if isinstance(items, str):
        items = [s.strip() for s in items.split(",")]
    items = [s for s in items if s]
    if not items:
        raise InputError("objects: expected at least one built-in name or .obj path, got none")
    out: list[ViewObject] = []
    used: set[str] = set()
    for i, item in enumerate(items):
        p = Path(item)
        if item in BUILTIN_OBJECTS:
            spec = BUILTIN_OBJECTS[item]
            m = object_mesh(spec, 1.0)
            name = item
            ocol = color
        elif p.suffix.lower() in MESH_SUFFIXES or p.is_file():
            if not p.is_file():
                raise ModelError(f"objects[{i}]: mesh file '{item}' does not exist")
            if p.suffix.lower() not in MESH_SUFFIXES:
                raise ModelError(f"objects[{i}]: '{item}': expected a built-in name or a mesh "
                                 f"file ({', '.join(MESH_SUFFIXES)}); built-ins: "
                                 f"{', '.join(sorted(BUILTIN_OBJECTS))}")
            try:   # the station's import path: normals added, colours kept, cached copy
                spec = mesh_object_spec(p.stem, p)
                imported = import_mesh(p, warn_units=False)
            except ModelError as e:
                raise ModelError(f"objects[{i}]: {e}") from None
            m = object_mesh(spec, 1.0)
            name = p.stem
            ocol = color if color is not None else (
                None if imported.has_colors else _PALETTE[i % len(_PALETTE)])
        else:
            raise ModelError(f"objects[{i}]: unknown object '{item}'; expected a built-in name "
                             f"({', '.join(sorted(BUILTIN_OBJECTS))}) or a path to a mesh file "
                             f"({', '.join(MESH_SUFFIXES)})")
        mk_sdf = (lambda s, spec=spec, i=i, name=name, ocol=ocol:
                  object_sdf(spec, _model_name(i, name), scale=s, color=ocol, collision=False))
        base, k = name, 2
        while name in used:
            name, k = f"{base}_{k}", k + 1
        used.add(name)
        v = np.asarray(m.vertices, float)
        lo, hi = v.min(0), v.max(0)
        c = (lo + hi) / 2
        r = float(np.linalg.norm(v - c, axis=1).max())
        if not np.isfinite(r) or r <= 0:
            raise ModelError(f"objects[{i}]: '{item}' has zero size")
        s = TARGET_RADIUS / r
        try:
            hull = np.asarray(trimesh.convex.convex_hull(v).vertices, float)
        except Exception:  # degenerate (flat) meshes: fall back to all vertices
            hull = v
        out.append(ViewObject(name, mk_sdf(s), c * s, (hi - lo) * s,
                              TARGET_RADIUS, hull * s))
    return out


def _look_at(p_WC: np.ndarray, target_W: np.ndarray) -> np.ndarray:
    """Rotation R_WC of a Drake camera (+z forward, +x right, +y down) at p looking at target."""
    z = target_W - p_WC
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


class ViewRenderer:
    """One Drake diagram that renders any of ``objects`` alone in front of a fixed camera.

    Args:
        objects: from :func:`resolve_objects`.
        render_size: square side (pixels) of the raw render (cropped and resized afterwards).
        elevation_deg: camera elevation above the horizontal plane through the object centre.
        lights: {key: [(direction_C, intensity), ...]} — one render engine per key.
        occluders: add the ``upper``/``lower`` dark bands of the ar13 protocol, sized to the
            object's silhouette width when turned by ``occluder_yaw_deg``.
    """

    def __init__(self, objects: list[ViewObject], render_size: int = 384,
                 elevation_deg: float = 15.0, lights: dict | None = None,
                 occluders: bool = False, occluder_yaw_deg: float = 0.0):
        from pydrake.geometry import (ClippingRange, ColorRenderCamera, DepthRange,
                                      DepthRenderCamera, LightParameter, MakeRenderEngineVtk,
                                      RenderCameraCore, RenderEngineVtkParams)
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.sensors import CameraInfo, RgbdSensor

        if not objects:
            raise InputError("objects: expected at least one object to render")
        if render_size < 16:
            raise InputError(f"render_size: expected >= 16 pixels, got {render_size}")
        self.objects = list(objects)
        self.render_size = int(render_size)
        lights = dict(lights or _ALOI_LIGHTS)
        self.light_keys = list(lights)
        el = math.radians(elevation_deg)
        self.p_WC = CAMERA_DISTANCE * np.array([0.0, -math.cos(el), math.sin(el)])
        self.R_WC = _look_at(self.p_WC, np.zeros(3))
        self._lights_W = {k: self.R_WC @ np.asarray(v[0][0], float) for k, v in lights.items()}

        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        parser = Parser(plant)
        self._bodies = []
        for ob in self.objects:
            (mi,) = parser.AddModelsFromString(ob.sdf, "sdf")
            self._bodies.append(plant.GetBodyByName("body", mi))
        self._occ = {}
        self._occ_front: dict[int, float] = {}
        if occluders:
            for i, ob in enumerate(self.objects):
                for band, (f0, f1) in _BANDS.items():
                    h = (f1 - f0) * ob.extent[2]
                    q = (ob.hull_O - ob.center_O) @ _rot_z(math.radians(occluder_yaw_deg)).T
                    self._occ_front[i] = float(-q[:, 1].min()) + 0.004
                    # The band is nearer the camera than the object's mid plane: shrink it by
                    # the same ratio so its image covers the intended fraction of the object.
                    lam = (-self._occ_front[i] - self.p_WC[1]) / (0.0 - self.p_WC[1])
                    w = float(np.ptp(q[:, 0])) * 1.04 * lam
                    h = h * lam
                    sdf = f"""<?xml version="1.0"?><sdf version="1.9"><model name="occ_{i}_{band}">
<link name="body"><inertial><mass>0.01</mass><inertia><ixx>1e-6</ixx><iyy>1e-6</iyy>
<izz>1e-6</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
<visual name="v"><geometry><box><size>{w:.5f} 0.004 {h:.5f}</size></box></geometry>
<material><diffuse>0.06 0.06 0.07 1</diffuse></material></visual></link></model></sdf>"""
                    (mi,) = parser.AddModelsFromString(sdf, "sdf")
                    self._occ[(i, band)] = plant.GetBodyByName("body", mi)
        plant.Finalize()
        self.plant = plant

        fov_y = 2.0 * math.asin(TARGET_RADIUS / CAMERA_DISTANCE) * 1.12
        info = CameraInfo(self.render_size, self.render_size, fov_y)
        X_WC = RigidTransform(RotationMatrix(self.R_WC), self.p_WC)
        self._sensors = {}
        for key, lst in lights.items():
            params = RenderEngineVtkParams()
            params.default_clear_color = [0.0, 0.0, 0.0]
            params.lights = [LightParameter(type="directional", frame="camera",
                                            direction=np.asarray(d, float) / np.linalg.norm(d),
                                            intensity=float(it)) for d, it in lst]
            rname = f"vtk_{key}"
            scene_graph.AddRenderer(rname, MakeRenderEngineVtk(params))
            core = RenderCameraCore(rname, info, ClippingRange(0.05, 5.0), RigidTransform())
            sensor = builder.AddSystem(RgbdSensor(
                scene_graph.world_frame_id(), X_WC, ColorRenderCamera(core, False),
                DepthRenderCamera(core, DepthRange(0.06, 4.9))))
            sensor.set_name(f"camera_{key}")
            builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
            self._sensors[key] = sensor
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self._plant_ctx = plant.GetMyMutableContextFromRoot(self.context)
        self._sensor_ctx = {k: s.GetMyContextFromRoot(self.context) for k, s in self._sensors.items()}
        self._RigidTransform, self._RotationMatrix = RigidTransform, RotationMatrix
        self._park_all()
        self._shown: tuple | None = None

    def _park(self, body, k: int) -> None:
        # Far below the floor, outside the camera frustum (camera looks at the origin).
        self.plant.SetFreeBodyPose(self._plant_ctx, body,
                                   self._RigidTransform([0.0, 0.0, -50.0 - 2.0 * k]))

    def _park_all(self) -> None:
        for k, b in enumerate(self._bodies):
            self._park(b, k)
        for k, b in enumerate(self._occ.values()):
            self._park(b, len(self._bodies) + k)

    def object_pose(self, index: int, yaw_deg: float, tilt_deg: float = 0.0) -> np.ndarray:
        """4×4 X_WO putting object ``index``'s bounding-box centre at the origin, turned by
        ``yaw_deg`` about the vertical axis and tilted by ``tilt_deg`` towards the camera."""
        ob = self.objects[index]
        R = _rot_x(math.radians(tilt_deg)) @ _rot_z(math.radians(yaw_deg))
        X = np.eye(4)
        X[:3, :3] = R
        X[:3, 3] = -R @ ob.center_O
        return X

    def _occluder_pose(self, index: int, band: str) -> np.ndarray:
        """Band pose: just in front of the object (towards the camera), at the band's height."""
        ob = self.objects[index]
        f0, f1 = _BANDS[band]
        z_top = ob.extent[2] / 2
        zc = z_top - (f0 + f1) / 2 * ob.extent[2]
        front = self._occ_front[index]
        # On the camera ray through the band's centre in the object's mid plane, so it covers
        # the intended rows despite the camera elevation.
        T = np.array([0.0, 0.0, zc])
        lam = (-front - self.p_WC[1]) / (T[1] - self.p_WC[1])
        X = np.eye(4)
        X[:3, 3] = self.p_WC + lam * (T - self.p_WC)
        return X

    def show(self, index: int, yaw_deg: float = 0.0, tilt_deg: float = 0.0,
             occluder: str | None = None) -> None:
        """Move object ``index`` (and optionally an occluder band) into view; park the rest."""
        if not 0 <= index < len(self.objects):
            raise InputError(f"index: expected 0..{len(self.objects) - 1}, got {index}")
        if occluder is not None and (index, occluder) not in self._occ:
            raise InputError(f"occluder: expected one of {sorted(_BANDS)} with occluders=True, "
                             f"got {occluder!r}")
        prev = self._shown
        if prev is not None:
            self._park(self._bodies[prev[0]], prev[0])
            if prev[1] is not None:
                keys = list(self._occ)
                self._park(self._occ[(prev[0], prev[1])],
                           len(self._bodies) + keys.index((prev[0], prev[1])))
        X = self.object_pose(index, yaw_deg, tilt_deg)
        self.plant.SetFreeBodyPose(self._plant_ctx, self._bodies[index],
                                   self._RigidTransform(X))
        if occluder is not None:
            self.plant.SetFreeBodyPose(self._plant_ctx, self._occ[(index, occluder)],
                                       self._RigidTransform(self._occluder_pose(index, occluder)))
        self._shown = (index, occluder)

    def render(self, light: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (S,S,3) uint8, mask (S,S) bool of the shown object's pixels) at the current pose."""
        key = light or self.light_keys[0]
        if key not in self._sensors:
            raise InputError(f"light: expected one of {self.light_keys}, got {light!r}")
        sensor, ctx = self._sensors[key], self._sensor_ctx[key]
        rgb = np.array(sensor.color_image_output_port().Eval(ctx).data[:, :, :3], copy=True)
        label = sensor.label_image_output_port().Eval(ctx).data[:, :, 0]
        if self._shown is None:
            mask = np.zeros(label.shape, bool)
        else:
            mask = label == int(self._bodies[self._shown[0]].index())
        return rgb, mask

    def light_direction_W(self, key: str) -> list[float]:
        d = self._lights_W[key]
        return [float(v) for v in d / np.linalg.norm(d)]


def crop_box(masks: list[np.ndarray], margin: float = 0.06) -> tuple[int, int, int]:
    """Square crop (row0, col0, side) around the union of ``masks`` with a relative margin."""
    union = np.zeros_like(masks[0], bool)
    for m in masks:
        union |= m
    rows, cols = np.nonzero(union)
    if rows.size == 0:
        raise DataError("crop: the object is not visible in the rendered view (empty mask)")
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    side = int(math.ceil(max(r1 - r0, c1 - c0) * (1 + 2 * margin)))
    return int((r0 + r1) // 2 - side // 2), int((c0 + c1) // 2 - side // 2), side


def apply_crop(rgb: np.ndarray, box: tuple[int, int, int], size: tuple[int, int]) -> np.ndarray:
    """Crop ``rgb`` to the square ``box`` (black outside the image) and resize to ``size`` (W,H)."""
    import cv2

    r0, c0, side = box
    H, W = rgb.shape[:2]
    out = np.zeros((side, side, 3), np.uint8)
    rr0, cc0, rr1, cc1 = max(r0, 0), max(c0, 0), min(r0 + side, H), min(c0 + side, W)
    out[rr0 - r0:rr1 - r0, cc0 - c0:cc1 - c0] = rgb[rr0:rr1, cc0:cc1]
    interp = cv2.INTER_AREA if side >= max(size) else cv2.INTER_LINEAR
    return cv2.resize(out, (int(size[0]), int(size[1])), interpolation=interp)


def _write_png(path: Path, rgb: np.ndarray) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise DataError(f"cannot write image '{path}'")


def _check_size(image_size) -> tuple[int, int]:
    try:
        w, h = (int(image_size), int(image_size)) if np.isscalar(image_size) else \
            (int(image_size[0]), int(image_size[1]))
    except (TypeError, ValueError, IndexError):
        raise InputError(f"image_size: expected an int or (W, H), got {image_size!r}") from None
    if w < 8 or h < 8:
        raise InputError(f"image_size: expected at least 8×8 pixels, got {w}×{h}")
    return w, h


def _progress(iterable, total, desc, show):
    if not show:
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, leave=False)


def render_aloi(objects: list[str] | str, out_dir: str | Path, n_views: int = 72,
                image_size=192, elevation_deg: float = 15.0, progress: bool = True,
                color=None) -> dict:
    """Render the ALOI protocol: ``n_views`` views per object at 360°/n_views steps.

    Each object is cropped to the union of its silhouettes over all its views (so its scale is
    constant while it turns), padded to a square and resized to ``image_size``. Returns the
    index (also written to ``out_dir/index.json``); PNGs go to ``out_dir/<object>/NNN.png``.
    ``color`` (r, g, b in 0..1) paints every object in one colour (a shape-only view set).
    """
    if int(n_views) < 1:
        raise InputError(f"views: expected a positive number of views, got {n_views}")
    n_views = int(n_views)
    size = _check_size(image_size)
    objs = resolve_objects(objects, color=color)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ren = ViewRenderer(objs, render_size=max(2 * max(size), 128), elevation_deg=elevation_deg)
    views = []
    jobs = [(i, v) for i in range(len(objs)) for v in range(n_views)]
    cache: list = []
    for i, v in _progress(jobs, len(jobs), "rendering views", progress):
        angle = 360.0 * v / n_views
        ren.show(i, yaw_deg=angle)
        cache.append(ren.render())
        if v == n_views - 1:
            box = crop_box([m for _, m in cache])
            for vv, (rgb, _) in enumerate(cache):
                a = 360.0 * vv / n_views
                rel = f"{objs[i].name}/{vv:03d}.png"
                _write_png(out / rel, apply_crop(rgb, box, size))
                views.append({"object": objs[i].name, "class": i, "angle_deg": a, "file": rel})
            cache = []
    index = {"protocol": "aloi", "image_size": [size[0], size[1]],
             "objects": [o.name for o in objs], "views": views}
    (out / "index.json").write_text(json.dumps(index, indent=1))
    return index


def render_ar13(objects: list[str] | str | None, out_dir: str | Path, image_size=256,
                base_yaw_deg: float = 20.0, elevation_deg: float = 8.0,
                progress: bool = True) -> dict:
    """Render the AR-like 13-view protocol (see the module docstring) for each object.

    ``objects=None`` uses the first 10 built-in objects (an error if fewer than 10 exist).
    Views 1 and 5–13 share the study pose and its crop; views 2–4 are cropped to their own
    silhouette. PNGs go to ``out_dir/<object>/vNN_<condition>.png``.
    """
    from oac_drake.objects import EVERYDAY_OBJECTS

    if objects is None:
        names = list(EVERYDAY_OBJECTS)
        if len(names) < 10:
            raise DataError(f"ar13: need 10 built-in objects, only {len(names)} exist; "
                            f"pass --objects")
        objects = names[:10]
    size = _check_size(image_size)
    objs = resolve_objects(objects)
    if len(objs) < 2:
        raise InputError(f"objects: the ar13 protocol needs at least 2 objects (classes), "
                         f"got {len(objs)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ren = ViewRenderer(objs, render_size=max(int(1.5 * max(size)), 128),
                       elevation_deg=elevation_deg, lights=_LIGHTS_C, occluders=True,
                       occluder_yaw_deg=base_yaw_deg)
    views = []
    jobs = [(i, c) for i in range(len(objs)) for c in AR13_CONDITIONS]
    study_box = None
    for i, (view, cond, occ, light, dyaw, tilt) in _progress(jobs, len(jobs), "rendering ar13",
                                                             progress):
        yaw = base_yaw_deg + dyaw
        ren.show(i, yaw_deg=yaw, tilt_deg=tilt, occluder=occ)
        rgb, mask = ren.render(light)
        if view == 1:
            study_box = crop_box([mask])
        box = crop_box([mask]) if 2 <= view <= 4 else study_box
        rel = f"{objs[i].name}/v{view:02d}_{cond}.png"
        _write_png(out / rel, apply_crop(rgb, box, size))
        views.append({"object": objs[i].name, "class": i, "view": view, "condition": cond,
                      "occluded": occ is not None, "file": rel, "yaw_deg": float(yaw),
                      "tilt_deg": float(tilt), "light": ren.light_direction_W(light)})
    index = {"protocol": "ar13", "image_size": [size[0], size[1]],
             "objects": [o.name for o in objs], "views": views}
    (out / "index.json").write_text(json.dumps(index, indent=1))
    return index


@dataclass(frozen=True)
class ViewSet:
    """A loaded view set: images (N,H,W,3) uint8, labels (N,) class index, object names."""

    images: np.ndarray
    labels: np.ndarray
    objects: list
    angles_deg: np.ndarray
    entries: list = field(default_factory=list)
    protocol: str = "aloi"


def load_view_set(directory: str | Path) -> ViewSet:
    """Read ``directory/index.json`` (either protocol) and its PNGs; checks sizes and labels."""
    import cv2

    d = Path(directory)
    idx_path = d / "index.json"
    if not idx_path.is_file():
        raise DataError(f"view set '{d}': no index.json (render one with `oac-drake views`)")
    try:
        index = json.loads(idx_path.read_text())
        entries = index["views"]
        objects = list(index["objects"])
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise DataError(f"'{idx_path}': malformed index ({e}); expected keys "
                        f"'objects' and 'views'") from None
    if not entries:
        raise DataError(f"'{idx_path}': the view set is empty (no views)")
    images, labels, angles = [], [], []
    shape = None
    for k, e in enumerate(entries):
        try:
            f, cls = d / e["file"], int(e["class"])
        except (KeyError, TypeError, ValueError):
            raise DataError(f"'{idx_path}': views[{k}] needs 'file' and 'class'") from None
        img = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if img is None:
            raise DataError(f"'{idx_path}': views[{k}]: cannot read image '{f}'")
        if shape is None:
            shape = img.shape
        elif img.shape != shape:
            raise DataError(f"'{idx_path}': views[{k}] '{e['file']}' is {img.shape[1]}×"
                            f"{img.shape[0]}, expected {shape[1]}×{shape[0]} like the first view")
        if not 0 <= cls < len(objects):
            raise DataError(f"'{idx_path}': views[{k}]: class {cls} outside 0..{len(objects) - 1}")
        images.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        labels.append(cls)
        angles.append(float(e.get("angle_deg", e.get("yaw_deg", 0.0))))
    return ViewSet(np.stack(images), np.asarray(labels, int), objects, np.asarray(angles),
                   list(entries), str(index.get("protocol", "aloi")))


def contact_sheet(directory: str | Path, out_png: str | Path, per_object: int = 13,
                  thumb: int = 72, max_objects: int = 10) -> Path:
    """PNG grid of a view set: one row per object, ``per_object`` evenly spaced views."""
    import cv2

    vs = load_view_set(directory)
    rows = []
    for c in range(min(len(vs.objects), max_objects)):
        idx = np.flatnonzero(vs.labels == c)
        if idx.size == 0:
            continue
        pick = idx[np.linspace(0, idx.size - 1, min(per_object, idx.size)).round().astype(int)]
        tiles = [cv2.resize(vs.images[i], (thumb, thumb), interpolation=cv2.INTER_AREA)
                 for i in pick]
        tiles += [np.zeros((thumb, thumb, 3), np.uint8)] * (per_object - len(tiles))
        rows.append(np.hstack(tiles))
    out = Path(out_png)
    _write_png(out, np.vstack(rows))
    return out
