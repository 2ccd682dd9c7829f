"""``SceneSegmenter``: object hypotheses of the held frame, for recognition (a pure function).

Input ports: ``frame`` (the frame grabber's), ``primitives_3d_W`` (the stereo extractor's, of
that frame), ``rgbd.point_cloud_W`` (the RGBD camera's points, now). Output ``scene_hypotheses``
(:class:`~oac_drake.systems.messages.SceneHypotheses`): the groups of
:func:`oac_drake.cognition.recognition.segment_objects` inside the region of interest, tagged
with the frame's id; computed once per input value (a cache entry), when pulled.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem

from oac_drake.cognition.recognition import segment_objects
from oac_drake.perception.types import Primitives3D
from oac_drake.systems.messages import SceneHypotheses


class SceneSegmenter(LeafSystem):
    """``roi_lo``/``roi_hi``: the region of interest (W, m) the hypotheses must lie in;
    ``exclude_discs``: ((x, y, r), ...) vertical cylinders whose points are the robot's own
    body (the arm's base), not objects."""

    def __init__(self, roi_lo=None, roi_hi=None, exclude_discs=()):
        super().__init__()
        self._discs = tuple(tuple(float(v) for v in d) for d in exclude_discs)
        from oac_drake.systems.frame_grabber import CapturedFrame

        self._roi = (roi_lo, roi_hi)
        blank = CapturedFrame.blank(2, 2)
        self._frame = self.DeclareAbstractInputPort("frame", AbstractValue.Make(blank))
        self._p3 = self.DeclareAbstractInputPort("primitives_3d_W",
                                                 AbstractValue.Make(Primitives3D.empty("W")))
        self._cloud = self.DeclareAbstractInputPort("rgbd.point_cloud_W",
                                                    AbstractValue.Make(PointCloud(0)))
        self.DeclareAbstractOutputPort("scene_hypotheses",
                                       lambda: AbstractValue.Make(SceneHypotheses()),
                                       self._calc, {self.all_input_ports_ticket()})

    def _calc(self, context, output):
        P = self._p3.Eval(context) if self._p3.HasValue(context) else Primitives3D.empty("W")
        cloud = None
        if self._cloud.HasValue(context):
            xyz = self._cloud.Eval(context).xyzs().T
            cloud = xyz[np.all(np.isfinite(xyz), axis=1)]
            for x, y, r in self._discs:
                cloud = cloud[np.hypot(cloud[:, 0] - x, cloud[:, 1] - y) > r]
        hyps = segment_objects(P, cloud, roi_lo=self._roi[0], roi_hi=self._roi[1])
        output.set_value(SceneHypotheses(int(self._frame.Eval(context).frame_id), P,
                                         tuple(hyps)))
