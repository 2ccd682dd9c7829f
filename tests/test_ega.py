"""EGA generation (paper E Eq. 3), reduction stages (Table 1) and jaw-width success rules."""

import numpy as np
import pytest

from oac_drake.errors import InputError
from oac_drake.grasping import ega as E
from oac_drake.perception.types import Primitives3D


def prims(X, d, color=None):
    X = np.asarray(X, float)
    n = len(X)
    c = np.full((n, 3, 3), 0.5) if color is None else color
    return Primitives3D(X, np.asarray(d, float), np.zeros(n), c, np.ones(n), np.full(n, 0.01))


@pytest.fixture
def pair():
    # two parallel edges of a horizontal face 4 cm apart at height 5 cm; normal given pointing down
    P = prims([[0, 0, 0.05], [0, 0.04, 0.05]], [[1, 0, 0], [-1, 0, 0]])
    return P, np.array([[0, 1]]), np.array([[0, 0, -1.0]])


def by_type(egas, t):
    return egas.subset(np.flatnonzero(egas.ega_type == t))


def test_six_egas_per_pair_with_hand_checked_parameters(pair):
    P, pairs, normals = pair
    egas = E.generate_egas(P, pairs, normals, params=E.EgaParams(view_point_W=None))
    assert len(egas) == 6
    assert egas.counts_by_type() == {1: 2, 2: 1, 3: 2, 4: 1}
    # EGA4: centre between the edges, 12 mm below, approach down, closing across, δ = 40+2·10 mm
    e4 = by_type(egas, 4)
    np.testing.assert_allclose(e4.position[0], [0, 0.02, 0.038], atol=1e-12)
    np.testing.assert_allclose(e4.X_WG[0, :3, :3], [[-1, 0, 0], [0, 1, 0], [0, 0, -1]], atol=1e-12)
    np.testing.assert_allclose(e4.opening, [0.06])
    # 7 parameters: rpy of diag(-1, 1, -1) is (π, 0, π)
    prm = e4.params[0]
    assert prm.shape == (7,)
    np.testing.assert_allclose(np.abs(prm[3:6]), [np.pi, 0, np.pi], atol=1e-9)
    np.testing.assert_allclose(E.rotation_from_rpy(prm[3:6]), e4.X_WG[0, :3, :3], atol=1e-12)
    # EGA2: same pose, starts closed
    e2 = by_type(egas, 2)
    np.testing.assert_allclose(e2.X_WG[0], e4.X_WG[0])
    np.testing.assert_allclose(e2.opening, [0.0])
    # EGA1 on Π_0: at the primitive, approach -n, x along the edge, jaws across it (Rx(π))
    e1 = by_type(egas, 1)
    k0 = np.flatnonzero(e1.pair[:, 0] == 0)[0]
    np.testing.assert_allclose(e1.position[k0], [0, 0, 0.038], atol=1e-12)
    np.testing.assert_allclose(e1.X_WG[k0, :3, :3], np.diag([1.0, -1, -1]), atol=1e-12)
    np.testing.assert_allclose(e1.params[k0, 3:6], [np.pi, 0, 0], atol=1e-9)
    np.testing.assert_allclose(e1.opening, [0.03, 0.03])
    # EGA3: inside the plane towards the other edge, jaws closing along the normal
    e3 = by_type(egas, 3)
    a = np.flatnonzero(e3.pair[:, 0] == 0)[0]
    b = np.flatnonzero(e3.pair[:, 0] == 1)[0]
    np.testing.assert_allclose(e3.position[a], [0, 0.012, 0.05], atol=1e-12)
    np.testing.assert_allclose(e3.approach[a], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(e3.X_WG[a, :3, 1], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(e3.position[b], [0, 0.028, 0.05], atol=1e-12)
    np.testing.assert_allclose(e3.approach[b], [0, -1, 0], atol=1e-12)
    # every frame is a proper rotation
    R = egas.X_WG[:, :3, :3]
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)


def test_degenerate_pairs():
    # edges 9 cm apart: no EGA4 (exceeds 70 mm), EGA2 still (it opens inside)
    P = prims([[0, 0, 0.05], [0, 0.09, 0.05]], [[1, 0, 0], [1, 0, 0]])
    e = E.generate_egas(P, [[0, 1]], [[0, 0, 1]])
    assert e.counts_by_type() == {1: 2, 2: 1, 3: 2, 4: 0}
    # edges 2 cm apart: too narrow for the closed fingers of EGA2
    P = prims([[0, 0, 0.05], [0, 0.02, 0.05]], [[1, 0, 0], [1, 0, 0]])
    assert E.generate_egas(P, [[0, 1]], [[0, 0, 1]]).counts_by_type()[2] == 0
    # no pairs → empty, bad shapes → InputError
    assert len(E.generate_egas(P, np.zeros((0, 2), int), np.zeros((0, 3)))) == 0
    with pytest.raises(InputError):
        E.generate_egas(P, [[0, 5]], [[0, 0, 1]])
    with pytest.raises(InputError):
        E.generate_egas(P, [[0, 1]], [[0, 0, 1], [0, 0, 1]])


def test_rpy_round_trip():
    rng = np.random.default_rng(0)
    rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(50, 3))
    np.testing.assert_allclose(E.rpy_from_rotation(E.rotation_from_rpy(rpy)), rpy, atol=1e-9)


