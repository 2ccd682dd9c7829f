"""``PoseEstimator``: object pose from 3D primitives by a hierarchical model (paper A §IV).

Thin wrapper over :meth:`oac_drake.pose.model.HierarchicalModel.estimate_pose` and, in 6-DoF
mode, :meth:`oac_drake.pose.localise.PoseLocaliser.localise`. The model is a parameter: learned
beforehand (e.g. :func:`oac_drake.pose.primitives.fit_primitive_model`) from primitives of a
reference scene in which the object frame O was at ``X_WO_reference``.

Ports:
    input ``primitives_3d_W`` (abstract :class:`~oac_drake.perception.types.Primitives3D`, frame
        "W"); each primitive's class comes from the model's appearance codebook (colour/phase),
        its orientation from :func:`oac_drake.pose.primitives.primitive_poses`.
    input ``extent_points_W`` (abstract (M, 3) array or None, optional): the object's dense
        points (e.g. its RGBD segment) for the refinements' extent terms.
    input ``pose_model`` (abstract :class:`PoseModelRef` or None, optional): when connected, the
        model (and its reference pose) to use instead of the constructor's — e.g. the model of
        the object the recogniser attends to, from the object memory.
    output ``X_WO`` (abstract ``RigidTransform``): X_WO = t · X_WO_reference with t the
        estimated motion reference → scene.
    output ``spread`` (vector, 3): δt translation (m), δt rotation (deg), fraction of primitives
        explained by the estimate. With ``refine="planar"`` (``refine_planar=True``: objects
        standing on the table in both scenes, :func:`oac_drake.pose.refine.refine_planar`, not
        in paper A) the estimate is refined over (x, y, yaw) against the model points; the
        spread is then (mean distance of the kept points (m), paper A's rotation spread,
        fraction within 5 mm). With ``refine="6dof"`` the object may lie on any stable face:
        :class:`~oac_drake.pose.localise.PoseLocaliser` (one paper-A model per stable face of
        the reference model's hull, then a 6-DoF refinement on the primitives and the seen
        extent), learned once per model from ``PoseModelRef.primitives_reference`` (the
        reference primitives in W; without them the estimator falls back to the planar path);
        its X_WO is the representative of the model's symmetry-equivalent poses
        (:func:`~oac_drake.pose.symmetry.canonical_pose`, symmetries of the model itself with
        its appearance classes) nearest X_WO_reference; the spread is (mean primitive distance
        (m), 0, fraction of primitives explained).
    output ``symmetry_O`` (abstract :class:`~oac_drake.pose.symmetry.Symmetry` or None): in
        6-DoF mode, the rotations (in O) that map the model onto itself — what the evaluation's
        :func:`~oac_drake.pose.symmetry.symmetric_pose_error` uses on the true mesh; None else.

The estimate is computed once per input value (a cache entry shared by the outputs). An empty
or class-less input, or no model (``model=None``: nothing learned yet), gives the reference pose
with infinite spread and fraction 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from oac_drake.errors import InputError, OacError
from oac_drake.perception.types import Primitives3D
from oac_drake.pose.codebook import primitive_appearance
from oac_drake.pose.model import HierarchicalModel
from oac_drake.pose.primitives import primitive_poses


@dataclass(frozen=True)
class PoseModelRef:
    """A fitted model (or None) and the pose X_WO_reference of O in the scene it was fitted on;
    ``points_reference``: the object's model points in that scene (for the planar refinement);
    ``primitives_reference``: its model primitives in that scene (for the 6-DoF localiser)."""

    model: HierarchicalModel | None
    X_WO_reference: np.ndarray
    object_id: str = ""
    points_reference: np.ndarray | None = None
    primitives_reference: Primitives3D | None = None

    def __deepcopy__(self, memo):
        return self


REFINE_MODES = (None, "planar", "6dof")


class PoseEstimator(LeafSystem):
    """See the module docstring. ``refine``: None (paper A's estimate), "planar" or "6dof";
    ``refine_planar=True`` is ``refine="planar"`` (today's wiring). ``primitives_reference``:
    the constructor model's reference primitives (W) for "6dof"."""

    def __init__(self, model: HierarchicalModel | None, X_WO_reference=None,
                 refine_planar: bool = False, points_reference=None, refine: str | None = None,
                 primitives_reference: Primitives3D | None = None):
        super().__init__()
        if refine not in REFINE_MODES:
            raise InputError(f"PoseEstimator: refine must be one of {REFINE_MODES}, got "
                             f"{refine!r}")
        self._mode = refine if refine is not None else ("planar" if refine_planar else None)
        self._refine = self._mode == "planar"
        self._prims_ref = primitives_reference
        self._localisers: dict = {}
        self._points_ref = None if points_reference is None else np.asarray(points_reference,
                                                                              float)
        if model is not None and (not isinstance(model, HierarchicalModel) or not model.features):
            raise InputError("PoseEstimator: model must be a fitted HierarchicalModel (or None: "
                             "no object learned yet)")
        if model is not None and model.codebook is None:
            raise InputError("PoseEstimator: the model needs an appearance codebook (fit it with "
                             "appearance=..., e.g. fit_primitive_model)")
        self._model = model
        X = np.eye(4) if X_WO_reference is None else (
            X_WO_reference.GetAsMatrix4() if isinstance(X_WO_reference, RigidTransform)
            else np.asarray(X_WO_reference, float))
        if X.shape != (4, 4):
            raise InputError(f"PoseEstimator: X_WO_reference must be 4x4, got {X.shape}")
        self._X_ref = X
        self._in = self.DeclareAbstractInputPort("primitives_3d_W",
                                                 AbstractValue.Make(Primitives3D.empty()))
        self._model_in = self.DeclareAbstractInputPort("pose_model", AbstractValue.Make(None))
        self._extent_in = self.DeclareAbstractInputPort("extent_points_W",
                                                        AbstractValue.Make(None))
        self._cache = self.DeclareCacheEntry(
            "pose_estimate",
            ValueProducer(allocate=AbstractValue.Make((np.eye(4), np.inf, np.inf, 0.0,
                                                       None)).Clone,
                          calc=self._calc_estimate),
            {self.all_input_ports_ticket()})
        self.DeclareAbstractOutputPort("X_WO", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_X, {self._cache.ticket()})
        self.DeclareVectorOutputPort("spread", 3, self._calc_spread, {self._cache.ticket()})
        self.DeclareAbstractOutputPort("symmetry_O", lambda: AbstractValue.Make(None),
                                       self._calc_symmetry, {self._cache.ticket()})

    def _localiser(self, key, prims_ref: Primitives3D, seed: int):
        """The 6-DoF localiser of a reference model (learned once per object and remembered
        while its reference primitives stay the same: a pure function of them) and the model's
        symmetry (in W at the reference)."""
        from oac_drake.pose.localise import PoseLocaliser
        from oac_drake.pose.symmetry import symmetry_rotations

        hit = self._localisers.get(key)
        if hit is not None and (hit[0] is prims_ref or (
                len(hit[0]) == len(prims_ref) and np.array_equal(hit[0].X, prims_ref.X)
                and np.array_equal(hit[0].color, prims_ref.color))):
            return hit[1], hit[2]
        loc = PoseLocaliser(prims_ref, seed=seed)
        sym = None
        try:
            sym = symmetry_rotations(prims_ref.X, loc.model_classes)
        except InputError:
            pass
        if len(self._localisers) > 32:
            self._localisers.clear()
        self._localisers[key] = (prims_ref, loc, sym)
        return loc, sym

    @property
    def model(self) -> HierarchicalModel:
        return self._model

    def _calc_estimate(self, context, value):
        prims: Primitives3D = self._in.Eval(context)
        if prims.frame != "W":
            raise InputError(f"PoseEstimator: primitives_3d_W must be in frame 'W', "
                             f"got '{prims.frame}'")
        model, X_ref, pts = self._model, self._X_ref, self._points_ref
        prims_ref, key = self._prims_ref, "constructor"
        if self._model_in.HasValue(context):
            ref = self._model_in.Eval(context)
            model, X_ref, pts, prims_ref = (None, self._X_ref, None, None) if ref is None else (
                ref.model, np.asarray(ref.X_WO_reference, float), ref.points_reference,
                ref.primitives_reference)
            key = None if ref is None else ref.object_id
        ext = self._extent_in.Eval(context) if self._extent_in.HasValue(context) else None
        if self._mode == "6dof" and prims_ref is not None and len(prims_ref) >= 6 \
                and len(prims) >= 3:
            from oac_drake.pose.symmetry import canonical_pose

            try:
                loc, sym = self._localiser(key, prims_ref, 0)
                res = loc.localise(prims, ext)
                X = res.T @ X_ref
                if sym is not None:   # in O: X_WO · S for the model's symmetries S
                    X = canonical_pose(X, sym_in_O(sym, X_ref), X_ref)
                value.set_value((X, res.fit.mean_distance, 0.0, res.fit.inlier_fraction,
                                 sym_in_O(sym, X_ref) if sym is not None else None))
                return
            except OacError:
                pass          # nothing found: the planar / paper-A path below
        result = (X_ref.copy(), np.inf, np.inf, 0.0, None)
        T = None
        if len(prims) and model is not None:
            p, q = primitive_poses(prims)
            try:
                est = model.estimate_pose(p, q, appearance=primitive_appearance(prims))
                T = est.transform
                result = (est.transform @ X_ref, est.translation_spread,
                          est.rotation_spread_deg, est.inlier_fraction, None)
            except OacError:
                pass  # none of the model's classes / features in view: keep the reference
        if self._mode in ("planar", "6dof") and pts is not None and len(prims) >= 3 \
                and len(pts) >= 3:
            from oac_drake.pose.refine import refine_planar

            fit = refine_planar(pts, prims.X, T, extent_points=ext)
            result = (fit.T @ X_ref, fit.mean_distance, result[2], fit.inlier_fraction, None)
        value.set_value(result)

    def _calc_X(self, context, output):
        T = self._cache.Eval(context)[0]
        output.set_value(RigidTransform(T))

    def _calc_spread(self, context, output: BasicVector):
        _, ts, rs, frac, _ = self._cache.Eval(context)
        output.SetFromVector([ts, rs, frac])

    def _calc_symmetry(self, context, output):
        output.set_value(self._cache.Eval(context)[4])


def sym_in_O(sym_W_ref, X_WO_ref):
    """A symmetry found on the reference model in W expressed in O (X_WO_ref: O in W)."""
    return sym_W_ref.expressed_in(X_WO_ref)
