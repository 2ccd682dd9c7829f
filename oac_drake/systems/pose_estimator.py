"""``PoseEstimator``: object pose from 3D primitives by a hierarchical model (paper A §IV).

Thin wrapper over :meth:`oac_drake.pose.model.HierarchicalModel.estimate_pose`. The model is a
parameter: learned beforehand (e.g. :func:`oac_drake.pose.primitives.fit_primitive_model`) from
primitives of a reference scene in which the object frame O was at ``X_WO_reference``.

Ports:
    input ``primitives_3d_W`` (abstract :class:`~oac_drake.perception.types.Primitives3D`, frame
        "W"); each primitive's class comes from the model's appearance codebook (colour/phase),
        its orientation from :func:`oac_drake.pose.primitives.primitive_poses`.
    output ``X_WO`` (abstract ``RigidTransform``): X_WO = t · X_WO_reference with t the
        estimated motion reference → scene.
    output ``spread`` (vector, 3): δt translation (m), δt rotation (deg), fraction of primitives
        explained by the estimate.

The estimate is computed once per input value (a cache entry shared by both outputs). An empty
or class-less input, or no model (``model=None``: nothing learned yet), gives the reference pose
with infinite spread and fraction 0.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from oac_drake.errors import InputError, OacError
from oac_drake.perception.types import Primitives3D
from oac_drake.pose.codebook import primitive_appearance
from oac_drake.pose.model import HierarchicalModel
from oac_drake.pose.primitives import primitive_poses


class PoseEstimator(LeafSystem):
    def __init__(self, model: HierarchicalModel | None, X_WO_reference=None):
        super().__init__()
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
        self._cache = self.DeclareCacheEntry(
            "pose_estimate",
            ValueProducer(allocate=AbstractValue.Make((np.eye(4), np.inf, np.inf, 0.0)).Clone,
                          calc=self._calc_estimate),
            {self.input_port_ticket(self._in.get_index())})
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
        result = (self._X_ref.copy(), np.inf, np.inf, 0.0)
        if len(prims) and self._model is not None:
            p, q = primitive_poses(prims)
            try:
                est = self._model.estimate_pose(p, q, appearance=primitive_appearance(prims))
                result = (est.transform @ self._X_ref, est.translation_spread,
                          est.rotation_spread_deg, est.inlier_fraction)
            except OacError:
                pass  # none of the model's classes / features in view: keep the reference
        value.set_value(result)

    def _calc_X(self, context, output):
        T = self._cache.Eval(context)[0]
        output.set_value(RigidTransform(T))

    def _calc_spread(self, context, output: BasicVector):
        _, ts, rs, frac = self._cache.Eval(context)
        output.SetFromVector([ts, rs, frac])