def two_contours(n=4):
    xs = np.linspace(-0.03, 0.03, n)
    X = np.concatenate([np.stack([xs, np.zeros(n), np.full(n, .05)], 1),
                        np.stack([xs, np.full(n, .04), np.full(n, .05)], 1)])
    P = prims(X, np.tile([1.0, 0, 0], (2 * n, 1)))
    pairs = np.array([(i, n + j) for i in range(n) for j in range(n)])
    groups = np.array([0] * n + [1] * n)
    return P, pairs, groups


def test_collinear_groups_keep_one_per_group_and_never_increase():
    P, pairs, groups = two_contours()
    egas = E.generate_egas(P, pairs, np.tile([0, 0, 1.0], (len(pairs), 1)))
    # parallel edges: the wide grasp closes perpendicular to them (40 mm) even for diagonal pairs
    assert egas.counts_by_type() == {1: 32, 2: 16, 3: 32, 4: 16}
    np.testing.assert_allclose(egas.opening[egas.ega_type == 4], 0.06)
    keep = E.cluster_by_collinear_groups(egas, groups)
    kept = egas.subset(keep)
    # EGA1/EGA3: one on contour 0 (partner contour 1) and one on contour 1; EGA2/EGA4: one each
    assert kept.counts_by_type() == {1: 2, 2: 1, 3: 2, 4: 1}
    # the representative of the wide grasps is the central one
    assert abs(kept.subset(np.flatnonzero(kept.ega_type == 4)).position[0, 0]) < 0.011
    # ungrouped primitives (-1) are their own group: nothing merges
    assert len(E.cluster_by_collinear_groups(egas, -np.ones(len(P), int))) == len(egas)


