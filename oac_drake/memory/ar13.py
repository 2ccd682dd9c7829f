"""The AR-like 13-view classification protocol of paper B §3 (reading, validating, a synthetic set).

Paper B (Lacroix et al., "Toward a visual cognitive system using active top-down saccadic
control") evaluates NIM-CLASS on the AR face data set: 10 individuals (classes), 13 views each.
View 1 (the standard view) is the *study* view (one per class: the training set), views 2–13 are
the *test* views: facial expression (2–4), illumination (5–7), occlusion by sunglasses (8) and
scarf (11), each occlusion also under changed light (9–10, 12–13).

oac-drake renders the same protocol with objects instead of faces (``oac-drake views --protocol
ar13``). A data set directory ``DIR`` holds::

    DIR/index.json
    DIR/<relative/path>.png        one RGB (or grey) PNG per view

and ``index.json`` is::

    {"protocol": "ar13",
     "image_size": [W, H],
     "objects": ["name0", "name1", ...],            # class order: class i is objects[i]
     "views": [{"object": "name0", "class": 0, "view": 1, "condition": "study",
                "occluded": false, "file": "name0/01.png",
                "yaw_deg": 0.0, "light": [x, y, z]}, ...]}

View numbers and conditions: 1 ``study``; 2–4 ``expression`` (pose changes); 5
``light_left``, 6 ``light_right``, 7 ``light_both``; 8 ``occlusion_upper``, 9–10
``occlusion_upper_light_left/right``; 11 ``occlusion_lower``, 12–13
``occlusion_lower_light_left/right``. ``occluded`` is true for views 8–13. ``yaw_deg``, ``tilt_deg``,
``zoom``, ``shift`` and ``light`` are informative only (not needed to classify).

A fair test set changes more than the condition: in the AR set's second session every test
image also differs from the study image in pose and distance. The session renderer
:func:`oac_drake.view_protocols.render_ar13_session` (objects in Drake) and
:func:`make_synthetic_ar13` (drawings) give every test view its own pose and scale; the older
``oac-drake views --protocol ar13`` keeps views 5–13 at the study pose (their test views are
then nearly the training view, under another light).

:func:`load_ar13` reads and checks such a directory (every problem raises :class:`DataError`
naming the file and the field). :func:`make_synthetic_ar13` writes a small data set in the same
layout from OpenCV drawings (for tests and the notebook; no Drake needed).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oac_drake.errors import DataError, InputError

CONDITIONS: dict[int, str] = {
    1: "study",
    2: "expression", 3: "expression", 4: "expression",
    5: "light_left", 6: "light_right", 7: "light_both",
    8: "occlusion_upper", 9: "occlusion_upper_light_left", 10: "occlusion_upper_light_right",
    11: "occlusion_lower", 12: "occlusion_lower_light_left", 13: "occlusion_lower_light_right",
}
OCCLUDED_VIEWS = frozenset(range(8, 14))


@dataclass(frozen=True)
class Ar13View:
    """One entry of ``index.json`` (paths resolved)."""

    object: str
    label: int
    view: int
    condition: str
    occluded: bool
    path: Path

    @property
    def is_study(self) -> bool:
        return self.view == 1


@dataclass(frozen=True)
class Ar13Dataset:
    """A validated AR-like data set: ``objects[i]`` is the name of class ``i``."""

    root: Path
    image_size: tuple[int, int]
    objects: tuple[str, ...]
    views: tuple[Ar13View, ...]

    @property
    def n_classes(self) -> int:
        return len(self.objects)

    @property
    def study(self) -> tuple[Ar13View, ...]:
        """The study views (view 1), one per class, in class order."""
        return tuple(sorted((v for v in self.views if v.is_study), key=lambda v: v.label))

    @property
    def test(self) -> tuple[Ar13View, ...]:
        """The test views (2–13), ordered by class then view number."""
        return tuple(sorted((v for v in self.views if not v.is_study),
                            key=lambda v: (v.label, v.view)))

    def image(self, view: Ar13View) -> np.ndarray:
        """The view's image as an (H, W, 3) uint8 RGB array."""
        return read_image(view.path)


