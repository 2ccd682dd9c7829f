"""The OAC diagram: its structure (every module a system of its own, connected through ports),
the whole diagram simulated to a terminal mode (the README's Python API), a user's own system
added to it, outcomes that do not depend on who evaluates which port when, and packaging."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

REPO = Path(__file__).resolve().parents[1]

#: (from, to): a connection the diagram must have, per task
LINKS = [("frame_grabber", "stereo_primitives"), ("stereo_primitives", "ega_proposer"),
         ("grasp_success_monitor", "grasp_executor"), ("grasp_executor", "grasp_success_monitor"),
         ("grasp_executor", "station"), ("task_sequencer", "grasp_executor"),
         ("grasp_executor", "task_sequencer"), ("birth_sequencer", "grasp_executor"),
         ("grasp_executor", "birth_sequencer"), ("grasp_success_monitor", "birth_sequencer"),
         ("accumulator", "birth_sequencer"), ("birth_sequencer", "accumulator"),
         ("accumulator", "mvbb_planner"), ("mvbb_planner", "object_memory"),
         ("task_sequencer", "object_memory"), ("object_memory", "task_sequencer"),
         ("scene_segmenter", "recogniser"), ("recogniser", "attention"),
         ("attention", "pose_estimator"), ("attention", "gaze_controller"),
         ("attention", "gng_memory"), ("gaze_controller", "recogniser"),
         ("gng_memory", "recogniser"), ("pose_estimator", "recogniser"),
         ("object_memory", "gng_memory"), ("object_memory", "gaze_controller")]
EXPLORE = [("ega_proposer", "task_sequencer"), ("task_sequencer", "ega_proposer"),
           ("task_sequencer", "birth_sequencer"), ("birth_sequencer", "task_sequencer")]
RECOGNISE = [("task_sequencer", "recogniser"), ("recogniser", "task_sequencer"),
             ("task_sequencer", "task_planner"), ("task_planner", "task_sequencer"),
             ("task_sequencer", "ega_proposer"), ("ega_proposer", "task_sequencer")]


def _connected(d, a, b) -> bool:
    ia, ib = d.GetSubsystemByName(a), d.GetSubsystemByName(b)
    return any(d.AreConnected(ia.get_output_port(i), ib.get_input_port(j))
               for i in range(ia.num_output_ports()) for j in range(ib.num_input_ports()))


@pytest.mark.parametrize("task", ["birth", "recognise"])
def test_the_diagram_holds_every_module_connected(task):
    """build_oac_diagram: one Diagram with the named subsystems (a system per job: no
    supervisor doing everything), the connections of the task, and the exported ports."""
    from oac_drake import build_oac_diagram, load_scenario
    from oac_drake.oac.config import OacConfig
    from oac_drake.oac.diagram import SUBSYSTEMS

    oac = build_oac_diagram(load_scenario("simple_plane"), config=OacConfig(task=task))
    d = oac.diagram
    names = {s.get_name() for s in d.GetSystems()}
    assert set(SUBSYSTEMS) <= names
    for a, b in LINKS + (RECOGNISE if task == "recognise" else EXPLORE):
        assert _connected(d, a, b), f"{a} -> {b} not connected"
    assert d.HasOutputPort("mode") and d.HasOutputPort("objects_born")
    assert d.num_input_ports() == 0


def test_systems_files_stay_small():
    """Every file in oac_drake/systems/ is at most 400 lines: one job per system."""
    for f in sorted((REPO / "oac_drake" / "systems").glob("*.py")):
        n = len(f.read_text().splitlines())
        assert n <= 400, f"{f.name}: {n} lines"


def test_user_script_births_the_plate():
    """The README's Python API, as a user types it: build, simulate to a terminal mode, read
    the exported ports — born, one object — and the model lies on the board (ground truth,
    evaluation only: ≥ 95 % of its primitives within 5 mm)."""
    from oac_drake import build_oac_diagram, load_scenario
    from oac_drake.oac.episode import evaluate_birth, simulate_episode

    oac = build_oac_diagram(load_scenario("simple_plane"))
    sim, res = simulate_episode(oac, 240.0)
    ctx = sim.get_context()
    assert oac.mode(ctx) == "born"
    assert oac.objects_born(ctx) == 1
    ev = evaluate_birth(oac, ctx, res)
    assert ev["grasped_object"] == "plate"
    assert len(res.object_born.model) >= 20 and ev["model_within_5mm_fraction"] >= 0.95


def test_a_user_adds_a_system_to_the_diagram():
    """add_oac_systems puts everything into the user's builder; the user's own system (here a
    logger of the jaw width) is wired to the station's ports and records during the episode."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import VectorLogSink

    from oac_drake.oac.config import OacConfig
    from oac_drake.oac.diagram import add_oac_systems
    from oac_drake.scenario import scenario_from_string

    b = DiagramBuilder()
    S = add_oac_systems(b, scenario_from_string("objects: []"), config=OacConfig().with_(
        explore__max_attempts=1, explore__max_observations=1))
    sink = b.AddSystem(VectorLogSink(1, publish_period=0.1))
    b.Connect(S.station.GetOutputPort("gripper.width_measured"), sink.get_input_port())
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(4.0)
    log = sink.FindLog(sim.get_context())
    assert log.num_samples() >= 39 and log.data()[0, -1] == pytest.approx(0.07, abs=0.002)
    seq = S.sequencer
    assert seq.GetOutputPort("mode").Eval(seq.GetMyContextFromRoot(sim.get_context())) == "failed"


