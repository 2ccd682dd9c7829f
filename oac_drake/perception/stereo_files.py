"""Stereo pairs on disk: OpenCV calibration files, ROS camera_info, undistortion/rectification.

This is how the perception cores run on *your* cameras. A stereo pair on disk is

``left.png``, ``right.png``
    the two colour images (any format OpenCV reads; 8 or 16 bit, grey or colour).
``stereo.yaml``
    an OpenCV ``cv2.FileStorage`` YAML file as a stereo calibration leaves it
    (``cv2.stereoCalibrate``): ``K1``, ``D1``, ``K2``, ``D2`` (intrinsics and distortion of the
    left and right camera), ``R``, ``T`` (the right camera's pose relative to the left one, OpenCV's
    convention: a point ``X_L`` in the left camera frame is ``R @ X_L + T`` in the right one, T in
    metres) and the image size (``image_width``/``image_height``, or ``imageSize``/``image_size``
    as ``[w, h]``). Optional: ``X_WL``, the 4×4 pose of the left camera in a world frame W (then
    3D primitives are expressed in W, else in the left camera frame "L"). The names of OpenCV's
    ``stereo_calib`` sample (``M1``, ``M2`` and two files ``intrinsics.yml``/``extrinsics.yml``)
    and ``cameraMatrix1``/``distCoeffs1`` are accepted too; several files are merged.
``left.yaml``, ``right.yaml``
    the same calibration as ROS ``sensor_msgs/CameraInfo`` YAML files (``camera_matrix``,
    ``distortion_coefficients``, ``rectification_matrix``, ``projection_matrix``); a pair of
    them can be given instead of ``stereo.yaml``.
``depth.png`` / ``depth.npy``
    optional depth: 16-bit PNG in millimetres (0 = no measurement) and float32 metres
    (inf = no measurement); its camera is described in ``stereo.yaml`` (``depth_camera``).

Camera frames follow OpenCV (and Drake's RgbdSensor): +x right, +y down, +z along the optical
axis. Distortion is OpenCV's (plumb-bob / rational polynomial: 4, 5, 8, 12 or 14 coefficients;
fisheye models are not supported).

**How distortion is honoured.** The primitive cores assume pinhole images. ``rectify="auto"``
(default) uses the images as they are when every distortion coefficient is zero (no resampling,
so the primitives are exactly those of the original images); otherwise each image is undistorted
onto its own camera matrix (``cv2.initUndistortRectifyMap`` + ``cv2.remap``), which keeps each
camera's pose. ``rectify="stereo"`` instead rectifies the pair with ``cv2.stereoRectify``
(row-aligned epipolar lines, common intrinsics). Pixels the undistortion had to invent (outside
the original image) are masked: 2D primitives there are dropped. 2D primitives are given in the
coordinates of the undistorted/rectified images, which :func:`load_stereo_pair` returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from oac_drake.errors import DataError, InputError
from oac_drake.perception.types import CameraCalibration, Primitives2D, Primitives3D, \
    StereoCalibration

__all__ = ["StereoRig", "StereoPair", "load_stereo_calibration", "write_stereo_calibration",
           "rig_from_calibration", "write_camera_info_yaml", "load_camera_info_yaml",
           "undistort_pair", "load_stereo_pair", "extract_primitives_from_files",
           "extract_primitives_from_pair", "write_stereo_files", "read_image_rgb",
           "write_depth", "read_depth", "RECTIFY_MODES", "STEREO_FORMAT", "STEREO_VERSION"]

STEREO_FORMAT = "oac-drake-stereo"
STEREO_VERSION = 1
RECTIFY_MODES = ("auto", "none", "undistort", "stereo")

_ALIASES = {
    "K1": ("K1", "M1", "cameraMatrix1", "camera_matrix_left", "left_camera_matrix"),
    "D1": ("D1", "distCoeffs1", "dist_coeffs_left", "left_distortion"),
    "K2": ("K2", "M2", "cameraMatrix2", "camera_matrix_right", "right_camera_matrix"),
    "D2": ("D2", "distCoeffs2", "dist_coeffs_right", "right_distortion"),
    "R": ("R",),
    "T": ("T",),
}


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = np.asarray(t, float).reshape(3)
    return X


def _inv(X: np.ndarray) -> np.ndarray:
    R, p = X[:3, :3], X[:3, 3]
    return _pose(R.T, -R.T @ p)


@dataclass(frozen=True)
class StereoRig:
    """A calibrated stereo pair in OpenCV's terms (see the module docstring).

    Attributes:
        K1, K2: (3, 3) camera matrices of the left and right camera.
        D1, D2: distortion coefficients (OpenCV order k1, k2, p1, p2[, k3[, k4, k5, k6[, ...]]]).
        R, T: rotation (3, 3) and translation (3,) in metres taking left-camera coordinates to
            right-camera coordinates (``X_R = R X_L + T``), as ``cv2.stereoCalibrate`` returns.
        width, height: image size in pixels (None if the file did not say).
        X_WL: (4, 4) pose of the left camera in the world frame (identity when not given).
        frame: name of the frame 3D results are expressed in: "W" with ``X_WL``, else "L".
        source: where the calibration came from (for error messages).
        extra: other entries of the file (e.g. ``X_WD``, ``depth_camera``).
    """

    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    width: int | None = None
    height: int | None = None
    X_WL: np.ndarray = field(default_factory=lambda: np.eye(4))
    frame: str = "L"
    source: str = "<memory>"
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        src = self.source
        for name, shape in (("K1", (3, 3)), ("K2", (3, 3)), ("R", (3, 3)), ("X_WL", (4, 4))):
            a = np.asarray(getattr(self, name), float)
            if a.shape != shape:
                raise DataError(f"{src}: {name}: expected a {shape[0]}x{shape[1]} matrix, got "
                                f"shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise DataError(f"{src}: {name}: contains NaN/inf")
            object.__setattr__(self, name, a)
        T = np.asarray(self.T, float).reshape(-1)
        if T.shape != (3,) or not np.all(np.isfinite(T)):
            raise DataError(f"{src}: T: expected 3 finite numbers (metres), got {T.tolist()}")
        object.__setattr__(self, "T", T)
        for name in ("D1", "D2"):
            d = np.asarray(getattr(self, name), float).reshape(-1)
            if d.size not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
                raise DataError(f"{src}: {name}: expected 0, 4, 5, 8, 12 or 14 finite OpenCV "
                                f"distortion coefficients, got {d.size}")
            object.__setattr__(self, name, d)
        for name in ("K1", "K2"):
            K = getattr(self, name)
            if not (K[0, 0] > 0 and K[1, 1] > 0 and abs(K[2, 2] - 1) < 1e-9
                    and np.allclose(K[2, :2], 0) and abs(K[1, 0]) < 1e-12):
                raise DataError(f"{src}: {name}: expected a camera matrix [[fx, s, cx], [0, fy, "
                                f"cy], [0, 0, 1]] with fx, fy > 0, got {K.tolist()}")
        if not np.allclose(self.R.T @ self.R, np.eye(3), atol=1e-5) or np.linalg.det(self.R) < 0:
            raise DataError(f"{src}: R: expected a rotation matrix (orthonormal, det +1)")
        if np.linalg.norm(T) < 1e-6:
            raise DataError(f"{src}: T: the two camera centres coincide (baseline 0)")
        Rw = self.X_WL[:3, :3]
        if not np.allclose(Rw.T @ Rw, np.eye(3), atol=1e-5) or not np.allclose(
                self.X_WL[3], [0, 0, 0, 1]):
            raise DataError(f"{src}: X_WL: expected a rigid transform (rotation + translation)")
        for name in ("width", "height"):
            v = getattr(self, name)
            if v is not None:
                if int(v) <= 0:
                    raise DataError(f"{src}: image {name}: expected a positive number of pixels")
                object.__setattr__(self, name, int(v))

    @property
    def distorted(self) -> bool:
        """True if any distortion coefficient is non-zero."""
        return bool(np.any(self.D1 != 0) or np.any(self.D2 != 0))

    @property
    def baseline(self) -> float:
        return float(np.linalg.norm(self.T))

    @property
    def X_LR(self) -> np.ndarray:
        """Pose of the right camera in the left camera frame."""
        return _inv(_pose(self.R, self.T))

    @property
    def X_WR(self) -> np.ndarray:
        return self.X_WL @ self.X_LR

    def size(self, image_shape=None) -> tuple[int, int]:
        """(width, height): the calibration's, checked against an image's (H, W[, C]) shape."""
        if image_shape is not None:
            h, w = int(image_shape[0]), int(image_shape[1])
            if self.width is not None and (w, h) != (self.width, self.height):
                raise InputError(f"{self.source}: the calibration is for {self.width}x"
                                 f"{self.height} images, the image is {w}x{h}")
            return w, h
        if self.width is None:
            raise DataError(f"{self.source}: no image size (image_width/image_height or "
                            "imageSize) in the calibration")
        return self.width, self.height

    def pinhole(self, width: int | None = None, height: int | None = None) -> StereoCalibration:
        """The pair as :class:`StereoCalibration` (distortion ignored: for undistorted images)."""
        w = int(width if width is not None else self.size()[0])
        h = int(height if height is not None else self.size()[1])
        return StereoCalibration(CameraCalibration(self.K1, self.X_WL, w, h, "left"),
                                 CameraCalibration(self.K2, self.X_WR, w, h, "right"))


def rig_from_calibration(stereo: StereoCalibration, D1=None, D2=None,
                         frame: str = "W") -> StereoRig:
    """The :class:`StereoRig` of a :class:`StereoCalibration` (poses in ``frame``)."""
    if not isinstance(stereo, StereoCalibration):
        raise InputError(f"stereo: expected a StereoCalibration, got {type(stereo).__name__}")
    L, Rc = stereo.left, stereo.right
    X_RL = _inv(Rc.X_WC) @ L.X_WC
    return StereoRig(L.K, np.zeros(5) if D1 is None else D1, Rc.K,
                     np.zeros(5) if D2 is None else D2, X_RL[:3, :3], X_RL[:3, 3],
                     int(L.width), int(L.height), L.X_WC.copy(), frame, "<StereoCalibration>")


# ------------------------------------------------------------------------------------------------
# reading and writing calibration files
# ------------------------------------------------------------------------------------------------

def _node_value(node, where: str):
    """A FileStorage node as a numpy array / float / str / list (recursively).

    Matrices are read by OpenCV itself (``FileNode.mat()``): ``!!opencv-matrix`` (rows, cols,
    dt, data, as ``fs.write(name, 2-D array)`` writes them) and ``!!opencv-nd-matrix`` (sizes,
    dt, data: what ``fs.write("imageSize", np.array([w, h]))`` writes)."""
    if node.empty():
        return None
    if node.isString():
        return node.string()
    if node.isInt() or node.isReal():
        return node.real()
    if node.isMap():
        keys = node.keys()
        if "data" in keys and ({"rows", "cols"} <= set(keys) or "sizes" in keys):
            try:
                m = node.mat()
            except (cv2.error, SystemError):
                m = None
            if m is None:
                raise DataError(f"{where}: a matrix entry that OpenCV cannot read (expected "
                                "rows, cols (or sizes), dt and data)")
            return np.asarray(m, float)
        return {k: _node_value(node.getNode(k), f"{where}.{k}") for k in keys}
    if node.isSeq():
        vals = [_node_value(node.at(i), f"{where}[{i}]") for i in range(node.size())]
        try:
            return np.asarray(vals, float)
        except (TypeError, ValueError):
            return vals
    m = node.mat()
    return None if m is None else np.asarray(m, float)


def _read_filestorage(path: Path) -> dict:
    if not path.is_file():
        raise DataError(f"{path}: no such calibration file")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_AUTO)
    except (cv2.error, SystemError) as e:   # OpenCV 5 raises SystemError on a parse error
        msg = str(e.__cause__ or e).strip().splitlines()
        raise DataError(f"{path}: not an OpenCV FileStorage file (YAML/XML/JSON): "
                        f"{msg[-1] if msg else type(e).__name__}") from None
    if not fs.isOpened():
        raise DataError(f"{path}: OpenCV cannot open it as a FileStorage file (YAML/XML/JSON)")
    try:
        root = fs.root()
        return {k: _node_value(root.getNode(k), f"{path}: {k}") for k in root.keys()}
    finally:
        fs.release()


def _is_ros_camera_info(d: dict) -> bool:
    return "camera_matrix" in d and "projection_matrix" in d


def _ros_matrix(d: dict, key: str, shape, path: Path) -> np.ndarray:
    v = d.get(key)
    if isinstance(v, dict):
        data = v.get("data")
        rows, cols = v.get("rows", shape[0]), v.get("cols", shape[1])
    else:
        data, rows, cols = v, shape[0], shape[1]
    if data is None:
        raise DataError(f"{path}: {key}: missing (a ROS camera_info file needs camera_matrix, "
                        "distortion_coefficients, rectification_matrix, projection_matrix)")
    a = np.asarray(data, float).reshape(-1)
    if shape[0] is None:
        return a
    if a.size != shape[0] * shape[1] or (int(rows), int(cols)) != tuple(shape):
        raise DataError(f"{path}: {key}: expected {shape[0]}x{shape[1]} numbers, got {a.size}")
    return a.reshape(shape)


def load_camera_info_yaml(path) -> dict:
    """Read a ROS ``sensor_msgs/CameraInfo`` YAML file (camera_calibration_parsers layout).

    Returns a dict with ``K`` (3, 3), ``D`` (n,), ``R`` (3, 3) rectification, ``P`` (3, 4)
    projection, ``width``, ``height``, ``camera_name``, ``distortion_model``.
    """
    import yaml

    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: no such camera_info file")
    try:
        d = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise DataError(f"{p}: not a YAML file ({type(e).__name__})") from None
    if not isinstance(d, dict) or not _is_ros_camera_info(d):
        raise DataError(f"{p}: not a ROS camera_info YAML (expected keys camera_matrix, "
                        "projection_matrix, ...)")
    model = str(d.get("distortion_model", "plumb_bob"))
    if model not in ("plumb_bob", "rational_polynomial", "none", ""):
        raise DataError(f"{p}: distortion_model {model!r} is not supported (expected plumb_bob "
                        "or rational_polynomial)")
    D = (_ros_matrix(d, "distortion_coefficients", (None, None), p)
         if d.get("distortion_coefficients") is not None else np.zeros(5))
    return {"K": _ros_matrix(d, "camera_matrix", (3, 3), p), "D": D,
            "R": _ros_matrix(d, "rectification_matrix", (3, 3), p),
            "P": _ros_matrix(d, "projection_matrix", (3, 4), p),
            "width": int(d.get("image_width", 0)) or None,
            "height": int(d.get("image_height", 0)) or None,
            "camera_name": str(d.get("camera_name", "")), "distortion_model": model}


def _rig_from_ros(left: dict, right: dict, source: str) -> StereoRig:
    """Stereo geometry from a ROS camera_info pair: rectified right = rectified left shifted by
    the baseline (``P2[0, 3] = -fx' B``); ``X_R = R2ᵀ (R1 X_L + t)``, t = P2[:, 3] / fx'."""
    P2 = right["P"]
    fx = P2[0, 0]
    t = np.array([P2[0, 3] / fx, P2[1, 3] / P2[1, 1], P2[2, 3]])
    if np.linalg.norm(t) < 1e-9:
        raise DataError(f"{source}: the right camera_info's projection_matrix has no baseline "
                        "(P[0][3] = -fx * baseline expected for the right camera); did you "
                        "give the left file twice?")
    R1, R2 = left["R"], right["R"]
    R = R2.T @ R1
    T = R2.T @ t
    size = (left["width"], left["height"])
    return StereoRig(left["K"], left["D"], right["K"], right["D"], R, T, size[0], size[1],
                     np.eye(4), "L", source)


def load_stereo_calibration(*paths) -> StereoRig:
    """Read a stereo calibration: one OpenCV FileStorage file (``stereo.yaml``), several merged
    (``intrinsics.yml extrinsics.yml``), or a pair of ROS camera_info files (left, right).

    Raises :class:`DataError` naming the file and the missing/wrong entry.
    """
    files = [Path(p) for p in paths]
    if not files:
        raise InputError("load_stereo_calibration: give at least one calibration file")
    source = " + ".join(str(f) for f in files)
    for f in files:
        if not f.is_file():
            raise DataError(f"{f}: no such calibration file")
    if len(files) == 2 and all(f.suffix.lower() in (".yaml", ".yml") for f in files):
        heads = [f.read_text(errors="replace")[:4000] for f in files]
        if all("camera_matrix" in h and "projection_matrix" in h for h in heads):
            return _rig_from_ros(load_camera_info_yaml(files[0]), load_camera_info_yaml(files[1]),
                                 source)
    d: dict = {}
    for f in files:
        try:
            d.update(_read_filestorage(f))
        except DataError:
            if len(files) == 1 and f.suffix.lower() in (".yaml", ".yml"):
                head = f.read_text(errors="replace")[:4000]
                if "camera_matrix" in head:
                    raise DataError(f"{f}: a ROS camera_info file describes one camera; give "
                                    "the left and the right file (--calib left.yaml "
                                    "--calib right.yaml)") from None
            raise
    fmt = d.get("format")
    if isinstance(fmt, str) and fmt == STEREO_FORMAT:
        ver = d.get("version")
        if ver is not None and int(ver) > STEREO_VERSION:
            raise DataError(f"{source}: {STEREO_FORMAT} version {int(ver)}; this oac-drake "
                            f"reads version {STEREO_VERSION} (upgrade oac-drake)")
    vals = {}
    for key, names in _ALIASES.items():
        v = next((d[n] for n in names if d.get(n) is not None), None)
        if v is None:
            if key in ("D1", "D2"):
                v = np.zeros(5)
            else:
                raise DataError(f"{source}: missing {key} (accepted names: "
                                f"{', '.join(names)}); expected an OpenCV stereo calibration "
                                "with K1, D1, K2, D2, R, T")
        if not isinstance(v, np.ndarray):
            raise DataError(f"{source}: {key}: expected a matrix, got {type(v).__name__}")
        vals[key] = v
    if vals["R"].shape == (3, 1) or vals["R"].shape == (1, 3) or vals["R"].shape == (3,):
        vals["R"] = cv2.Rodrigues(vals["R"].reshape(3, 1))[0]   # a rotation vector
    w, h = _image_size(d, source)
    X_WL = d.get("X_WL")
    frame = d.get("world_frame") if isinstance(d.get("world_frame"), str) else "W"
    if X_WL is None:
        X_WL, frame = np.eye(4), "L"
    extra = {k: v for k, v in d.items()
             if k not in {n for ns in _ALIASES.values() for n in ns} | {"X_WL"}}
    return StereoRig(vals["K1"], vals["D1"], vals["K2"], vals["D2"], vals["R"], vals["T"], w, h,
                     np.asarray(X_WL, float), frame, source, extra)


def _image_size(d: dict, source: str):
    if d.get("image_width") is not None and d.get("image_height") is not None:
        return int(d["image_width"]), int(d["image_height"])
    for key in ("imageSize", "image_size", "size"):
        v = d.get(key)
        if v is not None:
            try:
                a = np.asarray(v, float).reshape(-1)
            except (TypeError, ValueError):
                raise DataError(f"{source}: {key}: expected [width, height], got "
                                f"{type(v).__name__}") from None
            if a.size != 2:
                raise DataError(f"{source}: {key}: expected [width, height], got {a.tolist()}")
            return int(a[0]), int(a[1])
    if d.get("width") is not None and d.get("height") is not None:
        return int(d["width"]), int(d["height"])
    return None, None


def write_stereo_calibration(path, rig: StereoRig, extra: dict | None = None) -> Path:
    """Write ``rig`` as an OpenCV FileStorage YAML (``K1 D1 K2 D2 R T image_width image_height``
    plus ``X_WL`` and oac-drake's ``format``/``version``/``units``)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise DataError(f"{p}: cannot open for writing")
    try:
        fs.write("format", STEREO_FORMAT)
        fs.write("version", STEREO_VERSION)
        fs.write("units", "metres (T, X_WL); pixels (K1, K2)")
        fs.write("convention", "OpenCV: X_R = R X_L + T; camera +x right, +y down, +z forward")
        if rig.width is not None:
            fs.write("image_width", int(rig.width))
            fs.write("image_height", int(rig.height))
        fs.write("K1", rig.K1)
        fs.write("D1", rig.D1.reshape(1, -1) if rig.D1.size else np.zeros((1, 5)))
        fs.write("K2", rig.K2)
        fs.write("D2", rig.D2.reshape(1, -1) if rig.D2.size else np.zeros((1, 5)))
        fs.write("R", rig.R)
        fs.write("T", rig.T.reshape(3, 1))
        fs.write("X_WL", rig.X_WL)
        fs.write("world_frame", rig.frame)
        for k, v in (extra or {}).items():
            fs.write(k, np.asarray(v, float) if not isinstance(v, (str, int, float)) else v)
    finally:
        fs.release()
    return p


def _rectified_pair(rig: StereoRig, size):
    """R1, R2, P1, P2 (ROS rectification/projection): exact for an already rectified pinhole
    pair, else ``cv2.stereoRectify`` (zero disparity at infinity, alpha 0)."""
    parallel = (np.allclose(rig.R, np.eye(3), atol=1e-9) and abs(rig.T[1]) < 1e-9
                and abs(rig.T[2]) < 1e-9 and np.allclose(rig.K1, rig.K2) and not rig.distorted)
    if parallel:
        P1 = np.hstack([rig.K1, np.zeros((3, 1))])
        P2 = np.hstack([rig.K2, np.array([[rig.K2[0, 0] * rig.T[0]], [0.0], [0.0]])])
        return np.eye(3), np.eye(3), P1, P2
    R1, R2, P1, P2, *_ = cv2.stereoRectify(rig.K1, rig.D1, rig.K2, rig.D2, size, rig.R,
                                           rig.T.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY,
                                           alpha=0)
    return R1, R2, P1, P2


def write_camera_info_yaml(path, K, D, width: int, height: int, R=None, P=None,
                           camera_name: str = "camera") -> Path:
    """Write a ROS ``sensor_msgs/CameraInfo`` YAML (camera_calibration_parsers layout)."""
    import yaml

    K = np.asarray(K, float)
    D = np.asarray(D, float).reshape(-1)
    R = np.eye(3) if R is None else np.asarray(R, float)
    P = np.hstack([K, np.zeros((3, 1))]) if P is None else np.asarray(P, float)
    model = "rational_polynomial" if D.size >= 8 else "plumb_bob"

    def mat(a):
        a = np.atleast_2d(a)
        return {"rows": int(a.shape[0]), "cols": int(a.shape[1]),
                "data": [float(v) for v in a.ravel()]}

    d = {"image_width": int(width), "image_height": int(height), "camera_name": camera_name,
         "camera_matrix": mat(K), "distortion_model": model,
         "distortion_coefficients": mat(D.reshape(1, -1) if D.size else np.zeros((1, 5))),
         "rectification_matrix": mat(R), "projection_matrix": mat(P)}
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(yaml.safe_dump(d, sort_keys=False, default_flow_style=None))
    return p


# ------------------------------------------------------------------------------------------------
# images and depth
# ------------------------------------------------------------------------------------------------

def read_image_rgb(path) -> np.ndarray:
    """An image file as (H, W, 3) uint8 RGB (grey is replicated; 16-bit is scaled to 8 bit)."""
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: no such image file")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(f"{p}: OpenCV cannot read it as an image (PNG, JPEG, TIFF, ...)")
    if img.dtype == np.uint16:
        img = (img / 257.0).round().astype(np.uint8)
    elif img.dtype != np.uint8:
        raise DataError(f"{p}: expected an 8- or 16-bit image, got {img.dtype}")
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    if img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    raise DataError(f"{p}: expected 1, 3 or 4 channels, got {img.shape[2]}")


def _write_rgb(path: Path, rgb) -> Path:
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] < 3 or a.dtype != np.uint8:
        raise InputError(f"{path.name}: expected an (H, W, 3) uint8 RGB image, got "
                         f"{a.shape} {a.dtype}")
    if not cv2.imwrite(str(path), cv2.cvtColor(np.ascontiguousarray(a[:, :, :3]),
                                               cv2.COLOR_RGB2BGR)):
        raise DataError(f"{path}: OpenCV could not write the image")
    return path


def write_depth(out_dir, depth_m, name: str = "depth") -> tuple[Path, Path]:
    """``NAME.npy`` (float32 metres, inf = no measurement) and ``NAME.png`` (uint16 millimetres,
    0 = no measurement, values above 65.535 m clipped)."""
    d = np.asarray(depth_m, np.float32)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[:, :, 0]
    if d.ndim != 2:
        raise InputError(f"depth: expected an (H, W) image in metres, got shape {d.shape}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    npy = out / f"{name}.npy"
    np.save(npy, np.where(np.isfinite(d) & (d > 0), d, np.inf).astype(np.float32))
    ok = np.isfinite(d) & (d > 0)
    mm = np.zeros(d.shape, np.uint16)
    mm[ok] = np.clip(np.round(d[ok] * 1000.0), 1, 65535).astype(np.uint16)
    png = out / f"{name}.png"
    if not cv2.imwrite(str(png), mm):
        raise DataError(f"{png}: OpenCV could not write the depth image")
    return png, npy


def read_depth(path) -> np.ndarray:
    """Depth in metres (inf = no measurement) from ``.npy`` (metres) or a 16-bit PNG (mm)."""
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: no such depth file")
    if p.suffix.lower() == ".npy":
        try:
            d = np.load(p, allow_pickle=False).astype(np.float32)
        except (ValueError, OSError) as e:
            raise DataError(f"{p}: not a .npy array ({e})") from None
        return np.where(np.isfinite(d) & (d > 0), d, np.inf)
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        raise DataError(f"{p}: expected a single-channel 16-bit PNG of millimetres")
    return np.where(img > 0, img.astype(np.float32) / 1000.0, np.inf)


# ------------------------------------------------------------------------------------------------
# undistortion / rectification
# ------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StereoPair:
    """Images ready for the pinhole cores and their calibration.

    Attributes:
        left_rgb, right_rgb: (H, W, 3) uint8 images (undistorted / rectified as ``mode`` says).
        stereo: the pinhole :class:`StereoCalibration` of those images, poses in ``rig.frame``.
        valid_left, valid_right: (H, W) bool, pixels that come from inside the original image
            (all True when ``mode`` is "none").
        mode: "none", "undistort" or "stereo" (what was done).
        rig: the calibration read from the file(s).
        depth: depth in metres if the pair came with one, else None.
    """

    left_rgb: np.ndarray
    right_rgb: np.ndarray
    stereo: StereoCalibration
    valid_left: np.ndarray
    valid_right: np.ndarray
    mode: str
    rig: StereoRig
    depth: np.ndarray | None = None


def undistort_pair(left_rgb, right_rgb, rig: StereoRig, mode: str = "auto") -> StereoPair:
    """Undistort / rectify a raw pair for the pinhole cores (see the module docstring)."""
    if mode not in RECTIFY_MODES:
        raise InputError(f"rectify: expected one of {', '.join(RECTIFY_MODES)}, got {mode!r}")
    L = np.asarray(left_rgb)
    Rimg = np.asarray(right_rgb)
    if L.shape[:2] != Rimg.shape[:2]:
        raise InputError(f"left {L.shape[1]}x{L.shape[0]} and right {Rimg.shape[1]}x"
                         f"{Rimg.shape[0]} images differ in size")
    w, h = rig.size(L.shape)
    if mode == "auto":
        mode = "undistort" if rig.distorted else "none"
    ones = np.ones((h, w), bool)
    if mode == "none":
        return StereoPair(L, Rimg, rig.pinhole(w, h), ones, ones.copy(), "none", rig)
    if mode == "undistort":
        maps = [cv2.initUndistortRectifyMap(K, D, None, K, (w, h), cv2.CV_32FC1)
                for K, D in ((rig.K1, rig.D1), (rig.K2, rig.D2))]
        stereo = rig.pinhole(w, h)
    else:
        R1, R2, P1, P2 = _rectified_pair(rig, (w, h))
        maps = [cv2.initUndistortRectifyMap(K, D, Rr, P[:3, :3], (w, h), cv2.CV_32FC1)
                for K, D, Rr, P in ((rig.K1, rig.D1, R1, P1), (rig.K2, rig.D2, R2, P2))]
        X_WL1 = rig.X_WL @ _pose(R1.T, np.zeros(3))
        X_WR1 = rig.X_WR @ _pose(R2.T, np.zeros(3))
        stereo = StereoCalibration(CameraCalibration(P1[:3, :3], X_WL1, w, h, "left"),
                                   CameraCalibration(P2[:3, :3], X_WR1, w, h, "right"))
    out, valid = [], []
    for img, (mx, my) in zip((L, Rimg), maps):
        out.append(cv2.remap(np.ascontiguousarray(img), mx, my, cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE))
        inside = (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
        valid.append(inside)
    return StereoPair(out[0], out[1], stereo, valid[0], valid[1], mode, rig)


def _drop_invalid(P: Primitives2D, valid: np.ndarray, margin: float) -> Primitives2D:
    if len(P) == 0 or valid.all():
        return P
    m = int(np.ceil(margin))
    v = cv2.erode(valid.astype(np.uint8), np.ones((2 * m + 1, 2 * m + 1), np.uint8)) > 0 \
        if m > 0 else valid
    u = np.clip(np.round(P.x[:, 0]).astype(int), 0, v.shape[1] - 1)
    r = np.clip(np.round(P.x[:, 1]).astype(int), 0, v.shape[0] - 1)
    return P.subset(np.flatnonzero(v[r, u]))


def load_stereo_pair(left, right=None, calib=None, rectify: str = "auto") -> StereoPair:
    """Read a stereo pair and make it ready for the cores.

    ``left`` may be a directory holding ``left.png``, ``right.png`` and ``stereo.yaml`` (or
    ``left.yaml``/``right.yaml``; ``depth.npy`` is loaded if present); otherwise ``left`` and
    ``right`` are image files and ``calib`` one calibration file or a list of them.
    """
    depth = None
    if right is None and calib is None:
        d = Path(left)
        if not d.is_dir():
            raise DataError(f"{d}: expected a stereo directory (left.png, right.png, "
                            "stereo.yaml) or --left/--right/--calib")
        left, right = d / "left.png", d / "right.png"
        if (d / "stereo.yaml").is_file():
            calib = [d / "stereo.yaml"]
        elif (d / "left.yaml").is_file() and (d / "right.yaml").is_file():
            calib = [d / "left.yaml", d / "right.yaml"]
        else:
            raise DataError(f"{d}: no stereo.yaml (nor left.yaml + right.yaml) calibration")
        if (d / "depth.npy").is_file():
            depth = read_depth(d / "depth.npy")
    if right is None or calib is None:
        raise InputError("a stereo pair needs a left image, a right image and a calibration")
    calib = [calib] if isinstance(calib, (str, Path)) else list(calib)
    rig = load_stereo_calibration(*calib)
    L, R = read_image_rgb(left), read_image_rgb(right)
    try:
        pair = undistort_pair(L, R, rig, rectify)
    except InputError as e:
        raise InputError(f"{left}, {right}: {e}") from None
    return replace(pair, depth=depth)


def extract_primitives_from_pair(pair: StereoPair, params2d=None, params3d=None):
    """2D primitives of both images (dropped where the undistortion invented pixels) and their
    3D reconstruction, in the rig's frame ("W" if the calibration has ``X_WL``, else "L").

    Returns ``(left: Primitives2D, right: Primitives2D, primitives_3d: Primitives3D)``.
    """
    from oac_drake.perception.primitives2d import Primitive2DParams, extract_primitives_2d
    from oac_drake.perception.stereo import _check_calibration, reconstruct_3d

    _check_calibration(pair.stereo)
    p2 = params2d or Primitive2DParams()
    Lp = extract_primitives_2d(pair.left_rgb, None, p2)
    Rp = extract_primitives_2d(pair.right_rgb, None, p2)
    margin = float(p2.patch_size)
    Lp = _drop_invalid(Lp, pair.valid_left, margin)
    Rp = _drop_invalid(Rp, pair.valid_right, margin)
    P = reconstruct_3d(Lp, Rp, pair.stereo, params3d)
    if pair.rig.frame != P.frame:
        P = Primitives3D(P.X, P.direction, P.phase, P.color, P.confidence, P.length,
                         pair.rig.frame)
    return Lp, Rp, P


def extract_primitives_from_files(left, right=None, calib=None, rectify: str = "auto",
                                  params2d=None, params3d=None):
    """:func:`load_stereo_pair` + :func:`extract_primitives_from_pair`.

    Returns ``(left: Primitives2D, right: Primitives2D, primitives_3d: Primitives3D,
    pair: StereoPair)``.
    """
    pair = load_stereo_pair(left, right, calib, rectify)
    Lp, Rp, P = extract_primitives_from_pair(pair, params2d, params3d)
    return Lp, Rp, P, pair


# ------------------------------------------------------------------------------------------------
# the writer the station and birth commands call
# ------------------------------------------------------------------------------------------------

def write_stereo_files(out_dir, left_rgb, right_rgb, stereo: StereoCalibration, depth=None,
                       depth_camera: CameraCalibration | None = None, distortion=None,
                       world_frame: str = "W") -> dict:
    """Write a stereo pair the way :func:`load_stereo_pair` (and ``oac-drake primitives --stereo
    DIR``) reads it.

    Writes ``left.png``, ``right.png``, ``stereo.yaml`` (OpenCV FileStorage: K1 D1 K2 D2 R T,
    image size, ``X_WL`` = the left camera's pose in ``world_frame``), ROS camera_info files
    ``left.yaml``/``right.yaml`` and, given ``depth`` (H, W) in metres, ``depth.png`` (uint16
    mm) and ``depth.npy`` (float32 m); ``depth_camera`` (the camera the depth image belongs to)
    adds ``depth.yaml`` and its pose ``X_WD`` in stereo.yaml (without it the depth is declared
    aligned with the left image).

    Args:
        out_dir: directory (created).
        left_rgb, right_rgb: (H, W, 3) uint8 RGB images.
        stereo: their calibration (pinhole; poses in the world frame).
        depth: optional depth image in metres (inf/NaN/0 = no measurement).
        depth_camera: optional calibration of the depth image's camera.
        distortion: optional (D1, D2) distortion coefficients the images have (default none).
        world_frame: name of the frame the poses are in (stored as ``world_frame``).

    Returns:
        dict of the written paths: ``left``, ``right``, ``stereo``, ``left_info``,
        ``right_info`` and (with depth) ``depth_png``, ``depth_npy``, (``depth_info``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    D1, D2 = (None, None) if distortion is None else distortion
    rig = rig_from_calibration(stereo, D1, D2, world_frame)
    L, R = np.asarray(left_rgb), np.asarray(right_rgb)
    if L.shape[:2] != (stereo.left.height, stereo.left.width) or R.shape[:2] != L.shape[:2]:
        raise InputError(f"write_stereo_files: images {L.shape[:2]} / {R.shape[:2]} do not match "
                         f"the calibration's {stereo.left.height}x{stereo.left.width} (HxW)")
    paths = {"left": _write_rgb(out / "left.png", L), "right": _write_rgb(out / "right.png", R)}
    extra: dict = {}
    if depth is not None:
        if depth_camera is not None:
            extra["depth_camera"] = "depth"
            extra["X_WD"] = depth_camera.X_WC
            extra["K_depth"] = depth_camera.K
        else:
            extra["depth_camera"] = "left"
        paths["depth_png"], paths["depth_npy"] = write_depth(out, depth)
        extra["depth_units"] = "depth.png: uint16 millimetres, 0 = none; depth.npy: float32 m"
    paths["stereo"] = write_stereo_calibration(out / "stereo.yaml", rig, extra)
    w, h = int(stereo.left.width), int(stereo.left.height)
    R1, R2, P1, P2 = _rectified_pair(rig, (w, h))
    paths["left_info"] = write_camera_info_yaml(out / "left.yaml", rig.K1, rig.D1, w, h, R1, P1,
                                                "left")
    paths["right_info"] = write_camera_info_yaml(out / "right.yaml", rig.K2, rig.D2, w, h, R2,
                                                 P2, "right")
    if depth is not None and depth_camera is not None:
        paths["depth_info"] = write_camera_info_yaml(out / "depth.yaml", depth_camera.K,
                                                     np.zeros(5), depth_camera.width,
                                                     depth_camera.height, None, None, "depth")
    return paths
