"""Growing neural gas (paper D §II-C) and the view memory's labels/activations (§II-D, §II-E)."""

from __future__ import annotations

import numpy as np
import pytest

from oac_drake.errors import DataError, InputError
from oac_drake.memory.gng import GrowingNeuralGas
from oac_drake import modelio
from oac_drake.memory.view_memory import ViewMemory

GAMMA = 0.995


def _clusters(seed=0, n=200, sigma=0.5):
    rng = np.random.default_rng(seed)
    C = np.array([[0, 0], [10, 0], [0, 10], [10, 10], [5, 20]], float)
    X = np.concatenate([c + sigma * rng.normal(size=(n, 2)) for c in C])
    return C, X, np.repeat(np.arange(len(C)), n)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gng_finds_separated_clusters(seed):
    C, X, y = _clusters(seed)
    g = GrowingNeuralGas(e_max=100.0, r=20.0, random_state=seed).fit(X)
    assert g.converged_ and g.n_iter_ >= g.window - 1 + g.delta_t
    p = g.predict(X)
    wins = np.bincount(p, minlength=g.n_nodes_) > 0
    d = np.sqrt(((g.nodes_[:, None] - C[None]) ** 2).sum(-1))
    cl = d.argmin(1)
    # Every cluster is covered, every node that represents data sits in a cluster and holds
    # the views of that cluster only, and no edge joins two clusters.
    assert set(cl[wins]) == set(range(len(C)))
    assert d.min(1)[wins].max() < 3.0
    assert (cl[p] == y).all()
    for a, b in g.edges_:
        if wins[a] and wins[b]:
            assert cl[a] == cl[b]
    assert g.n_nodes_ <= 20


def test_step_hand_checked_move_error_edge():
    g = GrowingNeuralGas(e_max=1e9).initialize([0.0, 0.0], [10.0, 0.0])
    info = g.step([1.0, 0.0])
    assert (info.nearest, info.second, info.inserted) == (0, 1, -1)
    assert info.sq_dist == pytest.approx(1.0)
    np.testing.assert_allclose(g._W[0], [0.16, 0.0])            # sp_a (f - w_a)
    np.testing.assert_allclose(g._W[1], [10 - 0.01 * 9, 0.0])    # sp_b (f - w_b)
    assert g._err[0] == pytest.approx(1.0 * GAMMA)               # step 5, then step 10
    assert g._age[0, 1] == g._age[1, 0] == 0                     # step 7: edge created
    assert g._E[-1] == pytest.approx(GAMMA)                      # Eq. 9


def test_edge_ageing_and_removal_after_a_max():
    g = GrowingNeuralGas(e_max=1e9, a_max=20).initialize([0.0, 0.0], [10.0, 0.0])
    # Add a third node at 20 by hand and connect 1-2 through a sample near both.
    g._W[2] = [20.0, 0.0]
    g._n = 3
    g.step([15.5, 0.0])            # nearest 2 (4.5), second 1 (5.5): edge (1, 2) age 0
    assert g._age[1, 2] == 0
    g._W[2] = [20.0, 0.0]
    for k in range(1, 21):         # nearest 1, second 0: edges of node 1 age, (0, 1) reset
        g.step([6.0, 0.0])
        assert g._age[1, 2] == k and g._age[0, 1] == 0
    g.step([6.0, 0.0])             # age 21 > a_max: removed (step 8)
    assert g._age[1, 2] == -1 and g._age[2, 1] == -1
    assert g._age[0, 1] == 0


def test_node_insertion_hand_checked():
    g = GrowingNeuralGas(e_max=50.0, alpha=0.001).initialize([0.0, 0.0], [10.0, 0.0])
    g.step([5.0, 0.0])             # edge (0, 1); e_0 = 25 < e_max: no insertion
    assert g._n == 2
    w0, w1, e0, e1 = g._W[0].copy(), g._W[1].copy(), g._err[0], g._err[1]
    info = g.step([w0[0], -8.0])   # d² = 64 + ... ≥ e_max at node 0: insert between 0 and 1
    assert info.inserted == 2 and g._n == 3
    d2 = 64.0
    e0_new = e0 + d2
    wa = w0 + 0.16 * (np.array([w0[0], -8.0]) - w0)
    wb = w1 + 0.01 * (np.array([w0[0], -8.0]) - w1)
    np.testing.assert_allclose(g._W[2], (wa + wb) / 2)
    assert g._err[2] == pytest.approx((e0_new + e1) / 2 * GAMMA)
    assert g._err[0] == pytest.approx(e0_new * 0.001 * GAMMA)
    assert g._err[1] == pytest.approx(e1 * 0.001 * GAMMA)
    assert g._age[0, 1] == -1 and g._age[0, 2] == 0 and g._age[1, 2] == 0