def test_reduction_stages_drop_table_collisions_and_count_table():
    P, pairs, groups = two_contours()
    egas = E.generate_egas(P, pairs, np.tile([0, 0, 1.0], (len(pairs), 1)))
    low = E.generate_egas(prims([[0.2, 0, 0.01], [0.2, 0.04, 0.01]], [[1, 0, 0]] * 2), [[0, 1]],
                          [[0, 0, 1]])
    both = E.Egas(np.concatenate([egas.X_WG, low.X_WG]), np.r_[egas.opening, low.opening],
                  np.r_[egas.ega_type, low.ega_type], np.r_[egas.pair, low.pair],
                  np.r_[egas.pair_id, low.pair_id], np.r_[egas.score, low.score])
    keep = E.filter_table_collision(both)
    kept = both.subset(keep)
    # the grasps of the 1 cm high edges (finger tips below the table) are gone
    assert not np.any(np.isclose(kept.position[:, 0], 0.2))
    # EGA3 approaching horizontally at 5 cm: the 10 cm housing hits the table
    assert kept.counts_by_type()[3] == 0
    # EGA4 at 5 cm high edges: tips at 38-15 = 23 mm, fine
    assert kept.counts_by_type()[4] == 16
    roi = (np.array([-0.02, -0.1, 0.0]), np.array([0.1, 0.1, 0.2]))
    reach = lambda X, d: X[0, 3] > -0.015  # a stand-in "IK" callable
    out, table = E.reduce_egas(both, groups=np.r_[groups, -1, -1], pair_cocolor=np.ones(17, bool),
                               roi=roi, table_kwargs={}, reachable=reach,
                               self_collision_free=lambda X, d: True)
    rows = table.as_dicts()
    assert [r["stage"] for r in rows][0].startswith("collinear")
    for a, b in zip(rows, rows[1:]):
        assert b["initial"] == a["remaining"]
    assert all(r["remaining"] <= r["initial"] for r in rows)
    assert rows[-1]["remaining"] == len(out)
    assert "remaining" in table.format()


def test_cocolor_filters_only_two_edge_grasps():
    P, pairs, _ = two_contours(2)
    egas = E.generate_egas(P, pairs, np.tile([0, 0, 1.0], (len(pairs), 1)))
    cc = np.array([True, False, False, False])
    kept = egas.subset(E.filter_cocolor(egas, cc))
    assert kept.counts_by_type() == {1: 8, 2: 1, 3: 8, 4: 1}
    with pytest.raises(InputError):
        E.filter_cocolor(egas, [True])


def test_two_edge_grasps_need_parallel_edges():
    P = prims([[0, 0, 0.05], [0.03, 0.03, 0.05]], [[1, 0, 0], [0, 1, 0]])
    assert E.generate_egas(P, [[0, 1]], [[0, 0, 1]]).counts_by_type() == {1: 2, 2: 0, 3: 2, 4: 0}
    loose = E.EgaParams(max_edge_angle_deg=None)
    assert E.generate_egas(P, [[0, 1]], [[0, 0, 1]], params=loose).counts_by_type()[4] == 1


def test_plane_support_counts_primitives_in_the_plane():
    P, pairs, _ = two_contours(4)
    extra = prims([[0, 0.02, 0.09], [0, 0.02, 0.05]], [[1, 0, 0], [0, 0, 1]])  # above; across
    both = Primitives3D.concatenate([P, extra])
    egas = E.generate_egas(both, pairs[:1], [[0, 0, 1.0]])
    sup = E.plane_support(egas, both)
    # the pair sits at x = -3 cm: 6 of the 8 contour primitives are within 5 cm (the two at
    # x = +3 cm are 6.3 cm away); the primitive above and the one across the plane do not count
    e4 = np.flatnonzero(egas.ega_type == 4)[0]
    assert sup[e4] == 6


def test_rank_prefers_type_then_score():
    P, pairs, _ = two_contours(2)
    egas = E.generate_egas(P, pairs, np.tile([0, 0, 1.0], (len(pairs), 1)), scores=[1, 2, 3, 4])
    order = E.rank_egas(egas)
    first = egas.subset(order[:1])
    assert first.ega_type[0] == 4 and first.score[0] == 4


