"""Synthetic objects and scenes of paper A §V (Fig. 4–5).

Primitive features are *blobs* (positions Gaussian about a 3D point, orientations VMF about a
random rotation), *lines* (positions Gaussian about a segment, orientations VMF about the rotation
whose first axis is along the line and whose second axis lies in a fixed plane) and *curves*
(circular arcs, the orientation following the tangent). Objects (all in arbitrary units, the
object centred at the origin of the reference scene):

* ``blobs``: three blobs; the noisy scene adds a foreign object made of three blobs of the same
  classes in another configuration;
* ``square``: four lines, the edges of a square of side 2; the noisy scene adds a square with one
  displaced edge;
* ``triangle``: an equilateral triangle of side 2 (three lines) in a *very* noisy scene: clutter of
  every class uniformly spread (positions and orientations) plus a second, distorted triangle.

:func:`make_experiment` returns the reference observations, a noisy and a noise-free scene with the
object in a random pose, and the ground-truth rigid motion T.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.errors import InputError
from oac_drake.geometry import quaternion as qt
from oac_drake.geometry import se3

EXPERIMENTS = ("blobs", "square", "triangle")


@dataclass(frozen=True)
class Shape:
    """One primitive-feature distribution: kind 'blob' | 'line' | 'curve'."""

    kind: str
    label: int
    a: np.ndarray  # blob: centre; line: start; curve: centre of the arc
    b: np.ndarray  # blob: unused; line: end; curve: (radius, angle0, angle1)
    q: np.ndarray  # blob: mean rotation; line/curve: rotation of the plane frame
    sigma: float
    kappa: float


@dataclass(frozen=True)
class Observations:
    positions: np.ndarray
    quaternions: np.ndarray
    classes: np.ndarray

    def __len__(self):
        return int(self.positions.shape[0])

    def transformed(self, T) -> "Observations":
        p, q = se3.from_matrix(T)
        pp, qq = se3.compose(p, q, self.positions, self.quaternions)
        return Observations(pp, qq, self.classes)

    @staticmethod
    def concatenate(items) -> "Observations":
        return Observations(np.concatenate([o.positions for o in items]),
                            np.concatenate([o.quaternions for o in items]),
                            np.concatenate([o.classes for o in items]))

    def as_tuple(self):
        return self.positions, self.quaternions, self.classes


@dataclass(frozen=True)
class Experiment:
    name: str
    reference: Observations
    noisy: Observations
    clean: Observations
    T: np.ndarray  # ground-truth motion reference → scene
    size: float  # std of the reference observations about their centre
    center: np.ndarray


def _frame_quat(x, plane_normal) -> np.ndarray:
    x = np.asarray(x, float) / np.linalg.norm(x)
    z = np.asarray(plane_normal, float)
    z = z - (z @ x) * x
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    return qt.from_matrix(np.stack([x, y, z], axis=1))


def blob(label, center, q, sigma=0.1, kappa=None) -> Shape:
    return Shape("blob", label, np.asarray(center, float), np.zeros(3), np.asarray(q, float),
                 sigma, qt.kappa_for_angle(np.radians(8)) if kappa is None else kappa)


def line(label, a, b, plane_normal=(0, 0, 1), sigma=0.04, kappa=None) -> Shape:
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    return Shape("line", label, a, b, _frame_quat(b - a, plane_normal), sigma,
                 qt.kappa_for_angle(np.radians(8)) if kappa is None else kappa)


def curve(label, center, radius, angle0, angle1, q_plane=qt.IDENTITY, sigma=0.04,
          kappa=None) -> Shape:
    return Shape("curve", label, np.asarray(center, float), np.array([radius, angle0, angle1]),
                 np.asarray(q_plane, float), sigma,
                 qt.kappa_for_angle(np.radians(8)) if kappa is None else kappa)


def sample_shape(s: Shape, n: int, rng: np.random.Generator) -> Observations:
    """``n`` observations (positions, VMF orientations) of one primitive-feature distribution."""
    if s.kind == "blob":
        p = s.a + rng.normal(0, s.sigma, (n, 3))
        mu = np.broadcast_to(s.q, (n, 4))
    elif s.kind == "line":
        u = rng.random(n)[:, None]
        p = s.a + u * (s.b - s.a) + rng.normal(0, s.sigma, (n, 3))
        mu = np.broadcast_to(s.q, (n, 4))
    elif s.kind == "curve":
        r, a0, a1 = s.b
        t = a0 + (a1 - a0) * rng.random(n)
        local = np.stack([r * np.cos(t), r * np.sin(t), np.zeros(n)], 1)
        p = s.a + qt.rotate(s.q, local) + rng.normal(0, s.sigma, (n, 3))
        tang = qt.from_axis_angle(np.array([0.0, 0.0, 1.0]), t + np.pi / 2)  # x along tangent
        mu = qt.multiply(s.q, tang)
    else:  # pragma: no cover
        raise InputError(f"unknown shape kind {s.kind!r}")
    q = qt.sample_vmf(np.ascontiguousarray(mu), s.kappa, rng=rng, antipodal=False)
    return Observations(p, q, np.full(n, s.label, int))


def sample_object(shapes, n_per_shape: int, rng) -> Observations:
    return Observations.concatenate([sample_shape(s, n_per_shape, rng) for s in shapes])


def _triangle(side=2.0, labels=(0, 1, 2), distort=0.0, rng=None):
    R = side / np.sqrt(3)
    ang = np.radians([90, 210, 330])
    v = np.stack([R * np.cos(ang), R * np.sin(ang), np.zeros(3)], 1)
    if distort:
        v[0] += np.array([distort, 0.3 * distort, 0.0])
    return [line(labels[i], v[i], v[(i + 1) % 3]) for i in range(3)]


def _square(side=2.0, displaced: float = 0.0):
    h = side / 2
    c = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], float)
    shapes = [line(i, c[i], c[(i + 1) % 4]) for i in range(4)]
    if displaced:
        s = shapes[2]  # move the top edge up and sideways
        off = np.array([0.5 * displaced, displaced, 0.0])
        shapes[2] = line(2, s.a + off, s.b + off)
    return shapes


def object_shapes(name: str, rng: np.random.Generator):
    """The shapes of experiment ``name`` (the blob layout is random, drawn from ``rng``)."""
    if name == "blobs":
        for _ in range(100):
            c = rng.uniform(-1, 1, (3, 3))
            d = np.linalg.norm(c[:, None] - c[None], axis=2)[np.triu_indices(3, 1)]
            if d.min() > 0.8:
                break
        c -= c.mean(0)
        qs = qt.random_uniform(3, rng)
        return [blob(i, c[i], qs[i]) for i in range(3)]
    if name == "square":
        return _square()
    if name == "triangle":
        return _triangle()
    raise InputError(f"unknown experiment {name!r}; expected one of {', '.join(EXPERIMENTS)}")


def make_experiment(name: str, seed: int = 0, n_per_shape: int = 50,
                    clutter: float | None = None) -> Experiment:
    """Reference scene, noisy and noise-free scene, ground truth for experiment ``name`` (§V).

    ``clutter`` (triangle only; default 1.5): clutter observations per class as a multiple of
    ``n_per_shape``, uniform in a box around the scene with uniform orientations.
    """
    if name not in EXPERIMENTS:
        raise InputError(f"unknown experiment {name!r}; expected one of {', '.join(EXPERIMENTS)}")
    rng = np.random.default_rng([seed, 77])
    shapes = object_shapes(name, rng)
    if name == "blobs":
        foreign = lambda r: object_shapes("blobs", r)  # noqa: E731 - drawn after the scene
    elif name == "square":
        foreign = lambda r: _square(displaced=0.7)  # noqa: E731
    else:
        foreign = lambda r: _triangle(distort=0.8)  # noqa: E731
    c = (1.5 if clutter is None else clutter) if name == "triangle" else None
    return scene_experiment(name, shapes, foreign, rng, n_per_shape, c)


def scene_experiment(name: str, shapes, foreign, rng: np.random.Generator,
                     n_per_shape: int = 50, clutter: float | None = None) -> Experiment:
    """The §V scene around an object made of ``shapes``: reference and scene samples at a random
    pose, a foreign object (``foreign(rng)`` → its shapes) about 3 sizes away in a random
    direction and, unless ``clutter`` is None, ``clutter · n_per_shape`` uniform observations
    per class in a box around both, shuffled."""
    ref = sample_object(shapes, n_per_shape, rng)
    center = ref.positions.mean(0)
    size = float(np.sqrt(np.mean(np.sum((ref.positions - center) ** 2, 1))))
    T = se3.random_pose(rng, translation_scale=1.0)
    clean = sample_object(shapes, n_per_shape, rng).transformed(T)
    obj_scene = sample_object(shapes, n_per_shape, rng).transformed(T)
    foreign_shapes = foreign(rng)
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    T_f = se3.to_matrix(T[:3, 3] + 3.0 * size * 2.0 * d, qt.random_uniform(1, rng)[0])
    parts = [obj_scene, sample_object(foreign_shapes, n_per_shape, rng).transformed(T_f)]
    if clutter is not None:
        m = int(round(clutter * n_per_shape))
        lo = np.minimum(T[:3, 3], T_f[:3, 3]) - 2.5 * size * 2
        hi = np.maximum(T[:3, 3], T_f[:3, 3]) + 2.5 * size * 2
        for lab in sorted({s.label for s in shapes}):
            parts.append(Observations(rng.uniform(lo, hi, (m, 3)), qt.random_uniform(m, rng),
                                      np.full(m, lab, int)))
    noisy = Observations.concatenate(parts)
    perm = rng.permutation(len(noisy))
    noisy = Observations(noisy.positions[perm], noisy.quaternions[perm], noisy.classes[perm])
    return Experiment(name, ref, noisy, clean, T, size, center)


def pose_errors(T_est, exp: Experiment) -> tuple[float, float]:
    """(translation error / object size, rotation error in degrees) of an estimate (§V)."""
    te, re = se3.pose_error(T_est, exp.T, center=exp.center)
    return te / exp.size, re
