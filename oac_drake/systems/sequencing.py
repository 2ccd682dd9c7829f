"""What the task sequencers share: the episode record, the ports to the grasp executor and the
frame grabber, and the periodic update that dispatches on an ``Enum`` mode.

A task sequencer (:class:`~oac_drake.systems.explore_sequencer.ExploreSequencer`,
:class:`~oac_drake.systems.recognise_sequencer.RecogniseSequencer`) asks other systems for one
action at a time and waits for the answer with the same serial; it keeps three abstract states:
its mode (an ``Enum``), the :class:`Episode` so far (what the robot did and saw: observations,
attempts, births, log, ...; the figures and JSON are made from it) and its own bookkeeping
(serials, budgets). It never reads ground truth and never computes what another system computes.

Ports common to both: input ``frame`` (the frame grabber's held frame), ``grasp_result``
(the grasp executor's :class:`~oac_drake.systems.messages.ExecutorResult`); output
``grasp_request`` (:class:`~oac_drake.systems.messages.GraspRequest`), ``grab_request`` (1),
``mode`` (str: the sequencer's mode, the episode's terminal outcome at the end),
``objects_born`` (1) and ``episode`` (:class:`Episode`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum
from typing import Callable

import numpy as np
from pydrake.common.value import AbstractValue

from oac_drake.systems.messages import ExecutorResult, GraspRequest
from oac_drake.systems.mode_machine import ModeMachine

TERMINAL = ("born", "failed", "grasped", "explored", "done")


@dataclass(frozen=True)
class Episode:
    """An episode as the robot lived it (immutable: each update makes a new one; arrays and
    records are shared, never changed)."""

    outcome: str = ""
    stage: str = ""                       # a Stage value, when it ended without its goal
    log: tuple = ()                       # (time, message)
    observations: tuple = ()              # Observation
    attempts: tuple = ()                  # AttemptRecord
    oac_records: tuple = ()
    object_born: object = None            # ObjectBorn of the last birth
    objects_born: int = 0
    false_successes: int = 0
    births: tuple = ()                    # (object id, index of the attempt that picked it)
    known: tuple = ()                     # ids committed to the memory by this episode
    frames: tuple = ()                    # AccumulationFrame of the last accumulation
    images: tuple = ()
    rounds: tuple = ()                    # explore: one dict per object tried (attribution)
    # recognise
    hypotheses: tuple = ()
    recognitions: tuple = ()
    poses: tuple = ()                     # (object id, X_WO, spread)
    problem: str = ""
    plan_steps: tuple = ()
    plans: tuple = ()                     # every planner call: dict(reason, steps, ...)
    step_results: tuple = ()              # (object id, picked, attempts)
    checks: tuple = ()                    # after each action: dict(action, expected, seen, ok)

    def __deepcopy__(self, memo):
        return self


class SequencerBase(ModeMachine):
    """Common ports and helpers of the task sequencers (module docstring). Subclasses set
    ``Mode`` (an Enum with ``.value`` strings, terminal values in :data:`TERMINAL`) and define
    ``_do_<mode value>(context, t, episode, work)`` handlers returning ``(mode, episode,
    work)`` or None (nothing to do this tick)."""

    Mode: type[Enum]

    def __init__(self, work0, period: float, offset: float, frame_size=(640, 480),
                 progress: Callable[[str], None] | None = None):
        from oac_drake.systems.frame_grabber import CapturedFrame

        super().__init__(next(iter(self.Mode)), (Episode(), work0), period, offset)
        self._progress = progress
        blank = CapturedFrame.blank(*frame_size)
        self._frame = self.DeclareAbstractInputPort("frame", AbstractValue.Make(blank))
        self._gres = self.DeclareAbstractInputPort("grasp_result",
                                                   AbstractValue.Make(ExecutorResult()))
        self.declare_state_output("grasp_request", GraspRequest(),
                                  lambda c: self.work(c).grasp_request)
        self.declare_state_output("grab_request", None, lambda c: self.work(c).grab_request, 1)
        self.declare_state_output("mode", "", lambda c: self.mode(c).value)
        self.declare_state_output("objects_born", None, lambda c: self.episode(c).objects_born,
                                  1)
        self.declare_state_output("episode", Episode(), self.episode)

    def episode(self, context) -> Episode:
        return self.part(context, 0)

    def work(self, context):
        return self.part(context, 1)

    def step(self, context, t, mode, ep, wk):
        if mode.value in TERMINAL:
            return None
        return getattr(self, "_do_" + mode.value)(context, t, ep, wk)

    # ------------------------------------------------------------------ helpers
    def say(self, ep: Episode, t: float, msg: str) -> Episode:
        if self._progress is not None:
            self._progress(msg)
        return replace(ep, log=ep.log + ((round(t, 3), msg),))

    def request_frame(self, context, wk):
        """Ask the grabber for a fresh frame; ``wk.awaited_frame`` is its id."""
        return replace(wk, grab_request=wk.grab_request + 1,
                       awaited_frame=self._frame.Eval(context).frame_id + 1)

    def frame_ready(self, context, wk):
        """The awaited frame, or None while it is not grabbed yet."""
        f = self._frame.Eval(context)
        return f if f.frame_id >= wk.awaited_frame else None

    def ask_executor(self, wk, **kw):
        req = GraspRequest(serial=wk.grasp_request.serial + 1, **kw)
        return replace(wk, grasp_request=req)

    def executor_answer(self, context, wk) -> ExecutorResult | None:
        """The executor's result for the last request, once it is done (else None)."""
        res = self._gres.Eval(context)
        return res if res.serial == wk.grasp_request.serial and res.done else None

    def finish(self, ep: Episode, t: float, mode, outcome: str, stage: str = ""):
        ep = self.say(ep, t, outcome)
        return mode, replace(ep, outcome=outcome, stage=stage)
