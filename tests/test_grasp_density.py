"""Grasp densities learned from every try (Detry et al. 2011; issue 21 item 3), simulation-free:
a synthetic object whose side grasps succeed in one sector only."""

from __future__ import annotations

import json

import numpy as np
import pytest

from oac_drake.cognition.grasp_density import (GraspDensity, GraspDensityParams, GraspTry,
                                               density_from_record, learning_curve,
                                               learning_curve_figure, simulate_learning)
from oac_drake.errors import DataError, InputError

R = 0.05            # grasp positions on a circle of 5 cm about the object's axis
SECTOR = (0.0, 60.0)   # degrees: grasps from this side succeed, all others fail


def side_grasp(theta_deg: float, z: float = 0.05) -> np.ndarray:
    """X_OG of a grasp approaching the axis horizontally from angle θ, jaws closing
    horizontally (G: +z approach, +y closing axis)."""
    t = np.deg2rad(theta_deg)
    zg = -np.array([np.cos(t), np.sin(t), 0.0])
    yg = np.array([-np.sin(t), np.cos(t), 0.0])
    X = np.eye(4)
    X[:3, :3] = np.column_stack([np.cross(yg, zg), yg, zg])
    X[:3, 3] = [R * np.cos(t), R * np.sin(t), z]
    return X


def theta_of(X_OG) -> float:
    return float(np.degrees(np.arctan2(X_OG[1, 3], X_OG[0, 3])) % 360.0)


def outcome(X_OG) -> bool:
    return SECTOR[0] <= theta_of(X_OG) < SECTOR[1]


def birth_density() -> GraspDensity:
    """At birth: the reflex succeeded once at 59° (at the sector's edge) after failures at
    120°, 200° and 300°; the box grasps are hypotheses every 30°."""
    tries = [GraspTry(side_grasp(a), outcome(side_grasp(a)), 1, 0.06)
             for a in (120.0, 200.0, 300.0, 59.0)]
    hyps = [(side_grasp(a), 0, 0.06) for a in range(0, 360, 30)]
    return GraspDensity.seed(tries, hyps)


def _run(learn: bool, seed: int, tries: int = 40):
    return simulate_learning(birth_density(), outcome, tries, rng=seed, learn=learn)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_best_sample_moves_into_the_successful_region(seed):
    """As tries accumulate, the density's best sample moves from the sector's edge (59°) into
    the sector and nearly every pick succeeds; with the updates ignored (the control: the
    birth density forever) the best sample stays at the edge and about half fail."""
    ok, X, d = _run(True, seed)
    ok0, X0, d0 = _run(False, seed)
    th, th0 = np.array([theta_of(x) for x in X]), np.array([theta_of(x) for x in X0])
    assert len(d) == len(birth_density()) + 40 and len(d0) == len(birth_density())
    assert ok[-20:].mean() >= 0.85
    assert ok0[-20:].mean() <= 0.7
    assert ok[-20:].mean() > ok0[-20:].mean() + 0.2
    inside_margin = lambda t: np.minimum(t - SECTOR[0], SECTOR[1] - t)  # noqa: E731
    assert np.median(inside_margin(th[-10:])) > np.median(inside_margin(th0[-10:])) + 3.0
    # the learned estimate rose inside the sector and ranks inside above beyond its edge
    from oac_drake.geometry import quaternion as qt

    P = np.array([side_grasp(a)[:3, 3] for a in (50.0, 66.0)])
    Q = qt.from_matrix(np.array([side_grasp(a)[:3, :3] for a in (50.0, 66.0)]))
    pr, pr0 = d.success_probability(P, Q), d0.success_probability(P, Q)
    assert pr[0] > pr0[0] + 0.1 and pr[0] > pr[1] + 0.05


