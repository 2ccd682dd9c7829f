"""OAC records: what each Object-Action Complex tried, predicted and got (paper E §1, §3, §4).

An OAC couples an action with the perception that triggers it and the outcome that evaluates it.
Paper E has two: **B1**, the object-independent grasp reflex (trigger: co-planar primitives →
EGAs; evaluation: the jaw width), and **B2**, accumulation (trigger: B1's success; evaluation:
which features move as predicted by the robot's motion → an object and its shape). The records
below are plain dataclasses so a run can be written to JSON.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import Enum

import numpy as np

from oac_drake.perception.types import Primitives3D


class Stage(str, Enum):
    """Where an attempt — or an object's whole birth — failed (``NONE``: it did not).

    Attempt stages (set by the grasp executor and the birth sequencer): ``MOTION`` (no
    collision-free motion to the pre-grasp or the grasp), ``CLOSED_ON_NOTHING`` (fully closed,
    or for EGA2 fully open: paper E §3.1), ``TOO_WIDE`` (a pinch halted too wide),
    ``NOT_HALTED`` (the jaws were still moving when judged), ``LOST_AT_LIFT``,
    ``SLIPPED_TURNING`` (lost while turning in front of the cameras), ``FALSE_SUCCESS``
    (judged holding, but nothing moved with the hand), ``MODEL_TOO_SMALL`` (turned, but too few
    features were confirmed for a model). Episode stages (set by the task sequencer when it
    gives up): ``NO_PRIMITIVES``, ``NO_PAIRS``, ``NO_EGA`` (no EGA survived the reductions;
    the record says which reduction removed the last ones), ``BUDGET`` (attempts or
    observations used up), ``TIME_BUDGET``."""

    NONE = ""
    MOTION = "motion failed"
    CLOSED_ON_NOTHING = "closed on nothing"
    TOO_WIDE = "halted too wide"
    NOT_HALTED = "jaws still moving"
    LOST_AT_LIFT = "lost at lift"
    SLIPPED_TURNING = "slipped while turning"
    FALSE_SUCCESS = "false success"
    MODEL_TOO_SMALL = "model too small"
    NO_PRIMITIVES = "no primitives"
    NO_PAIRS = "no co-planar pairs"
    NO_EGA = "no EGA after the reductions"
    BUDGET = "attempt budget"
    TIME_BUDGET = "time budget"


def judged_stage(reason: str) -> Stage:
    """The stage of a failed jaw-width judgement (:func:`oac_drake.grasping.ega.judge_grasp`'s
    reason)."""
    if reason.startswith("fully"):
        return Stage.CLOSED_ON_NOTHING
    if reason.startswith("halted too wide"):
        return Stage.TOO_WIDE
    return Stage.NOT_HALTED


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
    stage: str = ""               # a Stage value: where it failed ("" = success)
    candidate: int = -1           # index of the grasp candidate in its request (memory grasp
    #                               index for transferred grasps)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["width_trace"] = [round(float(w), 5) for w in self.width_trace]
        d["stage"] = str(Stage(self.stage).value) if self.stage else ""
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
    #: X_WG (K, 4, 4) of the EGAs the seen-surface check flagged (grasping/ega.py Proposal)
    seen_hits: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))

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


@dataclass(frozen=True)
class AccumulationFrame:
    """Proprioception and counts at one accumulation frame (for the figures and JSON)."""

    frame: int
    time: float
    X_WG: np.ndarray
    width: float
    jaw_offset: float
    num_accumulated: int
    num_model: int
    eliminated_gripper: int
