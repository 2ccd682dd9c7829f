"""OAC records: what each Object-Action Complex tried, predicted and got (paper E §1, §3, §4).

An OAC couples an action with the perception that triggers it and the outcome that evaluates it.
Paper E has two: **B1**, the object-independent grasp reflex (trigger: co-planar primitives →
EGAs; evaluation: the jaw width), and **B2**, accumulation (trigger: B1's success; evaluation:
which features move as predicted by the robot's motion → an object and its shape). The records
below are plain dataclasses so a run can be written to JSON.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from oac_drake.perception.types import Primitives3D


@dataclass
class AttemptRecord:
    """One execution of an EGA by the grasp reflex (B1)."""

    index: int
    observation: int
    ega_type: int
    params: list            # (x, y, z, roll, pitch, yaw, δ)
    success: bool
    reason: str
    final_width: float
    width_trace: list = field(default_factory=list)
    touched: list = field(default_factory=list)   # ground truth (evaluation only): objects moved
    seconds: float = 0.0                          # wall time
    t_start: float = 0.0                          # simulated time of the attempt
    t_judge: float = 0.0                          # ... when the closed jaws were judged
    t_end: float = 0.0
    false_success: bool = False   # the jaws said "holding" but nothing moved with the hand

    def as_dict(self) -> dict:
        d = asdict(self)
        d["width_trace"] = [round(float(w), 5) for w in self.width_trace]
        return d


@dataclass(frozen=True)
class Observation:
    """One look at the table by the grasp reflex (paper E §2–§3): the frame seen, the
    primitives, the co-planar pairs, every EGA generated and the reduced, ranked ones (tried in
    ``order``) with the Table 1 reduction counts."""

    index: int
    time: float
    frame: object                 # oac_drake.systems.frame_grabber.CapturedFrame
    num_2d_left: int
    num_2d_right: int
    primitives: Primitives3D      # 3D primitives (W) the EGAs were made from
    pairs: np.ndarray
    egas: object                  # oac_drake.grasping.ega.Egas, every EGA generated
    reduced: object               # ... after the reductions, ranked
    table: object                 # ReductionTable
    order: np.ndarray
    seconds: float                # wall time of the proposal

    def __deepcopy__(self, memo):   # immutable
        return self

    @property
    def left_rgb(self) -> np.ndarray:
        return self.frame.left_rgb

    @property
    def right_rgb(self) -> np.ndarray:
        return self.frame.right_rgb


@dataclass
class OacRecord:
    """A generic OAC execution record: name, trigger, action, predicted and observed outcome."""

    name: str
    trigger: str
    action: str
    predicted: str
    outcome: str
    success: bool

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class ObjectBorn:
    """The "object born" record (paper E §4): the features that moved with the hand.

    ``model`` holds the accumulated primitives in the object frame O (= the gripper frame G at
    the grasp) with their Eq. 7 confidences.
    """

    ega_type: int
    attempt_index: int
    model: Primitives3D
    frames_used: int
    grasp_width: float
    stop_reason: str
    X_WG_grasp: np.ndarray

    def as_dict(self) -> dict:
        return dict(ega_type=self.ega_type, attempt_index=self.attempt_index,
                    model_num_primitives=len(self.model), frames_used=self.frames_used,
                    grasp_width=self.grasp_width, stop_reason=self.stop_reason,
                    X_WG_grasp=np.asarray(self.X_WG_grasp).round(5).tolist())