def test_failures_count_and_unknown_regions_keep_the_prior():
    """P̂ is the kernel-weighted Beta posterior: at a pose tried twice with one success it is
    (1 + 1) / (2 + 2); far from every try the prior's 0.5."""
    from oac_drake.geometry import quaternion as qt

    X = side_grasp(10.0)
    d = GraspDensity.seed([GraspTry(X, True), GraspTry(X, False)], [])
    far = side_grasp(190.0)
    P = np.array([X[:3, 3], far[:3, 3]])
    Q = qt.from_matrix(np.array([X[:3, :3], far[:3, :3]]))
    np.testing.assert_allclose(d.success_probability(P, Q), [0.5, 0.5], atol=1e-9)
    d2 = d.with_try(X, True)
    assert d2.success_probability(P[:1], Q[:1])[0] == pytest.approx(3 / 5)
    assert d.n_successes == 1 and d2.n_successes == 2 and len(d) == 2   # immutable


def test_importance_weights_correct_for_the_proposal():
    """A try drawn from the proposal q gets w = π(x)/q(x), clipped to [1/10, 10]; a try not
    drawn from the density (log_q None) w = 1."""
    d = birth_density()
    X = side_grasp(59.0)
    from oac_drake.geometry import quaternion as qt

    p, q = X[None, :3, 3], qt.from_matrix(X[None, :3, :3])
    lq = float(d.log_proposal(p, q)[0])
    lp = float(d.hypothesis_density().log_pdf(p, q)[0])
    assert d.importance_weight(X, lq) == pytest.approx(float(np.clip(np.exp(lp - lq), 0.1, 10)))
    assert d.importance_weight(X, None) == 1.0
    assert d.importance_weight(X, lq + 50.0) == pytest.approx(0.1)
    assert d.with_try(X, True, lq + 50.0).weights[-1] == pytest.approx(0.1)
    with pytest.raises(InputError, match="log_q"):
        d.importance_weight(X, float("nan"))


def test_best_reachable_asks_the_callers_predicate_best_first():
    """Grasps are drawn in O, put at X_WO and offered to the predicate best first: the answer
    is the best-scoring accepted one, its X_WG = X_WO · X_OG; none accepted: None."""
    d = birth_density()
    X_WO = np.eye(4)
    X_WO[:3, 3] = [0.1, -0.2, 0.0]
    asked = []

    def reachable(X_WG):
        asked.append(X_WG)
        return X_WG[1, 3] > -0.2 + R * np.sin(np.deg2rad(50.0))   # only grasps above 50°

    c = d.best_reachable(X_WO, reachable, rng=3)
    assert c is not None and theta_of(c.X_OG) > 50.0
    np.testing.assert_allclose(c.X_WG, X_WO @ c.X_OG)
    assert c.checked == len(asked) and c.ega_type in (0, 1) and c.opening == 0.06
    from oac_drake.geometry import quaternion as qt

    X_OG = np.array([np.linalg.inv(X_WO) @ a for a in asked])
    scores = d.success_probability(X_OG[:, :3, 3], qt.from_matrix(X_OG[:, :3, :3]))
    assert np.all(np.diff(scores) <= 1e-12)                          # best first
    assert d.best_reachable(X_WO, lambda X: False, rng=3) is None
    again = d.best_reachable(X_WO, reachable, rng=3)
    np.testing.assert_allclose(again.X_OG, c.X_OG)                  # seeded
    with pytest.raises(InputError, match="X_WO"):
        d.best_reachable(np.eye(3), reachable)


