"""``EgaProposer``: 3D primitives → ranked, reduced EGAs (paper E §3; thin wrapper over
:func:`oac_drake.grasping.ega.propose_egas`), and the same reductions for grasps from elsewhere.

Ports:
    input ``primitives_3d_W`` (abstract :class:`~oac_drake.perception.types.Primitives3D`)
    input ``relaxation`` (vector 1, optional; 0 when unconnected): how far the reductions are
        relaxed (:meth:`~oac_drake.grasping.ega.ProposalParams.relaxed`: 1 a wider region of
        interest, 2 also EGAs from every pair of a collinear group, no co-colority) — what a
        robot that found nothing to try does next.
    input ``rgbd.point_cloud_W`` (abstract ``pydrake.perception.PointCloud``, optional): the
        RGB-D camera's points, now; when connected, the EGAs whose gripper would sweep through
        a seen surface (:func:`~oac_drake.grasping.ega.seen_flags`; not in the paper) are tried
        after the others (``ProposalParams.seen["mode"]`` "rank", the default) or removed
        ("filter": the stage "collision free (seen surfaces)", after the table stage), and
        such pinches on solid edges add wide grasps fitted to the seen extent
        (:func:`~oac_drake.grasping.ega.fit_to_seen`, the row "fitted wide grasps (added)").
    input ``candidates_W`` (abstract :class:`~oac_drake.grasping.ega.Egas`, optional): grasps
        from elsewhere (e.g. transferred from the object memory by X_WG = X_WO · X_OG).
    output ``egas_W`` (abstract :class:`~oac_drake.grasping.ega.Egas`, in trial order)
    output ``reduction_table`` (abstract list of dicts, the Table 1 rows)
    output ``proposal`` (abstract :class:`~oac_drake.grasping.ega.Proposal`: primitives, pairs,
        every EGA generated, the reduced ranked ones and the table)
    output ``candidates_reduced`` (abstract :class:`~oac_drake.grasping.ega.Proposal` with no
        primitives or pairs): ``candidates_W`` through the same table-collision, reachability
        and self-collision stages, their order kept — one reachability filter for every grasp.

Each result is computed once per input value (a cache entry), and only when an output is
evaluated: in the OAC diagram the task sequencer pulls it when it observes. The proposer owns
its robot-only IK (:class:`~oac_drake.station.ik.RobotIk`, a pure function of its questions), so
evaluating its ports changes nothing another system computes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.perception import PointCloud
from pydrake.systems.framework import LeafSystem, ValueProducer

from oac_drake.grasping.ega import (Egas, Proposal, ProposalParams, ReductionTable, propose_egas,
                                    reduce_egas)
from oac_drake.perception.types import Primitives3D, StereoCalibration


def _empty_proposal() -> Proposal:
    return Proposal(Primitives3D.empty(), np.zeros((0, 2), int), Egas.empty(), Egas.empty(),
                    ReductionTable(), np.zeros(0, int))


class EgaProposer(LeafSystem):
    """Generates EGA1–EGA4 from co-planar pairs and applies the reductions of Table 1.

    Args:
        stereo: calibration (collinearity and co-colority use the 2D projections).
        params: :class:`~oac_drake.grasping.ega.ProposalParams`.
        q_home: the arm's home joints; with it the reachability and self-collision stages use
            an IK of the proposer's own (:class:`~oac_drake.station.planning.IkFeasibility`).
        pregrasp_distance, side_pregrasp_distance: the pre-grasps the reachability test
            checks (as the grasp executor moves).
        max_ik_checks: IK budget (best ranked EGAs only; doubled at relaxation ≥ 1).
        reachable, self_collision_free: instead of ``q_home``, callables ``(X_WG, δ) -> bool``.
    """

    def __init__(self, stereo: StereoCalibration, params: ProposalParams = ProposalParams(),
                 q_home=None, pregrasp_distance: float = 0.08,
                 side_pregrasp_distance: float = 0.04, max_ik_checks: int | None = None,
                 reachable=None, self_collision_free=None, ik_seed: int = 1):
        super().__init__()
        self._stereo = stereo
        self._params = params
        if q_home is not None and reachable is None:
            from oac_drake.station.ik import RobotIk
            from oac_drake.station.planning import IkFeasibility

            feas = IkFeasibility(RobotIk(seed=ik_seed), q_home, pregrasp_distance,
                                 side_pregrasp_distance)
            reachable, self_collision_free = feas.reachable, feas.self_collision_free
        self._reach = reachable
        self._self = self_collision_free
        self._budget = max_ik_checks
        self._in = self.DeclareAbstractInputPort("primitives_3d_W",
                                                 AbstractValue.Make(Primitives3D.empty()))
        self._relax = self.DeclareVectorInputPort("relaxation", 1)
        self._cand = self.DeclareAbstractInputPort("candidates_W",
                                                   AbstractValue.Make(Egas.empty()))
        self._cloud = self.DeclareAbstractInputPort("rgbd.point_cloud_W",
                                                    AbstractValue.Make(PointCloud(0)))
        self._seen_kwargs = dict(distance=pregrasp_distance, side_distance=side_pregrasp_distance)
        cache = self.DeclareCacheEntry(
            "proposal", ValueProducer(allocate=lambda: AbstractValue.Make(_Holder()),
                                      calc=self._calc_proposal),
            {self._in.ticket(), self._relax.ticket(), self._cloud.ticket()})
        cand = self.DeclareCacheEntry(
            "candidates", ValueProducer(allocate=lambda: AbstractValue.Make(_Holder()),
                                        calc=self._calc_candidates), {self._cand.ticket()})
        self._cache, self._cand_cache = cache, cand
        self.DeclareAbstractOutputPort("egas_W", lambda: AbstractValue.Make(Egas.empty()),
                                       lambda c, o: o.set_value(self._proposal(c).reduced),
                                       {cache.ticket()})
        self.DeclareAbstractOutputPort("reduction_table", lambda: AbstractValue.Make([]),
                                       lambda c, o: o.set_value(
                                           self._proposal(c).table.as_dicts()),
                                       {cache.ticket()})
        self.DeclareAbstractOutputPort("proposal", lambda: AbstractValue.Make(_empty_proposal()),
                                       lambda c, o: o.set_value(self._proposal(c)),
                                       {cache.ticket()})
        self.DeclareAbstractOutputPort(
            "candidates_reduced", lambda: AbstractValue.Make(_empty_proposal()),
            lambda c, o: o.set_value(self._cand_cache.Eval(c).proposal), {cand.ticket()})

    def params_at(self, level: int) -> ProposalParams:
        return self._params.relaxed(int(level))

    def _calc_proposal(self, context, holder):
        P = self._in.Eval(context)
        level = int(round(self._relax.Eval(context)[0])) if self._relax.HasValue(context) else 0
        budget = self._budget if self._budget is None or level == 0 else 2 * self._budget
        params = self.params_at(level)
        seen = None
        if self._cloud.HasValue(context):
            seen = seen_points(self._cloud.Eval(context))
            params = replace(params, seen={**self._seen_kwargs, **params.seen})
        prop = propose_egas(P, [self._stereo.left, self._stereo.right], params,
                            self._reach, self._self, budget, seen_points_W=seen)
        holder.set_value(_Holder(prop))

    def _calc_candidates(self, context, holder):
        egas = self._cand.Eval(context) if self._cand.HasValue(context) else Egas.empty()
        kept, table = reduce_egas(egas, table_kwargs=dict(self._params.table),
                                  reachable=self._reach, self_collision_free=self._self)
        t0 = ReductionTable()
        t0.add("candidates given", len(egas), len(egas))
        t0.rows += table.rows
        holder.set_value(_Holder(Proposal(Primitives3D.empty(), np.zeros((0, 2), int), egas,
                                          kept, t0, np.zeros(0, int))))

    def _proposal(self, context):
        return self._cache.Eval(context).proposal


def seen_points(cloud, voxel: float = 0.003) -> np.ndarray:
    """The finite points (N, 3) of a ``PointCloud``, thinned to one per ``voxel`` (m) cube."""
    thin = cloud.VoxelizedDownSample(voxel_size=voxel) if cloud.size() else cloud
    xyz = thin.xyzs().T
    return np.ascontiguousarray(xyz[np.all(np.isfinite(xyz), axis=1)], float)


class _Holder:
    def __init__(self, proposal=None):
        self.proposal = proposal