@pytest.mark.parametrize("t,trace,ok,word", [
    (4, np.linspace(0.06, 0.0, 30).tolist() + [0.0] * 6, False, "fully closed"),
    (4, np.linspace(0.06, 0.05, 30).tolist() + [0.05] * 6, True, "holding"),
    (1, np.linspace(0.03, 0.008, 30).tolist() + [0.008] * 6, True, "holding"),
    (1, [0.03] * 10, True, "holding"),
    (3, np.linspace(0.07, 0.05, 30).tolist() + [0.05] * 6, False, "too wide"),
    (3, [0.0005] * 10, False, "fully closed"),
    (2, np.linspace(0.0, 0.07, 30).tolist() + [0.07] * 6, False, "fully open"),
    (2, np.linspace(0.0, 0.045, 30).tolist() + [0.045] * 6, True, "holding"),
    (4, np.linspace(0.06, 0.02, 30).tolist(), False, "still moving"),
])
def test_success_rules_on_width_traces(t, trace, ok, word):
    out = E.judge_grasp(t, trace)
    assert out.success is ok
    assert word in out.reason
    assert out.ega_type == t


def test_success_rules_errors_and_slip():
    with pytest.raises(InputError):
        E.judge_grasp(5, [0.01])
    with pytest.raises(InputError):
        E.judge_grasp(1, [])
    with pytest.raises(InputError):
        E.judge_grasp(1, [np.nan])
    assert E.still_holding(4, 0.05, 0.049)
    assert not E.still_holding(4, 0.05, 0.0)
    assert not E.still_holding(4, 0.05, 0.04)
    assert not E.still_holding(2, 0.04, 0.07)


def test_refine_directions_and_normals():
    rng = np.random.default_rng(1)
    P, pairs, groups = two_contours(6)
    noisy = Primitives3D(P.X, P.direction + rng.normal(0, 0.3, P.direction.shape), P.phase,
                         P.color, P.confidence, P.length)
    ref = E.refine_directions_by_groups(noisy, groups)
    np.testing.assert_allclose(np.abs(ref.direction[:, 0]), 1.0, atol=1e-9)
    # a tilted normal is replaced by the fitted one (the 12 primitives span the plane z = 0.05)
    tilted = np.array([[0.2, 0.0, 1.0]]) / np.linalg.norm([0.2, 0, 1])
    n = E.refine_plane_normals(ref, pairs[:1], tilted, tol=0.01)
    np.testing.assert_allclose(n[0], [0, 0, 1], atol=1e-9)
    with pytest.raises(InputError):
        E.refine_directions_by_groups(P, groups[:3])


def test_line_pairs_get_the_vertical_plane_and_side_pinch():
    # two primitives on one straight horizontal edge (a board's rim along x at y = 0.06): the
    # pair's own normal is noise (here 40° off); it is replaced by the vertical plane through
    # the line, so EGA1 is the side pinch: horizontal approach, jaws closing vertically
    P = prims([[0.0, 0.06, 0.078], [0.03, 0.06, 0.078], [0.015, 0.11, 0.03]],
              [[1, 0, 0], [1, 0, 0], [1, 0, 0]])
    n0 = np.array([[0.0, np.sin(0.7), np.cos(0.7)]])
    n = E.line_pair_normals(P, [[0, 1]], n0)
    np.testing.assert_allclose(np.abs(n[0]), [0, 1, 0], atol=1e-12)
    # a non-collinear pair keeps its normal
    np.testing.assert_allclose(E.line_pair_normals(P, [[0, 2]], n0), n0)
    e = E.generate_egas(P, [[0, 1]], n, params=E.EgaParams(types=(1,)))
    # approach towards the bulk of the thing (the primitive beyond the rim, +y), from outside
    np.testing.assert_allclose(e.approach[0], [0, 1, 0], atol=1e-12)
    assert abs(e.X_WG[0, 2, 1]) > 0.999                      # closing axis vertical
    np.testing.assert_allclose(e.position[0], [0, 0.06 + 0.012, 0.078], atol=1e-12)
    # without the bulk cue the view point (in front, +y) decides: approach from the camera side
    e2 = E.generate_egas(P, [[0, 1]], n, params=E.EgaParams(types=(1,), outward_radius=None))
    np.testing.assert_allclose(e2.approach[0], [0, -1, 0], atol=1e-12)


