"""``PoseEstimator``: object pose from 3D primitives by a hierarchical model (paper A §IV).

Thin wrapper over :meth:`oac_drake.pose.model.HierarchicalModel.estimate_pose`. The model is a
parameter: learned beforehand (e.g. :func:`oac_drake.pose.primitives.fit_primitive_model`) from
primitives of a reference scene in which the object frame O was at ``X_WO_reference``.

Ports:
    input ``primitives_3d_W`` (abstract :class:`~oac_drake.perception.types.Primitives3D`, frame
        "W"); each primitive's class comes from the model's appearance codebook (colour/phase),
        its orientation from :func:`oac_drake.pose.primitives.primitive_poses`.
    input ``extent_points_W`` (abstract (M, 3) array or None, optional): the object's dense
        points (e.g. its RGBD segment) for the planar refinement's extent term.
    input ``pose_model`` (abstract :class:`PoseModelRef` or None, optional): when connected, the
        model (and its reference pose) to use instead of the constructor's — e.g. the model of
        the object the recogniser attends to, from the object memory.
    output ``X_WO`` (abstract ``RigidTransform``): X_WO = t · X_WO_reference with t the
        estimated motion reference → scene.
    output ``spread`` (vector, 3): δt translation (m), δt rotation (deg), fraction of primitives
        explained by the estimate. With ``refine_planar`` (objects standing on the table in both
        scenes: :func:`oac_drake.pose.refine.refine_planar`, not in paper A) the estimate is
        refined over (x, y, yaw) against the model points; the spread is then (mean distance of
        the kept points (m), paper A's rotation spread, fraction within 5 mm).

The estimate is computed once per input value (a cache entry shared by both outputs). An empty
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
    ``points_reference``: the object's model points in that scene (for the planar refinement)."""

    model: HierarchicalModel | None
    X_WO_reference: np.ndarray
    object_id: str = ""
    points_reference: np.ndarray | None = None

    def __deepcopy__(self, memo):
        return self


class PoseEstimator(LeafSystem):
    def __init__(self, model: HierarchicalModel | None, X_WO_reference=None,
                 refine_planar: bool = False, points_reference=None):
        super().__init__()
        self._refine = bool(refine_planar)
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
            ValueProducer(allocate=AbstractValue.Make((np.eye(4), np.inf, np.inf, 0.0)).Clone,
                          calc=self._calc_estimate),
            {self.all_input_ports_ticket()})
        self.DeclareAbstractOutputPort("X_WO", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_X, {self._cache.ticket()})
        self.DeclareVectorOutputPort("spread", 3, self._calc_spread, {self._cache.ticket()})

    @property
    def model(self) -> HierarchicalModel:
        return self._model

    def _calc_estimate(self, context, value):
        prims: Primitives3D = self._in.Eval(context)
        if prims.frame != "W":
            raise InputError(f"PoseEstimator: primitives_3d_W must be in frame 'W', "
                             f"got '{prims.frame}'")
        model, X_ref, pts = self._model, self._X_ref, self._points_ref
        if self._model_in.HasValue(context):
            ref = self._model_in.Eval(context)
            model, X_ref, pts = (None, self._X_ref, None) if ref is None else (
                ref.model, np.asarray(ref.X_WO_reference, float), ref.points_reference)
        result = (X_ref.copy(), np.inf, np.inf, 0.0)
        T = None
        if len(prims) and model is not None:
            p, q = primitive_poses(prims)
            try:
                est = model.estimate_pose(p, q, appearance=primitive_appearance(prims))
                T = est.transform
                result = (est.transform @ X_ref, est.translation_spread,
                          est.rotation_spread_deg, est.inlier_fraction)
            except OacError:
                pass  # none of the model's classes / features in view: keep the reference
        if self._refine and pts is not None and len(prims) >= 3 and len(pts) >= 3:
            from oac_drake.pose.refine import refine_planar

            ext = self._extent_in.Eval(context) if self._extent_in.HasValue(context) else None
            fit = refine_planar(pts, prims.X, T, extent_points=ext)
            result = (fit.T @ X_ref, fit.mean_distance, result[2], fit.inlier_fraction)
        value.set_value(result)

    def _calc_X(self, context, output):
        T = self._cache.Eval(context)[0]
        output.set_value(RigidTransform(T))

    def _calc_spread(self, context, output: BasicVector):
        _, ts, rs, frac = self._cache.Eval(context)
        output.SetFromVector([ts, rs, frac])
