"""Synthetic calibrated cameras and anti-aliased renderings of 3D polygons (for tests and demos).

Lets the perception cores be checked against an exactly known scene without the simulator:
polygons given in W are projected by :class:`CameraCalibration` objects and filled with OpenCV
at ``supersample`` × resolution, then area-averaged (anti-aliasing). Pixel centres are at integer
coordinates, as everywhere in :mod:`oac_drake.perception`.
"""

from __future__ import annotations

import cv2
import numpy as np

from oac_drake.errors import InputError
from oac_drake.perception.types import CameraCalibration, StereoCalibration

__all__ = ["look_at_camera", "stereo_head", "render_polygons", "box_polygons"]


def look_at_camera(position, target, width: int = 640, height: int = 480,
                   fov_y_deg: float = 45.0, name: str = "camera",
                   up=(0.0, 0.0, 1.0)) -> CameraCalibration:
    """A pinhole camera at ``position`` looking at ``target`` (C: +z forward, +x right, +y down)."""
    p = np.asarray(position, float)
    z = np.asarray(target, float) - p
    if np.linalg.norm(z) < 1e-9:
        raise InputError("look_at_camera: position and target coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        raise InputError("look_at_camera: viewing direction parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    X = np.eye(4)
    X[:3, :3] = np.stack([x, y, z], axis=1)
    X[:3, 3] = p
    f = 0.5 * height / np.tan(0.5 * np.radians(fov_y_deg))
    K = np.array([[f, 0, width / 2.0 - 0.5], [0, f, height / 2.0 - 0.5], [0, 0, 1]])
    return CameraCalibration(K, X, int(width), int(height), name)


def stereo_head(center=(0.0, 0.55, 0.55), target=(0.0, 0.0, 0.05), baseline: float = 0.1,
                width: int = 640, height: int = 480, fov_y_deg: float = 45.0) -> StereoCalibration:
    """A parallel stereo pair (same orientation, centres ``baseline`` apart along camera x)."""
    mid = look_at_camera(center, target, width, height, fov_y_deg, "mid")
    ex = mid.X_WC[:3, 0]
    c = np.asarray(center, float)
    cams = []
    for name, s in (("left", -0.5), ("right", 0.5)):
        X = mid.X_WC.copy()
        X[:3, 3] = c + s * baseline * ex
        cams.append(CameraCalibration(mid.K, X, width, height, name))
    return StereoCalibration(*cams)


def box_polygons(center, size, yaw: float = 0.0):
    """The 6 faces (each (4, 3), outward counter-clockwise) of a box resting at ``center``."""
    c = np.asarray(center, float)
    hx, hy, hz = 0.5 * np.asarray(size, float)
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sz in (-1, 1) for sy in (-1, 1)
                        for sx in (-1, 1)])
    cz, sz_ = np.cos(yaw), np.sin(yaw)
    R = np.array([[cz, -sz_, 0], [sz_, cz, 0], [0, 0, 1]])
    corners = corners @ R.T + c
    faces = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    return [corners[f] for f in faces]


def render_polygons(cam: CameraCalibration, polygons, colors, background=(40, 40, 40),
                    supersample: int = 4, shade: bool = False) -> np.ndarray:
    """Render convex 3D polygons (painter's algorithm by mean depth) into an (H, W, 3) uint8 image.

    ``colors`` are RGB uint8 triples, one per polygon. Polygons behind the camera are skipped.
    """
    if len(polygons) != len(colors):
        raise InputError("render_polygons: need one colour per polygon")
    S = int(supersample)
    H, W = cam.height * S, cam.width * S
    img = np.empty((H, W, 3), np.uint8)
    img[:] = np.asarray(background, np.uint8)
    order = []
    for k, poly in enumerate(polygons):
        uv, z = cam.project(np.asarray(poly, float))
        if np.any(z <= 1e-6):
            continue
        order.append((float(np.mean(z)), k, uv))
    shift = 4
    for _, k, uv in sorted(order, key=lambda t: -t[0]):
        hi = (uv + 0.5) * S - 0.5
        pts = np.round(hi * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
        col = tuple(int(c) for c in colors[k])
        cv2.fillPoly(img, [pts], col, lineType=cv2.LINE_8, shift=shift)
    return cv2.resize(img, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
