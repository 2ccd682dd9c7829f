"""``GazeController``: saccade-based classification (NIM-CLASS / NIM-CLASS^TD, paper B) as a
Drake LeafSystem.

Input ports
  ``color_image``     ImageRgba8U (e.g. a station camera's ``color_image``).
  ``nim_memory``      optional :class:`NimMemory` (or None): when connected, saccades use this
                      memory (e.g. the object memory's, learned during the simulation) instead
                      of the constructor's; its classes must be at most ``max_classes``.
  ``attention_serial`` optional BasicVector(1): the serial number of the request the image
                      answers (the attention window's ``attention_serial``); a new serial starts
                      a new episode even on the same image, and ``gaze_state.serial`` echoes the
                      serial its beliefs belong to, so a consumer never fuses the beliefs of an
                      earlier request.
Output ports
  ``fixation_px``     BasicVector(2): the current fixation (u, v) in pixels ((−1, −1) only before
                      the initialisation event has made the first saccade).
  ``class_beliefs``   BasicVector(n): the class beliefs normalised to sum to 1 (histogram bins,
                      or the posterior with ``rule="bayes"``).
  ``gaze_state``      :class:`GazeState` (abstract): beliefs, fixation history, decision.
  ``head_pan_tilt``   BasicVector(2), only when ``camera_intrinsics`` are given: the pan and tilt
                      (rad) that turn the camera's optical axis onto the fixation, pan =
                      atan((u − cx)/fx) (positive towards +u), tilt = atan((v − cy)/fy) (positive
                      towards +v) — relative angles for a pan/tilt head.

Every ``period`` seconds (default 0.2 s: humans make about five fixations per second, paper B
§4.2.1), and once at initialisation, an unrestricted update makes one saccade: with
``top_down`` by steps (i)–(v) of §5.2 from the stored memory (plus the gist step on the first
saccade of a new image), otherwise at random along the contours (NIM-CLASS); the fixated
patch then votes. When the input image changes (content hash) a new episode starts. Features of
the current image are computed once and cached in the system (a pure function of the image);
the episode itself lives in the abstract state. An image with no contour location (Canny finds
no edge: a near-black object on black) is a hard case, never an error: no saccade, uniform
beliefs, ``decision`` −1, ``GazeState.no_contours`` set and ``hard_images`` counted.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from oac_drake.errors import InputError
from oac_drake.memory.nim_class import NimEvidence, NimMemory, NimSession, fixation_evidence
from oac_drake.memory.nim_features import FeatureParams, ImageFeatures, extract_image_features


@dataclass(frozen=True)
class GazeState:
    """One classification episode: image key, beliefs (raw), fixation indices and pixels."""

    image_key: bytes
    beliefs: np.ndarray
    fixations: np.ndarray          # (k,) indices into the image's contour locations
    fixations_px: np.ndarray       # (k, 2) pixels (u, v)
    probabilities: np.ndarray      # (n,) normalised beliefs
    decision: int                  # current class (-1 before the first saccade)
    serial: int = 0                # the attention request these beliefs answer
    # a hard case: the image has no contour location (Canny found no edge: a blank or
    # near-black view); no saccade is possible, the beliefs stay uniform, decision -1
    no_contours: bool = False
    hard_images: int = 0           # images without contour locations seen so far (counted)
    # open set (paper B's memory with an "unknown" threshold): the fixations' mean squared
    # distance to each class's stored samples (None before the first fixation)
    evidence: NimEvidence | None = None

    @property
    def n_fixations(self) -> int:
        return int(self.fixations.size)


def _image_rgb(image) -> np.ndarray:
    data = np.asarray(image.data if hasattr(image, "data") else image)
    if data.ndim != 3 or data.shape[2] not in (3, 4):
        raise InputError(f"color_image: expected an (H, W, 3|4) image, got shape {data.shape}")
    return np.ascontiguousarray(data[:, :, :3], dtype=np.uint8)


class GazeController(LeafSystem):
    """Chooses fixations on the camera image and accumulates class beliefs (paper B).

    Args:
        memory: a stored :class:`NimMemory` (from :func:`oac_drake.memory.nim_class.store`), or
            None (nothing learned yet: no saccades, empty beliefs).
        feature_params: the front-end parameters the memory was built with.
        top_down: NIM-CLASS^TD (True) or NIM-CLASS (False).
        period: seconds between saccades.
        seed: seed of the tie-break priority and random choices (per image).
        camera_intrinsics: optional (fx, fy, cx, cy) → adds the ``head_pan_tilt`` output.
        max_classes: size of ``class_beliefs`` when ``memory`` is None (the memory then comes
            from the ``nim_memory`` input; extra classes are cut, missing ones 0).
    """

    def __init__(self, memory: NimMemory | None, feature_params: FeatureParams = FeatureParams(),
                 top_down: bool = True, period: float = 0.2, seed: int = 0,
                 camera_intrinsics: tuple[float, float, float, float] | None = None,
                 max_classes: int | None = None):
        super().__init__()
        if memory is not None and not isinstance(memory, NimMemory):
            raise InputError(f"memory: expected a NimMemory, got {type(memory).__name__}")
        if not period > 0:
            raise InputError(f"period: expected > 0 s, got {period}")
        if memory is not None and memory.pca_mean.shape[0] != feature_params.dim:
            raise InputError(f"feature_params: give {feature_params.dim}-D features but the "
                             f"memory was built from {memory.pca_mean.shape[0]}-D ones")
        self.memory = memory
        self.feature_params = feature_params
        self.top_down = bool(top_down)
        self.seed = int(seed)
        self._features: dict[bytes, ImageFeatures] = {}
        n = memory.n_classes if memory is not None else int(max_classes or 0)
        self._n_out = n
        empty = GazeState(b"", np.zeros(n), np.zeros(0, np.int64), np.zeros((0, 2)),
                          np.full(n, 1.0 / max(n, 1)), -1)
        self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U(2, 2)))
        self._mem_in = self.DeclareAbstractInputPort("nim_memory", AbstractValue.Make(None))
        self._serial_in = self.DeclareVectorInputPort("attention_serial", 1)
        self._state = self.DeclareAbstractState(AbstractValue.Make(empty))
        self.DeclareVectorOutputPort("fixation_px", 2, self._calc_fixation)
        self.DeclareVectorOutputPort("class_beliefs", n, self._calc_beliefs)
        self.DeclareAbstractOutputPort("gaze_state", lambda: AbstractValue.Make(empty),
                                       self._calc_state)
        self._intrinsics = None
        if camera_intrinsics is not None:
            fx, fy, cx, cy = (float(v) for v in camera_intrinsics)
            if not (fx > 0 and fy > 0):
                raise InputError(f"camera_intrinsics: fx, fy must be > 0, got {fx}, {fy}")
            self._intrinsics = (fx, fy, cx, cy)
            self.DeclareVectorOutputPort("head_pan_tilt", 2, self._calc_pan_tilt)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._saccade)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, period, self._saccade)

    # -- features of the current image (memoised pure function) --------------------------------
    def image_features(self, rgb: np.ndarray) -> tuple[bytes, ImageFeatures]:
        key = hashlib.blake2b(rgb.tobytes() + repr(rgb.shape).encode(), digest_size=16).digest()
        feats = self._features.get(key)
        if feats is None:
            feats = extract_image_features(rgb, self.feature_params)
            if len(self._features) >= 4:
                self._features.pop(next(iter(self._features)))
            self._features[key] = feats
        return key, feats

    def _rng(self, key: bytes) -> np.random.Generator:
        return np.random.default_rng([self.seed, int.from_bytes(key[:8], "little")])

    def memory_in_use(self, context) -> NimMemory | None:
        """The ``nim_memory`` input if connected, else the constructor's memory."""
        if self._mem_in.HasValue(context):
            return self._mem_in.Eval(context)
        return self.memory

    def _saccade(self, context, state):
        memory = self.memory_in_use(context)
        if memory is None:
            return EventStatus.DidNothing()       # nothing learned yet: no class to look for
        rgb = _image_rgb(self.get_input_port(0).Eval(context))
        if not rgb.any():
            return EventStatus.DidNothing()       # a blank frame (nothing attended)
        key, feats = self.image_features(rgb)
        serial = (int(round(self._serial_in.Eval(context)[0]))
                  if self._serial_in.HasValue(context) else 0)
        key = key + bytes([memory.n_classes % 256]) + serial.to_bytes(8, "little", signed=True)
        prev: GazeState = context.get_abstract_state(self._state).get_value()
        if len(feats) == 0:                       # hard case: nothing to fixate
            if prev.image_key == key:
                return EventStatus.DidNothing()
            n = memory.n_classes
            new = GazeState(key, np.zeros(n), np.zeros(0, np.int64), np.zeros((0, 2)),
                            np.full(n, 1.0 / max(n, 1)), -1, serial, no_contours=True,
                            hard_images=prev.hard_images + 1)
            state.get_mutable_abstract_state(self._state).set_value(new)
            return EventStatus.Succeeded()
        if prev.image_key == key:
            if prev.n_fixations >= len(feats):
                return EventStatus.DidNothing()     # every contour location was fixated
            sess = NimSession.restore(memory, feats, self.top_down, self._rng(key),
                                      prev.beliefs, prev.fixations)
        else:
            sess = NimSession(memory, feats, self.top_down, self._rng(key))
        sess.step()
        fix = np.asarray(sess.fixations, np.int64)
        new = GazeState(key, sess.beliefs.copy(), fix, feats.xy[fix].copy(),
                        sess.probabilities.copy(), sess.decision, serial,
                        hard_images=prev.hard_images,
                        evidence=fixation_evidence(memory, feats, fix))
        state.get_mutable_abstract_state(self._state).set_value(new)

    # -- outputs -------------------------------------------------------------------------------
    def _gs(self, context) -> GazeState:
        return context.get_abstract_state(self._state).get_value()

    def _calc_fixation(self, context, output: BasicVector):
        gs = self._gs(context)
        output.SetFromVector(gs.fixations_px[-1] if gs.n_fixations else
                             np.array([-1.0, -1.0]))

    def _calc_beliefs(self, context, output: BasicVector):
        p = np.zeros(self._n_out)
        q = self._gs(context).probabilities[:self._n_out]
        p[:len(q)] = q
        output.SetFromVector(p)

    def _calc_state(self, context, output):
        output.set_value(self._gs(context))

    def _calc_pan_tilt(self, context, output: BasicVector):
        gs = self._gs(context)
        fx, fy, cx, cy = self._intrinsics
        if not gs.n_fixations:
            output.SetFromVector(np.zeros(2))
            return
        u, v = gs.fixations_px[-1]
        output.SetFromVector(np.array([np.arctan((u - cx) / fx), np.arctan((v - cy) / fy)]))
