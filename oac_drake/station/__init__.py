"""The simulated station: builder (:func:`build_station`), robot-only IK (:class:`RobotIk`),
motion planning as pure functions (:mod:`.planning`), the table model (:mod:`.models`) and,
for evaluation only, ground truth (:mod:`.ground_truth`)."""

from oac_drake.station.builder import StationInfo, build_station
from oac_drake.station.ik import RobotIk

__all__ = ["StationInfo", "build_station", "RobotIk"]