def test_snap_vertical_planes():
    n = np.array([[0.97, 0.0, 0.24], [0.0, 0.6, 0.8], [0.0, 0.0, -1.0]])
    s = E.snap_vertical_planes(n, 15.0)
    np.testing.assert_allclose(s[0], [1, 0, 0], atol=1e-12)     # 14° off vertical: snapped
    np.testing.assert_allclose(s[1:], n[1:])                    # others untouched


def test_rank_puts_vertical_closing_pinches_first():
    top = np.eye(4)
    top[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]          # from above, closing along y
    side = np.eye(4)
    side[:3, :3] = np.column_stack([[1, 0, 0], [0, 0, 1], [0, -1, 0]])  # from the side, closing vertical
    egas = E.Egas(np.stack([top, side]), [0.03, 0.03], [1, 1], [[0, 1], [0, 1]], [0, 0], [1, 1])
    assert E.rank_egas(egas).tolist() == [1, 0]
    assert E.rank_egas(egas, top_down_cos=None).tolist() == [0, 1]


# ------------------------------------------------------------------ seen-surface collision
def _surface_of_box(center, half, step=0.002, top_only=False):
    """Points on the top and the four sides of an axis-aligned box (what a camera above and
    around sees of a solid block standing on the table)."""
    cx, cy, cz = center
    hx, hy, hz = half
    xs = np.arange(-hx, hx + 1e-9, step)
    ys = np.arange(-hy, hy + 1e-9, step)
    zs = np.arange(-hz, hz + 1e-9, step)
    pts = [np.array([[cx + x, cy + y, cz + hz] for x in xs for y in ys])]
    if not top_only:
        pts += [np.array([[cx + sx * hx, cy + y, cz + z] for y in ys for z in zs]) for sx in (-1, 1)]
        pts += [np.array([[cx + x, cy + sy * hy, cz + z] for x in xs for z in zs]) for sy in (-1, 1)]
    return np.concatenate(pts)


def _top_grasp(p, opening, ega_type, closing_axis="y"):
    """A grasp from above at p (approach -z of W), jaws closing along W's ``closing_axis``."""
    from oac_drake.grasping.ega import Egas

    X = np.eye(4)
    if closing_axis == "y":
        X[:3, :3] = np.array([[-1.0, 0, 0], [0, 1, 0], [0, 0, -1]])
    else:
        X[:3, :3] = np.array([[0, 1.0, 0], [1, 0, 0], [0, 0, -1]])
    X[:3, 3] = p
    return Egas(X[None], [opening], [ega_type], [[0, 1]], [0], [1.0])


def test_seen_collision_removes_a_pad_inside_a_solid_and_keeps_fingers_around_it():
    """A 5 cm solid block standing on the table, its top and sides seen. A wide grasp (EGA4)
    from above with the fingers outside its sides is kept; a pinch (EGA1) on its top edge,
    12 mm down past the edge with a 20 mm opening, puts one pad inside the block and is
    removed; an inverted grasp (EGA2) approaching closed onto its top face is removed. With
    the table's points only (below min_z), nothing is removed."""
    from oac_drake.grasping.ega import filter_seen_collision

    pts = _surface_of_box((0.0, 0.0, 0.025), (0.025, 0.025, 0.025))
    wide = _top_grasp((0.0, 0.0, 0.04), 0.066, 4)
    pinch = _top_grasp((0.0, 0.025, 0.038), 0.020, 1)
    inverted = _top_grasp((0.0, 0.0, 0.038), 0.040, 2)
    assert list(filter_seen_collision(wide, pts)) == [0]
    assert list(filter_seen_collision(pinch, pts)) == []
    assert list(filter_seen_collision(inverted, pts)) == []
    table = np.array([[x, y, 0.0] for x in np.linspace(-0.1, 0.1, 60)
                      for y in np.linspace(-0.1, 0.1, 60)])
    for e in (wide, pinch, inverted):
        assert list(filter_seen_collision(e, table)) == [0]


