"""6-DoF localisation of a learned object from stereo primitives (paper A's model + refinement).

Not in the papers as such; issue 21's "poses in 6-DoF". An object seen in a new scene may lie on
any of its stable faces (on a side, upside down), not only stand turned about the vertical.

**Why stable faces.** A 3D primitive has a position and a tangent only (paper E); the pose
observation of paper A needs a full orientation, and :func:`~oac_drake.pose.primitives.
primitive_poses` completes the tangent with the horizontal direction z × Θ. That is rigid for
turns about the vertical and only approximately for tilts, so one hierarchical model learned with
the object standing cannot explain the object lying on its side. An object at rest on a table
rests on one of a few faces of its convex hull, though (``trimesh.poses.compute_stable_poses``):
:class:`PoseLocaliser` learns one :class:`~oac_drake.pose.model.HierarchicalModel` per stable face
(the reference primitives turned onto that face about their centre, so the vertical of the
primitive orientations is the vertical the object would have lying there). In a scene, each
face's model runs NBP (paper A §III–IV) and its verification; each gives a full SE(3) hypothesis
reference → scene.

**Refinement** (:func:`refine_rigid`): trimmed 6-DoF ICP, point-to-line — a scene primitive is an
edge piece, so its residual is its distance to the line of its nearest model primitive of similar
direction (the edge analogue of point-to-plane) — plus, given the object's dense points seen by
the depth camera (``extent_points``), point-to-plane residuals of the seen points that fall
outside the moved model's convex hull (the seen extent must lie on or inside the object).
Gates shrink from 3 cm to 6 mm; each step is a Gauss–Newton solve of the 6 × 6 normal equations.

**Choice** among the hypotheses: the score of :func:`score_pose`, the fraction of scene primitives
the moved model explains (within ``inlier_distance`` of a model line, direction within 20°) plus
the fraction of seen extent points on or inside the moved hull; with ``refine=False`` the faces'
own paper-A answers are compared by the same score. No pydrake import.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, cKDTree

from oac_drake.errors import InputError, OacError


# --------------------------------------------------------------------------------------------
# stable faces
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StableFace:
    """A face the object can rest on: ``R`` turns the reference (as learned) about the points'
    centre so that it rests on it; ``down_ref`` is the reference-frame direction that then points
    down; ``probability`` the quasi-static probability (trimesh) summed over merged poses."""

    R: np.ndarray
    down_ref: np.ndarray
    probability: float


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


def stable_faces(points, *, max_faces: int = 6, min_probability: float = 0.03,
                 merge_deg: float = 25.0, include_reference: bool = True) -> tuple:
    """The stable faces of the convex hull of ``points`` (N, 3; z up in their frame), most
    probable first; poses whose down directions are within ``merge_deg`` are one face (a faceted
    cylinder's side). With ``include_reference`` the points' own pose (R = I: resting as they
    are) is the first face. At most ``max_faces``; faces below ``min_probability`` are dropped
    (but at least one other than the reference is kept when any exists)."""
    import trimesh

    P = np.asarray(points, float).reshape(-1, 3)
    if len(P) < 4:
        raise InputError(f"stable_faces: need >= 4 points, got {len(P)}")
    faces = []
    if include_reference:
        faces.append(StableFace(np.eye(3), np.array([0.0, 0.0, -1.0]), 1.0))
    try:
        hull = trimesh.convex.convex_hull(P)
        Ts, probs = trimesh.poses.compute_stable_poses(hull, n_samples=1, threshold=0.0)
    except Exception:      # noqa: BLE001 - flat / degenerate point sets: only the reference
        Ts, probs = np.zeros((0, 4, 4)), np.zeros(0)
    cands = []
    for T, p in sorted(zip(Ts, probs), key=lambda tp: -tp[1]):
        R = np.asarray(T, float)[:3, :3]
        down = R.T @ np.array([0.0, 0.0, -1.0])
        for c in cands:
            if _angle(c[1], down) < merge_deg:
                c[2] += float(p)
                break
        else:
            cands.append([R, down, float(p)])
    cands.sort(key=lambda c: -c[2])
    others = 0
    for R, down, p in cands:
        if len(faces) >= max_faces:
            break
        if any(_angle(f.down_ref, down) < merge_deg for f in faces):
            continue
        if p < min_probability and others > 0:
            continue
        faces.append(StableFace(R, down, p))
        others += 1
    return tuple(faces)


def face_transform(face: StableFace, center) -> np.ndarray:
    """The 4×4 motion of the reference onto ``face``: x ↦ R (x − c) + c."""
    c = np.asarray(center, float)
    A = np.eye(4)
    A[:3, :3] = face.R
    A[:3, 3] = c - face.R @ c
    return A


# --------------------------------------------------------------------------------------------
# refinement and score
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RigidFit:
    """A refined motion T (reference → scene) and how well it explains the scene."""

    T: np.ndarray
    inlier_fraction: float      # scene primitives within inlier_distance of a model line
    extent_fraction: float      # seen extent points on or inside the moved hull (0: none given)
    mean_distance: float        # of the kept (trimmed) primitive residuals (m)
    class_agreement: float = 0.0  # explained primitives whose model match has their class

    @property
    def score(self) -> float:
        """inlier fraction + extent fraction + ¼ class agreement (appearance settles poses the
        shape alone cannot: a box upside down)."""
        return self.inlier_fraction + self.extent_fraction + 0.25 * self.class_agreement


@dataclass
class _Model:
    """The reference model's geometry for refinement: points, unit directions, hull planes."""

    X: np.ndarray
    D: np.ndarray
    tree: cKDTree
    planes: np.ndarray | None   # (F, 4): n·x + b <= 0 inside

    @staticmethod
    def of(X, D) -> "_Model":
        X = np.asarray(X, float).reshape(-1, 3)
        D = np.asarray(D, float).reshape(-1, 3)
        D = D / np.maximum(np.linalg.norm(D, axis=1, keepdims=True), 1e-12)
        planes = None
        try:
            planes = ConvexHull(X).equations
        except Exception:  # noqa: BLE001 - flat model: no hull term
            planes = None
        return _Model(X, D, cKDTree(X), planes)


def _skew_rows(P):
    """(N, 3, 3) matrices [p]× for the rows of P."""
    Z = np.zeros(len(P))
    x, y, z = P[:, 0], P[:, 1], P[:, 2]
    return np.stack([np.stack([Z, -z, y], 1), np.stack([z, Z, -x], 1),
                     np.stack([-y, x, Z], 1)], 1)


def _exp_so3(w) -> np.ndarray:
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * (K @ K)


def _matches(model: _Model, S_ref, Ds_ref, gate: float, cos_dir: float, k: int = 6):
    """For each scene primitive (in the reference frame): the nearest model primitive within
    ``gate`` whose direction is within the angle of ``cos_dir`` (sign-free); -1 if none."""
    kk = min(k, len(model.X))
    d, j = model.tree.query(S_ref, k=kk, distance_upper_bound=gate)
    d, j = d.reshape(len(S_ref), kk), j.reshape(len(S_ref), kk)
    ok = np.isfinite(d)
    jj = np.where(ok, j, 0)
    al = np.abs(np.einsum("nkj,nj->nk", model.D[jj], Ds_ref))
    good = ok & (al >= cos_dir)
    first = np.where(good.any(1), np.argmax(good, 1), -1)
    out = np.where(first >= 0, jj[np.arange(len(S_ref)), np.maximum(first, 0)], -1)
    return out


def _line_residuals(model: _Model, S_ref, match):
    """Point-to-line residual vectors (N, 3) and their projectors (N, 3, 3) of matched rows."""
    m = match >= 0
    dm = model.D[match[m]]
    Pj = np.eye(3)[None] - dm[:, :, None] * dm[:, None, :]
    r = np.einsum("nij,nj->ni", Pj, S_ref[m] - model.X[match[m]])
    return m, r, Pj


def score_pose(model: _Model, T, S, Ds, extent=None, *, inlier_distance: float = 0.004,
               max_angle_deg: float = 20.0, extent_tolerance: float = 0.004,
               scene_classes=None, model_classes=None) -> RigidFit:
    """How well the motion ``T`` (reference → scene) explains the scene primitives (S, Ds) and
    the seen extent points (module docstring); with appearance classes of both, also the
    share of explained primitives whose model primitive has their class."""
    Ti = np.linalg.inv(np.asarray(T, float))
    S_ref = S @ Ti[:3, :3].T + Ti[:3, 3]
    Ds_ref = Ds @ Ti[:3, :3].T
    match = _matches(model, S_ref, Ds_ref, 3 * inlier_distance, np.cos(np.radians(max_angle_deg)))
    m, r, _ = _line_residuals(model, S_ref, match)
    dist = np.linalg.norm(r, axis=1)
    good = dist <= inlier_distance
    inl = float(np.sum(good) / max(len(S), 1))
    agree = 0.0
    if scene_classes is not None and model_classes is not None and np.any(good):
        sc = np.asarray(scene_classes)[m][good]
        mc = np.asarray(model_classes)[match[m][good]]
        agree = float(np.mean(sc == mc))
    ext = 0.0
    if extent is not None and len(extent) and model.planes is not None:
        E_ref = extent @ Ti[:3, :3].T + Ti[:3, 3]
        out = (E_ref @ model.planes[:, :3].T + model.planes[:, 3]).max(1)
        ext = float(np.mean(out <= extent_tolerance))
    return RigidFit(np.asarray(T, float).copy(), inl, ext,
                    float(dist.mean()) if len(dist) else np.inf, agree)


def clusters(X, link: float = 0.02, min_size: int = 6) -> list:
    """Index arrays of the single-linkage clusters of the points ``X`` (N, 3) — points closer
    than ``link`` are one object hypothesis — with at least ``min_size`` points, largest
    first."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    X = np.asarray(X, float).reshape(-1, 3)
    if len(X) == 0:
        return []
    pairs = cKDTree(X).query_pairs(link, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(X), len(X)))
    _, lab = connected_components(g, directed=False)
    out = [np.flatnonzero(lab == v) for v in np.unique(lab)]
    return sorted([ix for ix in out if len(ix) >= min_size], key=len, reverse=True)


def near_hull(model: _Model, T, X, margin: float = 0.01) -> np.ndarray:
    """Which points ``X`` (scene frame) lie within ``margin`` of the hull of the model moved
    by ``T`` (inside or outside it by less); all within ``margin`` of a model point when the
    model is flat."""
    Ti = np.linalg.inv(np.asarray(T, float))
    Y = np.asarray(X, float) @ Ti[:3, :3].T + Ti[:3, 3]
    if model.planes is None:
        return model.tree.query(Y)[0] <= margin
    return (Y @ model.planes[:, :3].T + model.planes[:, 3]).max(1) <= margin


def refine_rigid(model: _Model, T_init, S, Ds, extent=None, *, iterations: int = 30,
                 keep: float = 0.8, gates=(0.03, 0.006), max_angle_deg: float = 25.0,
                 extent_weight: float = 0.5, max_extent_points: int = 400,
                 rng_seed: int = 0) -> np.ndarray:
    """Trimmed 6-DoF ICP of the model onto the scene (module docstring) from ``T_init``."""
    T = np.asarray(T_init, float).copy()
    E = None
    if extent is not None and len(extent) and model.planes is not None:
        E = np.asarray(extent, float).reshape(-1, 3)
        if len(E) > max_extent_points:
            E = E[np.random.default_rng(rng_seed).choice(len(E), max_extent_points,
                                                          replace=False)]
    cos_dir = np.cos(np.radians(max_angle_deg))
    for it in range(int(iterations)):
        g = float(np.exp(np.log(gates[0]) + (np.log(gates[1]) - np.log(gates[0]))
                         * min(1.0, it / max(iterations * 0.6, 1))))
        Ti = np.linalg.inv(T)
        S_ref = S @ Ti[:3, :3].T + Ti[:3, 3]
        Ds_ref = Ds @ Ti[:3, :3].T
        match = _matches(model, S_ref, Ds_ref, g, cos_dir)
        m, r, Pj = _line_residuals(model, S_ref, match)
        if m.sum() < 6:
            break
        dist = np.linalg.norm(r, axis=1)
        sel = np.argsort(dist)[:max(6, int(round(keep * len(dist))))]
        X = S_ref[m][sel]
        # residual(δ) = P (x + ω × x + v − m) ≈ r + P [−[x]×, I] δ  (δ = (ω, v) moves the scene
        # points in the reference frame)
        J = np.concatenate([-Pj[sel] @ _skew_rows(X), Pj[sel]], axis=2)     # (n, 3, 6)
        H = np.einsum("nki,nkj->ij", J, J)
        b = np.einsum("nki,nk->i", J, r[sel])
        if E is not None:
            E_ref = E @ Ti[:3, :3].T + Ti[:3, 3]
            vals = E_ref @ model.planes[:, :3].T + model.planes[:, 3]
            f = np.argmax(vals, 1)
            out = vals[np.arange(len(E_ref)), f]
            o = (out > 0) & (out < g)
            if np.any(o):
                n = model.planes[f[o], :3]
                x = E_ref[o]
                Je = np.concatenate([np.cross(x, n), n], axis=1)       # n·(ω × x) = (x × n)·ω
                w = extent_weight * len(sel) / max(len(E_ref), 1)
                H += w * Je.T @ Je
                b += w * Je.T @ out[o]
        H += 1e-9 * np.eye(6)
        delta = -np.linalg.solve(H, b)
        Rd = _exp_so3(delta[:3])
        D = np.eye(4)
        D[:3, :3] = Rd
        D[:3, 3] = delta[3:]
        T = T @ np.linalg.inv(D)      # scene points in ref: x' = D x  ⇒  T' = T D⁻¹
        if np.linalg.norm(delta[:3]) < 1e-6 and np.linalg.norm(delta[3:]) < 1e-7:
            break
    return T


# --------------------------------------------------------------------------------------------
# the localiser
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Localisation:
    """The localiser's answer: ``T`` (reference → scene, 4×4) and its fit; ``face`` the index of
    the stable face whose model gave the winning hypothesis; ``T_model`` that model's paper-A
    estimate (before the 6-DoF refinement); ``hypotheses`` one (face, RigidFit) per face."""

    T: np.ndarray
    fit: RigidFit
    face: int
    T_model: np.ndarray
    refined: bool
    hypotheses: tuple = field(default=(), repr=False)
    source: str = "model"        # the winning start: "model" (paper A) or "yaw <deg>"


class PoseLocaliser:
    """6-DoF localisation of one learned object (module docstring).

    Args:
        reference: the object's 3D primitives (:class:`~oac_drake.perception.types.
            Primitives3D`) in the reference scene, z up (as it stood when it was learned, in W;
            or a born model's frame turned so that z is up).
        n_classes: appearance classes of the codebook (None: :func:`auto_classes`).
        levels, seed, n_particles, **model_kw: of each face's
            :class:`~oac_drake.pose.model.HierarchicalModel` (default one level and 100
            particles: a face model's answer is one start of the refinement among others, and
            each face costs an NBP run per scene).
        max_faces: stable faces modelled (the reference pose first).
    """

    def __init__(self, reference, *, n_classes: int | None = None, levels: int = 1,
                 seed: int = 0, max_faces: int = 6, faces=None, n_particles: int = 100,
                 **model_kw):
        from oac_drake.pose.codebook import AppearanceCodebook, primitive_appearance
        from oac_drake.pose.model import HierarchicalModel
        from oac_drake.pose.primitives import auto_classes, primitive_poses

        if len(reference) < 6:
            raise InputError(f"PoseLocaliser: {len(reference)} reference primitives are too few "
                             "(need >= 6)")
        self.reference = reference
        X = np.asarray(reference.X, float)
        self.center = (X.max(0) + X.min(0)) / 2
        self.geometry = _Model.of(X, reference.direction)
        app = primitive_appearance(reference)
        self.n_classes = auto_classes(app, seed=seed) if n_classes is None else int(n_classes)
        self.codebook = AppearanceCodebook.fit(app, self.n_classes, seed)
        classes = self.codebook.predict(app)
        self.model_classes = classes
        self.faces = tuple(faces) if faces is not None else stable_faces(X, max_faces=max_faces)
        self.face_transforms = [face_transform(f, self.center) for f in self.faces]
        self.models = []
        lv = levels if len(set(classes.tolist())) >= 2 else 0
        for k, A in enumerate(self.face_transforms):
            turned = reference.transformed(A, reference.frame)
            p, q = primitive_poses(turned)
            m = HierarchicalModel(levels=lv, seed=seed, n_particles=n_particles, **model_kw)
            m.fit(p, q, classes)
            m.codebook = self.codebook
            self.models.append(m)

    def localise_in_scene(self, scene, *, table_z: float | None = 0.0, link: float = 0.02,
                          max_hypotheses: int = 6, **kw) -> Localisation:
        """:meth:`localise` in a whole scene (several objects, the table): the primitives above
        ``table_z`` + 4 mm (None: all) are split into object hypotheses (:func:`clusters`, at
        most ``max_hypotheses`` of a plausible size: no wider than 1.5 × the model), the object
        is localised in each, and the hypothesis whose pose explains the largest share of its
        own primitives (:meth:`agreement`) wins."""
        X = np.asarray(scene.X, float)
        keep = np.ones(len(X), bool) if table_z is None else X[:, 2] > table_z + 0.004
        idx = np.flatnonzero(keep)
        size = float(np.linalg.norm(self.geometry.X.max(0) - self.geometry.X.min(0)))
        best = None
        n = 0
        for ix in clusters(X[idx], link):
            sub = idx[ix]
            if np.linalg.norm(X[sub].max(0) - X[sub].min(0)) > 1.5 * size + 0.02:
                continue
            n += 1
            if n > max_hypotheses:
                break
            try:
                res = self.localise(scene.subset(sub), **kw)
            except InputError:
                continue
            a, near = self.agreement(res.T, scene.subset(sub))
            key = (a / max(near, 1), a)
            if best is None or key > best[0]:
                best = (key, res)
        if best is None:
            raise InputError("localise: no object hypothesis of the model's size above the "
                             "table (clusters of primitives)")
        return best[1]

    def agreement(self, T, scene, *, inlier_distance: float = 0.004,
                  margin: float = 0.01) -> tuple[int, int]:
        """(scene primitives the moved model explains, scene primitives within ``margin`` of
        its hull): how much of what is seen where the object is the pose accounts for."""
        fit = score_pose(self.geometry, T, scene.X, scene.direction,
                         inlier_distance=inlier_distance)
        near = near_hull(self.geometry, T, scene.X, margin)
        return int(round(fit.inlier_fraction * len(scene))), int(max(near.sum(), 1))

    def localise(self, scene, extent_points=None, *, refine: bool = True,
                 inlier_distance: float = 0.004, yaw_starts: int = 12,
                 keep_starts: int = 6, start_iterations: int = 12,
                 max_extent_points: int = 600) -> Localisation:
        """The object's pose in ``scene`` (its primitives, same frame convention: z up).

        Without ``refine``: every face model's paper-A estimate (NBP + its verification),
        turned back by its face; the best by :func:`score_pose`. With ``refine``: those
        estimates and, per face, ``yaw_starts`` turns about the vertical (the face-turned model
        centred on the scene, its lowest point on the scene's) start a short 6-DoF refinement
        (``start_iterations`` steps, at most 150 extent points); the ``keep_starts`` best
        are refined to convergence and scored; the best wins.
        """
        from oac_drake.pose.codebook import primitive_appearance
        from oac_drake.pose.primitives import primitive_poses

        if len(scene) < 3:
            raise InputError(f"localise: {len(scene)} scene primitives are too few (need >= 3)")
        S = np.asarray(scene.X, float)
        Ds = np.asarray(scene.direction, float)
        E = None if extent_points is None else np.asarray(extent_points, float).reshape(-1, 3)
        if E is not None and not len(E):
            E = None
        if E is not None and len(E) > max_extent_points:   # an even subsample (seeded)
            E = E[np.sort(np.random.default_rng(0).choice(len(E), int(max_extent_points),
                                                           replace=False))]
        cls_model = self.model_classes
        p, q = primitive_poses(scene)
        classes = self.codebook.predict(primitive_appearance(scene))
        starts = []                                   # (face, source, T)
        for k, (m, A) in enumerate(zip(self.models, self.face_transforms)):
            try:
                est = m.estimate_pose(p, q, classes)
            except OacError:
                continue
            starts.append((k, "model", est.transform @ A))
        model_hyps = [(k, T, score_pose(self.geometry, T, S, Ds, E,
                                        inlier_distance=inlier_distance,
                                        scene_classes=classes, model_classes=cls_model))
                      for k, _, T in starts]
        if not refine:
            if not model_hyps:
                raise InputError("localise: no face model found the object (none of its "
                                 "classes near each other in the scene)")
            k, T, fit = max(model_hyps, key=lambda h: (round(h[2].score, 6),
                                                      -h[2].mean_distance))
            return Localisation(T, fit, k, T, False, tuple((h[0], h[2]) for h in model_hyps))
        # yaw starts per face: the face-turned model centred on the scene
        pts = S if E is None else np.concatenate([S, E])
        c_scene = np.r_[(pts[:, :2].max(0) + pts[:, :2].min(0)) / 2, pts[:, 2].min()]
        X = self.geometry.X
        for k, A in enumerate(self.face_transforms):
            XA = X @ A[:3, :3].T + A[:3, 3]
            c_model = np.r_[(XA[:, :2].max(0) + XA[:, :2].min(0)) / 2, XA[:, 2].min()]
            for j in range(int(yaw_starts)):
                th = 2 * np.pi * j / yaw_starts
                Rz = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0],
                               [0, 0, 1]])
                Y = np.eye(4)
                Y[:3, :3] = Rz
                Y[:3, 3] = c_scene - Rz @ c_model
                starts.append((k, f"yaw {np.degrees(th):.0f}", Y @ A))
        stage = []
        for k, src, T0 in starts:
            T = refine_rigid(self.geometry, T0, S, Ds, E, iterations=int(start_iterations),
                             max_extent_points=150, rng_seed=k)
            stage.append((k, src, score_pose(self.geometry, T, S, Ds, E,
                                             inlier_distance=inlier_distance,
                                             scene_classes=classes, model_classes=cls_model)))
        stage.sort(key=lambda h: -h[2].score)
        final = []
        for k, src, fit in stage[:max(1, int(keep_starts))]:
            T = refine_rigid(self.geometry, fit.T, S, Ds, E, iterations=30, rng_seed=k)
            final.append((k, src, score_pose(self.geometry, T, S, Ds, E,
                                             inlier_distance=inlier_distance,
                                             scene_classes=classes, model_classes=cls_model)))
        k, src, fit = max(final, key=lambda h: (round(h[2].score, 6), -h[2].mean_distance))
        T_model = next((T for kk, s, T in starts if kk == k and s == "model"), fit.T)
        return Localisation(fit.T, fit, k, T_model, True,
                            tuple((h[0], h[2]) for h in final), source=src)
