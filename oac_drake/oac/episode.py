"""Run an OAC diagram to a terminal mode, then read and evaluate what happened.

:func:`simulate_episode` is the whole episode: one ``Simulator.AdvanceTo(t_max)`` with a monitor
that stops at a terminal mode of the task sequencer (``born``, ``failed``, ``grasped``,
``explored``, ``done``). Time advances nowhere else. :func:`episode_result` turns the task
sequencer's episode record and the accumulator's final state into an :class:`EpisodeResult` (what the figures and the JSON are made from);
:func:`evaluate_birth` measures a born model against ground truth — evaluation only, after the
episode, never seen by the robot.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from oac_drake.errors import OacError, PhysicsDiverged
from oac_drake.systems.sequencing import TERMINAL


@dataclass
class EpisodeResult:
    """An episode as the robot lived it (no ground truth in here but ``grasped_object``,
    filled by :func:`evaluate_birth`)."""

    born: bool
    outcome: str
    mode: str
    observations: list = field(default_factory=list)
    attempts: list = field(default_factory=list)
    oac_records: list = field(default_factory=list)
    object_born: object = None               # ObjectBorn
    state: object = None                     # AccumulationState of the last object
    reports: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    accumulation_images: list = field(default_factory=list)
    log: list = field(default_factory=list)
    objects_born: int = 0
    false_successes: int = 0
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    timings: dict = field(default_factory=dict)
    grasped_object: str | None = None
    stage: str = ""                          # where it failed (a Stage value), if it did
    rounds: list = field(default_factory=list)

    @property
    def successful_ega_type(self) -> int | None:
        return None if self.object_born is None else self.object_born.ega_type

    @property
    def realtime_factor(self) -> float | None:
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else None


def diverged_bodies(plant, plant_context) -> list[str]:
    """The model instances of ``plant`` whose positions or velocities are not finite (empty:
    the state is finite)."""
    from pydrake.multibody.tree import ModelInstanceIndex

    out = []
    for i in range(plant.num_model_instances()):
        m = ModelInstanceIndex(i)
        if plant.num_positions(m) + plant.num_velocities(m) == 0:
            continue
        if not (np.all(np.isfinite(plant.GetPositions(plant_context, m)))
                and np.all(np.isfinite(plant.GetVelocities(plant_context, m)))):
            out.append(plant.GetModelInstanceName(m))
    return out


def physics_monitor(oac):
    """A simulator monitor that fails the simulation as soon as the station plant's state is
    not finite, naming the bodies: :func:`simulate_episode` turns that into
    :class:`~oac_drake.errors.PhysicsDiverged`. Without it the next system that copies the
    state into a plant of its own (the X_WG forward kinematics, the gravity feed-forward)
    stops the whole process in a Drake assertion (``SetPositions(): AllFinite(q)``), which
    Python cannot catch. Checked after every step (the monitor runs before the next step's
    updates read the state)."""
    plant = oac.station.GetSubsystemByName("plant")

    def monitor(root_context):
        ctx = plant.GetMyContextFromRoot(root_context)
        if np.all(np.isfinite(plant.GetPositionsAndVelocities(ctx))):
            return EventStatus.Succeeded()
        names = diverged_bodies(plant, ctx)
        return EventStatus.Failed(oac.diagram, f"{DIVERGED}: the state of "
                                  f"{', '.join(names) or 'the plant'} is not finite at "
                                  f"t = {root_context.get_time():.3f} s")

    return monitor


#: how a :func:`physics_monitor` failure message starts
DIVERGED = "the physics diverged"


def terminal_monitor(oac):
    """A simulator monitor that stops at a terminal mode of the task sequencer, and fails the
    simulation when the physics diverged (:func:`physics_monitor`)."""
    port = oac.diagram.GetOutputPort("mode")
    physics = physics_monitor(oac)

    def monitor(root_context):
        status = physics(root_context)
        if status.severity() == EventStatus.Severity.kFailed:
            return status
        mode = port.Eval(root_context)
        if mode in TERMINAL:
            return EventStatus.ReachedTermination(oac.diagram, f"task sequencer reached '{mode}'")
        return EventStatus.Succeeded()

    return monitor


def simulate_episode(oac, t_max: float = 240.0, *, simulator: Simulator | None = None,
                     record: bool = False, progress=None) -> tuple[Simulator, EpisodeResult]:
    """Simulate ``oac`` (an :class:`~oac_drake.oac.diagram.OacDiagram`) until the task sequencer
    reaches a terminal mode or ``t_max``; returns the simulator and the episode's result.
    ``record``: record the Meshcat animation (publish it with :func:`save_meshcat_html`).
    ``progress``: an :class:`oac_drake.progress.EpisodeProgress` showing a progress line."""
    sim = simulator or Simulator(oac.diagram)
    if record:
        vis = oac.visualizer()
        if vis is None:
            raise OacError("simulate_episode(record=True) needs an OAC diagram built with meshcat")
        vis.StartRecording(False)
    mon = terminal_monitor(oac)
    sim.set_monitor(mon if progress is None else progress.monitor(oac, t_max, mon))
    t0 = time.perf_counter()
    try:
        sim.Initialize()
        sim.AdvanceTo(float(t_max))
    except RuntimeError as e:
        if DIVERGED not in str(e):
            raise
        if progress is not None:
            progress.close()
        sim.clear_monitor()
        msg = str(e)[str(e).index(DIVERGED):].rstrip(".\"\n ")
        raise PhysicsDiverged(f"{oac.scenario.source}: {msg}; try a shorter "
                              "time_step or check the objects' placement") from None
    wall = time.perf_counter() - t0
    if progress is not None:
        progress.close()
    sim.clear_monitor()
    res = episode_result(oac, sim.get_context())
    res.wall_seconds = wall
    if res.mode not in TERMINAL:
        res.outcome = (res.outcome or "") + f" (stopped at t_max = {t_max:.0f} s in mode " \
                                            f"'{res.mode}')"
    return sim, res


def save_meshcat_html(oac, path) -> str:
    """Publish the recording (if one runs) and write Meshcat's self-contained HTML page."""
    from pathlib import Path

    vis = oac.visualizer()
    if vis is None:
        raise OacError("no Meshcat: build the OAC diagram with meshcat=Meshcat()")
    vis.StopRecording()
    vis.PublishRecording()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(oac.meshcat.StaticHtml())
    return str(p)