def test_seen_collision_keeps_a_pinch_on_a_thin_wall():
    """A 3 mm thin wall (a box's or bowl's rim, seen on both faces and its top): a pinch on it
    from above with a 20 mm opening has both fingers in free space — kept; the same pinch
    moved 14 mm sideways puts a finger into the wall — removed."""
    from oac_drake.grasping.ega import filter_seen_collision

    pts = _surface_of_box((0.0, 0.0, 0.04), (0.03, 0.0015, 0.04), step=0.0015)
    on_wall = _top_grasp((0.0, 0.0, 0.07), 0.020, 1)
    beside = _top_grasp((0.0, 0.014, 0.07), 0.020, 1)
    assert list(filter_seen_collision(on_wall, pts)) == [0]
    assert list(filter_seen_collision(beside, pts)) == []


def test_seen_check_ranks_flagged_egas_last_and_bad_settings_are_refused():
    """In its default "rank" mode the seen-surface check keeps every EGA and moves the flagged
    ones behind the others, each part in its order (a patient robot still tries them); an
    unknown key or mode in ``ProposalParams.seen`` is refused with the field named."""
    from oac_drake.errors import InputError
    from oac_drake.grasping.ega import Egas, ProposalParams, _seen_last

    X = np.repeat(np.eye(4)[None], 4, axis=0)
    X[:, 0, 3] = [0.0, 0.1, 0.2, 0.3]
    e = Egas(X, [0.03] * 4, [1, 4, 1, 4], np.zeros((4, 2), int), np.arange(4), np.ones(4))
    out = _seen_last(e, X[[0, 2]])
    assert list(out.X_WG[:, 0, 3]) == [0.1, 0.3, 0.0, 0.2]
    assert len(_seen_last(e, np.zeros((0, 4, 4)))) == 4
    with pytest.raises(InputError, match="ProposalParams.seen"):
        ProposalParams(seen={"mode": "sometimes"})
    with pytest.raises(InputError, match="max_pointz"):
        ProposalParams(seen={"max_pointz": 3})


def test_a_pinch_on_a_solid_edge_becomes_a_wide_grasp_fitted_to_the_seen_block():
    """A pinch (EGA1, 30 mm) on the top edge of a seen 5 cm block puts a pad inside it; the
    fitted grasp is an EGA4 centred on the block across the jaws, opened to its 50 mm plus
    8 mm per side, whose fingers are free. A pinch on a 3 mm wall is not flagged, so nothing is
    fitted to it; a block wider than the jaws (8 cm) gets no fitted grasp."""
    from oac_drake.grasping.ega import filter_seen_collision, fit_to_seen

    block = _surface_of_box((0.0, 0.0, 0.025), (0.025, 0.025, 0.025))
    pinch = _top_grasp((0.0, 0.025, 0.038), 0.030, 1)
    fitted = fit_to_seen(pinch, block)
    assert len(fitted) == 1 and fitted.ega_type[0] == 4
    assert abs(fitted.X_WG[0, 1, 3]) < 0.003                  # centred on the block
    assert abs(fitted.opening[0] - 0.066) < 0.004
    assert list(filter_seen_collision(fitted, block)) == [0]
    wall = _surface_of_box((0.0, 0.0, 0.04), (0.03, 0.0015, 0.04), step=0.0015)
    assert len(fit_to_seen(_top_grasp((0.0, 0.0, 0.07), 0.030, 1), wall)) == 0
    wide = _surface_of_box((0.0, 0.0, 0.025), (0.04, 0.04, 0.025))
    assert len(fit_to_seen(_top_grasp((0.0, 0.04, 0.038), 0.030, 1), wide)) == 0


