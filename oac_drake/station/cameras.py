"""The station's camera geometry, without building anything: where the stereo head's two
cameras are (``X_WL``, ``X_WR``) and their calibrations, from a scenario's ``stereo`` section.

Shared by the station builder and by what needs the calibration without a station (placement's
"still in the cameras' view" check, the perception commands)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.sensors import CameraInfo

from oac_drake.perception.types import CameraCalibration, StereoCalibration
from oac_drake.scenario import CameraConfig, Scenario


def look_at(position, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """4×4 pose X_WC of a camera at ``position`` looking at ``target``: +z_C along the view
    direction, +x_C right, +y_C down (Drake's camera convention)."""
    p = np.asarray(position, float)
    z = np.asarray(target, float) - p
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:  # looking straight along `up`
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.c_[x, y, z]
    T[:3, 3] = p
    return T


def camera_info(cfg: CameraConfig) -> CameraInfo:
    return CameraInfo(width=cfg.width, height=cfg.height, fov_y=np.deg2rad(cfg.fov_y_deg))


def calibration_from(info: CameraInfo, X_WC: np.ndarray, name: str) -> CameraCalibration:
    K = np.array([[info.focal_x(), 0.0, info.center_x()],
                  [0.0, info.focal_y(), info.center_y()],
                  [0.0, 0.0, 1.0]])
    return CameraCalibration(K=K, X_WC=X_WC, width=info.width(), height=info.height(), name=name)


def stereo_poses(cfg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """X_WH (head), X_WL, X_WR for a StereoConfig: two parallel cameras ±baseline/2 along x_H."""
    X_WH = look_at(cfg.camera.position, cfg.camera.look_at, cfg.camera.up)
    X_WL, X_WR = X_WH.copy(), X_WH.copy()
    X_WL[:3, 3] = X_WH[:3, 3] - X_WH[:3, 0] * cfg.baseline / 2
    X_WR[:3, 3] = X_WH[:3, 3] + X_WH[:3, 0] * cfg.baseline / 2
    return X_WH, X_WL, X_WR


def stereo_calibration(scenario: Scenario) -> StereoCalibration:
    """The stereo head's calibration of ``scenario`` (what :func:`build_station` gives the
    robot in ``StationInfo.stereo``), without building anything."""
    _, X_WL, X_WR = stereo_poses(scenario.stereo)
    info = camera_info(scenario.stereo.camera)
    return StereoCalibration(calibration_from(info, X_WL, "left"),
                             calibration_from(info, X_WR, "right"))
