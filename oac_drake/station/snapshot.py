"""A snapshot of a scenario's station at rest: the sensor images and (for evaluation) ground
truth, for commands and notebooks that run perception on one scene (``oac-drake primitives``,
MVBB on the RGBD cloud). It is a simulation of its own: build the station, let the objects
settle for ``settle`` s with the arm at home, read the cameras."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oac_drake.perception.types import CameraCalibration, StereoCalibration
from oac_drake.scenario import Scenario


@dataclass
class StationSnapshot:
    """Images of the station at rest, its calibration, and the simulator it came from."""

    left_rgb: np.ndarray           # (H, W, 3) uint8
    right_rgb: np.ndarray
    rgbd_rgb: np.ndarray
    depth: np.ndarray              # (H, W) float32 m, inf where nothing
    cloud_xyz_W: np.ndarray        # (N, 3) finite points of the RGBD camera
    cloud_rgb: np.ndarray          # (N, 3) uint8
    stereo: StereoCalibration
    rgbd: CameraCalibration
    station: object                # the station Diagram
    context: object                # its root context at the snapshot
    scenario: Scenario
    info: object = None            # its StationInfo (calibration, robot-only IK, home)

    def ground_truth(self):
        """Evaluation only: :class:`~oac_drake.station.ground_truth.GroundTruth`."""
        from oac_drake.station.ground_truth import GroundTruth

        return GroundTruth(self.station, self.scenario)


def station_snapshot(scenario: Scenario, settle: float = 0.3, meshcat=None) -> StationSnapshot:
    """Build the station of ``scenario``, simulate ``settle`` s (arm at home, gripper open: the
    station's unconnected inputs), and read every camera."""
    from pydrake.systems.analysis import Simulator

    from oac_drake.station.builder import build_station

    station, info = build_station(scenario, meshcat=meshcat, cameras=True)
    sim = Simulator(station)
    sim.AdvanceTo(float(settle))
    ctx = sim.get_context()
    img = lambda name: np.array(station.GetOutputPort(name).Eval(ctx).data[:, :, :3])
    depth = np.array(station.GetOutputPort("rgbd.depth_image").Eval(ctx).data[:, :, 0],
                     np.float32)
    pc = station.GetOutputPort("rgbd.point_cloud_W").Eval(ctx)
    xyz, rgb = pc.xyzs().T.copy(), pc.rgbs().T.copy()
    ok = np.all(np.isfinite(xyz), axis=1)
    return StationSnapshot(img("left.rgb_image"), img("right.rgb_image"), img("rgbd.rgb_image"),
                           depth, xyz[ok], rgb[ok], info.stereo, info.rgbd, station, ctx,
                           scenario, info)
