"""EgaProposer and GraspSuccessMonitor LeafSystems: fix the input ports, evaluate the outputs."""

import numpy as np

from oac_drake.grasping.ega import Egas, ProposalParams
from oac_drake.perception.synthetic import stereo_head
from oac_drake.perception.types import Primitives3D
from oac_drake.systems.ega_proposer import EgaProposer
from oac_drake.systems.grasp_success_monitor import GraspSuccessMonitor


def top_face_edges(h=0.05, a=0.05, step=0.008):
    pts, dirs = [], []
    for s in np.arange(-a / 2 + step / 2, a / 2, step):
        for y in (-a / 2, a / 2):
            pts.append([s, y, h]); dirs.append([1, 0, 0])
        for x in (-a / 2, a / 2):
            pts.append([x, s, h]); dirs.append([0, 1, 0])
    n = len(pts)
    col = np.tile([[0.8, 0.2, 0.1]] * 3, (n, 1, 1))   # one colour: every pair is co-colour
    return Primitives3D(np.array(pts), np.array(dirs), np.full(n, np.pi / 2), col, np.ones(n),
                        np.full(n, step))


def test_ega_proposer_outputs_reduced_egas_and_table():
    stereo = stereo_head()
    sys_ = EgaProposer(stereo, ProposalParams())
    ctx = sys_.CreateDefaultContext()
    sys_.get_input_port(0).FixValue(ctx, top_face_edges())
    egas = sys_.GetOutputPort("egas_W").Eval(ctx)
    table = sys_.GetOutputPort("reduction_table").Eval(ctx)
    assert isinstance(egas, Egas) and len(egas) > 0
    assert table[-1]["remaining"] == len(egas)
    assert all(r["remaining"] <= r["initial"] for r in table)
    # the top face of a 5 cm block gives top-down wide grasps closing across 5 cm, tried first
    assert egas.ega_type[0] == 4
    np.testing.assert_allclose(egas.approach[0], [0, 0, -1], atol=1e-6)
    assert 0.054 <= egas.opening[0] <= 0.070
    # empty input → empty output, no crash
    sys_.get_input_port(0).FixValue(ctx, Primitives3D.empty())
    assert len(sys_.GetOutputPort("egas_W").Eval(ctx)) == 0


def test_grasp_success_monitor_on_traces():
    mon = GraspSuccessMonitor()
    ctx = mon.CreateDefaultContext()
    out = mon.GetOutputPort("grasp_outcome")
    mon.GetInputPort("ega_type").FixValue(ctx, [0.0])
    mon.GetInputPort("gripper.width_measured").FixValue(ctx, [0.07])
    assert out.Eval(ctx).reason == "not monitoring"

    def feed(t, trace):
        mon.GetInputPort("ega_type").FixValue(ctx, [0.0])
        mon.ExecuteForcedEvents(ctx)            # clears
        mon.GetInputPort("ega_type").FixValue(ctx, [float(t)])
        for w in trace:
            mon.GetInputPort("gripper.width_measured").FixValue(ctx, [w])
            mon.ExecuteForcedEvents(ctx)
        return out.Eval(ctx)

    o = feed(4, list(np.linspace(0.065, 0.05, 10)) + [0.05] * 6)
    assert o.success and o.ega_type == 4
    assert len(mon.trace(ctx)) == 16
    o = feed(4, list(np.linspace(0.065, 0.0, 10)) + [0.0] * 6)
    assert not o.success and "closed" in o.reason
    o = feed(2, list(np.linspace(0.0, 0.07, 10)) + [0.07] * 6)
    assert not o.success and "open" in o.reason
    o = feed(1, list(np.linspace(0.03, 0.06, 10)) + [0.06] * 6)
    assert not o.success and "too wide" in o.reason