def test_density_saved_in_the_object_memory_and_old_memories_load(tmp_path):
    """An object record's density is saved with the memory and loads back equal; a memory
    directory written without densities (before them) loads, each record then seeded from its
    grasps' tries and successes; with_grasp_try updates only that object's density."""
    from oac_drake.cognition.knowledge import (GraspRecord, KnowledgeBase, ObjectRecord,
                                               load_knowledge, save_knowledge)
    from oac_drake.perception.types import Primitives3D

    rng = np.random.default_rng(0)
    n = 30
    model = Primitives3D(rng.uniform(-0.02, 0.02, (n, 3)), np.tile([1.0, 0, 0], (n, 1)),
                         np.zeros(n), np.full((n, 3, 3), 0.5), np.ones(n), np.full(n, 0.01),
                         "O")
    grasps = (GraspRecord(np.eye(4), 1, 0.05, "reflex", 3, 2),
              GraspRecord(side_grasp(90.0), 0, 0.06, "box"))
    rec = ObjectRecord("object_1", model, np.eye(4), np.zeros((0, 128, 128, 3), np.uint8),
                       (), grasps)
    kb = KnowledgeBase((rec,))
    d0 = rec.density()
    assert len(d0) == 3 and d0.n_successes == 2 and len(d0.hyp_positions) == 4
    save_knowledge(kb, tmp_path / "old")
    assert not (tmp_path / "old" / "object_1" / "grasp_density.npz").exists()
    old = load_knowledge(tmp_path / "old", relearn=False)
    assert old.get("object_1").grasp_density is None
    assert len(old.get("object_1").density()) == 3
    kb2 = kb.with_grasp_try("object_1", side_grasp(30.0), False, None, 0, 0.06)
    d = kb2.get("object_1").grasp_density
    assert len(d) == 4 and not d.successes[-1] and kb.get("object_1").grasp_density is None
    save_knowledge(kb2, tmp_path / "new")
    index = json.loads((tmp_path / "new" / "index.json").read_text())
    assert index["objects"][0]["grasp_density"] == {"tries": 4, "successes": 2}
    back = load_knowledge(tmp_path / "new", relearn=False).get("object_1").grasp_density
    for k in GraspDensity._ARRAYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(d, k))
    assert back.params == d.params
    from oac_drake import modelio
    from oac_drake.cognition.grasp_density import load_grasp_density

    path = tmp_path / "new" / "object_1" / "grasp_density.npz"
    assert modelio.read_header(path)["kind"] == "grasp_density"
    assert len(load_grasp_density(path)) == 4
    with pytest.raises(DataError, match="expected a 'grasp_density'"):
        load_grasp_density(tmp_path / "new" / "object_1" / "views.npz")
    arrays, meta = d.to_arrays()
    with pytest.raises(DataError, match="shape"):
        GraspDensity.from_arrays({**arrays, "weights": np.ones(7)}, meta)


def test_learning_curve_figure():
    """The learning curve: the k-th point is the first-attempt success after k earlier tries,
    averaged over the objects; the figure shows it with one line per object."""
    from matplotlib.figure import Figure

    curves = {"a": [False, True, True, True], "b": [False, False, True]}
    k, rate, cnt = learning_curve(curves)
    np.testing.assert_allclose(rate, [0.0, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(cnt, [2, 2, 2, 1])
    fig = learning_curve_figure(curves)
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "earlier tries on that object"
    assert len(ax.lines) == 3
    np.testing.assert_allclose(ax.lines[-1].get_ydata(), rate)
    with pytest.raises(InputError):
        learning_curve({})


def test_a_long_learning_curve_title_stays_inside_the_figure():
    """A long title (the life-cycle benchmark's) is wrapped, so its drawn extent lies inside
    the figure's width instead of being cut off at both sides."""
    fig = learning_curve_figure({"a": [True, False, True]},
                                title="re-grasp first-attempt success against earlier picks "
                                      "of the object (grasp densities)")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box = fig.axes[0].title.get_window_extent(canvas.get_renderer())
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width


def test_params_are_checked():
    with pytest.raises(InputError, match="GraspDensityParams"):
        GraspDensityParams(sigma=0.0)
    with pytest.raises(InputError, match="no grasp"):
        GraspDensity.seed([], [])


def test_grasp_samples_drawn_in_meshcat():
    """draw_grasp_density puts the samples, coloured by their success probability, under the
    given Meshcat path."""
    from pydrake.geometry import Meshcat

    from oac_drake.systems.grasp_density_view import draw_grasp_density

    meshcat = Meshcat()
    n = draw_grasp_density(meshcat, birth_density(), np.eye(4), "/test/grasps", n=20)
    assert n == 20 and meshcat.HasPath("/test/grasps")
    drawn = [b for b in range(5) if meshcat.HasPath(f"/test/grasps/p{b}")]
    assert drawn
