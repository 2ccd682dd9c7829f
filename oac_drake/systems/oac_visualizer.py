"""``OacVisualizer``: draws the OAC diagram's perception in Meshcat by publish events — the
3D primitives of the current frame, the ranked EGAs of the current observation (closing-axis
segments) and the growing object model at the gripper.

Input ports: ``primitives_3d_W`` (Primitives3D), ``egas_W`` (Egas), ``object_model_O``
(Primitives3D in O; drawn at ``X_WG``, since O = G at the grasp), ``X_WG`` (RigidTransform).
A periodic publish (``period`` s) redraws what changed (by identity of the input values).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from oac_drake.grasping.ega import Egas
from oac_drake.perception.types import Primitives3D
from oac_drake.systems.stereo_primitives import draw_primitives_3d


def draw_egas(meshcat: Meshcat, egas: Egas, path: str = "/oac/egas", max_count: int = 300) -> None:
    """EGAs as segments along their closing axis (y of G), as long as their opening."""
    meshcat.Delete(path)
    if len(egas) == 0:
        return
    e = egas.subset(np.arange(min(len(egas), max_count)))
    half = np.maximum(e.opening, 0.02)[:, None] / 2
    p, y = e.position, e.X_WG[:, :3, 1]
    meshcat.SetLineSegments(path, np.asfortranarray((p - half * y).T),
                            np.asfortranarray((p + half * y).T), 2.0, Rgba(1.0, 0.5, 0.0, 1.0))


def draw_model(meshcat: Meshcat, model_O: Primitives3D, X_WO: np.ndarray,
               path: str = "/oac/model") -> None:
    """An object model (primitives in O) drawn at pose X_WO, green segments along Θ."""
    meshcat.Delete(path)
    if len(model_O) == 0:
        return
    m = model_O.transformed(np.asarray(X_WO), "W")
    L = np.maximum(m.length, 0.004)[:, None] / 2
    meshcat.SetLineSegments(path, np.asfortranarray((m.X - L * m.direction).T),
                            np.asfortranarray((m.X + L * m.direction).T), 4.0,
                            Rgba(0.1, 0.9, 0.2, 1.0))


class OacVisualizer(LeafSystem):
    def __init__(self, meshcat: Meshcat, period: float = 0.25, prefix: str = "/oac"):
        super().__init__()
        self._meshcat = meshcat
        self._prefix = prefix
        self._p3 = self.DeclareAbstractInputPort("primitives_3d_W",
                                                 AbstractValue.Make(Primitives3D.empty("W")))
        self._egas = self.DeclareAbstractInputPort("egas_W", AbstractValue.Make(Egas.empty()))
        self._model = self.DeclareAbstractInputPort("object_model_O",
                                                    AbstractValue.Make(Primitives3D.empty("O")))
        self._X = self.DeclareAbstractInputPort("X_WG", AbstractValue.Make(RigidTransform()))
        self._drawn: dict[str, int] = {}
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)

    def _changed(self, key: str, value) -> bool:
        if self._drawn.get(key) == id(value):
            return False
        self._drawn[key] = id(value)
        return True

    def _publish(self, context):
        mc, pre = self._meshcat, self._prefix
        if self._p3.HasValue(context):
            P = self._p3.Eval(context)
            if self._changed("p3", P):
                draw_primitives_3d(mc, P, f"{pre}/primitives")
        if self._egas.HasValue(context):
            e = self._egas.Eval(context)
            if self._changed("egas", e):
                draw_egas(mc, e, f"{pre}/egas")
        if self._model.HasValue(context) and self._X.HasValue(context):
            m = self._model.Eval(context)
            if len(m) or self._changed("model", m):
                draw_model(mc, m, self._X.Eval(context).GetAsMatrix4(), f"{pre}/model")
