"""Where each object that was not born got lost: one stage per object, read from the episode's
records (no Drake, no simulation; evaluation only).

An explore episode (:func:`oac_drake.oac.lifecycle.explore_config`) leaves records: its
observations (the 3D primitives and the EGAs of each, paper E §2–§3), its attempts (the EGA
tried, the reason it failed or "holding", the structured failure stage the sequencers set —
:class:`oac_drake.cognition.records.Stage` — and whether it was a false success), the
accumulation records (B2: why it stopped, whether an object was born) and, from the
ground-truth logger, which objects each attempt moved (``touched``). :func:`episode_records` turns those, plus the
ground truth of which primitives and EGAs lay on which object, into plain dataclasses
(:class:`EpisodeRecords`); :func:`attribute_failure` then names, for one object, the first stage
of the grasp-and-birth pipeline it did not pass:

========================================  ================================================
stage                                     meaning
========================================  ================================================
``placement``                             it left the table or the cameras' view while
                                          settling (:mod:`oac_drake.station.placement`)
``no primitives on it``                   no 3D primitive of any observation lay on it
``no EGA generated``                      primitives, but no co-planar pair gave an EGA on it
``no EGA after reduction: <X>``           its EGAs were all removed, the last ones by
                                          reduction X (``co-colority``, ``to region of
                                          interest``, ``collision free (table/floor)``,
                                          ``collision free (seen surfaces)``, ``to
                                          reachable configurations`` or ``IK budget,
                                          collinear groups or self-collision``)
``motion failed``                         an attempt on it could not be executed (IK)
``closed on nothing``                     the jaws closed fully (EGA2: opened fully)
``halted too wide``                       a pinch halted too wide
``jaws still moving``                     the jaws had not halted when judged
``false success``                         the jaws said "holding" but it did not move with
                                          the hand
``lost at lift``                          held, then lost while lifting
``slipped while turning``                 held and lifted, lost while being turned (B2)
``model too small``                       turned in front of the cameras, but too few
                                          features were confirmed: nothing born
``attempt budget`` / ``time budget``      EGAs on it survived every reduction, but the
                                          attempts, observations, objects or (simulated)
                                          time ran out before one on it was tried
========================================  ================================================

The attempts on an object are those that moved it (``touched``) or were aimed at it (the grasp
centre within :data:`AIM_DISTANCE` of its true surface, :attr:`AttemptTruth.aimed_at`); the
failure of the *last* of them names the stage (the robot's final word on the object).
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: the stages, in pipeline order (``no EGA after reduction: X`` stands for every X)
STAGES = ("placement", "no primitives on it", "no EGA generated", "no EGA after reduction",
          "motion failed", "closed on nothing", "halted too wide", "jaws still moving",
          "false success", "lost at lift", "slipped while turning", "model too small",
          "attempt budget", "time budget")
#: the attempt stages the sequencers record (``Stage`` values) that are stages here as they are
ATTEMPT_STAGES = ("motion failed", "closed on nothing", "halted too wide", "jaws still moving",
                  "false success", "lost at lift", "slipped while turning", "model too small")
#: the reductions, in the order the proposer runs them that are replayed per object
REDUCTIONS = ("co-colority", "to region of interest", "collision free (table/floor)",
              "collision free (seen surfaces)",
              "to reachable configurations", "IK budget, collinear groups or self-collision")
#: an attempt whose grasp centre lies this close (m) to an object's true surface aims at it
AIM_DISTANCE = 0.03


@dataclass(frozen=True)
class AttemptTruth:
    """One attempt, as recorded, with what ground truth says about it.

    ``reason``: the supervisor's reason ("holding", "fully closed: ...", "lost during the lift
    ...", "motion failed: ...", "lost while turning to verify ..."); ``touched``: objects it
    moved; ``aimed_at``: the object nearest its grasp centre (None: none within
    :data:`AIM_DISTANCE`); ``accumulation``: for a successful grasp, the accumulation's stop
    reason and whether an object was born (``{"stop_reason": str, "born": bool,
    "model_size": int}``), else None."""

    index: int
    observation: int
    success: bool
    reason: str
    false_success: bool = False
    touched: tuple = ()
    aimed_at: str | None = None
    accumulation: dict | None = None
    stage: str = ""            # the sequencers' Stage value ("" = none recorded / success)


@dataclass(frozen=True)
class ObjectTruth:
    """One object of the table: ground truth of what perception and the proposal made of it.

    ``placement``: why it left its placement (None: it stayed); per observation:
    ``primitives`` (3D primitives on it), ``egas`` (EGAs generated on it) and ``funnel`` (its
    EGAs remaining after each of :data:`REDUCTIONS`, a dict; the last one is the count in the
    reduced, ranked list the robot tried)."""

    name: str
    placement: str | None = None
    primitives: tuple = ()
    egas: tuple = ()
    funnel: tuple = ()


@dataclass
class EpisodeRecords:
    """What :func:`attribute_failure` reads: the objects, the attempts, which objects were
    born (ground truth: the object each birth's grasp held) and how the episode ended."""

    objects: dict = field(default_factory=dict)          # name -> ObjectTruth
    attempts: list = field(default_factory=list)         # AttemptTruth, in order
    born: tuple = ()
    outcome: str = ""
    mode: str = ""
    budget: str = ""          # which budget ended the episode ("" when none did)


@dataclass(frozen=True)
class Attribution:
    """The stage an object stopped at (one of :data:`STAGES`, ``no EGA after reduction: X``
    spelled out), a sentence of detail and the attempts on it."""

    name: str
    stage: str
    detail: str
    attempts: tuple = ()

    def as_dict(self) -> dict:
        return dict(name=self.name, stage=self.stage, detail=self.detail,
                    attempts=list(self.attempts))


def attempt_stage(att: AttemptTruth) -> tuple[str, str]:
    """The stage a failed (or born-less) attempt ends at: the structured stage the sequencers
    recorded when there is one, else read from its reason."""
    if att.stage in ATTEMPT_STAGES:
        return att.stage, att.reason
    r = (att.reason or "").lower()
    if att.false_success or r.startswith("false success"):
        return "false success", att.reason
    if att.success:
        acc = att.accumulation or {}
        if acc.get("born"):
            return "born", acc.get("stop_reason", "")
        stop = str(acc.get("stop_reason", "")).lower()
        if "slipped" in stop or "lost" in stop:
            return "slipped while turning", acc.get("stop_reason", "")
        return "model too small", (f"{acc.get('model_size', 0)} features in the model "
                                   f"({acc.get('stop_reason', 'accumulation ended')})")
    if r.startswith("motion failed"):
        return "motion failed", att.reason
    if "lost while turning" in r or "slipped" in r:
        return "slipped while turning", att.reason
    if "lost during the lift" in r or "lost at" in r:
        return "lost at lift", att.reason
    return "closed on nothing", att.reason


def attempts_on(name: str, rec: EpisodeRecords) -> list[AttemptTruth]:
    """The attempts that moved ``name`` or were aimed at it."""
    return [a for a in rec.attempts if name in a.touched or a.aimed_at == name]


def attribute_failure(name: str, rec: EpisodeRecords) -> Attribution:
    """The stage of the pipeline at which object ``name`` was lost (see the module
    docstring); ``born`` if it was born."""
    obj = rec.objects.get(name, ObjectTruth(name))
    atts = attempts_on(name, rec)
    idx = tuple(a.index for a in atts)
    if name in rec.born:
        return Attribution(name, "born", "", idx)
    if obj.placement:
        return Attribution(name, "placement", obj.placement, idx)
    if atts:
        stage, detail = attempt_stage(atts[-1])
        if stage == "born":          # born by the records, but not the object held (truth)
            stage, detail = "false success", "the birth's grasp held another object"
        return Attribution(name, stage, detail, idx)
    if not any(int(n) > 0 for n in obj.primitives):
        n_obs = len(obj.primitives)
        return Attribution(name, "no primitives on it",
                           f"no 3D primitive on it in {n_obs} observation(s)", idx)
    if not any(int(n) > 0 for n in obj.egas):
        return Attribution(name, "no EGA generated",
                           f"{max(int(n) for n in obj.primitives)} primitives on it, no EGA "
                           f"from their co-planar pairs", idx)
    # the observation that did best for it: the most EGAs left the longest
    best = None
    for f in obj.funnel:
        if not f:
            continue
        depth = next((k for k, st in enumerate(REDUCTIONS) if int(f.get(st, 0)) == 0),
                     len(REDUCTIONS))
        if best is None or depth > best[0]:
            best = (depth, f)
    if best is not None and best[0] < len(REDUCTIONS):
        st = REDUCTIONS[best[0]]
        before = (max(int(n) for n in obj.egas) if best[0] == 0
                  else int(best[1].get(REDUCTIONS[best[0] - 1], 0)))
        return Attribution(name, f"no EGA after reduction: {st}",
                           f"its last {before} EGA(s) removed by '{st}'", idx)
    why = rec.budget or rec.outcome or "the episode ended"
    stage = "time budget" if "time budget" in why or "t_max" in why else "attempt budget"
    return Attribution(name, stage, f"EGAs on it survived every reduction, none was tried: "
                                    f"{why}", idx)


def stage_key(stage: str) -> str:
    """The stage without its reduction name (for counting per :data:`STAGES`)."""
    return "no EGA after reduction" if stage.startswith("no EGA after reduction") else stage


def count_stages(attributions) -> dict:
    """Counts per stage (full names, so each reduction is its own bar), born included."""
    out: dict = {}
    for a in attributions:
        out[a.stage] = out.get(a.stage, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: _order(kv[0])))


def _order(stage: str) -> tuple:
    k = stage_key(stage)
    i = STAGES.index(k) if k in STAGES else (-1 if k == "born" else len(STAGES))
    j = next((n for n, r in enumerate(REDUCTIONS) if stage.endswith(r)), 0)
    return (i, j, stage)


def budget_of(outcome: str, stage: str, t_max_reached: bool, objects_born: int,
              max_objects: int) -> str:
    """Which budget ended an explore episode, as a sentence ("" when the robot stopped for
    another reason, e.g. nothing left to try): the episode's ``t_max``, the object budget
    (``max_objects`` births), or the budget the sequencer recorded as the episode's ``stage``
    (``attempt budget``: attempts or observations; ``time budget``: simulated seconds)."""
    if t_max_reached:
        return "the time budget (t_max of the episode) ran out"
    if objects_born >= max_objects:
        return f"the object budget ({max_objects} births) was reached"
    if stage == "time budget":
        return f"the time budget ran out ({outcome})"
    if stage == "attempt budget":
        return f"the attempt budget was used up ({outcome})"
    return ""