def test_no_wide_grasp_is_fitted_across_a_thin_board_and_given_flags_change_nothing():
    """A 10 mm board standing on edge, seen on both faces: a pinch moved 12 mm sideways puts
    a finger into it (flagged). Its seen extent across the jaws (10 mm) is thinner than
    FIT_MIN_EXTENT, a rim the pinch itself is for, so no wide grasp is fitted across it (one
    would slip); with ``min_extent=0`` the fit exists and is centred on the board. Passing the
    flags of :func:`seen_flags` gives the same fitted grasps as computing them inside, and the
    seen-surface filter keeps exactly the unflagged EGAs."""
    from oac_drake.grasping.ega import (FIT_MIN_EXTENT, SeenCloud, concat_egas,
                                        filter_seen_collision, fit_to_seen, seen_flags)

    assert FIT_MIN_EXTENT > 0.010
    board = _surface_of_box((0.0, 0.0, 0.04), (0.03, 0.005, 0.04), step=0.0015)
    beside = _top_grasp((0.0, 0.012, 0.07), 0.020, 1)
    assert seen_flags(beside, board).tolist() == [True]
    assert len(fit_to_seen(beside, board)) == 0
    thin_fit = fit_to_seen(beside, board, min_extent=0.0)
    assert len(thin_fit) == 1 and abs(thin_fit.X_WG[0, 1, 3]) < 0.003
    block = _surface_of_box((0.0, 0.0, 0.025), (0.025, 0.025, 0.025))
    e = concat_egas(_top_grasp((0.0, 0.025, 0.038), 0.030, 1),
                    _top_grasp((0.0, 0.0, 0.04), 0.066, 4))
    cloud = SeenCloud(block)
    flags = seen_flags(e, cloud)
    assert flags.tolist() == [True, False]
    assert list(filter_seen_collision(e, cloud)) == [1]
    a, b = fit_to_seen(e, block), fit_to_seen(e, cloud, flagged=flags)
    assert len(a) == len(b) == 1 and np.allclose(a.X_WG, b.X_WG)
    assert np.allclose(a.opening, b.opening)


def test_poses_in_names_egas_by_pose():
    """``poses_in`` is True exactly for the poses that are among the given ones (up to
    rounding far below a micrometre) and handles empty lists."""
    from oac_drake.grasping.ega import poses_in

    X = np.repeat(np.eye(4)[None], 3, axis=0)
    X[:, 0, 3] = [0.0, 0.1, 0.2]
    among = X[[2, 0]].copy()
    among[0, 0, 3] += 1e-12
    assert poses_in(X, among).tolist() == [True, False, True]
    assert poses_in(X, np.zeros((0, 4, 4))).tolist() == [False] * 3
    assert poses_in(np.zeros((0, 4, 4)), X).tolist() == []


def test_low_edges_get_shallower_grasps_that_clear_the_table_and_are_tried_last():
    """An EGA on the edges of a 16 mm high face reaches 27 mm below the edge (12 mm depth +
    half the pad), into the table: ``lift_off_table`` backs each one off along its approach by
    just enough that every gripper box clears the table top by the clearance, and no further
    than ``max_lift``; EGAs that cleared it already are untouched; 1 cm edges (a 17 mm lift
    is not enough) stay colliding; ``_seen_last`` tries the lifted EGAs after the full-depth
    ones and the seen-surface hits after both."""
    low = E.generate_egas(prims([[0.2, 0, 0.016], [0.2, 0.04, 0.016]], [[1, 0, 0]] * 2),
                          [[0, 1]], [[0, 0, 1]])
    high = E.generate_egas(prims([[0, 0, 0.05], [0, 0.04, 0.05]], [[1, 0, 0]] * 2),
                           [[0, 1]], [[0, 0, 1]])
    down = np.flatnonzero(low.X_WG[:, 2, 2] < -0.3)
    assert len(down) and len(E.filter_table_collision(low.subset(down))) == 0
    out, lifted = E.lift_off_table(low)
    assert lifted[down].all() and not lifted[np.setdiff1d(np.arange(len(low)), down)].any()
    for i in down:
        w = E.pg70.MAX_OPENING if low.ega_type[i] == 2 else low.opening[i]
        zmin = E.gripper_box_corners_W(out.X_WG[i], w)[:, 2].min()
        assert 0.003 <= zmin < 0.0031                       # just clear
        shift = low.X_WG[i, :3, 3] - out.X_WG[i, :3, 3]
        assert np.allclose(np.cross(shift, low.X_WG[i, :3, 2]), 0, atol=1e-12)   # along -z_G
        assert np.linalg.norm(shift) <= 0.017
    assert len(E.filter_table_collision(out.subset(down))) == len(down)
    same, none = E.lift_off_table(high)
    assert not none.any() and np.array_equal(same.X_WG, high.X_WG)
    tiny = E.generate_egas(prims([[0.2, 0, 0.010], [0.2, 0.04, 0.010]], [[1, 0, 0]] * 2),
                           [[0, 1]], [[0, 0, 1]])
    _, up = E.lift_off_table(tiny)
    assert not up.any()
    assert E.lift_off_table(low, max_lift=0.005)[1].sum() == 0
    X = np.repeat(np.eye(4)[None], 3, axis=0)
    X[:, 0, 3] = [0.0, 0.1, 0.2]
    e = E.Egas(X, [0.03] * 3, [1, 1, 1], np.zeros((3, 2), int), np.arange(3), np.ones(3))
    order = E._seen_last(e, X[[1]], X[[0]]).X_WG[:, 0, 3]
    assert list(order) == [0.2, 0.0, 0.1]