def test_termination_criterion_band():
    g = GrowingNeuralGas(window=3, delta_t=4, r=1.0).initialize([0.0], [1.0])
    g._M = [np.nan, np.nan] + [10.0, 10.2, 10.5]
    assert not g.terminated()      # fewer than Δt smoothed values yet
    g._M.append(10.9)
    assert g.terminated()          # last Δt = 4 values span 0.9 < r
    g._M.append(11.3)
    assert not g.terminated()      # 10.2 .. 11.3 spans 1.1 ≥ r
    g._M.append(11.0)
    assert g.terminated()          # 10.5 .. 11.3 spans 0.8 < r


def test_fit_is_seeded_and_sklearn_style():
    _, X, _ = _clusters(3)
    a = GrowingNeuralGas(e_max=100.0, r=20.0, random_state=7).fit(X)
    b = GrowingNeuralGas(e_max=100.0, r=20.0, random_state=7).fit(X)
    np.testing.assert_array_equal(a.nodes_, b.nodes_)
    assert a.get_params()["e_max"] == 100.0
    assert a.transform(X).shape == (len(X), a.n_nodes_)
    assert a.history_["E"].shape == (a.n_iter_,)
    s = a.scaled(10.0)
    assert s.e_max == pytest.approx(1e4) and s.r == pytest.approx(2e3)


def test_gng_bad_input():
    with pytest.raises(InputError, match="at least 2"):
        GrowingNeuralGas().fit(np.zeros((1, 3)))
    with pytest.raises(InputError, match="2-D"):
        GrowingNeuralGas().fit(np.zeros(5))
    with pytest.raises(InputError, match="NaN"):
        GrowingNeuralGas().fit(np.full((4, 2), np.nan))
    with pytest.raises(InputError, match="e_max"):
        GrowingNeuralGas(e_max=-1).fit(np.zeros((4, 2)))
    with pytest.raises(InputError, match="not fitted"):
        GrowingNeuralGas().predict(np.zeros((2, 2)))


def _memory(seed=0):
    C, X, y = _clusters(seed)
    # Objects 0 and 1 share cluster 0; objects 2..4 have their own clusters.
    names = ["a", "b", "c", "d", "e"]
    y = y.copy()
    y[:100] = 1
    y[100:200] = 0
    y[200:400] = 1
    mem = ViewMemory(gng=GrowingNeuralGas(e_max=100.0, r=20.0, random_state=seed))
    mem.fit_features(X, y, names)
    return mem, X, y


def test_labels_and_activations():
    mem, X, y = _memory()
    A = mem.activations
    np.testing.assert_allclose(A.sum(1), 1.0)                    # Eq. 7, every stored node
    near = mem._nearest(X)[0]
    for i in range(mem.n_nodes):                                 # Eq. 3 and 5 by hand
        b = np.bincount(y[near == i], minlength=5)
        np.testing.assert_array_equal(mem.counts[i], b)
        np.testing.assert_allclose(A[i], b / b.sum())
        assert mem.label_list(i) == [mem.object_names[x] for x in np.flatnonzero(b)]
    st = mem.statistics(X, y)
    assert st["accuracy"] == 1.0
    assert 0 < st["unique_fraction"] < 1
    assert sum(st["candidates_histogram"]) == pytest.approx(1.0)
    c = mem.classify_features(X[0])                              # cluster 0: shared by a, b
    assert set(c.objects) <= {"a", "b"} and c.activations.sum() == pytest.approx(1.0)
    c = mem.classify_features(X[-1])                             # cluster 4: object e only
    assert c.unique and c.best == "e"


def test_save_load_round_trip(tmp_path):
    mem, X, y = _memory(1)
    path = modelio.save_view_memory(tmp_path / "mem.npz", mem)
    back = modelio.load_view_memory(path)
    np.testing.assert_array_equal(back.nodes, mem.nodes)
    np.testing.assert_array_equal(back.counts, mem.counts)
    np.testing.assert_array_equal(back.edges, mem.edges)
    assert back.object_names == mem.object_names
    assert back.gng.get_params() == mem.gng.get_params()
    for f in X[::97]:
        a, b = mem.classify_features(f), back.classify_features(f)
        assert a.node == b.node and a.objects == b.objects
    with np.load(path, allow_pickle=False) as z:                 # no pickled objects inside
        assert "nodes" in z.files
    with pytest.raises(DataError, match="does not exist"):
        modelio.load_view_memory(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DataError):
        modelio.load_view_memory(tmp_path / "junk.npz")


def test_single_object_is_defined():
    _, X, _ = _clusters(0)
    mem = ViewMemory(gng=GrowingNeuralGas(e_max=100.0, r=20.0)).fit_features(
        X, np.zeros(len(X), int), ["only"])
    st = mem.statistics(X, np.zeros(len(X), int))
    assert st["unique_fraction"] == 1.0 and st["mean_labels_per_view"] == 1.0
    with pytest.raises(InputError, match="labels"):
        mem.statistics(X, np.zeros(3, int))
