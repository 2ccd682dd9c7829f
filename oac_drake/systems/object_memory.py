"""``ObjectMemory``: the object knowledge base (:mod:`oac_drake.cognition.knowledge`) as a LeafSystem
that learns while the robot holds a newborn object.

Input ports
  ``frame``               the frame grabber's :class:`~oac_drake.systems.frame_grabber.CapturedFrame`
  ``box_tree_O``, ``box_grasps_O``  the MVBB planner's decomposition of the born model (paper C)
  ``learning``            a :class:`LearnCommand` from the task sequencer
Output ports
  ``knowledge``    the :class:`~oac_drake.cognition.knowledge.KnowledgeBase`
  ``view_memory``  its GNG view memory (paper D; None until an object is known)
  ``nim_memory``   its NIM-CLASS memory (paper B; None until two objects are known)

A periodic unrestricted update (after the accumulator's at the same instant) does what the
task sequencer's command says:

* ``collect`` — each new frame of the accumulation session is kept (a window of the left image
  around the gripper, with X_WG and the jaw width);
* ``commit`` — the born object becomes an :class:`~oac_drake.cognition.knowledge.ObjectRecord`: in
  each kept frame, the hull of the born model's projections at that frame's X_WG, minus the
  projected gripper boxes (paper E Fig. 7), is the object's region — stored (masked, resized) as
  a view labelled with the new object's id (paper D), a few (``study_frames``) as NIM study
  images (paper B); its model in O, X_WO_ref = X_WG at the grasp (O = G then), a hierarchical pose model (paper A)
  fitted on the model at X_WO_ref, the MVBB boxes and box grasps (paper C), the reflex grasp that
  worked (X_OG = I, its EGA type), and the memories over all objects are learned again;
* ``feedback`` events (a serial number and ((object id, grasp index, success[, X_OG, log q,
  EGA type, opening]), ...)) count tries and successes of the stored grasps (index >= 0) and
  add each try with its X_OG to the object's grasp density (Detry et al. 2011,
  :meth:`~oac_drake.cognition.knowledge.KnowledgeBase.with_grasp_try`; log q from the density
  draw it was, None for a stored grasp).

The initial knowledge base is a parameter (e.g. loaded with ``oac-drake run --memory DIR``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from oac_drake.cognition.knowledge import (STUDY_SIZE, GraspRecord, KnowledgeBase, ObjectRecord,
                                     gripper_polygons, masked_region)
from oac_drake.errors import InputError


@dataclass(frozen=True)
class LearnCommand:
    """What the task sequencer asks of the object memory (see :class:`ObjectMemory`)."""

    mode: str = "idle"            # "idle", "collect" or "commit"
    object_id: str = ""
    session: int = 0              # the accumulator session of the object being born
    commit_serial: int = 0        # raised once per object to commit
    model_O: object = None        # the born model (commit)
    X_WG_grasp: np.ndarray = None  # (commit) where G was at the grasp
    ega_type: int = 0
    opening: float = 0.0
    born_at: float = 0.0
    feedback_serial: int = 0      # raised once per grasp result
    feedback: tuple = ()          # (object_id, grasp_index, success[, X_OG, log_q, ega, opening])

    def __deepcopy__(self, memo):
        return self


@dataclass(frozen=True)
class _Collect:
    session: int = 0
    last_frame: int = 0
    features: tuple = ()          # per frame: (window of the left image, its corner, X_WG, width)
    study: tuple = ()
    views: int = 0
    commit_serial: int = 0
    feedback_serial: int = 0

    def __deepcopy__(self, memo):
        return self


class ObjectMemory(LeafSystem):
    """The object knowledge base, learning during the simulation (module docstring).

    Args:
        stereo: the stereo calibration (the left camera's view is the one remembered).
        knowledge: the initial knowledge base (default: empty).
        period, offset: of the periodic update.
        study_frames: accumulation frames kept as NIM study images.
        max_box_grasps: box grasps kept per object (best ε first).
    """

    def __init__(self, stereo, knowledge: KnowledgeBase | None = None, period: float = 0.02,
                 offset: float = 0.0015, study_frames=(0, 8, 16, 24, 32), max_box_grasps: int = 4,
                 window: int = 256):
        super().__init__()
        self._window = int(window)
        self._cam = stereo.left
        self._study_frames = tuple(int(k) for k in study_frames)
        self._max_box = int(max_box_grasps)
        from oac_drake.grasping.box_grasps import GraspHypotheses
        from oac_drake.grasping.fit_split import BoxTree
        from oac_drake.systems.frame_grabber import CapturedFrame

        kb = knowledge if knowledge is not None else KnowledgeBase()
        if not isinstance(kb, KnowledgeBase):
            raise InputError(f"ObjectMemory: knowledge must be a KnowledgeBase, got "
                             f"{type(kb).__name__}")
        w, h = self._cam.width, self._cam.height
        blank = CapturedFrame.blank(w, h)
        self._frame = self.DeclareAbstractInputPort("frame", AbstractValue.Make(blank))
        self._tree = self.DeclareAbstractInputPort("box_tree_O", AbstractValue.Make(None))
        self._hyps = self.DeclareAbstractInputPort("box_grasps_O", AbstractValue.Make(None))
        self._cmd = self.DeclareAbstractInputPort("learning", AbstractValue.Make(LearnCommand()))
        self._kb = self.DeclareAbstractState(AbstractValue.Make(kb))
        self._col = self.DeclareAbstractState(AbstractValue.Make(_Collect()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._update)
        state_only = {self.all_state_ticket()}
        self.DeclareAbstractOutputPort("knowledge", lambda: AbstractValue.Make(kb),
                                       lambda c, o: o.set_value(self.knowledge(c)), state_only)
        self.DeclareAbstractOutputPort("view_memory", lambda: AbstractValue.Make(None),
                                       lambda c, o: o.set_value(self.knowledge(c).view_memory),
                                       state_only)
        self.DeclareAbstractOutputPort("nim_memory", lambda: AbstractValue.Make(None),
                                       lambda c, o: o.set_value(self.knowledge(c).nim_memory),
                                       state_only)

    def knowledge(self, context) -> KnowledgeBase:
        return context.get_abstract_state(self._kb).get_value()

    def collected(self, context) -> _Collect:
        return context.get_abstract_state(self._col).get_value()

    # ------------------------------------------------------------------ update
    def _update(self, context, state):
        cmd: LearnCommand = self._cmd.Eval(context) if self._cmd.HasValue(context) \
            else LearnCommand()
        col: _Collect = self.collected(context)
        kb = self.knowledge(context)
        col2, kb2 = col, kb
        if cmd.mode == "collect" and cmd.session > 0:
            col2 = self._collect(context, cmd, col)
        if cmd.mode == "commit" and cmd.commit_serial > col.commit_serial:
            kb2 = self._commit(context, cmd, col, kb)
            col2 = _Collect(commit_serial=cmd.commit_serial, feedback_serial=col2.feedback_serial)
        if cmd.feedback_serial > col2.feedback_serial and cmd.feedback:
            for entry in cmd.feedback:
                kb2 = _with_feedback(kb2, *entry)
            col2 = replace(col2, feedback_serial=cmd.feedback_serial)
        if col2 is col and kb2 is kb:
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(self._col).set_value(col2)
        state.get_mutable_abstract_state(self._kb).set_value(kb2)
        return EventStatus.Succeeded()

    def _collect(self, context, cmd, col):
        """Keep a window of the left image around the gripper of each new frame of the session
        (with its X_WG and jaw width); the object's regions are cut at commit, with the final
        model."""
        if cmd.session != col.session:
            col = _Collect(session=cmd.session, commit_serial=col.commit_serial,
                           feedback_serial=col.feedback_serial)
        frame = self._frame.Eval(context)
        if frame.frame_id <= col.last_frame or frame.frame_id == 0:
            return col
        uv, z = self._cam.project(frame.X_WG[:3, 3][None])
        if z[0] <= 0:
            return replace(col, last_frame=frame.frame_id)
        h, w = frame.left_rgb.shape[:2]
        half = self._window // 2
        u0 = int(np.clip(round(uv[0, 0]) - half, 0, max(w - self._window, 0)))
        v0 = int(np.clip(round(uv[0, 1]) - half, 0, max(h - self._window, 0)))
        win = np.ascontiguousarray(frame.left_rgb[v0:v0 + self._window, u0:u0 + self._window])
        return replace(col, last_frame=frame.frame_id,
                       features=col.features + ((win, (u0, v0), frame.X_WG, frame.width),))

    def _regions(self, col, model_O) -> tuple[list, list]:
        """The object's masked regions in the kept windows: the hull of the final model's
        projections at each frame's X_WG, minus the projected gripper boxes (paper E Fig. 7)."""
        views, study = [], []
        for k, (win, (u0, v0), X_WG, width) in enumerate(col.features):
            X_W = model_O.X @ X_WG[:3, :3].T + X_WG[:3, 3]
            uv, z = self._cam.project(X_W)
            off = np.array([u0, v0], float)
            polys = [np.asarray(p, float) - off for p in gripper_polygons(self._cam, X_WG, width)]
            try:
                region, _ = masked_region(win, uv[z > 0] - off, polys, size=STUDY_SIZE)
            except InputError:
                continue
            views.append(region)
            if k in self._study_frames:
                study.append(region)
        return views, study

    def _commit(self, context, cmd, col, kb):
        from oac_drake.pose.primitives import fit_primitive_model

        model = cmd.model_O
        X_ref = np.asarray(cmd.X_WG_grasp, float)
        pose = None
        try:
            pose = fit_primitive_model(model.transformed(X_ref, "W"), n_classes=4, levels=2,
                                       seed=len(kb))
        except (InputError, ValueError):
            pose = None       # too few primitives for a pose model: recognised, not localised
        grasps = [GraspRecord(np.eye(4), int(cmd.ega_type), float(cmd.opening), "reflex", 1, 1)]
        boxes = {}
        tree = self._tree.Eval(context) if self._tree.HasValue(context) else None
        hyps = self._hyps.Eval(context) if self._hyps.HasValue(context) else None
        if tree is not None and len(getattr(tree, "leaves", [])):
            leaves = np.asarray(tree.leaves)
            boxes = dict(centers=np.asarray(tree.centers)[leaves],
                         rotations=np.asarray(tree.rotations)[leaves],
                         extents=np.asarray(tree.extents)[leaves])
        if hyps is not None and len(hyps.X_WG):
            ok = np.flatnonzero(hyps.valid)[:self._max_box]
            grasps += [GraspRecord(np.asarray(hyps.X_WG[i], float), 0, float(hyps.opening[i]),
                                   "box", 0, 0, float(hyps.epsilon[i])) for i in ok]
        regions, study = self._regions(col, model)
        views = (np.stack(regions) if regions
                 else np.zeros((0, STUDY_SIZE, STUDY_SIZE, 3), np.uint8))
        rec = ObjectRecord(cmd.object_id, model, X_ref, views, tuple(study), tuple(grasps),
                           pose, boxes, float(cmd.born_at))
        return kb.with_object(rec)


def _with_feedback(kb, oid, k, ok, X_OG=None, log_q=None, ega_type=0, opening=0.0):
    """One try of object ``oid``: the stored grasp ``k``'s record (k >= 0) and the grasp density
    (the try at X_OG; a stored grasp without X_OG: at its own X_OG)."""
    if oid not in kb.ids:
        return kb
    rec = kb.get(oid)
    stored = 0 <= int(k) < len(rec.grasps)
    if X_OG is None and stored:
        g = rec.grasps[int(k)]
        X_OG, ega_type, opening = g.X_OG, g.ega_type, g.opening
    # the density first: made from the record (memories without one), it must not count this
    # try twice
    if X_OG is not None and (rec.grasps or rec.grasp_density is not None):
        kb = kb.with_grasp_try(oid, np.asarray(X_OG, float), bool(ok), log_q, int(ega_type),
                               float(opening))
    if stored:
        kb = kb.with_grasp_result(oid, int(k), bool(ok))
    return kb
