"""Grasps out: poses as position + quaternion (order stated), frame id, width and quality.

Every command that writes grasps uses this one module, in one of :data:`FORMATS`:

``json`` (default)
    ``{"format": "oac-drake-grasps", "version": 1, "frame_id": "world", "child_frame_id": "G",
    "quaternion_order": "wxyz", "units": {...}, "quality_measure": "epsilon", "grasps": [{"position":
    [x, y, z], "quaternion": [w, x, y, z], "width": δ, "quality": ε, ...}]}``. Drake's order
    (``pydrake.common.eigen_geometry.Quaternion(w, x, y, z)``); ``--quaternion-order xyzw``
    writes ROS/scipy order instead, and the field says which.
``ros-yaml``
    a YAML document whose grasps are ``geometry_msgs/PoseStamped``-shaped
    (``pose: {header: {frame_id}, pose: {position: {x, y, z}, orientation: {x, y, z, w}}}``), so
    the orientation keys are named and the order is ROS's ``xyzw`` (also stated in
    ``quaternion_order``), plus ``width`` and ``quality``.
``matrix-json``
    the older layout: the 4×4 homogeneous matrix ``X_<frame>G`` per grasp (row-major), for
    readers that want matrices; it too says its frame and width.

The gripper frame G (:mod:`oac_drake.gripper`): origin midway between the finger pads, +z the
approach direction, +y the closing axis (the jaws move along ±y), x = y × z. ``width`` is the jaw
opening to set before closing (m); ``grasp_width`` (when known) the expected jaw width on the
object. :func:`read_grasps` reads all three formats back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from oac_drake.errors import DataError, InputError
from oac_drake.jsonio import write_json

__all__ = ["FORMATS", "ORDERS", "GRIPPER_FRAME", "GraspSet", "grasps_from_box_hypotheses",
           "grasps_from_egas", "grasp_records", "write_grasps", "read_grasps",
           "add_grasp_format_arguments", "GRASP_FORMAT", "GRASP_VERSION"]

FORMATS = ("json", "ros-yaml", "matrix-json")
ORDERS = ("wxyz", "xyzw")
GRASP_FORMAT = "oac-drake-grasps"
GRASP_VERSION = 1
GRIPPER_FRAME = ("G (Schunk PG 70 grasp frame): origin midway between the finger pads, +z "
                 "approach direction, +y closing axis (jaws move along +-y), x = y cross z")
_SUFFIX = {"json": ".json", "ros-yaml": ".yaml", "matrix-json": ".json"}


@dataclass(frozen=True)
class GraspSet:
    """N grasps: poses ``X`` (N, 4, 4) of G in ``frame_id``, ``width`` (N,) jaw opening (m),
    ``quality`` (N,) (named ``quality_measure``), optional ``grasp_width`` (N,) and per-grasp
    ``extra`` fields (dicts, e.g. strategy, validity)."""

    X: np.ndarray
    width: np.ndarray
    quality: np.ndarray
    frame_id: str = "world"
    quality_measure: str = "epsilon"
    grasp_width: np.ndarray | None = None
    extra: list = field(default_factory=list)

    def __post_init__(self):
        X = np.asarray(self.X, float).reshape(-1, 4, 4)
        n = len(X)
        if not np.all(np.isfinite(X)):
            raise InputError("GraspSet.X: poses contain NaN/inf")
        R = X[:, :3, :3]
        if n and (not np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-6)
                  or not np.allclose(X[:, 3], [0, 0, 0, 1])):
            raise InputError("GraspSet.X: expected rigid transforms (orthonormal rotation, last "
                             "row 0 0 0 1)")
        object.__setattr__(self, "X", X)
        for name in ("width", "quality"):
            a = np.asarray(getattr(self, name), float).reshape(-1)
            if a.shape != (n,):
                raise InputError(f"GraspSet.{name}: expected {n} values, got {a.shape}")
            object.__setattr__(self, name, a)
        if self.grasp_width is not None:
            object.__setattr__(self, "grasp_width",
                               np.asarray(self.grasp_width, float).reshape(n))
        if self.extra and len(self.extra) != n:
            raise InputError(f"GraspSet.extra: expected {n} dicts, got {len(self.extra)}")

    def __len__(self) -> int:
        return int(self.X.shape[0])

    def subset(self, idx) -> "GraspSet":
        idx = np.asarray(idx, int).reshape(-1)
        return GraspSet(self.X[idx], self.width[idx], self.quality[idx], self.frame_id,
                        self.quality_measure,
                        None if self.grasp_width is None else self.grasp_width[idx],
                        [self.extra[i] for i in idx] if self.extra else [])

    def quaternions(self, order: str = "wxyz") -> np.ndarray:
        """(N, 4) unit quaternions of the rotations, w >= 0, in ``order``."""
        from oac_drake.geometry import quaternion as qt

        if order not in ORDERS:
            raise InputError(f"quaternion order: expected one of {ORDERS}, got {order!r}")
        if len(self) == 0:
            return np.zeros((0, 4))
        q = qt.from_matrix(self.X[:, :3, :3])
        q = np.where(q[:, :1] < 0, -q, q)
        return q if order == "wxyz" else q[:, [1, 2, 3, 0]]


def grasps_from_box_hypotheses(hyps, frame_id: str = "world", valid_only: bool = False):
    """A :class:`GraspSet` of MVBB box grasps (:class:`~oac_drake.grasping.box_grasps.
    GraspHypotheses`): width = pre-grasp opening, grasp_width = box extent across the jaws,
    quality = ε; extra: box, face, strategy, valid, reason, volume."""
    rec = hyps.as_dicts()
    extra = [{k: r[k] for k in ("box", "face", "closing_axis", "strategy", "valid", "reason",
                                "volume")} for r in rec]
    gs = GraspSet(hyps.X_WG, hyps.opening, hyps.epsilon, frame_id, "epsilon", hyps.width, extra)
    return gs.subset(np.flatnonzero(hyps.valid)) if valid_only else gs


def grasps_from_egas(egas, frame_id: str = "world"):
    """A :class:`GraspSet` of EGAs (paper E): width = initial opening δ, quality = the source
    pair's co-planarity score; extra: EGA type."""
    return GraspSet(egas.X_WG, egas.opening, egas.score, frame_id, "coplanarity_score", None,
                    [{"ega_type": int(t)} for t in egas.ega_type])


