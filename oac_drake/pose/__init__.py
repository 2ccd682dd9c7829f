"""Paper A: SE(3) kernel densities, feature hierarchy, nonparametric belief propagation (no pydrake).

Main entry points: :class:`~oac_drake.pose.model.HierarchicalModel` (``fit`` / ``estimate_pose``
→ :class:`~oac_drake.pose.model.PoseEstimate`), :class:`~oac_drake.pose.density.SE3Density`, the
§V scenes in :mod:`oac_drake.pose.synthetic`, the FPFH+RANSAC+ICP baseline in
:mod:`oac_drake.pose.baseline`. See ``docs/pose.md``.
"""

from oac_drake.pose.density import SE3Density, sample_product
from oac_drake.pose.model import HierarchicalModel, PoseEstimate

__all__ = ["HierarchicalModel", "PoseEstimate", "SE3Density", "sample_product"]
