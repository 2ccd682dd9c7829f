"""The exploring robot's pure decisions (cognition/exploration.py): trial order, why there is
nothing to try, the budget."""

import numpy as np

from oac_drake.cognition.exploration import (Budget, in_regions, near_tried, nothing_to_try,
                                             trial_order)
from oac_drake.grasping.ega import Egas, Proposal, ReductionTable
from oac_drake.perception.types import Primitives3D
from oac_drake.station.planning import grasp_pose_top_down


def _poses(xs, axis=(1, 0, 0)):
    return np.array([grasp_pose_top_down([x, 0.0, 0.05], axis) for x in xs])


def test_tried_grasps_go_last_and_given_up_regions_are_left_out():
    """A candidate within 1 cm / 20° of a failed attempt is tried after the fresh ones (the
    jaws' closing sign does not matter); one inside a given-up region is not tried at all."""
    X = _poses([0.0, 0.03, 0.10, 0.20])
    tried = [_poses([0.005], (-1, 0, 0))[0]]            # the same grasp, jaws flipped
    assert near_tried(X, tried).tolist() == [True, False, False, False]
    order, last = trial_order(X, tried, regions=[(0.21, 0.0)])
    assert order.tolist() == [1, 2, 0] and last == 1
    turned = _poses([0.0], (0, 1, 0))                   # same place, closing across: fresh
    assert not near_tried(turned, tried)[0]
    assert in_regions(np.array([[0.0, 0.05, 0.0], [0.0, 0.07, 0.0]]), [(0.0, 0.0)]).tolist() \
        == [True, False]
    assert trial_order(np.zeros((0, 4, 4)), tried, [(0.0, 0.0)])[0].tolist() == []


def test_egas_on_a_parked_born_object_are_not_tried():
    """A born object parked at a spot is known: EGAs within 8 cm of the spot are left out of
    the trial order (the relaxed region of interest reaches the parking area, and on the
    default table the can was born three times before this rule), those farther are kept."""
    X = _poses([0.0, 0.25, 0.30, 0.40])
    order, _ = trial_order(X, [], regions=(), parked=[(0.34, 0.0)])
    assert order.tolist() == [0, 1]
    assert trial_order(X, [], regions=())[0].tolist() == [0, 1, 2, 3]


def test_nothing_to_try_names_the_stage_and_the_reduction():
    empty = Proposal(Primitives3D.empty(), np.zeros((0, 2), int), Egas.empty(), Egas.empty(),
                     ReductionTable(), np.zeros(0, int))
    assert nothing_to_try(empty, 0)[0].value == "no primitives"
    P = Primitives3D(np.zeros((2, 3)), np.tile([1.0, 0, 0], (2, 1)), np.zeros(2),
                     np.zeros((2, 3, 3)), np.ones(2), np.ones(2), "W")
    t = ReductionTable()
    t.add("collinear groups (one per group)", 10, 4)
    t.add("to reachable configurations", 4, 0)
    prop = Proposal(P, np.array([[0, 1]]), Egas.empty(), Egas.empty(), t, np.zeros(0, int))
    stage, detail = nothing_to_try(prop, 0)
    assert stage.value == "no EGA after the reductions"
    assert "to reachable configurations removed the last ones" in detail


def test_budget():
    b = Budget(attempts=3, looks=2, seconds=100.0)
    assert b.used_up(2, 1, 50.0) is None
    assert b.used_up(3, 0, 0.0) == "3 attempts"
    assert b.used_up(0, 2, 0.0) == "2 observations" and b.used_up(0, 2, 0.0, False) is None
    assert b.used_up(0, 0, 100.0) == "100 s"


def test_a_can_that_slid_down_in_the_jaws_is_put_down_higher():
    """A 10 cm can grasped from above 6 cm up (G at z = 0.06, approach straight down): held as
    picked, its model reaches 6 cm below G, so the put-down stays at the grasp height. When it
    slid 1.5 cm down in the jaws (its model now reaches 7.5 cm below G), the put-down is raised
    by 1.5 cm so it is not driven into the table; the raise is capped, never negative, and no
    model leaves the pose as it is."""
    from oac_drake.cognition.exploration import MAX_PLACE_RAISE, place_grasp_pose

    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])          # z of G points down
    X[2, 3] = 0.06
    ang = np.linspace(0, 2 * np.pi, 40)
    # in G: the can's axis along +z of G (down in W), from 0.04 above G's origin to 0.06 below
    ring = lambda zg: np.c_[0.033 * np.cos(ang), 0.033 * np.sin(ang), np.full(40, zg)]
    as_picked = np.concatenate([ring(zg) for zg in np.linspace(-0.04, 0.06, 11)])
    X1, up1 = place_grasp_pose(X, as_picked)
    assert up1 == 0.0 and np.allclose(X1, X)
    slid = as_picked + [0.0, 0.0, 0.015]
    X2, up2 = place_grasp_pose(X, slid)
    assert abs(up2 - 0.015) < 1e-3 and abs(X2[2, 3] - 0.075) < 1e-3
    assert np.allclose(X2[:3, :3], X[:3, :3])
    _, up3 = place_grasp_pose(X, as_picked + [0.0, 0.0, 0.2])
    assert up3 == MAX_PLACE_RAISE
    _, up4 = place_grasp_pose(X, as_picked - [0.0, 0.0, 0.02])   # rides higher: no lowering
    assert up4 == 0.0
    assert place_grasp_pose(X, np.zeros((0, 3)))[1] == 0.0


def test_a_parked_object_that_toppled_off_its_spot_is_still_left_out():
    """A box parked at (0.34, 0.0) toppled: its seen points now run from the spot to
    x = 0.20 in 1 cm steps. EGAs on its far end (x = 0.21, 11-13 cm from the spot, beyond
    PARKED_RADIUS) are left out because its points chain back to the spot; an object 6 cm
    beyond that gap (x = 0.14) is kept, and without the points only the spot's radius acts."""
    from oac_drake.cognition.exploration import PARKED_RADIUS, parked_points

    box = np.c_[np.arange(0.20, 0.345, 0.01), np.zeros(15), np.full(15, 0.02)]
    other = np.c_[np.full(5, 0.14), np.linspace(-0.02, 0.02, 5), np.full(5, 0.03)]
    pts = np.concatenate([box, other])
    q = parked_points(pts, [(0.34, 0.0)])
    assert len(q) == len(box) and q[:, 0].min() < 0.205
    X = _poses([0.21, 0.14])
    assert np.all(np.abs(X[:, 0, 3] - 0.34) > PARKED_RADIUS)
    assert trial_order(X, [], parked=[(0.34, 0.0)], points_W=pts)[0].tolist() == [1]
    assert trial_order(X, [], parked=[(0.34, 0.0)])[0].tolist() == [0, 1]
    assert trial_order(X, [], points_W=pts)[0].tolist() == [0, 1]     # nothing parked
    assert len(parked_points(pts, [])) == 0 and len(parked_points(np.zeros((0, 3)),
                                                                  [(0.34, 0.0)])) == 0
