"""``MvbbPlanner``: point cloud -> MVBB box tree and ranked box grasps (paper C; thin wrapper over
:func:`oac_drake.grasping.mvbb_pipeline.plan_box_grasps`).

Ports:
    input ``point_cloud_W`` (abstract ``pydrake.perception.PointCloud``, e.g. the station's
    ``rgbd.point_cloud_W``) — or, with ``source="primitives"``, input ``primitives_3d_W``
    (abstract :class:`~oac_drake.perception.types.Primitives3D`, e.g. accumulated primitives);
    or, with ``source="model"``, input ``object_model_O`` (a born object's primitives in its own
    frame O, the accumulator's output; no table crop) and the outputs are in O (``box_tree_O``,
    ``box_grasps_O``, ``best_grasp_X_OG``).
    output ``box_tree_W`` (abstract :class:`~oac_drake.grasping.fit_split.BoxTree`)
    output ``box_grasps_W`` (abstract :class:`~oac_drake.grasping.box_grasps.GraspHypotheses`,
    best first)
    output ``best_grasp_X_WG`` (abstract ``RigidTransform``; identity if no valid hypothesis)
    output ``best_grasp_opening`` (vector of size 1, m; 0 if no valid hypothesis)

With a ``meshcat``, a forced publish draws the leaf boxes (transparent) and the best grasps
(:func:`draw_box_tree`, :func:`draw_grasps`).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from oac_drake.errors import InputError
from oac_drake.grasping.box_grasps import GraspHypotheses
from oac_drake.grasping.fit_split import BoxTree
from oac_drake.grasping.mvbb_pipeline import MvbbParams, plan_box_grasps, prepare_cloud

_PALETTE = np.array([[0.90, 0.30, 0.20], [0.20, 0.60, 0.90], [0.30, 0.80, 0.30],
                     [0.95, 0.75, 0.10], [0.70, 0.35, 0.85], [0.10, 0.80, 0.75],
                     [0.95, 0.50, 0.70], [0.60, 0.60, 0.60]])


def _empty_tree() -> BoxTree:
    z = np.zeros((0,), np.int64)
    return BoxTree(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), z, z,
                   np.zeros((0, 2), np.int64), z, np.zeros(0), z)


def _empty_hyps() -> GraspHypotheses:
    z = np.zeros((0,), np.int64)
    f = np.zeros(0)
    return GraspHypotheses(np.zeros((0, 4, 4)), z, z, z, f, f, z, z, f, f, f, f)


class _Result:
    def __init__(self, tree=None, hyps=None, error=""):
        self.tree = _empty_tree() if tree is None else tree
        self.hyps = _empty_hyps() if hyps is None else hyps
        self.error = error


class MvbbPlanner(LeafSystem):
    """Fit-and-split MVBB decomposition and box grasp hypotheses of the input cloud.

    Args:
        params: :class:`~oac_drake.grasping.mvbb_pipeline.MvbbParams` (gain t, min points, table
            height, region of interest, voxel size, ...).
        source: ``"point_cloud"`` (Drake PointCloud input) or ``"primitives"`` (Primitives3D).
        meshcat: optional Meshcat; boxes and the ``num_draw`` best grasps are drawn on publish.
    """

    def __init__(self, params: MvbbParams = MvbbParams(), source: str = "point_cloud",
                 meshcat=None, num_draw: int = 3):
        super().__init__()
        self._params = params
        self._meshcat = meshcat
        self._num_draw = num_draw
        if source == "point_cloud":
            from pydrake.perception import PointCloud

            self._in = self.DeclareAbstractInputPort("point_cloud_W",
                                                     AbstractValue.Make(PointCloud(0)))
        elif source in ("primitives", "model"):
            from oac_drake.perception.types import Primitives3D

            self._in = self.DeclareAbstractInputPort(
                "primitives_3d_W" if source == "primitives" else "object_model_O",
                AbstractValue.Make(Primitives3D.empty("W" if source == "primitives" else "O")))
        else:
            raise InputError(f"source: expected 'point_cloud', 'primitives' or 'model', got "
                             f"{source!r}")
        F = "O" if source == "model" else "W"
        self._source = source
        self._cache = self.DeclareCacheEntry(
            "plan", ValueProducer(allocate=lambda: AbstractValue.Make(_Result()),
                                  calc=self._calc_plan),
            {self.input_port_ticket(self._in.get_index())})
        self.DeclareAbstractOutputPort(f"box_tree_{F}", lambda: AbstractValue.Make(_empty_tree()),
                                       self._calc_tree)
        self.DeclareAbstractOutputPort(f"box_grasps_{F}", lambda: AbstractValue.Make(_empty_hyps()),
                                       self._calc_hyps)
        from pydrake.math import RigidTransform

        self.DeclareAbstractOutputPort(f"best_grasp_X_{F}G", lambda: AbstractValue.Make(
            RigidTransform()), self._calc_best)
        self.DeclareVectorOutputPort("best_grasp_opening", 1, self._calc_best_opening)
        if meshcat is not None:
            self.DeclareForcedPublishEvent(self._publish)

    def _points(self, context) -> np.ndarray:
        v = self._in.Eval(context)
        if self._source == "point_cloud":
            return np.asarray(v.xyzs(), dtype=np.float64).T
        return np.asarray(v.X, dtype=np.float64)

    def _calc_plan(self, context, holder):
        pts = prepare_cloud(self._points(context), self._params)
        if len(pts) < max(4, self._params.min_points):
            holder.set_value(_Result(error=f"only {len(pts)} usable points"))
            return
        tree, hyps, _ = plan_box_grasps(pts, self._params, prepared=True)
        holder.set_value(_Result(tree, hyps))

    def plan(self, context) -> _Result:
        return self._cache.Eval(context)

    def _calc_tree(self, context, output):
        output.set_value(self.plan(context).tree)

    def _calc_hyps(self, context, output):
        output.set_value(self.plan(context).hyps)

    def _calc_best(self, context, output):
        from pydrake.math import RigidTransform

        h = self.plan(context).hyps
        ok = np.flatnonzero(h.valid)
        output.set_value(RigidTransform(h.X_WG[ok[0]]) if len(ok) else RigidTransform())

    def _calc_best_opening(self, context, output):
        h = self.plan(context).hyps
        ok = np.flatnonzero(h.valid)
        output.SetAtIndex(0, float(h.opening[ok[0]]) if len(ok) else 0.0)

    def _publish(self, context):
        r = self.plan(context)
        draw_box_tree(self._meshcat, r.tree)
        draw_grasps(self._meshcat, r.hyps, self._num_draw)


def draw_box_tree(meshcat, tree: BoxTree, path: str = "mvbb/boxes", alpha: float = 0.35) -> None:
    """Draw the leaf boxes of ``tree`` as transparent coloured boxes under ``path``."""
    from pydrake.geometry import Box, Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    meshcat.Delete(path)
    for k, i in enumerate(tree.leaves):
        c = _PALETTE[k % len(_PALETTE)]
        e = np.maximum(tree.extents[i], 1e-4)
        p = f"{path}/{k}"
        meshcat.SetObject(p, Box(*e), Rgba(c[0], c[1], c[2], alpha))
        meshcat.SetTransform(p, RigidTransform(RotationMatrix(tree.rotations[i]),
                                               tree.centers[i]))


def draw_grasps(meshcat, hyps: GraspHypotheses, num: int = 3, path: str = "mvbb/grasps") -> None:
    """Draw the ``num`` best valid hypotheses as PG 70 box outlines (housing + fingers)."""
    from pydrake.geometry import Box, Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    from oac_drake.gripper import gripper_boxes_G

    meshcat.Delete(path)
    idx = np.flatnonzero(hyps.valid)[:num]
    for r, i in enumerate(idx):
        X = hyps.X_WG[i]
        col = (0.1, 0.8, 0.1, 0.6) if r == 0 else (0.9, 0.6, 0.1, 0.35)
        for b in gripper_boxes_G(float(hyps.opening[i])):
            p = f"{path}/{r}/{b.name}"
            meshcat.SetObject(p, Box(*(2 * b.half_extents)), Rgba(*col))
            meshcat.SetTransform(p, RigidTransform(RotationMatrix(X[:3, :3]),
                                                   X[:3, :3] @ b.center_G + X[:3, 3]))
