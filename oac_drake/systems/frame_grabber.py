"""``FrameGrabber``: samples the cameras at frame instants, so images are rendered at a frame
rate and not at every simulation step.

Input ports
  ``left.rgb_image``, ``right.rgb_image`` (ImageRgba8U; the station's stereo pair),
  ``X_WG`` (RigidTransform), ``gripper.width_measured`` (1), ``gripper.jaw_positions`` (2)
  (proprioception at the instant of the frame), ``grab_request`` (``num_requesters``, optional:
  one counter per system that asks for frames; a frame is grabbed when their sum exceeds the
  requests served).
Output ports
  ``left.rgb_image``, ``right.rgb_image`` (the held frame), ``X_WG``, ``gripper.width_measured``,
  ``jaw_offset`` ((q_left - q_right)/2) at the frame's instant, ``frame`` (the whole
  :class:`CapturedFrame`), ``frame_id`` (1: how many frames were grabbed).

A periodic unrestricted update (``period`` s) grabs a frame when ``grab_request`` exceeds the
number of requests served (a controller asks for the frames it needs), or at every tick with
``continuous=True`` (a camera running at 1/period Hz). Ticks that grab nothing return
``DidNothing``, so the held frame — and every perception result computed from it — stays cached.
At t = 0 the hold is a blank (black) frame with ``frame_id`` 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U


@dataclass(frozen=True)
class CapturedFrame:
    """One stereo frame with the gripper's pose and jaw state at the instant it was taken.
    Immutable (shared, never copied, by the simulator's state handling)."""

    frame_id: int
    time: float
    left_rgba: np.ndarray          # (H, W, 4) uint8
    right_rgba: np.ndarray
    X_WG: np.ndarray               # 4×4
    width: float                   # jaw width (m)
    jaw_offset: float              # (q_left - q_right) / 2 (m)

    def __deepcopy__(self, memo):
        return self

    @staticmethod
    def blank(width: int = 2, height: int = 2) -> "CapturedFrame":
        """The frame before any was grabbed (id 0, black images): a port's model value."""
        z = np.zeros((height, width, 4), np.uint8)
        return CapturedFrame(0, 0.0, z, z.copy(), np.eye(4), 0.0, 0.0)

    @property
    def left_rgb(self) -> np.ndarray:
        return self.left_rgba[:, :, :3]

    @property
    def right_rgb(self) -> np.ndarray:
        return self.right_rgba[:, :, :3]


def _image(rgba: np.ndarray) -> ImageRgba8U:
    img = ImageRgba8U(rgba.shape[1], rgba.shape[0])
    img.mutable_data[:] = rgba
    return img


class FrameGrabber(LeafSystem):
    """Holds stereo frames grabbed at ``period`` (see the module docstring).

    Args:
        width, height: image size of the stereo cameras.
        period: frame period (s).
        continuous: grab at every tick (no ``grab_request`` needed).
    """

    def __init__(self, width: int, height: int, period: float = 0.05, continuous: bool = False,
                 offset: float = 0.0, num_requesters: int = 1):
        super().__init__()
        self._blank = CapturedFrame.blank(width, height)
        self._continuous = bool(continuous)
        model = AbstractValue.Make(ImageRgba8U(width, height))
        self._left = self.DeclareAbstractInputPort("left.rgb_image", model)
        self._right = self.DeclareAbstractInputPort("right.rgb_image", model)
        self._X = self.DeclareAbstractInputPort("X_WG", AbstractValue.Make(RigidTransform()))
        self._w = self.DeclareVectorInputPort("gripper.width_measured", 1)
        self._jaws = self.DeclareVectorInputPort("gripper.jaw_positions", 2)
        self._req = self.DeclareVectorInputPort("grab_request", int(num_requesters))
        # state: (frame, requests served)
        self._state = self.DeclareAbstractState(AbstractValue.Make((self._blank, 0)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._tick)
        state_only = {self.all_state_ticket()}
        self.DeclareAbstractOutputPort(
            "left.rgb_image", lambda: AbstractValue.Make(ImageRgba8U(width, height)),
            lambda c, o: o.set_value(_image(self.frame(c).left_rgba)), state_only)
        self.DeclareAbstractOutputPort(
            "right.rgb_image", lambda: AbstractValue.Make(ImageRgba8U(width, height)),
            lambda c, o: o.set_value(_image(self.frame(c).right_rgba)), state_only)
        self.DeclareAbstractOutputPort(
            "X_WG", lambda: AbstractValue.Make(RigidTransform()),
            lambda c, o: o.set_value(RigidTransform(self.frame(c).X_WG)), state_only)
        self.DeclareAbstractOutputPort("frame", lambda: AbstractValue.Make(self._blank),
                                       lambda c, o: o.set_value(self.frame(c)), state_only)
        self.DeclareVectorOutputPort("gripper.width_measured", 1,
                                     lambda c, o: o.SetAtIndex(0, self.frame(c).width), state_only)
        self.DeclareVectorOutputPort("jaw_offset", 1,
                                     lambda c, o: o.SetAtIndex(0, self.frame(c).jaw_offset),
                                     state_only)
        self.DeclareVectorOutputPort("frame_id", 1,
                                     lambda c, o: o.SetAtIndex(0, self.frame(c).frame_id),
                                     state_only)

    def frame(self, context) -> CapturedFrame:
        return context.get_abstract_state(self._state).get_value()[0]

    def _tick(self, context, state):
        frame, served = context.get_abstract_state(self._state).get_value()
        wanted = (int(round(float(np.sum(self._req.Eval(context)))))
                  if self._req.HasValue(context) else served)
        if not self._continuous and wanted <= served:
            return EventStatus.DidNothing()
        jaws = self._jaws.Eval(context)
        new = CapturedFrame(
            frame.frame_id + 1, float(context.get_time()),
            np.array(self._left.Eval(context).data, copy=True),
            np.array(self._right.Eval(context).data, copy=True),
            self._X.Eval(context).GetAsMatrix4(), float(self._w.Eval(context)[0]),
            float(jaws[0] - jaws[1]) / 2.0)
        state.get_mutable_abstract_state(self._state).set_value((new, max(wanted, served)))
        return EventStatus.Succeeded()
