"""Test support: build a station, let it settle, or drive it with scripted trajectories."""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from oac_drake.station.builder import build_station
from oac_drake.station.ground_truth import GroundTruth, StationLogger


@dataclass
class Run:
    diagram: object
    station: object
    info: object
    simulator: Simulator
    gt: GroundTruth
    logger: StationLogger | None = None

    @property
    def context(self):
        return self.simulator.get_context()

    def port(self, name):
        """Evaluate a station output port at the current state."""
        return self.station.GetOutputPort(name).Eval(
            self.station.GetMyContextFromRoot(self.context))

    def X_WO(self, name):
        return self.gt.X_WO(self.context, name)


def settled(scenario, t: float = 0.3, cameras: bool = True, **kw) -> Run:
    """The station alone (unconnected inputs: arm at home, gripper open), simulated ``t`` s."""
    station, info = build_station(scenario, cameras=cameras, **kw)
    sim = Simulator(station)
    sim.AdvanceTo(t)
    return Run(station, station, info, sim, GroundTruth(station, scenario))


def driven(scenario, arm, width, t_end=None, cameras: bool = False) -> Run:
    """The station with its arm and gripper inputs fed by ``TrajectorySource`` systems from the
    trajectories ``arm`` (q) and ``width``, plus a ground-truth logger; simulated to ``t_end``
    (default: the end of ``arm`` + 0.5 s)."""
    b = DiagramBuilder()
    station, info = build_station(scenario, cameras=cameras)
    b.AddNamedSystem("station", station)
    a = b.AddSystem(TrajectorySource(arm, output_derivative_order=1))
    w = b.AddSystem(TrajectorySource(width))
    b.Connect(a.get_output_port(), station.GetInputPort("arm.desired_state"))
    b.Connect(w.get_output_port(), station.GetInputPort("gripper.width_command"))
    gt = GroundTruth(station, scenario)
    log = b.AddSystem(StationLogger(gt))
    for n in ("body_poses", "X_WG", "gripper.width_measured"):
        b.Connect(station.GetOutputPort(n), log.GetInputPort(n))
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(arm.end_time() + 0.5 if t_end is None else t_end)
    return Run(d, station, info, sim, gt, log)