def read_image(path: Path | str) -> np.ndarray:
    """Read a PNG/JPEG as (H, W, 3) uint8 RGB; DataError if missing or unreadable."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: image file does not exist")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(f"{path}: not a readable image (expected a PNG or JPEG)")
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    else:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    if img.dtype != np.uint8:
        img = (img.astype(np.float64) / np.iinfo(img.dtype).max * 255).round().astype(np.uint8)
    return img


def _need(d: dict, key: str, typ, where: str):
    if key not in d:
        raise DataError(f"{where}: missing field '{key}'")
    val = d[key]
    if typ is float:
        ok = isinstance(val, (int, float)) and not isinstance(val, bool)
    elif typ is int:
        ok = isinstance(val, int) and not isinstance(val, bool)
    else:
        ok = isinstance(val, typ)
    if not ok:
        raise DataError(f"{where}: field '{key}' must be {getattr(typ, '__name__', typ)}, "
                        f"got {type(val).__name__} {val!r}")
    return val


def load_ar13(root: Path | str, check_files: bool = True) -> Ar13Dataset:
    """Read and validate ``root/index.json`` (layout in the module docstring).

    Raises DataError when the directory or index is missing, a field is missing or of the wrong
    type, a class index does not match its object, a view number is outside 1..13, an object has
    no study view (view 1), fewer than 2 classes are present, or (``check_files``) an image file
    does not exist.
    """
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: data set directory does not exist (write one with "
                        "`oac-drake views --protocol ar13 --out DIR`)")
    index_path = root / "index.json"
    if not index_path.is_file():
        raise DataError(f"{index_path}: missing; an ar13 data set directory must contain "
                        "index.json (see oac_drake.memory.ar13)")
    try:
        index = json.loads(index_path.read_text())
    except json.JSONDecodeError as e:
        raise DataError(f"{index_path}: not valid JSON ({e})") from None
    if not isinstance(index, dict):
        raise DataError(f"{index_path}: expected a JSON object at top level")
    where = str(index_path)
    protocol = _need(index, "protocol", str, where)
    if protocol != "ar13":
        raise DataError(f"{where}: protocol is '{protocol}', expected 'ar13'")
    size = _need(index, "image_size", list, where)
    if len(size) != 2 or not all(isinstance(x, int) and x > 0 for x in size):
        raise DataError(f"{where}: image_size must be [W, H] positive integers, got {size!r}")
    objects = _need(index, "objects", list, where)
    if not all(isinstance(o, str) for o in objects) or len(set(objects)) != len(objects):
        raise DataError(f"{where}: objects must be a list of distinct names, got {objects!r}")
    if len(objects) < 2:
        raise DataError(f"{where}: {len(objects)} object(s); classification needs at least 2 "
                        "classes")
    raw_views = _need(index, "views", list, where)
    views: list[Ar13View] = []
    seen: set[tuple[int, int]] = set()
    for i, v in enumerate(raw_views):
        w = f"{where}: views[{i}]"
        if not isinstance(v, dict):
            raise DataError(f"{w}: expected an object, got {type(v).__name__}")
        name = _need(v, "object", str, w)
        label = _need(v, "class", int, w)
        number = _need(v, "view", int, w)
        condition = _need(v, "condition", str, w)
        occluded = _need(v, "occluded", bool, w)
        file = _need(v, "file", str, w)
        if name not in objects:
            raise DataError(f"{w}: object '{name}' is not in objects {objects}")
        if label != objects.index(name):
            raise DataError(f"{w}: class {label} does not match object '{name}' "
                            f"(objects[{objects.index(name)}])")
        if not 1 <= number <= 13:
            raise DataError(f"{w}: view {number} outside 1..13")
        if (label, number) in seen:
            raise DataError(f"{w}: duplicate view {number} of object '{name}'")
        seen.add((label, number))
        path = root / file
        if check_files and not path.is_file():
            raise DataError(f"{w}: image file {path} does not exist")
        views.append(Ar13View(name, label, number, condition, occluded, path))
    for c, name in enumerate(objects):
        if (c, 1) not in seen:
            raise DataError(f"{where}: object '{name}' has no study view (view 1)")
        if not any(lab == c and n != 1 for lab, n in seen):
            raise DataError(f"{where}: object '{name}' has no test view (views 2..13)")
    return Ar13Dataset(root, (int(size[0]), int(size[1])), tuple(objects), tuple(views))


# ------------------------------------------------------------------------------------------------
# Synthetic data set (OpenCV drawings), same layout
# ------------------------------------------------------------------------------------------------

def _draw_object(rng: np.random.Generator, size: int) -> list[tuple]:
    """A random 'object': a list of drawing commands in unit coordinates."""
    cmds = []
    # body: a large filled ellipse or polygon
    if rng.random() < 0.5:
        cmds.append(("ellipse", (0.5, 0.5), (rng.uniform(0.25, 0.38), rng.uniform(0.25, 0.38)),
                     rng.uniform(0, 180), tuple(rng.uniform(60, 200, 3))))
    else:
        k = int(rng.integers(4, 8))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.uniform(0.25, 0.4, k)
        pts = np.stack([0.5 + rad * np.cos(ang), 0.5 + rad * np.sin(ang)], 1)
        cmds.append(("poly", pts, tuple(rng.uniform(60, 200, 3))))
    # parts: smaller shapes and lines spread over upper and lower halves
    for _ in range(int(rng.integers(5, 9))):
        kind = rng.choice(["circle", "rect", "line"])
        c = (rng.uniform(0.25, 0.75), rng.uniform(0.2, 0.8))
        col = tuple(rng.uniform(0, 255, 3))
        if kind == "circle":
            cmds.append(("circle", c, rng.uniform(0.03, 0.09), col))
        elif kind == "rect":
            cmds.append(("rect", c, (rng.uniform(0.03, 0.12), rng.uniform(0.03, 0.12)), col))
        else:
            d = rng.uniform(-0.15, 0.15, 2)
            cmds.append(("line", c, (c[0] + d[0], c[1] + d[1]), col,
                         int(rng.integers(1, 4))))
    return cmds


def _render(cmds: list[tuple], size: int, shift: tuple[float, float], angle: float,
            light: float, occlusion: str | None, scale: float = 1.0) -> np.ndarray:
    import cv2

    ss = 4  # supersampling for anti-aliased edges
    big = size * ss
    img = np.zeros((big, big, 3), np.uint8)
    c = np.array([0.5, 0.5])
    ca, sa = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    rot = np.array([[ca, -sa], [sa, ca]])

    def tf(p):
        p = scale * (np.asarray(p, float) - c) @ rot.T + c + np.asarray(shift)
        return p * big

    for cmd in cmds:
        kind = cmd[0]
        if kind == "ellipse":
            _, ctr, ax, ang, col = cmd
            cv2.ellipse(img, tuple(int(x) for x in tf(ctr)),
                        (int(scale * ax[0] * big), int(scale * ax[1] * big)),
                        ang + angle, 0, 360, col, -1)
        elif kind == "poly":
            _, pts, col = cmd
            cv2.fillPoly(img, [tf(pts).astype(np.int32)], col)
        elif kind == "circle":
            _, ctr, r, col = cmd
            cv2.circle(img, tuple(int(x) for x in tf(ctr)), int(scale * r * big), col, -1)
        elif kind == "rect":
            _, ctr, half, col = cmd
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half + ctr
            cv2.fillPoly(img, [tf(corners).astype(np.int32)], col)
        elif kind == "line":
            _, a, b, col, w = cmd
            cv2.line(img, tuple(int(x) for x in tf(a)), tuple(int(x) for x in tf(b)), col,
                     w * ss)
    img = cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA).astype(np.float64)
    # illumination: a horizontal gain ramp (light from left / right / both) and mild global gain
    u = np.linspace(-1, 1, size)[None, :, None]
    gain = 1.0 + light * 0.45 * u if light != 0 else np.ones_like(u)
    img = np.clip(img * gain, 0, 255)
    if occlusion == "upper":
        img[int(0.28 * size):int(0.45 * size), int(0.12 * size):int(0.88 * size)] = (25, 25, 25)
    elif occlusion == "lower":
        img[int(0.62 * size):int(0.85 * size), int(0.15 * size):int(0.85 * size)] = (
            150, 40, 40)
    return img.round().astype(np.uint8)


#: per-view pose/scale change of every synthetic test view (views 2–13): shift (fraction of the
#: image), in-plane angle (degrees), scale factor — on top of the view's light/occlusion
SYNTHETIC_TEST_CHANGES = {"shift": 0.03, "angle_deg": (3.0, 8.0), "scale": (0.9, 1.1)}


def make_synthetic_ar13(out: Path | str, n_classes: int = 10, size: int = 128,
                        seed: int = 0) -> Ar13Dataset:
    """Write a small AR-like data set of OpenCV drawings to ``out`` and return it loaded.

    Each class is a random composition of filled shapes and lines. As in the AR set's second
    session, **every** test view differs from the study view in pose and scale — a shift of up
    to ±3 % of the image, an in-plane turn of ±(3°–8°) and a scale of 0.9–1.1
    (:data:`SYNTHETIC_TEST_CHANGES`) — and then by its condition: 2–4 nothing more
    ("expression"), 5–7 a left/right/both illumination ramp, 8–10 a dark band over the upper
    part (sunglasses-like), 11–13 a band over the lower part (scarf-like), the occluded ones
    also under the changed lights. Deterministic in ``seed``.
    """
    import cv2

    if n_classes < 2:
        raise InputError(f"n_classes: need at least 2 classes, got {n_classes}")
    if size < 48:
        raise InputError(f"size: images must be at least 48 px, got {size}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    names = [f"shape{c:02d}" for c in range(n_classes)]
    light_of = {"left": -1.0, "right": 1.0, "both": 0.0}
    ch = SYNTHETIC_TEST_CHANGES
    views = []
    for c, name in enumerate(names):
        cmds = _draw_object(rng, size)
        (out / name).mkdir(exist_ok=True)
        for number in range(1, 14):
            cond = CONDITIONS[number]
            shift, angle, light, occ, scale = (0.0, 0.0), 0.0, 0.0, None, 1.0
            if number != 1:
                shift = tuple(rng.uniform(-ch["shift"], ch["shift"], 2))
                angle = float(rng.choice([-1.0, 1.0]) * rng.uniform(*ch["angle_deg"]))
                scale = float(rng.uniform(*ch["scale"]))
            if "light_left" in cond:
                light = light_of["left"]
            if "light_right" in cond:
                light = light_of["right"]
            if cond.startswith("occlusion_upper"):
                occ = "upper"
            if cond.startswith("occlusion_lower"):
                occ = "lower"
            img = _render(cmds, size, shift, angle, light, occ, scale)
            if cond == "light_both":
                img = np.clip(img.astype(np.float64) * 1.3 + 10, 0, 255).astype(np.uint8)
            file = f"{name}/{number:02d}.png"
            cv2.imwrite(str(out / file), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            lx = {"left": -1.0, "right": 1.0}.get(cond.rsplit("_", 1)[-1], 0.0)
            views.append({"object": name, "class": c, "view": number, "condition": cond,
                          "occluded": number in OCCLUDED_VIEWS, "file": file,
                          "yaw_deg": float(angle), "zoom": round(scale, 4),
                          "shift": [round(float(v), 4) for v in shift],
                          "light": [lx, -1.0, 1.0]})
    index = {"protocol": "ar13", "image_size": [size, size], "objects": names, "views": views}
    (out / "index.json").write_text(json.dumps(index, indent=1))
    return load_ar13(out)