def episode_result(oac, root_context) -> EpisodeResult:
    """The :class:`EpisodeResult` of the diagram's current state."""
    ep = oac.episode(root_context)
    mode = oac.mode(root_context)
    acc = oac.accumulator_state(root_context)
    reports = list(oac.accumulator_reports(root_context))
    accumulated = bool(ep.frames)
    res = EpisodeResult(
        born=mode == "born", outcome=ep.outcome, mode=mode,
        observations=list(ep.observations), attempts=list(ep.attempts),
        oac_records=list(ep.oac_records), object_born=ep.object_born,
        state=acc if accumulated else None, reports=reports if accumulated else [],
        frames=list(ep.frames), accumulation_images=list(ep.images), log=list(ep.log),
        objects_born=ep.objects_born, false_successes=ep.false_successes,
        sim_seconds=float(root_context.get_time()), stage=ep.stage, rounds=list(ep.rounds))
    if ep.frames:
        res.timings["jaw_offset"] = float(ep.frames[-1].jaw_offset)
    res.timings["proposal_s"] = float(sum(o.seconds for o in ep.observations))
    return res


def evaluate_birth(oac, root_context, res: EpisodeResult, correct_distance: float = 0.005
                   ) -> dict:
    """Ground-truth figures of a born object (evaluation only; the robot never sees them).

    The grasped object is the one nearest the grasp centre at the last accumulation frame (from
    the evaluation logger, else now); its true surface is expressed in O (G at that frame: no
    assumption that it did not slip before, nor that it stayed in the hand after). Returns the
    within-5 mm fraction, the foreign fraction (> 1 cm: gripper/background left), coverage and
    α, β, γ (:mod:`oac_drake.accumulation.evaluation`)."""
    from oac_drake.accumulation.evaluation import (SurfaceDistance, estimate_rates,
                                                   surface_coverage, within_fraction)

    out = dict(model_within_5mm_fraction=None, foreign_fraction=None, coverage=None,
               alpha=None, beta=None, gamma=None)
    if res.object_born is None or not res.frames:
        return out
    gt = oac.ground_truth()
    log = oac.logger()
    if log is not None and log.times:
        # where hand and object were at the last accumulation frame (the object may have
        # slipped out of the hand after it: the frame is what the model describes)
        t = res.frames[-1].time
        X_WG = log.X_WG[log.index_at(t)]
        poses = log.poses_at(t)
        d = {n: float(np.linalg.norm(P[:3, 3] - X_WG[:3, 3])) for n, P in poses.items()}
        name = min(d, key=d.get) if d and min(d.values()) <= 0.25 else None
        X_WO = poses.get(name)
    else:
        X_WG = oac.diagram.GetOutputPort("X_WG").Eval(root_context).GetAsMatrix4()
        name = gt.nearest_object(root_context, X_WG[:3, 3], max_distance=0.25)
        X_WO = None if name is None else gt.X_WO(root_context, name)
    if name is None:
        return out
    res.grasped_object = name
    mesh_O = gt.object_mesh_O(name)
    mesh_O.apply_transform(np.linalg.inv(X_WG) @ X_WO)
    dist = SurfaceDistance(mesh_O)
    model = res.object_born.model
    jaw = res.timings.get("jaw_offset", 0.0)
    out["model_within_5mm_fraction"] = within_fraction(model.X, dist, 0.005)
    out["model_within_2mm_fraction"] = within_fraction(model.X, dist, 0.002)
    out["foreign_fraction"] = float(np.mean(dist(model.X) > 0.01)) if len(model) else None
    out["coverage"] = surface_coverage(mesh_O, model.X, 0.01,
                                       opening=res.object_born.grasp_width, jaw_offset=jaw)
    if res.state is not None:        # the paper's rule alone (confidence fixed and >= 0.5)
        pm = res.state.model(min_observations=1)
        out["paper_rule_model_num_primitives"] = len(pm)
        out["paper_rule_within_5mm_fraction"] = within_fraction(pm.X, dist, 0.005)
        out["paper_rule_coverage"] = surface_coverage(
            mesh_O, pm.X, 0.01, opening=res.object_born.grasp_width, jaw_offset=jaw)
    try:
        r = estimate_rates(res.reports, dist, correct_distance)
        out.update(alpha=r.alpha, beta=r.beta, gamma=r.gamma, rate_counts=dict(
            entered=r.num_entered, tests_correct=r.num_tests_correct,
            tests_erroneous=r.num_tests_erroneous))
    except OacError:
        pass
    out["grasped_object"] = name
    return out