def grasp_records(grasps: GraspSet, order: str = "wxyz") -> list[dict]:
    """One JSON-ready dict per grasp: position, quaternion (in ``order``), width, quality, ..."""
    q = grasps.quaternions(order)
    out = []
    for i in range(len(grasps)):
        r = {"position": grasps.X[i, :3, 3].tolist(), "quaternion": q[i].tolist(),
             "width": float(grasps.width[i]), "quality": float(grasps.quality[i])}
        if grasps.grasp_width is not None:
            r["grasp_width"] = float(grasps.grasp_width[i])
        if grasps.extra:
            r.update(grasps.extra[i])
        out.append(r)
    return out


def _header(grasps: GraspSet, order: str, layout: str) -> dict:
    return {"format": GRASP_FORMAT, "version": GRASP_VERSION, "layout": layout,
            "frame_id": grasps.frame_id, "child_frame_id": "G", "gripper_frame": GRIPPER_FRAME,
            "quaternion_order": order,
            "units": {"position": "m", "width": "m (jaw opening before closing)",
                      "grasp_width": "m (expected jaw width on the object)"},
            "quality_measure": grasps.quality_measure, "count": len(grasps)}


def write_grasps(path, grasps: GraspSet, format: str = "json", order: str | None = None) -> Path:
    """Write ``grasps`` in ``format`` (see :data:`FORMATS`); ``order`` is the quaternion order
    of the ``json`` format (default ``wxyz``; ``ros-yaml`` is always ``xyzw``). A path without
    a suffix gets ``.json`` / ``.yaml``. Returns the path."""
    if format not in FORMATS:
        raise InputError(f"--format: expected one of {', '.join(FORMATS)}, got {format!r}")
    if not isinstance(grasps, GraspSet):
        raise InputError(f"write_grasps: expected a GraspSet, got {type(grasps).__name__}")
    p = Path(path)
    if p.suffix == "":
        p = p.with_suffix(_SUFFIX[format])
    if format == "json":
        o = order or "wxyz"
        doc = _header(grasps, o, "pose")
        doc["grasps"] = grasp_records(grasps, o)
        return write_json(p, doc)
    if format == "matrix-json":
        doc = _header(grasps, order or "wxyz", "matrix")
        del doc["quaternion_order"]
        recs = grasp_records(grasps, "wxyz")
        for r, X in zip(recs, grasps.X):
            del r["position"], r["quaternion"]
            r[f"X_{grasps.frame_id}G"] = X.tolist()
        doc["grasps"] = recs
        return write_json(p, doc)
    import yaml

    if order not in (None, "xyzw"):
        raise InputError("--quaternion-order: ros-yaml names the keys (x, y, z, w); its order "
                         "is always xyzw")
    from oac_drake.jsonio import to_jsonable

    doc = _header(grasps, "xyzw", "ros-pose-stamped")
    q = grasps.quaternions("xyzw")
    items = []
    for i, r in enumerate(grasp_records(grasps, "xyzw")):
        x, y, z = grasps.X[i, :3, 3]
        item = {"pose": {"header": {"frame_id": grasps.frame_id},
                         "pose": {"position": {"x": float(x), "y": float(y), "z": float(z)},
                                  "orientation": {"x": float(q[i, 0]), "y": float(q[i, 1]),
                                                  "z": float(q[i, 2]), "w": float(q[i, 3])}}}}
        for k, v in r.items():
            if k not in ("position", "quaternion"):
                item[k] = v
        items.append(item)
    doc["grasps"] = items
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(yaml.safe_dump(to_jsonable(doc), sort_keys=False))
    return p


