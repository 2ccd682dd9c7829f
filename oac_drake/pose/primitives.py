"""3D multi-modal primitives (paper E) as observations of a hierarchical pose model (paper A §V).

Paper A notes that the MoInS early-cognitive-vision system gives 3D primitives that can serve as
observations (Fig. 8). A primitive has a position X, a tangent direction Θ (sign-free), a phase and
side colours; a pose observation needs a full orientation. :func:`primitive_poses` builds it:

* first axis x = ±Θ, the sign fixed by the side colours: the tangent is flipped if needed so that
  the *left* side (sampled at −n, see :class:`~oac_drake.perception.types.Primitives2D`) is the
  darker one. Flipping Θ swaps left and right, so this choice moves rigidly with the object
  (ties of equal luminance keep the given sign);
* second axis y = the horizontal direction z_W × x (normalised; x_W × x for vertical tangents),
  third z = x × y. This is equivariant for rotations about the vertical — the motions of an object
  on a table — and only approximately for tilts.

Classes come from the appearance codebook of :mod:`oac_drake.pose.codebook` over (sorted side
colours, middle colour, phase).
"""

from __future__ import annotations

import numpy as np

from oac_drake.errors import InputError
from oac_drake.geometry import quaternion as qt
from oac_drake.pose.codebook import primitive_appearance
from oac_drake.pose.model import HierarchicalModel

_LUM = np.array([0.299, 0.587, 0.114])


def primitive_poses(primitives) -> tuple[np.ndarray, np.ndarray]:
    """(positions (N, 3), quaternions (N, 4)) of :class:`Primitives3D` (see the module doc)."""
    X = np.asarray(primitives.X, float)
    d = np.asarray(primitives.direction, float)
    if X.shape[0] == 0:
        return np.zeros((0, 3)), np.zeros((0, 4))
    col = np.asarray(primitives.color, float)
    lum = col @ _LUM
    flip = lum[:, 0] > lum[:, 2] + 1e-6
    x = np.where(flip[:, None], -d, d)
    ref = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    y = np.cross(ref, x)
    bad = np.linalg.norm(y, axis=1) < 1e-6
    y[bad] = np.cross(np.array([1.0, 0.0, 0.0]), x[bad])
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    z = np.cross(x, y)
    R = np.stack([x, y, z], axis=2)
    return X.copy(), qt.from_matrix(R)


def auto_classes(appearance, seed: int = 0, max_classes: int = 4, min_share: float = 0.25,
                 min_observations: int = 3) -> int:
    """A codebook size for the appearance vectors ``appearance`` (N, D) of an object's
    primitives: the largest n ≤ ``max_classes`` (and ≤ N / 12) whose k-means classes each hold
    at least ``min_observations`` and ``min_share`` of the N / n a class would hold on average —
    so a born model of a few dozen primitives, whose k-means with 4 classes leaves a class of
    one or two stray colours, gets fewer, well-populated classes. At least 1."""
    from oac_drake.pose.codebook import AppearanceCodebook

    A = np.asarray(appearance, float)
    n_obs = int(A.shape[0])
    top = max(1, min(int(max_classes), n_obs // 12))
    import warnings

    for n in range(top, 1, -1):
        with warnings.catch_warnings():   # a trial with more classes than distinct colours
            warnings.filterwarnings("ignore", message="Number of distinct clusters")
            counts = np.bincount(AppearanceCodebook.fit(A, n, seed).predict(A), minlength=n)
        if counts.min() >= max(int(min_observations), min_share * n_obs / n):
            return n
    return 1


def fit_primitive_model(primitives, n_classes: int | None = 4, levels: int = 2, seed: int = 0,
                        **kwargs) -> HierarchicalModel:
    """Learn a :class:`HierarchicalModel` from reference-scene primitives (codebook classes;
    ``n_classes`` None: :func:`auto_classes`; with one class the model has no meta-features)."""
    if n_classes is None:
        if len(primitives) < 6:
            raise InputError(f"fit_primitive_model: {len(primitives)} primitives are too few "
                             "for a pose model (need >= 6)")
        n_classes = auto_classes(primitive_appearance(primitives), seed=seed)
        if n_classes < 2:
            levels = 0
    if len(primitives) < 3 * n_classes:
        raise InputError(f"fit_primitive_model: {len(primitives)} primitives are too few for "
                         f"{n_classes} classes (need >= {3 * n_classes})")
    p, q = primitive_poses(primitives)
    model = HierarchicalModel(levels=levels, seed=seed, **kwargs)
    return model.fit(p, q, appearance=primitive_appearance(primitives), n_classes=n_classes)
