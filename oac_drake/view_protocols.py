"""Evaluation protocols for view sets: held-out angle sectors (paper D) and a second session of
the AR-like 13-view protocol (paper B), rendered with :class:`oac_drake.views.ViewRenderer`.

**ALOI with held-out sectors** (:func:`render_aloi_sectors`). Each object turns through
``n_views`` equal steps; one *contiguous* sector of ``sector_deg`` per object (its start drawn
from ``SeedSequence([seed, object index])``) is held out, so no held-out view has a training
view within less than one step on both sides — unlike alternating even/odd angles, whose test
views lie 2.5° from two training views. The square crop of each object is the union of its
*training* silhouettes only: the test views are cut with a box fixed before they were seen (a
test view that sticks out of it is cut, as it would be in a real system).

**AR-like, session 2** (:func:`render_ar13_session`). In the AR face set the test images of the
second session differ from the study image in everything: pose, distance, light, occlusion.
Here each of the 12 test views (2–13) of an object is seen under its condition (light from the
left/right/both, the upper or lower occluding band, or — views 2–4, "expression" — neither)
**and** with its own pose and scale: a yaw of ±(10°–25°) from the study yaw, a tilt in ±6°, a
zoom of the crop by 0.8–1.25 and a shift of up to ±6 % of the crop, all drawn from
``SeedSequence([seed, 13 · class + view])``. The study view (view 1) is the same in every
session. The layout is the ar13 one (:mod:`oac_drake.memory.ar13`), with the pose and scale of
every view in ``index.json``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.errors import InputError

__all__ = ["SectorViewSet", "render_aloi_sectors", "render_ar13_session", "AR13_TEST_RANGES"]

#: ranges of the per-view pose/scale change of the session protocol
AR13_TEST_RANGES = {"yaw_offset_deg": (10.0, 25.0), "tilt_deg": (-6.0, 6.0),
                    "zoom": (0.8, 1.12), "shift": (-0.06, 0.06)}

# Lights in the camera frame (direction the light travels, intensity), as the ar13 protocol of
# oac_drake.views: neutral, from the left, from the right, both.
_LIGHTS_C = {
    "neutral": [((0.0, 0.35, 1.0), 1.0)],
    "left": [((1.0, 0.25, 0.45), 1.1), ((0.0, 0.35, 1.0), 0.2)],
    "right": [((-1.0, 0.25, 0.45), 1.1), ((0.0, 0.35, 1.0), 0.2)],
    "both": [((1.0, 0.25, 0.45), 0.8), ((-1.0, 0.25, 0.45), 0.8), ((0.0, 0.35, 1.0), 0.2)],
}


@dataclass(frozen=True)
class SectorViewSet:
    """Views of objects turning about the vertical axis, with a held-out sector per object.

    ``images`` (N, H, W, 3) uint8, ``labels`` (N,), ``angles_deg`` (N,), ``train`` (N,) bool
    (False = in the object's held-out sector), ``objects`` names, ``sectors`` {object: (start,
    end) in degrees}, ``crop_boxes`` {object: (row0, col0, side)} from the training views.
    """

    images: np.ndarray
    labels: np.ndarray
    angles_deg: np.ndarray
    train: np.ndarray
    objects: list
    sectors: dict
    crop_boxes: dict

    def subset(self, mask) -> "SectorViewSet":
        m = np.asarray(mask, bool)
        return SectorViewSet(self.images[m], self.labels[m], self.angles_deg[m], self.train[m],
                             self.objects, self.sectors, self.crop_boxes)


def _resolve(objects):
    """Built-in names / .obj paths (via :func:`oac_drake.views.resolve_objects`) or
    :class:`~oac_drake.objects.ObjectSpec` objects (via :func:`oac_drake.object_sets.view_objects`)."""
    from oac_drake.objects import ObjectSpec
    from oac_drake.object_sets import view_objects
    from oac_drake.views import resolve_objects

    objects = list(objects)
    if not objects:
        raise InputError("objects: expected at least one object")
    if all(isinstance(o, ObjectSpec) for o in objects):
        return view_objects(objects)
    if any(isinstance(o, ObjectSpec) for o in objects):
        raise InputError("objects: give either names/paths or ObjectSpecs, not both")
    return resolve_objects(objects)


def render_aloi_sectors(objects, seed: int, n_views: int = 72, sector_deg: float = 90.0,
                        image_size: int = 192, elevation_deg: float = 15.0,
                        progress: bool = False) -> SectorViewSet:
    """Render the ALOI protocol with one held-out contiguous sector per object (module
    docstring). ``objects``: built-in names, ``.obj`` paths or ObjectSpecs."""
    from oac_drake.sweep import task_rng
    from oac_drake.views import ViewRenderer, apply_crop, crop_box

    n_views = int(n_views)
    if n_views < 4:
        raise InputError(f"n_views: expected >= 4, got {n_views}")
    k_out = int(round(sector_deg / 360.0 * n_views))
    if not 1 <= k_out < n_views:
        raise InputError(f"sector_deg: {sector_deg}° holds out {k_out} of {n_views} views; "
                         "expected at least one and not all")
    objs = _resolve(objects)
    ren = ViewRenderer(objs, render_size=max(2 * int(image_size), 128),
                       elevation_deg=elevation_deg)
    step = 360.0 / n_views
    images, labels, angles, train = [], [], [], []
    sectors, boxes = {}, {}
    it = range(len(objs))
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="rendering sectors", leave=False)
    for i in it:
        start = int(task_rng(seed, i).integers(n_views))
        held = {(start + j) % n_views for j in range(k_out)}
        renders = []
        for v in range(n_views):
            ren.show(i, yaw_deg=step * v)
            renders.append(ren.render())
        box = crop_box([m for v, (_, m) in enumerate(renders) if v not in held])
        boxes[objs[i].name] = tuple(int(b) for b in box)
        sectors[objs[i].name] = (step * start, (step * (start + k_out)) % 360.0)
        for v, (rgb, _) in enumerate(renders):
            images.append(apply_crop(rgb, box, (image_size, image_size)))
            labels.append(i)
            angles.append(step * v)
            train.append(v not in held)
    return SectorViewSet(np.stack(images), np.asarray(labels), np.asarray(angles),
                         np.asarray(train), [o.name for o in objs], sectors, boxes)


def _zoom_box(box, zoom: float, shift: tuple[float, float]) -> tuple[int, int, int]:
    """The square crop ``box`` (row0, col0, side) zoomed by ``zoom`` (> 1: the object looks
    bigger) about its centre and shifted by ``shift`` × side (rows, columns)."""
    r0, c0, side = box
    cr, cc = r0 + side / 2, c0 + side / 2
    new = max(8, int(round(side / zoom)))
    cr += shift[0] * side
    cc += shift[1] * side
    return int(round(cr - new / 2)), int(round(cc - new / 2)), new


def render_ar13_session(objects, out_dir, seed: int, image_size: int = 256,
                        base_yaw_deg: float = 20.0, elevation_deg: float = 8.0,
                        progress: bool = False) -> dict:
    """Render the ar13 protocol with the test views of session ``seed`` (module docstring) into
    ``out_dir`` (``index.json`` + PNGs); returns the index.

    ``objects``: built-in names, ``.obj`` paths or ObjectSpecs (at least 2). Every test view
    differs from the study view in pose *and* scale as well as in its light/occlusion condition.
    """
    import cv2

    from oac_drake.sweep import task_rng
    from oac_drake.views import AR13_CONDITIONS, ViewRenderer, apply_crop, crop_box

    objs = _resolve(objects)
    if len(objs) < 2:
        raise InputError(f"objects: the ar13 protocol needs at least 2 classes, got {len(objs)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ren = _SessionRenderer(objs, render_size=max(int(1.5 * image_size), 128),
                           elevation_deg=elevation_deg, lights=_LIGHTS_C, occluders=True,
                           occluder_yaw_deg=base_yaw_deg)
    views = []
    jobs = [(i, c) for i in range(len(objs)) for c in AR13_CONDITIONS]
    if progress:
        from tqdm import tqdm

        jobs = tqdm(jobs, desc="rendering ar13 session", leave=False)
    lo = AR13_TEST_RANGES
    for i, (view, cond, occ, light, _dyaw, _tilt) in jobs:
        if view == 1:
            yaw, tilt, zoom, shift = base_yaw_deg, 0.0, 1.0, (0.0, 0.0)
        else:
            rng = task_rng(seed, 13 * i + view)
            sign = 1.0 if rng.random() < 0.5 else -1.0
            yaw = base_yaw_deg + sign * float(rng.uniform(*lo["yaw_offset_deg"]))
            tilt = float(rng.uniform(*lo["tilt_deg"]))
            zoom = float(np.exp(rng.uniform(np.log(lo["zoom"][0]), np.log(lo["zoom"][1]))))
            shift = (float(rng.uniform(*lo["shift"])), float(rng.uniform(*lo["shift"])))
        ren.show(i, yaw_deg=yaw, tilt_deg=tilt, occluder=occ)
        rgb, mask = ren.render(light)
        if occ is not None:       # crop to the object, not to the band in front of it
            ren.show(i, yaw_deg=yaw, tilt_deg=tilt, occluder=None)
            _, mask = ren.render(light)
        box = _zoom_box(crop_box([mask]), zoom, shift)
        rel = f"{objs[i].name}/v{view:02d}_{cond}.png"
        img = apply_crop(rgb, box, (image_size, image_size))
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(out / rel), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        views.append({"object": objs[i].name, "class": i, "view": view, "condition": cond,
                      "occluded": occ is not None, "file": rel, "yaw_deg": round(yaw, 3),
                      "tilt_deg": round(tilt, 3), "zoom": round(zoom, 4),
                      "shift": [round(s, 4) for s in shift],
                      "light": ren.light_direction_W(light)})
    index = {"protocol": "ar13", "session": int(seed), "image_size": [image_size, image_size],
             "objects": [o.name for o in objs], "test_view_changes": {
                 k: list(v) for k, v in AR13_TEST_RANGES.items()},
             "views": views}
    (out / "index.json").write_text(json.dumps(index, indent=1))
    return index


def _session_renderer_base():
    from oac_drake.views import ViewRenderer

    return ViewRenderer


class _SessionRenderer:
    """A :class:`~oac_drake.views.ViewRenderer` whose occluding band is placed in front of the
    object *as turned for this view* (the base class places it for the study yaw; a turned
    object would poke through it)."""

    def __init__(self, objects, **kwargs):
        self._r = _session_renderer_base()(objects, **kwargs)

    def show(self, index, yaw_deg=0.0, tilt_deg=0.0, occluder=None):
        from oac_drake.views import _rot_x, _rot_z

        r = self._r
        if occluder is not None and hasattr(r, "_occ_front"):
            ob = r.objects[index]
            R = _rot_x(math.radians(tilt_deg)) @ _rot_z(math.radians(yaw_deg))
            q = (ob.hull_O - ob.center_O) @ R.T
            r._occ_front[index] = float(-q[:, 1].min()) + 0.004
        r.show(index, yaw_deg=yaw_deg, tilt_deg=tilt_deg, occluder=occluder)

    def render(self, light=None):
        return self._r.render(light)

    def light_direction_W(self, key):
        return self._r.light_direction_W(key)