def read_grasps(path) -> GraspSet:
    """Read a grasp file in any of :data:`FORMATS` (or the ``hypotheses`` list of an
    ``oac-drake grasp-boxes --json`` report, which carries 4×4 ``X_WG`` matrices)."""
    import json

    import yaml

    from oac_drake.geometry import quaternion as qt

    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: no such grasp file")
    text = p.read_text()
    try:
        doc = json.loads(text) if p.suffix.lower() == ".json" else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError) as e:
        raise DataError(f"{p}: not JSON/YAML ({type(e).__name__}: {e})") from None
    if isinstance(doc, dict) and "hypotheses" in doc and "format" not in doc:   # grasp-boxes
        hyps = doc["hypotheses"]
        try:
            X = np.array([h["X_WG"] for h in hyps], float).reshape(-1, 4, 4)
            extra = [{k: v for k, v in h.items() if k not in ("X_WG", "opening", "epsilon",
                                                               "width", "physics")}
                     for h in hyps]
            return GraspSet(X, [h["opening"] for h in hyps], [h["epsilon"] for h in hyps],
                            "world", "epsilon", [h["width"] for h in hyps], extra)
        except (KeyError, TypeError, ValueError) as e:
            raise DataError(f"{p}: grasp-boxes report with malformed hypotheses ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != GRASP_FORMAT:
        raise DataError(f"{p}: not an {GRASP_FORMAT} file (nor an oac-drake grasp-boxes report)")
    if int(doc.get("version", 0)) > GRASP_VERSION:
        raise DataError(f"{p}: {GRASP_FORMAT} version {doc.get('version')}; this oac-drake reads "
                        f"version {GRASP_VERSION} (upgrade oac-drake)")
    frame = str(doc.get("frame_id", "world"))
    items = doc.get("grasps") or []
    layout = doc.get("layout", "pose")
    try:
        if layout == "matrix":
            X = np.array([g[f"X_{frame}G"] for g in items], float).reshape(-1, 4, 4)
        else:
            if layout == "ros-pose-stamped":
                pos = np.array([[g["pose"]["pose"]["position"][k] for k in "xyz"]
                                for g in items], float).reshape(-1, 3)
                qx = np.array([[g["pose"]["pose"]["orientation"][k] for k in "xyzw"]
                               for g in items], float).reshape(-1, 4)
                order = "xyzw"
            else:
                pos = np.array([g["position"] for g in items], float).reshape(-1, 3)
                qx = np.array([g["quaternion"] for g in items], float).reshape(-1, 4)
                order = doc.get("quaternion_order")
                if order not in ORDERS:
                    raise DataError(f"{p}: quaternion_order {order!r}; expected one of {ORDERS}")
            q = qx if order == "wxyz" else qx[:, [3, 0, 1, 2]]
            X = np.tile(np.eye(4), (len(items), 1, 1))
            if len(items):
                X[:, :3, :3] = qt.to_matrix(qt.normalize(q))
                X[:, :3, 3] = pos
        skip = {"position", "quaternion", "pose", "width", "quality", "grasp_width",
                f"X_{frame}G"}
        extra = [{k: v for k, v in g.items() if k not in skip} for g in items]
        gw = ([g["grasp_width"] for g in items]
              if items and all("grasp_width" in g for g in items) else None)
        return GraspSet(X, [g["width"] for g in items], [g["quality"] for g in items], frame,
                        str(doc.get("quality_measure", "quality")), gw,
                        extra if any(extra) else [])
    except (KeyError, TypeError, ValueError, InputError) as e:
        raise DataError(f"{p}: malformed grasp entry ({type(e).__name__}: {e}); expected "
                        f"position, quaternion, width, quality per grasp") from None


def add_grasp_format_arguments(parser, default: str = "json") -> None:
    """``--format {json,ros-yaml,matrix-json}`` and ``--quaternion-order {wxyz,xyzw}`` for a
    command that writes grasps (then call :func:`write_grasps` with ``args.format`` and
    ``args.quaternion_order``)."""
    g = parser.add_argument_group("grasp output")
    g.add_argument("--format", choices=FORMATS, default=default,
                   help="grasp file format: json (position + quaternion), ros-yaml "
                        "(PoseStamped-shaped, xyzw), matrix-json (4x4 matrices)")
    g.add_argument("--quaternion-order", choices=ORDERS, default=None,
                   help="json: quaternion order, wxyz (Drake, the default) or xyzw (ROS, "
                        "scipy); the file states it in 'quaternion_order'")
    g.add_argument("--frame-id", default="world",
                   help="name of the frame the grasp poses are expressed in")