def lifted_object(oac, root_context, z0: dict, min_rise: float = 0.05) -> tuple[str | None, bool]:
    """Ground truth (evaluation only): the object between the jaws (its surface within 3 cm of
    the grasp centre) and whether it rose at least ``min_rise`` above its height in ``z0``
    (name → initial z)."""
    gt = oac.ground_truth()
    X = oac.diagram.GetOutputPort("X_WG").Eval(root_context).GetAsMatrix4()[:3, 3]
    name = gt.object_in_hand(root_context, X)
    if name is None:
        return None, False
    return name, bool(gt.X_WO(root_context, name)[2, 3] - z0[name] > min_rise)


def birth_summary(res: EpisodeResult, evaluation: dict | None = None) -> dict:
    """The JSON figures of an episode (keys of ``birth.json``)."""
    ob = res.object_born
    out = dict(
        born=bool(res.born), outcome=res.outcome, mode=res.mode,
        attempts=[a.as_dict() for a in res.attempts],
        num_attempts=len(res.attempts),
        num_observations=len(res.observations),
        false_successes=int(res.false_successes),
        successful_ega_type=None if ob is None or not res.born else int(ob.ega_type),
        reduction_table=res.observations[0].table.as_dicts() if res.observations else [],
        reduction_tables=[o.table.as_dicts() for o in res.observations],
        egas_by_type=[{f"EGA{t}": c for t, c in o.egas.counts_by_type().items()}
                      for o in res.observations],
        model_num_primitives=0 if ob is None else len(ob.model),
        frames_used=0 if ob is None else ob.frames_used,
        stop_reason=None if ob is None else ob.stop_reason,
        stage=res.stage,
        object_born=None if ob is None else ob.as_dict(),
        oac_records=[r.as_dict() for r in res.oac_records],
        sim_seconds=round(res.sim_seconds, 3),
        wall_seconds=round(res.wall_seconds, 3),
        realtime_factor=None if res.realtime_factor is None else round(res.realtime_factor, 3),
        timings={k: round(v, 3) for k, v in res.timings.items()},
        log=[dict(t=t, message=m) for t, m in res.log],
    )
    ev = dict(model_within_5mm_fraction=None, coverage=None, alpha=None, beta=None, gamma=None)
    if evaluation:
        ev.update(evaluation)
    out.update(ev)
    return out


@dataclass
class EpisodeRun:
    """Everything of one simulated episode: the diagram, its simulator, the robot's result and
    the ground-truth evaluation (a dict; empty if not evaluated)."""

    oac: object
    simulator: Simulator
    result: EpisodeResult
    evaluation: dict

    @property
    def context(self):
        return self.simulator.get_context()


def run_episode(scenario, config=None, *, meshcat=None, t_max: float = 240.0,
                progress=None, evaluate: bool = True, grasp_candidates=None,
                knowledge=None) -> EpisodeRun:
    """Build the OAC diagram of ``scenario`` (with the evaluation logger; ``knowledge``: the
    object memory's initial knowledge base), simulate it to a terminal mode and evaluate it
    against ground truth (``evaluate``): the ``touched`` objects of every attempt and, when an
    object was born, :func:`evaluate_birth`."""
    from oac_drake.oac.diagram import build_oac_diagram

    oac = build_oac_diagram(scenario, config=config, meshcat=meshcat, progress=progress,
                            evaluation_logger=True, grasp_candidates=grasp_candidates,
                            knowledge=knowledge)
    sim, res = simulate_episode(oac, t_max, record=meshcat is not None,
                                progress=progress if hasattr(progress, "monitor") else None)
    ev = {}
    if evaluate:
        log = oac.logger()
        res.attempts = [_with_touched(a, log.moved_between(a.t_start, a.t_end))
                        for a in res.attempts]
        ev = evaluate_birth(oac, sim.get_context(), res)
    return EpisodeRun(oac, sim, res, ev)


def _with_touched(att, touched):
    from dataclasses import replace

    return replace(att, touched=list(touched))
