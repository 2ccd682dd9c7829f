"""Data types shared by perception, grasping and accumulation (paper E §2.1).

All are frozen dataclasses holding a *struct of arrays*: N primitives cost a handful of numpy
arrays, not N Python objects. They are the values carried by the abstract ports of the
LeafSystems (``primitives_2d_left``, ``primitives_3d_W``, ...).

Conventions
-----------
* Pixel coordinates ``(u, v)``: u to the right, v down, origin at the centre of the top-left pixel
  (OpenCV and Drake ``CameraInfo`` convention).
* Camera frame C: +x right, +y down, +z along the optical axis (Drake's RgbdSensor convention).
* Colours are RGB in [0, 1].
* 2D orientation ``theta`` is the angle of the edge *tangent* from the +u axis, in [0, pi).
* Phase ``phase`` ω in (-pi, pi]: |ω| ≈ pi/2 is a step edge, ω ≈ 0 a bright line, |ω| ≈ pi a dark
  line (local phase of the quadrature filter response across the edge).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from oac_drake.errors import InputError


def _as(a, shape_tail: tuple, name: str, n: int | None = None, dtype=float) -> np.ndarray:
    arr = np.asarray(a, dtype=dtype)
    if arr.ndim != 1 + len(shape_tail) or tuple(arr.shape[1:]) != shape_tail:
        raise InputError(f"{name}: expected shape (N, {', '.join(map(str, shape_tail))})"
                         .replace(", )", ")") + f", got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise InputError(f"{name}: expected {n} rows like the positions, got {arr.shape[0]}")
    return arr


@dataclass(frozen=True)
class Primitives2D:
    """2D multi-modal primitives π = (x, θ, ω, c, f, ρ) of one image (paper E §2.1).

    Attributes (N primitives):
        x: (N, 2) sub-pixel position (u, v).
        theta: (N,) orientation of the edge tangent, radians in [0, pi).
        phase: (N,) local phase ω, radians in (-pi, pi].
        color: (N, 3, 3) RGB colour on the left [0], middle [1] and right [2] of the edge. With
            tangent t = (cos θ, sin θ) and normal n = (-sin θ, cos θ) in pixel coordinates, *left*
            is sampled at x - d·n and *right* at x + d·n.
        flow: (N, 2) optic flow in pixels/frame (zeros when no previous frame was given).
        size: (N,) patch size ρ in pixels.
        energy: (N,) local edge energy (magnitude of the quadrature response), >= 0.
    """

    x: np.ndarray
    theta: np.ndarray
    phase: np.ndarray
    color: np.ndarray
    flow: np.ndarray
    size: np.ndarray
    energy: np.ndarray

    def __post_init__(self):
        x = _as(self.x, (2,), "Primitives2D.x")
        n = x.shape[0]
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "theta", np.asarray(self.theta, float).reshape(n))
        object.__setattr__(self, "phase", np.asarray(self.phase, float).reshape(n))
        object.__setattr__(self, "color", _as(self.color, (3, 3), "Primitives2D.color", n))
        object.__setattr__(self, "flow", _as(self.flow, (2,), "Primitives2D.flow", n))
        object.__setattr__(self, "size", np.asarray(self.size, float).reshape(n))
        object.__setattr__(self, "energy", np.asarray(self.energy, float).reshape(n))

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @staticmethod
    def empty() -> "Primitives2D":
        return Primitives2D(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((0, 3, 3)),
                            np.zeros((0, 2)), np.zeros(0), np.zeros(0))

    def subset(self, idx) -> "Primitives2D":
        return Primitives2D(self.x[idx], self.theta[idx], self.phase[idx], self.color[idx],
                            self.flow[idx], self.size[idx], self.energy[idx])


@dataclass(frozen=True)
class Primitives3D:
    """3D multi-modal primitives Π = (X, Θ, Ω, C) (paper E §2.1), expressed in ``frame``.

    Attributes (N primitives):
        X: (N, 3) position in metres, in ``frame``.
        direction: (N, 3) unit tangent Θ of the contour (sign is arbitrary: Θ ~ -Θ).
        phase: (N,) phase Ω, radians.
        color: (N, 3, 3) RGB colours (left, middle, right), as in :class:`Primitives2D`.
        confidence: (N,) in [0, 1] (stereo match quality, or accumulated confidence of Eq. 7).
        length: (N,) length of the contour piece the primitive stands for, metres.
        frame: name of the frame the arrays are expressed in ("W", "O", "G", "C", ...).
    """

    X: np.ndarray
    direction: np.ndarray
    phase: np.ndarray
    color: np.ndarray
    confidence: np.ndarray
    length: np.ndarray
    frame: str = "W"

    def __post_init__(self):
        X = _as(self.X, (3,), "Primitives3D.X")
        n = X.shape[0]
        d = _as(self.direction, (3,), "Primitives3D.direction", n)
        if n:
            norm = np.linalg.norm(d, axis=1)
            if not np.all(np.isfinite(norm)) or np.any(norm < 1e-12):
                raise InputError("Primitives3D.direction: expected finite non-zero vectors")
            d = d / norm[:, None]
        if not np.all(np.isfinite(X)):
            raise InputError("Primitives3D.X: expected finite positions, got NaN/inf")
        object.__setattr__(self, "X", X)
        object.__setattr__(self, "direction", d)
        object.__setattr__(self, "phase", np.asarray(self.phase, float).reshape(n))
        object.__setattr__(self, "color", _as(self.color, (3, 3), "Primitives3D.color", n))
        object.__setattr__(self, "confidence", np.asarray(self.confidence, float).reshape(n))
        object.__setattr__(self, "length", np.asarray(self.length, float).reshape(n))

    def __len__(self) -> int:
        return int(self.X.shape[0])

    @staticmethod
    def empty(frame: str = "W") -> "Primitives3D":
        return Primitives3D(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3, 3)),
                            np.zeros(0), np.zeros(0), frame)

    def subset(self, idx) -> "Primitives3D":
        return Primitives3D(self.X[idx], self.direction[idx], self.phase[idx], self.color[idx],
                            self.confidence[idx], self.length[idx], self.frame)

    def transformed(self, X_AB: np.ndarray, new_frame: str) -> "Primitives3D":
        """Re-express primitives given in frame B in frame A (``X_AB`` a 4×4 homogeneous matrix)."""
        T = np.asarray(X_AB, float)
        if T.shape != (4, 4):
            raise InputError(f"transformed: X_AB must be 4x4, got {T.shape}")
        R, p = T[:3, :3], T[:3, 3]
        return Primitives3D(self.X @ R.T + p, self.direction @ R.T, self.phase, self.color,
                            self.confidence, self.length, new_frame)

    @staticmethod
    def concatenate(items: list["Primitives3D"]) -> "Primitives3D":
        if not items:
            return Primitives3D.empty()
        frames = {p.frame for p in items}
        if len(frames) != 1:
            raise InputError(f"Primitives3D.concatenate: mixed frames {sorted(frames)}")
        return Primitives3D(np.concatenate([p.X for p in items]),
                            np.concatenate([p.direction for p in items]),
                            np.concatenate([p.phase for p in items]),
                            np.concatenate([p.color for p in items]),
                            np.concatenate([p.confidence for p in items]),
                            np.concatenate([p.length for p in items]), items[0].frame)


@dataclass(frozen=True)
class CameraCalibration:
    """A calibrated pinhole camera: intrinsics ``K`` (3×3) and pose ``X_WC`` (4×4, C in W).

    Camera frame convention as Drake's RgbdSensor: +z optical axis, +x right, +y down.
    """

    K: np.ndarray
    X_WC: np.ndarray
    width: int
    height: int
    name: str = "camera"

    def __post_init__(self):
        K = np.asarray(self.K, float)
        X = np.asarray(self.X_WC, float)
        if K.shape != (3, 3) or X.shape != (4, 4):
            raise InputError(f"CameraCalibration {self.name}: K must be 3x3 and X_WC 4x4, "
                             f"got {K.shape} and {X.shape}")
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(X))):
            raise InputError(f"CameraCalibration {self.name}: K and X_WC must be finite (got NaN/inf)")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise InputError(f"CameraCalibration {self.name}: width/height must be positive")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "X_WC", X)

    @property
    def X_CW(self) -> np.ndarray:
        R, p = self.X_WC[:3, :3], self.X_WC[:3, 3]
        T = np.eye(4)
        T[:3, :3] = R.T
        T[:3, 3] = -R.T @ p
        return T

    @property
    def P(self) -> np.ndarray:
        """3×4 projection matrix mapping homogeneous world points to homogeneous pixels."""
        return self.K @ self.X_CW[:3, :]

    def project(self, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project (N, 3) world points: returns pixels (N, 2) and depths z_C (N,)."""
        p = np.asarray(p_W, float).reshape(-1, 3)
        p_C = p @ self.X_CW[:3, :3].T + self.X_CW[:3, 3]
        z = p_C[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (p_C[:, :2] / z[:, None]) * np.array([self.K[0, 0], self.K[1, 1]]) + self.K[:2, 2]
        return uv, z


@dataclass(frozen=True)
class StereoCalibration:
    """The calibrated stereo head: a left and a right :class:`CameraCalibration`."""

    left: CameraCalibration
    right: CameraCalibration

    @property
    def baseline(self) -> float:
        return float(np.linalg.norm(self.left.X_WC[:3, 3] - self.right.X_WC[:3, 3]))
