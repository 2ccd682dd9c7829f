"""``AttentionWindow``: what the recogniser attends to in the held frame — one object hypothesis.

Input ports
  ``frame``            the frame grabber's :class:`~oac_drake.systems.frame_grabber.CapturedFrame`
  ``primitives_3d_W``  the scene's 3D primitives (the stereo extractor's, of the same frame)
  ``knowledge``        the object memory's :class:`~oac_drake.cognition.knowledge.KnowledgeBase`
  ``attention``        an :class:`AttentionCommand` from the recogniser
Output ports
  ``color_image``      ImageRgba8U: the attended hypothesis's region of the left image — the hull
                       of its projected primitives and points, masked (black elsewhere) and resized to
                       128 × 128 like the views the memory learned from; blank when idle. Feeds
                       the ``gaze_controller`` (NIM-CLASS^TD) and the ``gng_memory``.
  ``primitives_3d_W``  the attended hypothesis's primitives (for the ``pose_estimator``)
  ``pose_model``       the :class:`~oac_drake.systems.pose_estimator.PoseModelRef` of the object
                       the recogniser asks about (None when none)
  ``points_W``         the hypothesis's RGBD points (its seen extent; None when none)
  ``attention_serial`` BasicVector(1): the command's serial, for consumers that answer it later
                       (the gaze controller echoes it in its state)

All outputs are computed when pulled (the recogniser pulls what it needs), from the inputs only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from oac_drake.errors import InputError
from oac_drake.cognition.knowledge import STUDY_SIZE, masked_region
from oac_drake.perception.types import Primitives3D


@dataclass(frozen=True)
class AttentionCommand:
    """Attend to the primitives ``indices`` of the current frame's scene; ``object_id``: the
    known object whose pose model to provide ("" for none)."""

    indices: np.ndarray = None
    object_id: str = ""
    serial: int = 0
    points_W: np.ndarray | None = None    # the hypothesis's RGBD points (its extent)

    def __deepcopy__(self, memo):
        return self


def _blank_image() -> ImageRgba8U:
    return ImageRgba8U(STUDY_SIZE, STUDY_SIZE)


class AttentionWindow(LeafSystem):
    def __init__(self, stereo):
        super().__init__()
        self._cam = stereo.left
        from oac_drake.systems.frame_grabber import CapturedFrame

        w, h = self._cam.width, self._cam.height
        blank = CapturedFrame.blank(w, h)
        self._frame = self.DeclareAbstractInputPort("frame", AbstractValue.Make(blank))
        self._p3 = self.DeclareAbstractInputPort("primitives_3d_W",
                                                 AbstractValue.Make(Primitives3D.empty("W")))
        self._kb = self.DeclareAbstractInputPort("knowledge", AbstractValue.Make(None))
        self._cmd = self.DeclareAbstractInputPort("attention",
                                                  AbstractValue.Make(AttentionCommand()))
        self.DeclareAbstractOutputPort("color_image", lambda: AbstractValue.Make(_blank_image()),
                                       self._calc_image)
        self.DeclareAbstractOutputPort("primitives_3d_W",
                                       lambda: AbstractValue.Make(Primitives3D.empty("W")),
                                       lambda c, o: o.set_value(self.attended(c)))
        self.DeclareAbstractOutputPort("pose_model", lambda: AbstractValue.Make(None),
                                       self._calc_model)
        self.DeclareAbstractOutputPort("points_W", lambda: AbstractValue.Make(None),
                                       lambda c, o: o.set_value(self._command(c).points_W))
        self.DeclareVectorOutputPort("attention_serial", 1,
                                     lambda c, o: o.SetAtIndex(0, float(self._command(c).serial)))

    def _command(self, context) -> AttentionCommand:
        return self._cmd.Eval(context) if self._cmd.HasValue(context) else AttentionCommand()

    def attended(self, context) -> Primitives3D:
        cmd = self._command(context)
        if cmd.indices is None or len(cmd.indices) == 0:
            return Primitives3D.empty("W")
        return self._p3.Eval(context).subset(np.asarray(cmd.indices))

    def _calc_image(self, context, output):
        img = _blank_image()
        P = self.attended(context)
        cmd = self._command(context)
        X = P.X if cmd.points_W is None or not len(P) else np.concatenate([P.X, cmd.points_W])
        if len(X) >= 3:
            uv, z = self._cam.project(X)
            try:
                region, _ = masked_region(self._frame.Eval(context).left_rgb, uv[z > 0],
                                          size=STUDY_SIZE)
                img.mutable_data[:, :, :3] = region
                img.mutable_data[:, :, 3] = 255
            except InputError:
                pass
        output.set_value(img)

    def _calc_model(self, context, output):
        from oac_drake.systems.pose_estimator import PoseModelRef

        cmd = self._command(context)
        kb = self._kb.Eval(context) if self._kb.HasValue(context) else None
        ref = None
        if kb is not None and cmd.object_id and cmd.object_id in kb.ids:
            rec = kb.get(cmd.object_id)
            ref = PoseModelRef(rec.pose_model, rec.X_WO_ref, rec.id, rec.model_W_ref.X,
                               rec.model_W_ref)
        output.set_value(ref)
