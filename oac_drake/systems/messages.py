"""The messages the OAC diagram's systems send each other through abstract ports.

Each is a small frozen dataclass with a ``serial``: a requester raises the serial to ask again,
the answering system echoes it (with ``done`` once finished), so a requester never takes an
earlier answer for the one it waits for, whatever the order in which ports are evaluated.

* grasp executor (:mod:`oac_drake.systems.grasp_executor`): :class:`GraspRequest` →
  :class:`ExecutorResult`; :class:`MotionRequest` → :class:`MotionResult`
* birth sequencer (:mod:`oac_drake.systems.birth_sequencer`): :class:`BirthRequest` →
  :class:`BirthResult`
* recogniser (:mod:`oac_drake.systems.recogniser`): :class:`RecognitionRequest` →
  :class:`SceneBelief`
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from oac_drake.grasping.ega import Egas


class Action(str, Enum):
    IDLE = "idle"
    GRASP = "grasp"
    PLACE = "place"
    RELEASE = "release"


class Status(str, Enum):
    NONE = ""
    HELD = "held"
    EXHAUSTED = "exhausted"
    SCENE_CHANGED = "scene changed"
    PLACED = "placed"
    PLACE_FAILED = "place failed"
    RELEASED = "released"


@dataclass(frozen=True)
class GraspRequest:
    """One action for the executor (module docstring). Grasp: ``candidates`` in trial order,
    ``candidate_ids`` (what the result and records call them; default their index),
    ``attempt_base`` / ``observation`` (numbering of the records), ``reference_rgb`` (the image
    the candidates were made from: a failed attempt that changed it ends the request),
    ``known_points_W`` and ``side_distances`` (a side grasp descends at the distance whose path
    clears these points), ``max_joint_step`` (refuse straight lines whose IK jumps). Place:
    ``spots`` ((x, y) in W) and ``X_WG_grasp`` (where G was at the grasp: the object is put down
    as it stood), or ``place_poses`` (poses of G, tried in order; the result's ``spot`` is the
    index of the one used)."""

    serial: int = 0
    action: Action = Action.IDLE
    candidates: Egas | None = None
    candidate_ids: tuple = ()
    max_attempts: int = 1
    attempt_base: int = 0
    observation: int = 0
    reference_rgb: np.ndarray | None = None
    known_points_W: np.ndarray | None = None
    side_distances: tuple = ()
    max_joint_step: float | None = None
    spots: tuple = ()
    X_WG_grasp: np.ndarray | None = None
    place_poses: tuple = ()               # place: exact poses of G to try instead of spots

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class ExecutorResult:
    """The executor's answer to the request ``serial`` (``done`` once finished)."""

    serial: int = 0
    done: bool = False
    status: Status = Status.NONE
    attempts: tuple = ()              # AttemptRecord of this request
    held: int = -1                    # candidate id held (GRASP → HELD)
    grasp_width: float = 0.0
    X_WG_grasp: np.ndarray | None = None
    X_WG_now: np.ndarray | None = None   # FK of the commanded joints at the end
    spot: int = -1                    # PLACE: index of the spot used
    message: str = ""

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class MotionRequest:
    """Move the held object: G to ``X_WG`` (joint-space, ``duration`` None: from the joint
    speeds), then wait ``settle`` s."""

    serial: int = 0
    X_WG: np.ndarray | None = None
    duration: float | None = None
    settle: float = 0.25

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class MotionResult:
    serial: int = 0
    done: bool = False
    ok: bool = False
    message: str = ""




# ------------------------------------------------------------------------------ birth
class BirthStatus(str, Enum):
    NONE = ""
    BORN = "born"                  # turned, accumulated, a model (paper E §4.1)
    NOT_BORN = "model too small"   # turned to the end, but too few features were confirmed
    SLIPPED = "slipped"            # the object left the hand while turning
    FALSE_SUCCESS = "false success"  # nothing moved with the hand: the grasp held nothing
    VERIFIED = "verified"          # verify only: features moved with the hand


@dataclass(frozen=True)
class BirthRequest:
    """Turn the held object in front of the stereo head (paper E §4.1) as accumulator session
    ``session``: ``frames`` frames, or with ``verify`` only until the grasp is verified (the
    object moves with the hand). ``X_WG``: where G is now (the schedule keeps its
    orientation's start)."""

    serial: int = 0
    session: int = 0
    X_WG: np.ndarray | None = None
    frames: int = 36
    verify: bool = False

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class BirthResult:
    """The birth sequencer's answer to the request ``serial``; ``model``: the accumulator's
    ``object_model_O`` at the end; ``frames``: AccumulationFrame records; ``images``: a few
    (frame, left rgb, predicted uv, μ) for figures."""

    serial: int = 0
    done: bool = False
    status: BirthStatus = BirthStatus.NONE
    model: object = None
    frames: tuple = ()
    images: tuple = ()
    stop_reason: str = ""
    confirmed: int = 0
    message: str = ""

    def __deepcopy__(self, memo):
        return self


# ------------------------------------------------------------------------------ recognition
@dataclass(frozen=True)
class SceneHypotheses:
    """The scene segmenter's object hypotheses of one frame (``frame_id``): the frame's 3D
    primitives and :class:`~oac_drake.cognition.recognition.Hypothesis` groups of them."""

    frame_id: int = 0
    primitives: object = None
    hypotheses: tuple = ()

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class RecognitionRequest:
    """``kind="scene"``: recognise every hypothesis of the frame ``frame_id`` (or later) and
    localise each known object found; ``kind="relocalise"``: localise ``object_id`` again in
    the hypothesis nearest (horizontally, within ``radius``) to ``near_xy``."""

    serial: int = 0
    kind: str = ""
    frame_id: int = 0
    object_id: str = ""
    near_xy: tuple = ()
    radius: float = 0.06

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class SceneBelief:
    """The recogniser's answer to request ``serial``: the hypotheses it looked at, what each
    is (:class:`~oac_drake.cognition.recognition.Recognition`) and the poses of the known
    objects ((object id, X_WO 4×4, spread (3,)))."""

    serial: int = 0
    done: bool = False
    frame_id: int = 0
    primitives: object = None
    hypotheses: tuple = ()
    recognitions: tuple = ()
    poses: tuple = ()
    log: tuple = ()

    def __deepcopy__(self, memo):
        return self