def test_propose_tries_lifted_grasps_of_a_low_block_after_full_depth_ones_and_lift_none_removes_them():
    """``propose_egas`` on two square tops seen from the stereo head, one 5 cm and one 16 mm
    high: with the default lift the low block's EGAs survive the table stage backed off (in
    ``Proposal.lifted``) and every one of them is ranked after every full-depth EGA of the
    high block; ``lift=None`` (the paper's reductions) keeps none of the low block's, and the
    high block's reduced EGAs are the same in both. A YAML config may switch the lift off with
    ``null`` and must give a number otherwise."""
    from oac_drake.oac.config import oac_config_from_dict
    from oac_drake.perception.synthetic import stereo_head

    def top(h, x0, a=0.05, step=0.008):
        pts, dirs = [], []
        for s in np.arange(-a / 2 + step / 2, a / 2, step):
            for y in (-a / 2, a / 2):
                pts.append([x0 + s, y, h]); dirs.append([1, 0, 0])
            for x in (-a / 2, a / 2):
                pts.append([x0 + x, s, h]); dirs.append([0, 1, 0])
        return np.array(pts), np.array(dirs)

    (p1, d1), (p2, d2) = top(0.05, -0.08), top(0.016, 0.08)
    X, D = np.concatenate([p1, p2]), np.concatenate([d1, d2])
    n = len(X)
    P = Primitives3D(X, D, np.full(n, np.pi / 2), np.tile([[0.8, 0.2, 0.1]] * 3, (n, 1, 1)),
                     np.ones(n), np.full(n, 0.008))
    st = stereo_head()
    cams = [st.left, st.right]
    on = E.ProposalParams(max_pairs=20000)
    with_lift = E.propose_egas(P, cams, on)
    without = E.propose_egas(P, cams, E.replace(on, lift=None))
    low = with_lift.reduced.position[:, 0] > 0
    assert low.any() and not (without.reduced.position[:, 0] > 0).any()
    assert E.poses_in(with_lift.reduced.X_WG[low], with_lift.lifted).all()
    assert np.flatnonzero(~low).max() < np.flatnonzero(low).min()     # full depth first
    high_on, high_off = with_lift.reduced.X_WG[~low], without.reduced.X_WG
    assert np.array_equal(high_on, high_off)
    cfg = oac_config_from_dict({"proposal": {"lift": None}})
    assert cfg.proposal.lift is None
    with pytest.raises(InputError, match=r"proposal\.lift: expected a number"):
        oac_config_from_dict({"proposal": {"lift": "deep"}})
