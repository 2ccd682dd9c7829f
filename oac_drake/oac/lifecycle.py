"""The OAC life cycle, run and measured: explore → remember → recognise → localise → re-grasp → plan.

Two simulations of the OAC diagram, each one ``Simulator.AdvanceTo`` to a terminal mode of its
task sequencer (the time between them is the experimenter's: a new scene is set up):

1. **explore** the scenario (``task="explore"``): every object the reflex can pick up is born,
   learned into the object memory and put down in the known-objects area;
2. **recognise** in a new scene (``task="recognise"``): the scenario's objects re-placed by the
   experiment at random free spots and yaws (seeded; the robot is not told), plus the
   ``recognise.objects`` distractors never seen before: the robot recognises, localises, plans
   (PDDL → pyperplan) and executes the plan with its OACs.

The **baseline** is the grasp reflex from scratch on the same new scene (``task="birth"``,
``until="grasped"``, no memory), once per localised object with its EGAs restricted to that
object's perceived region — the re-grasp's task, "pick this object", without what was learned:
its first attempt's success beside the re-grasp's.

Evaluation (ground truth, after the simulations, never seen by the robot): which true object each
learned id is, recognition accuracy over the hypotheses, pose errors of the localised objects
(rotation modulo the object's symmetry about its vertical axis), first-attempt successes, whether
the plan's goal holds in the simulator.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from oac_drake.cognition.task_state import BIN_REGIONS, TABLE_REGIONS, TRAY_REGIONS, in_regions
from oac_drake.errors import InputError
from oac_drake.grasping.ega import ProposalParams
from oac_drake.oac.config import OacConfig
from oac_drake.scenario import ObjectEntry, RecognisePart, Scenario

#: the exploration's region of interest: the workspace, not the known-objects area (x > 0.25)
EXPLORE_ROI_HI = (0.25, 0.35, 0.30)
#: recognition looks at the whole workspace, where the experiment may put objects (their
#: centres at |x| <= 0.25, so their sides reach 0.30)
RECOGNISE_ROI_HI = (0.30, 0.35, 0.30)
#: where the destinations are, for the goal check (ground truth): the "bin" (the known-objects
#: area) is two rectangles clear of the area objects start in (the old single rectangle from
#: x = 0.22 overlapped it, so objects that started there counted as put in the bin); see
#: oac_drake.cognition.task_state.check_destinations
GOAL_REGIONS = {"bin": BIN_REGIONS, "tray": TRAY_REGIONS, "table": TABLE_REGIONS}


def explore_config(max_objects: int = 6, **kw) -> OacConfig:
    """The explore phase (birth after birth, ROI off the known-objects area); ``kw``: changes
    as for :meth:`OacConfig.with_`."""
    return OacConfig(task="explore", proposal=ProposalParams(roi_hi=EXPLORE_ROI_HI)).with_(
        explore__max_objects=max_objects, **kw)


def recognise_config(goal: str = "all-in:bin", **kw) -> OacConfig:
    """The recognise phase (straight-line motions checked for IK jumps); ``kw``: changes as for
    :meth:`OacConfig.with_`."""
    return OacConfig(task="recognise", proposal=ProposalParams(roi_hi=RECOGNISE_ROI_HI)).with_(
        recognise__goal=goal, **kw)


def recognise_scene(scenario: Scenario, seed: int | None = None) -> Scenario:
    """The new scene of the recognise phase: every object of ``scenario`` at a free spot with a
    random yaw (the experiment's, seeded), plus the ``recognise.objects`` distractors."""
    part = scenario.recognise or RecognisePart()
    seed = part.seed if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    objs = [ObjectEntry(name=o.name, model=o.model, mesh=o.mesh, scale=o.scale, position=None,
                        rpy_deg=[0.0, 0.0, float(rng.uniform(0, 360))], color=o.color,
                        mass=o.mass) for o in list(scenario.objects) + list(part.objects)]
    return replace(scenario, objects=objs, seed=seed, recognise=part,
                   source=f"{scenario.source} (recognise scene, seed {seed})")


def lookalike_scene(scenario: Scenario, seed: int | None = None, per_object: int = 1
                    ) -> Scenario:
    """A recognise-phase scene with look-alikes (issue 21): :func:`recognise_scene` (every
    object of ``scenario`` at a free spot with a random yaw, plus the ``recognise.objects``)
    and, for every built-in object of ``scenario`` that has look-alikes
    (:data:`oac_drake.objects.LOOKALIKES`: the built-ins of its size, every extent within
    ±10 %, that look different), ``per_object`` of them as distractors — drawn (seeded) from
    those not already in the scene, so that a look-alike which is itself a known object (an
    equal-size known pair such as ``block`` and ``block_blue``) is not added twice. The
    distractors are named ``<model>`` (``<model>_2``, … if taken). Pure: the same arguments
    give the same scene."""
    from oac_drake.objects import LOOKALIKES

    if int(per_object) < 0:
        raise InputError(f"per_object: expected >= 0 look-alikes per object, got {per_object}")
    base = recognise_scene(scenario, seed)
    rng = np.random.default_rng([int(base.seed), 21])
    present = {o.model for o in base.objects if o.model}
    names = {o.name for o in base.objects}
    extra = []
    for o in scenario.objects:
        pool = [m for m in LOOKALIKES.get(o.model or "", ()) if m not in present]
        k = min(int(per_object), len(pool))
        for m in (rng.choice(pool, size=k, replace=False).tolist() if k else []):
            name, n = m, 2
            while name in names:
                name, n = f"{m}_{n}", n + 1
            names.add(name)
            present.add(m)
            extra.append(ObjectEntry(name=name, model=m, position=None,
                                     rpy_deg=[0.0, 0.0, float(rng.uniform(0, 360))]))
    return replace(base, objects=list(base.objects) + extra,
                   source=f"{scenario.source} (look-alike recognise scene, seed {base.seed})")


# ------------------------------------------------------------------------------ evaluation
def yaw_symmetry(mesh, tol: float = 0.002) -> int:
    """Order of the object's symmetry about its vertical axis (z of O): n for n-fold (1: none),
    0 for continuous (a body of revolution). Tested on the mesh vertices (nearest-vertex
    distance ≤ ``tol`` after rotating)."""
    from scipy.spatial import cKDTree

    V = np.asarray(mesh.vertices, float)
    c = np.r_[(V[:, :2].max(0) + V[:, :2].min(0)) / 2, 0.0]
    tree = cKDTree(V - c)

    def same(deg):
        a = np.deg2rad(deg)
        R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        return float(tree.query((V - c) @ R.T)[0].max()) <= tol

    if all(same(d) for d in (7.0, 13.0, 29.0, 61.0)):
        return 0
    for n in (8, 6, 4, 3, 2):
        if same(360.0 / n):
            return n
    return 1


def pose_error(X_est: np.ndarray, X_WT: np.ndarray, X_TO: np.ndarray, order: int
               ) -> tuple[float, float]:
    """(translation m, rotation deg) of an estimated X_WO against the truth X_WT · X_TO, over
    the poses the object's symmetry makes equivalent: X_WT · S · X_TO with S a turn about the
    object's own vertical axis (its mesh frame's z, through the centre of its bottom face) by a
    multiple of 360°/``order`` (``order`` 0: any angle, sampled every 1°). The translation error
    is that of the axis point (the bottom face's centre, X_est · X_TO⁻¹ against X_WT), which
    every S leaves in place; the rotation error is the smallest over S. (Choosing S by the
    nearest translation instead picked a turn 90° off whenever the grasp frame O lay near the
    axis, where the equivalents' translations differ by micrometres.)"""
    X_est = np.asarray(X_est, float)
    X_WT = np.asarray(X_WT, float)
    X_TO = np.asarray(X_TO, float)
    e_t = float(np.linalg.norm((X_est @ np.linalg.inv(X_TO))[:3, 3] - X_WT[:3, 3]))
    n = 360 if order == 0 else max(int(order), 1)
    e_r = None
    for k in range(n):
        a = 2 * np.pi * k / n
        S = np.eye(4)
        S[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        D = (X_WT @ S @ X_TO)[:3, :3].T @ X_est[:3, :3]
        e = float(np.degrees(np.arccos(np.clip((np.trace(D) - 1) / 2, -1, 1))))
        e_r = e if e_r is None else min(e_r, e)
    return e_t, e_r


@dataclass
class PhaseRun:
    """One phase: its episode run (:class:`~oac_drake.oac.episode.EpisodeRun`) and wall time."""

    name: str
    run: object
    scenario: Scenario
    wall_seconds: float


@dataclass
class LifecycleResult:
    phases: dict = field(default_factory=dict)        # name → PhaseRun
    knowledge: object = None                          # the final KnowledgeBase
    identities: dict = field(default_factory=dict)    # object id → true object name (evaluation)
    reference_poses: dict = field(default_factory=dict)  # object id → X_W(true)_ref (evaluation)
    metrics: dict = field(default_factory=dict)
    plan: list = field(default_factory=list)          # the executed steps, as text
    plans: list = field(default_factory=list)         # every planner call (Plan.as_dict + text)
    checks: list = field(default_factory=list)        # every check of an action's effect
    baseline: list = field(default_factory=list)      # the reflex's tries, one per object
    domain: str = ""
    problem: str = ""


def _identities(explore, kb) -> tuple[dict, dict]:
    """Evaluation: which true object each born id is (nearest to the grasp when it was picked),
    and its true pose then."""
    ids, X_ref = {}, {}
    if explore is None:
        return ids, X_ref
    oac, log = explore.run.oac, explore.run.oac.logger()
    s = oac.episode(explore.run.context)
    for oid, k in s.births:
        att = explore.run.result.attempts[k]
        poses = log.poses_at(att.t_judge)
        p = np.asarray(att.params[:3], float)
        name = min(poses, key=lambda n: np.linalg.norm(poses[n][:3, 3] - p))
        ids[oid] = name
        X_ref[oid] = poses[name]
    return ids, X_ref


def born_from(true_name: str, identities: dict) -> list:
    """The memory ids born from the true object ``true_name`` (``identities``: id → true name;
    ground truth, evaluation only). More than one when explore gave it a second birth (it
    came back into the workspace after it was parked)."""
    return sorted(oid for oid, n in identities.items() if n == true_name)


def said_correctly(said, true_name: str, identities: dict) -> bool:
    """The recognition scoring rule: an answer is correct when the memory it names was born
    from the true object (any of its births), and "unknown" (None) is correct only for an
    object the robot never learned."""
    ids = born_from(true_name, identities)
    return said is None if not ids else said in ids


def pose_scored(oid: str, localised: dict, recognitions_by_hypothesis: dict) -> bool:
    """Is the pose estimate of ``oid`` scored as a pose (ground truth, evaluation only)? Only
    when the hypothesis it was localised in (``localised``: id → hypothesis index,
    :func:`~oac_drake.cognition.recognition.localised_hypotheses`) was recognised correctly;
    an estimate in a look-alike's hypothesis is a recognition error, not a pose error."""
    x = recognitions_by_hypothesis.get(localised.get(oid))
    return bool(x is not None and x["said"] == oid and x["correct"])


def evaluate_lifecycle(res: LifecycleResult, objects_on_table: int) -> dict:
    """The ``lifecycle.json`` figures (ground truth; evaluation only)."""
    m = dict(objects_on_table=objects_on_table,
             objects_born=len(res.identities), born=sorted(res.identities.values()),
             false_successes=0, recognition_accuracy=None, recognitions=[],
             pose_translation_error_m=None, pose_rotation_error_deg=None, poses=[],
             regrasp_first_attempt_success=None, reflex_first_attempt_success=None,
             plan_length=len(res.plan), plan_success=None, goal=None,
             planner_calls=len(res.plans), replans=[p.get("reason", "") for p in res.plans[1:]],
             plans_validated=all(p.get("validated") for p in res.plans) if res.plans else None,
             effect_checks=len(res.checks), effect_checks_failed=sum(
                 not c["ok"] for c in res.checks),
             phase_wall_seconds={k: round(v.wall_seconds, 2) for k, v in res.phases.items()})
    ex = res.phases.get("explore")
    if ex is not None:
        m["false_successes"] = int(ex.run.result.false_successes)
    rec = res.phases.get("recognise")
    if rec is not None:
        oac, ctx = rec.run.oac, rec.run.context
        s = oac.episode(ctx)
        gt = oac.ground_truth()
        log = oac.logger()
        t_obs = s.observations[0].time if s.observations else 0.0
        true0 = log.poses_at(t_obs)
        known_names = {v: k for k, v in res.identities.items()}
        m["ground_truth_scoring"] = bool(set(known_names) & set(true0))
        if not m["ground_truth_scoring"]:     # a user's scene of objects never named at learning
            m["recognitions"] = [dict(hypothesis=r.hypothesis, said=r.object_id,
                                      rules=dict(getattr(r, "alternatives", {})))
                                 for r in s.recognitions]
            m["poses"] = [dict(object_id=o, X_WO=np.asarray(X).round(5).tolist())
                          for o, X, _ in s.poses]
            m["regrasp_attempts"] = [dict(object_id=o, picked=bool(ok), attempts=int(n))
                                     for o, ok, n in s.step_results]
            m["goal"] = rec.scenario.recognise.goal if rec.scenario.recognise else "all-in:bin"
            return m
        correct = []
        for r in s.recognitions:
            h = s.hypotheses[r.hypothesis]
            name = min(true0, key=lambda n: np.linalg.norm(true0[n][:2, 3] - h.centroid_W[:2]))
            truth = known_names.get(name)
            ok = said_correctly(r.object_id, name, res.identities)
            correct.append(ok)
            alt = {md: dict(said=o, correct=said_correctly(o, name, res.identities))
                   for md, o in getattr(r, "alternatives", {}).items()}
            # true_id: the memory the scenario names for the object (None: an object the
            # robot never learned, "unknown" is right); true_ids: every memory born from it
            m["recognitions"].append(dict(hypothesis=r.hypothesis, true_object=name,
                                          true_id=truth, true_ids=born_from(name,
                                                                            res.identities),
                                          said=r.object_id, correct=bool(ok), rules=alt))
        # a known object in the new scene that no hypothesis was taken for is a miss too
        seen = {x["true_object"] for x in m["recognitions"]}
        lo, hi = rec.run.oac.config.proposal.roi_lo, rec.run.oac.config.proposal.roi_hi
        for name in known_names:
            p = true0.get(name)
            if p is None or name in seen or not (lo[0] <= p[0, 3] <= hi[0]
                                                 and lo[1] <= p[1, 3] <= hi[1]):
                continue
            correct.append(False)
            m["recognitions"].append(dict(hypothesis=None, true_object=name,
                                          true_id=known_names[name], said=None, correct=False))
        if correct:
            m["recognition_accuracy"] = float(np.mean(correct))
        m.update(recognition_rule_summary(m["recognitions"]))
        te, re_ = [], []
        from oac_drake.cognition.recognition import localised_hypotheses

        where = localised_hypotheses(s.recognitions)        # the hypothesis each id was
        by_hyp = {x["hypothesis"]: x for x in m["recognitions"] if x["hypothesis"] is not None}
        for oid, X, spread in s.poses:
            name = res.identities.get(oid)
            if name is None or name not in true0:
                continue
            X_TO = np.linalg.inv(res.reference_poses[oid]) @ res.knowledge.get(oid).X_WO_ref
            order = yaw_symmetry(gt.object_mesh_O(name))
            e_t, e_r = pose_error(X, true0[name], X_TO, order)
            if m["recognitions"] and not pose_scored(oid, where, by_hyp):
                m["poses_in_wrong_hypothesis"] = m.get("poses_in_wrong_hypothesis", 0) + 1
                continue                  # localised a wrong hypothesis: counted as misrecognised
            te.append(e_t)
            re_.append(e_r)
            m["poses"].append(dict(object_id=oid, true_object=name, translation_error_m=e_t,
                                   rotation_error_deg=e_r, symmetry_order=order,
                                   explained=float(spread[2])))
        if te:
            m["pose_translation_error_m"] = float(np.median(te))
            m["pose_rotation_error_deg"] = float(np.median(re_))
        first = [a for a in s.step_results]
        if first:
            m["regrasp_first_attempt_success"] = float(np.mean(
                [ok and n == 1 for _, ok, n in first]))
        firsts = pick_first_attempts(first, list(s.attempts))
        m["regrasp_attempts"] = [
            dict(object_id=o, picked=bool(ok), attempts=int(n), true_object=res.identities.get(o),
                 first_attempt_lifted=bool(a is not None and attempt_lifted(
                     log, a, res.identities.get(o))))
            for (o, ok, n), (_, a) in zip(first, firsts)]
        if m["regrasp_attempts"]:
            m["regrasp_first_attempt_lifted"] = float(np.mean(
                [r["first_attempt_lifted"] for r in m["regrasp_attempts"]]))
        # the goal in the simulator
        goal = rec.scenario.recognise.goal if rec.scenario.recognise else "all-in:bin"
        m["goal"] = goal
        posed = [oid for oid, _, _ in s.poses]
        if res.plan or posed:
            end = gt.poses(ctx)
            m["plan_success"] = goal_reached_truth(goal, end, res.identities, posed,
                                                   gt.object_mesh_O)
    if res.baseline:
        m["reflex_first_attempt_success"] = float(np.mean(
            [b["first_attempt_success"] for b in res.baseline]))
        m["reflex_baseline"] = res.baseline
    return m


def recognition_rule_summary(recognitions) -> dict:
    """Accuracy of each recognition rule (shape, appearance, fused: the same hypotheses, the
    rules' answers on the same evidence) and the open-set false-accept rate (hypotheses of an
    object the robot never learned, answered with a known id). A known object no hypothesis
    was taken for counts as wrong for every rule."""
    out = {}
    for md in ("shape", "appearance", "fused"):
        ok = [(x["rules"][md]["correct"] if md in x.get("rules", {}) else x["correct"])
              if x["hypothesis"] is not None else False for x in recognitions]
        out[f"recognition_accuracy_{md}"] = float(np.mean(ok)) if ok else None
        unk = [x["rules"][md]["said"] is not None if md in x.get("rules", {}) else
               x["said"] is not None for x in recognitions
               if x["hypothesis"] is not None and x["true_id"] is None]
        out[f"unknown_false_accept_{md}"] = float(np.mean(unk)) if unk else None
    out["unknown_hypotheses"] = sum(1 for x in recognitions
                                    if x["hypothesis"] is not None and x["true_id"] is None)
    return out


#: how far the intended object must rise during an attempt to count as lifted (m; the
#: executor lifts by 12 cm)
LIFT_RISE = 0.05


def attempt_lifted(log, attempt, true_name: str | None, min_rise: float = LIFT_RISE) -> bool:
    """The one rule by which both arms of the re-grasp comparison are scored (ground truth,
    evaluation only): the robot judged the attempt a success, and the intended true object
    ``true_name`` rose at least ``min_rise`` between the attempt's start and its end (after the
    lift), per the simulator's pose log ``log``."""
    if true_name is None or not attempt.success or attempt.false_success:
        return False
    z0 = log.positions_at(attempt.t_start).get(true_name)
    z1 = log.positions_at(attempt.t_end).get(true_name)
    return bool(z0 is not None and z1 is not None and z1[2] - z0[2] >= min_rise)


def pick_first_attempts(step_results, attempts) -> list[tuple[str, object]]:
    """(object id, its first attempt or None) of every pick, in order: the episode's attempts
    are the picks' attempts one after another (``step_results``: (object id, picked, n))."""
    out, k = [], 0
    for oid, _, n in step_results:
        out.append((oid, attempts[k] if n > 0 and k < len(attempts) else None))
        k += int(n)
    return out


def goal_reached_truth(goal: str, end: dict, identities: dict, posed, mesh_of) -> bool:
    """Whether ``goal`` holds at the end (ground truth; evaluation only). ``end``: true name →
    X_WO; ``identities``: learned id → true name; ``posed``: the ids the robot localised;
    ``mesh_of(name)``: the true mesh in O. Goals: ``all-in:LOC`` (every localised known object,
    or every known one still on the table, in LOC), ``on:ID:LOC``, or a PDDL conjunction of
    ``(in ID DEST)`` and ``(on ID ID)`` (an object is in a destination when the centre of its
    bottom face (the origin of O) lies in the destination's regions, less than 6 cm above the
    table (standing, or fallen on its side there); on
    another when its bottom lies within 1.5 cm of that one's top, inside its outline)."""
    def in_dest(name, loc):
        p = end[name][:3, 3]
        return loc in GOAL_REGIONS and in_regions(p, GOAL_REGIONS[loc]) and p[2] < 0.06

    def on(a, b):
        pa, Xb = end[a][:3, 3], end[b]
        V = np.asarray(mesh_of(b).vertices, float) @ Xb[:3, :3].T + Xb[:3, 3]
        lo, hi = V.min(0), V.max(0)
        return bool(abs(pa[2] - hi[2]) <= 0.015 and np.all(pa[:2] >= lo[:2] - 0.005)
                    and np.all(pa[:2] <= hi[:2] + 0.005))

    goal = str(goal).strip()
    if goal.startswith("("):
        import re

        atoms = re.findall(r"\(\s*(in|on)\s+([^\s()]+)\s+([^\s()]+)\s*\)", goal)
        if not atoms:
            return False
        norm = {k.lower().replace("_", "-"): v for k, v in identities.items()}
        ok = []
        for pred, a, b in atoms:
            na = norm.get(a.lower().replace("_", "-"))
            if na is None or na not in end:
                ok.append(False)
            elif pred == "in":
                ok.append(in_dest(na, b.lower()))
            else:
                nb = norm.get(b.lower().replace("_", "-"))
                ok.append(nb is not None and nb in end and on(na, nb))
        return bool(ok and all(ok))
    parts = goal.split(":")
    if parts[0] == "all-in":
        targets = [identities[o] for o in identities if o in posed or identities[o] in end]
    else:
        targets = [identities.get(parts[1])]
    ok = [name is not None and name in end and in_dest(name, parts[-1]) for name in targets]
    return bool(ok and all(ok))


#: the evaluation-only file beside a saved object memory: which true object each id was learned
#: from, and its true pose then (ground truth; the robot never reads it)
IDENTITIES_FILE = "evaluation_identities.json"


def save_identities(directory, identities: dict, reference_poses: dict) -> None:
    """Write :data:`IDENTITIES_FILE` (strict JSON) into a memory directory."""
    from pathlib import Path

    from oac_drake.jsonio import write_json

    write_json(Path(directory) / IDENTITIES_FILE, dict(
        note="ground truth for evaluation only: the robot never reads this file",
        identities=dict(identities), reference_poses={
            k: np.asarray(v, float).round(9).tolist() for k, v in reference_poses.items()}))


def load_identities(directory) -> tuple[dict, dict]:
    """(identities, reference poses) from a memory directory's :data:`IDENTITIES_FILE`
    (empty when there is none); a malformed file is a DataError naming it."""
    import json
    from pathlib import Path

    from oac_drake.errors import DataError

    p = Path(directory) / IDENTITIES_FILE
    if not p.is_file():
        return {}, {}
    try:
        d = json.loads(p.read_text())
        ids = {str(k): str(v) for k, v in d["identities"].items()}
        X = {str(k): np.asarray(v, float).reshape(4, 4) for k, v in d["reference_poses"].items()}
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise DataError(f"{p}: expected {{identities: {{id: name}}, reference_poses: {{id: "
                        f"4x4}}}} ({e})") from None
    return ids, X


def run_lifecycle(scenario: Scenario, *, knowledge=None, recognise_seed: int | None = None,
                  meshcat_factory=None, progress=None, baseline: bool = True,
                  t_max_explore: float = 900.0, t_max_recognise: float = 600.0,
                  max_objects: int = 6, identities: dict | None = None,
                  reference_poses: dict | None = None, lookalikes: int = 0,
                  recognise_changes: dict | None = None,
                  scene_as_given: bool = False) -> LifecycleResult:
    """Run the life cycle on ``scenario`` (module docstring). With ``knowledge`` (a loaded
    memory holding objects) the explore phase is skipped: the robot starts knowing them; then
    ``identities`` / ``reference_poses`` (evaluation only: which true object each id is, and its
    true pose when it was learned) score the run. ``meshcat_factory``: a callable returning a
    fresh ``Meshcat`` per phase (recordings). ``lookalikes``: that many look-alikes per
    built-in object join the new scene (:func:`lookalike_scene`); ``recognise_changes``:
    changes of the recognise phase's config (:meth:`OacConfig.with_` keywords, e.g.
    ``recogniser__fusion="shape"`` or ``recognise__grasp_choice="record"`` for the ablations)."""
    from oac_drake.oac.episode import run_episode

    res = LifecycleResult()
    kb = knowledge
    say = progress or (lambda m: None)
    if kb is None or len(kb) == 0:
        say("life cycle, phase 1: explore the table (birth after birth)")
        t0 = time.perf_counter()
        run = run_episode(scenario, explore_config(max_objects), t_max=t_max_explore,
                          progress=progress, knowledge=kb,
                          meshcat=meshcat_factory() if meshcat_factory else None)
        res.phases["explore"] = PhaseRun("explore", run, scenario, time.perf_counter() - t0)
        kb = run.oac.knowledge(run.context)
    res.knowledge = kb
    res.identities, res.reference_poses = _identities(res.phases.get("explore"), kb)
    if "explore" not in res.phases:
        res.identities = dict(identities or {})
        res.reference_poses = {k: np.asarray(v, float) for k, v in
                               (reference_poses or {}).items()}
    if scene_as_given:
        scene = replace(scenario, recognise=scenario.recognise or RecognisePart())
    else:
        scene = (lookalike_scene(scenario, recognise_seed, lookalikes) if lookalikes
                 else recognise_scene(scenario, recognise_seed))
    goal = scene.recognise.goal
    say(f"life cycle, phase 2: recognise, localise, plan ({goal}) in a new scene")
    t0 = time.perf_counter()
    run = run_episode(scene, recognise_config(goal, **(recognise_changes or {})),
                      t_max=t_max_recognise, progress=progress,
                      knowledge=kb, meshcat=meshcat_factory() if meshcat_factory else None)
    res.phases["recognise"] = PhaseRun("recognise", run, scene, time.perf_counter() - t0)
    res.knowledge = run.oac.knowledge(run.context)
    s = run.oac.episode(run.context)
    res.plan = [str(x) for x in s.plan_steps]
    res.plans, res.checks = list(s.plans), list(s.checks)
    from oac_drake.cognition import pddl

    res.domain, res.problem = pddl.TASK_DOMAIN, s.problem
    if baseline:
        say("life cycle, baseline: the grasp reflex from scratch on the same new scene, aimed "
            "at each localised object's region")
        t0 = time.perf_counter()
        res.baseline = _reflex_baseline(scene, s, res.identities)
        res.phases["reflex"] = PhaseRun("reflex", None, scene, time.perf_counter() - t0)
    res.metrics = evaluate_lifecycle(res, len(scenario.objects))
    return res


def _reflex_baseline(scene, episode, identities) -> list[dict]:
    """The grasp reflex from scratch (no memory) on the new scene, once per object the robot
    localised, its EGAs restricted to that object's perceived region (the hypothesis's points'
    horizontal extent + 2 cm): the same "pick this object" task as the re-grasp, without what
    was learned. Its first attempt is scored by :func:`attempt_lifted`, the re-grasp's rule."""
    from oac_drake.oac.episode import run_episode

    best = {}
    for r in episode.recognitions:
        if r.object_id is not None:
            sc = r.scores.get(r.object_id, 0.0)
            if r.object_id not in best or sc > best[r.object_id][1]:
                best[r.object_id] = (r.hypothesis, sc)
    posed = {oid for oid, _, _ in episode.poses}
    rows = []
    for oid, (h, _) in sorted(best.items()):
        if oid not in posed:
            continue
        pts = episode.hypotheses[h].points
        lo, hi = pts.min(axis=0) - 0.02, pts.max(axis=0) + 0.02
        cfg = OacConfig(proposal=ProposalParams(
            roi_lo=(float(lo[0]), float(lo[1]), -0.005), roi_hi=(float(hi[0]), float(hi[1]),
                                                                  0.30))).with_(
            explore__until="grasped", explore__max_attempts=3)
        run = run_episode(scene, cfg, t_max=240.0, evaluate=False)
        atts = run.result.attempts
        lifted = bool(atts) and attempt_lifted(run.oac.logger(), atts[0], identities.get(oid))
        rows.append(dict(object_id=oid, true_object=identities.get(oid),
                         attempts=len(atts), first_attempt_success=lifted,
                         first_attempt_lifted=lifted, outcome=run.result.outcome))
    return rows