def _episode_signature(oac, ctx) -> dict:
    ep = oac.episode(ctx)
    return dict(mode=oac.mode(ctx), outcome=ep.outcome,
                attempts=[(a.index, a.candidate, a.success, a.reason, round(a.t_judge, 6))
                          for a in ep.attempts],
                observations=[(o.index, round(o.time, 6), len(o.reduced)) for o in
                              ep.observations],
                X_WG=[np.asarray(o.reduced.X_WG).round(9).tolist() for o in ep.observations],
                frames=len(ep.frames))


def test_the_episode_does_not_depend_on_who_evaluates_which_port_when():
    """The same episode twice: once plain, once with every output port of every OAC system
    evaluated in a shuffled order at extra instants (a monitor probing the diagram, as a
    visualiser or a user's logger would). No system shares a mutable helper with another
    (each owns its IK, whose answers are pure functions of the question), so the episodes are
    identical — attempts, their timing, the EGAs' poses."""
    from oac_drake import build_oac_diagram
    from oac_drake.oac.config import OacConfig
    from oac_drake.oac.episode import simulate_episode, terminal_monitor
    from oac_drake.scenario import scenario_from_string

    text = ("seed: 3\nobjects:\n  - {name: block, model: block, position: [0.02, 0.03, 0.0], "
            "rpy_deg: [0, 0, 25]}\n")
    cfg = OacConfig().with_(explore__until="grasped", explore__verify_frames=2)
    plain = build_oac_diagram(scenario_from_string(text), config=cfg)
    sim, _ = simulate_episode(plain, 60.0)
    a = _episode_signature(plain, sim.get_context())

    probed = build_oac_diagram(scenario_from_string(text), config=cfg)
    rng = np.random.default_rng(0)
    skip = {"station", "grab_requests"}
    ports = [(s, i) for s in probed.diagram.GetSystems() if s.get_name() not in skip
             for i in range(s.num_output_ports())]
    stop = terminal_monitor(probed)
    calls = [0]

    def probe(root):
        calls[0] += 1
        if calls[0] % 37 == 0:
            for k in rng.permutation(len(ports)):
                s, i = ports[k]
                s.get_output_port(i).Eval(s.GetMyContextFromRoot(root))
        return stop(root)

    sim2 = Simulator(probed.diagram)
    sim2.set_monitor(probe)
    sim2.AdvanceTo(60.0)
    b = _episode_signature(probed, sim2.get_context())
    assert a["attempts"] and a == b


def test_wheel_carries_models_scenarios_and_benchmarks(tmp_path):
    """A built wheel holds the package data (models, scenarios, benchmarks), so a non-editable
    install works from any directory."""
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(tmp_path), str(REPO)], check=True)
    (whl,) = tmp_path.glob("oac_drake-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    for f in ("oac_drake/models/pg70/pg70.sdf", "oac_drake/models/arm/rx60_like.sdf",
              "oac_drake/models/station/table.sdf", "oac_drake/models/objects/mug_body.obj",
              "oac_drake/models/shapes/bunny_like.ply", "oac_drake/scenarios/default.yaml",
              "oac_drake/scenarios/simple_plane.yaml", "oac_drake/benchmarks/reflex.py"):
        assert f in names, f




_DIVERGE = """
import numpy as np
from pydrake.systems.analysis import Simulator
from oac_drake.errors import PhysicsDiverged
from oac_drake.oac.diagram import build_oac_diagram
from oac_drake.oac.episode import simulate_episode
from oac_drake.scenario import scenario_from_string

oac = build_oac_diagram(scenario_from_string(
    "objects:\\n  - {name: cube, model: block, position: [0.3, 0.0, 0.0]}", "<t>"))
sim = Simulator(oac.diagram)
plant = oac.station.GetSubsystemByName("plant")
pctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
i = plant.GetModelInstanceByName("cube")
x = pctx.get_mutable_discrete_state_vector()
# the cube's x position (floating base: quaternion then translation) made NaN directly in the
# state vector (SetPositions would refuse it)
idx = plant.get_body(plant.GetBodyIndices(i)[0]).floating_positions_start() + 4
x.SetAtIndex(idx, float("nan"))
try:
    simulate_episode(oac, t_max=2.0, simulator=sim)
except PhysicsDiverged as e:
    print("DIVERGED", e)
"""


def test_diverged_physics_is_a_clear_error_naming_the_body():
    """A plant state that becomes non-finite ends the episode with PhysicsDiverged naming the
    model instance, instead of Drake's uncatchable ``SetPositions(): AllFinite(q)`` abort in
    the first system that copies the state (the process would exit non-zero). Run in a child
    process so that the abort, if it comes back, fails this test rather than the test run."""
    p = subprocess.run([sys.executable, "-c", _DIVERGE], capture_output=True, text=True,
                       cwd=REPO, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "DIVERGED" in p.stdout and "the physics diverged" in p.stdout
    assert "cube" in p.stdout and "t = 0.000 s" in p.stdout, p.stdout
