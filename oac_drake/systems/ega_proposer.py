"""``EgaProposer``: 3D primitives → ranked, reduced EGAs (paper E §3; thin wrapper over
:func:`oac_drake.grasping.ega.propose_egas`).

Ports:
    input ``primitives_3d_W`` (abstract :class:`~oac_drake.perception.types.Primitives3D`)
    output ``egas_W`` (abstract :class:`~oac_drake.grasping.ega.Egas`, in trial order)
    output ``reduction_table`` (abstract list of dicts, the Table 1 rows)
    output ``proposal`` (abstract :class:`~oac_drake.grasping.ega.Proposal`: primitives, pairs,
        every EGA generated, the reduced ranked ones and the table)

The proposal is computed once per input value (a cache entry shared by the outputs), and only
when an output is evaluated: in the OAC diagram the supervisor pulls it when it observes.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from oac_drake.grasping.ega import Egas, Proposal, ProposalParams, ReductionTable, propose_egas
from oac_drake.perception.types import Primitives3D, StereoCalibration


class EgaProposer(LeafSystem):
    """Generates EGA1–EGA4 from co-planar pairs and applies the reductions of Table 1.

    Args:
        stereo: calibration (collinearity and co-colority use the 2D projections).
        params: :class:`~oac_drake.grasping.ega.ProposalParams`.
        reachable, self_collision_free: optional callables ``(X_WG, δ) -> bool``.
        max_ik_checks: IK budget (best ranked EGAs only).
    """

    def __init__(self, stereo: StereoCalibration, params: ProposalParams = ProposalParams(),
                 reachable=None, self_collision_free=None, max_ik_checks: int | None = None):
        super().__init__()
        self._stereo = stereo
        self._params = params
        self._reach = reachable
        self._self = self_collision_free
        self._budget = max_ik_checks
        self._in = self.DeclareAbstractInputPort("primitives_3d_W",
                                                 AbstractValue.Make(Primitives3D.empty()))
        cache = self.DeclareCacheEntry(
            "proposal", ValueProducer(allocate=lambda: AbstractValue.Make(_Holder()),
                                      calc=self._calc_proposal),
            {self.input_port_ticket(self._in.get_index())})
        self._cache = cache
        self.DeclareAbstractOutputPort("egas_W", lambda: AbstractValue.Make(Egas.empty()),
                                       self._calc_egas, {cache.ticket()})
        self.DeclareAbstractOutputPort("reduction_table", lambda: AbstractValue.Make([]),
                                       self._calc_table, {cache.ticket()})
        self.DeclareAbstractOutputPort(
            "proposal", lambda: AbstractValue.Make(Proposal(
                Primitives3D.empty(), np.zeros((0, 2), int), Egas.empty(), Egas.empty(),
                ReductionTable(), np.zeros(0, int))),
            lambda c, o: o.set_value(self._proposal(c)), {cache.ticket()})

    def _calc_proposal(self, context, holder):
        P = self._in.Eval(context)
        prop = propose_egas(P, [self._stereo.left, self._stereo.right], self._params,
                            self._reach, self._self, self._budget)
        holder.set_value(_Holder(prop))

    def _proposal(self, context):
        return self._cache.Eval(context).proposal

    def _calc_egas(self, context, output):
        output.set_value(self._proposal(context).reduced)

    def _calc_table(self, context, output):
        output.set_value(self._proposal(context).table.as_dicts())


class _Holder:
    def __init__(self, proposal=None):
        self.proposal = proposal
