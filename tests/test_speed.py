"""The speed work of issue 15 changed no result: each optimised core against its reference.

References are either the slow implementation kept beside the fast one (CCH pair counts, the pose
kernels, NIM's step-by-step session) or values computed with the code before the optimisation
(commit 8b8468d) and checked in here (fit-and-split trees, pose errors, NIM tables). No timings
are asserted.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from oac_drake.memory import cch

# ---------------------------------------------------------------------------------------------
# CCH (paper D §II-B)


def _views(n=6, size=40, seed=0):
    """Coloured blobs on black, some touching the image border, one all black."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        im = np.zeros((size, size + 3, 3), np.uint8)
        for _ in range(3):
            c = rng.integers(0, size, 2)
            r = rng.integers(3, size // 2)
            yy, xx = np.mgrid[:size, :size + 3]
            m = (yy - c[0]) ** 2 + (xx - c[1]) ** 2 < r * r
            im[m] = rng.integers(0, 256, 3)
        im = np.clip(im.astype(int) + rng.integers(-8, 9, im.shape), 0, 255).astype(np.uint8)
        out.append(im)
    out.append(np.zeros_like(out[0]))
    return out


@pytest.mark.parametrize("shape", [(2, 2), (3, 5), (17, 9), (40, 43)])
def test_cch_kernel_counts_equal_numpy_reference(shape):
    """The compiled pair counter gives exactly the numpy reference's cells and counts (noise
    images: every pixel foreground; blobs on black: a cropped bounding box)."""
    rng = np.random.default_rng(shape[0])
    images = [rng.integers(0, 256, shape + (3,)).astype(np.uint8)]
    images += [im[:shape[0], :shape[1]] for im in _views(3, 40, seed=shape[1])]
    for im in images:
        ref = cch.pair_code_counts_reference(im)
        got = cch.pair_code_counts(im)
        for (nz_r, h_r), (nz_g, h_g) in zip(ref, got):
            assert np.array_equal(nz_r, nz_g) and np.array_equal(h_r, h_g)
            assert nz_g.dtype == np.int64 and h_g.dtype == np.int64


def test_cch_features_equal_with_and_without_kernel(monkeypatch):
    """fit_transform / transform / the view memory's GNG nodes are the same with the numpy
    reference (no numba kernel, no worker threads) as with the fast path."""
    from oac_drake.memory.gng import GrowingNeuralGas
    from oac_drake.memory.view_memory import ViewMemory

    ims = np.stack(_views(11, 40, seed=4))
    labels = np.arange(len(ims)) % 3
    fast = cch.CCHExtractor(n_clusters=12, seed=1)
    F = fast.fit_transform(ims)
    G = fast.transform(ims[::2])
    mf = ViewMemory(fast, GrowingNeuralGas(e_max=5.0, r=1.0, random_state=0)).fit_features(
        F, labels)
    monkeypatch.setattr(cch, "_kernel", lambda: None)
    monkeypatch.setattr(cch, "_workers", lambda: 1)
    slow = cch.CCHExtractor(n_clusters=12, seed=1)
    F0 = slow.fit_transform(ims)
    assert np.array_equal(slow._lut, fast._lut)
    np.testing.assert_allclose(slow.centers_, fast.centers_, rtol=0, atol=1e-9)
    assert np.array_equal(F0, F)
    assert np.array_equal(slow.transform(ims[::2]), G)
    m0 = ViewMemory(slow, GrowingNeuralGas(e_max=5.0, r=1.0, random_state=0)).fit_features(
        F0, labels)
    assert np.array_equal(m0.nodes, mf.nodes) and np.array_equal(m0.counts, mf.counts)


def _gng_reference(X, e_max, r, window, delta_t, seed, a_max=20, sp_a=0.16, sp_b=0.01,
                   alpha=0.001, gamma=0.995, max_iter=50000, max_nodes=1000):
    """Paper D's GNG steps 1-11 written out plainly (the code before issue 23's speed work:
    argpartition for the two nearest nodes, the termination band as max/min of a list slice)."""
    rng = np.random.default_rng(seed)
    i1, i2 = rng.choice(X.shape[0], 2, replace=False)
    W, err, age = [X[i1].copy(), X[i2].copy()], [0.0, 0.0], {}
    E, M, esum, t = [], [], 0.0, 0

    def edges(i):
        return [j for j in range(len(W)) if (min(i, j), max(i, j)) in age]

    while t < max_iter:
        for k in rng.integers(0, X.shape[0], size=min(4096, max_iter - t)):
            f = X[k]
            Wn = np.array(W)
            d2 = ((Wn - f) ** 2).sum(1)
            two = np.argpartition(d2, 1)[:2] if len(W) > 2 else np.array([0, 1])
            a, b = (int(two[0]), int(two[1])) if d2[two[0]] <= d2[two[1]] else \
                (int(two[1]), int(two[0]))
            for j in edges(a):
                age[(min(a, j), max(a, j))] += 1
            err[a] += d2[a]
            W[a] = W[a] + sp_a * (f - W[a])
            W[b] = W[b] + sp_b * (f - W[b])
            age[(min(a, b), max(a, b))] = 0
            for j in edges(a):
                if age[(min(a, j), max(a, j))] > a_max:
                    del age[(min(a, j), max(a, j))]
            ev = np.array(err)
            e = int(np.argmax(ev))
            if err[e] > e_max and len(W) < max_nodes:
                nb = edges(e)
                if nb:
                    m = nb[int(np.argmax([err[j] for j in nb]))]
                    c = len(W)
                    W.append(0.5 * (W[e] + W[m]))
                    del age[(min(e, m), max(e, m))]
                    age[(e, c)] = age[(m, c)] = 0
                    err.append(0.5 * (err[e] + err[m]))
                    err[e] *= alpha
                    err[m] *= alpha
            ev = np.array(err) * gamma
            err = list(ev)
            E.append(float(ev.sum()))
            esum += E[-1]
            if len(E) > window:
                esum -= E[-window - 1]
            M.append(esum / window if len(E) >= window else float("nan"))
            t += 1
            if len(M) >= window - 1 + delta_t:
                last = M[-delta_t:]
                if max(last) - min(last) < r:
                    return np.array(W), np.array(E), t
    return np.array(W), np.array(E), t


def test_gng_kernel_pairwise_sum_is_numpys():
    """The compiled GNG's sum is numpy's pairwise summation bit for bit (lengths 1 .. 5000,
    magnitudes over ten decades, the 128-element leaves and their splits)."""
    from oac_drake.memory._gng_kernel import _pairwise_sum

    rng = np.random.default_rng(0)
    for n in list(range(1, 300)) + [320, 513, 1000, 4999, 5000]:
        x = rng.normal(size=n) * 10.0 ** rng.uniform(-5, 5, n)
        assert _pairwise_sum(x, 0, n) == x.sum(), n
        assert _pairwise_sum(x, 1, n - 1) == x[1:].sum(), n


@pytest.mark.parametrize("compiled", ["never", "always"])
@pytest.mark.parametrize("seed,e_max,r,window,delta_t", [(0, 100.0, 20.0, 200, 500),
                                                         (3, 30.0, 5.0, 20, 50),
                                                         (5, 400.0, 40.0, 50, 100)])
def test_gng_fit_equals_plain_reference(monkeypatch, compiled, seed, e_max, r, window,
                                        delta_t):
    """The optimised GNG -- numpy steps (buffers, argmin twice, monotone queues for step 11's
    band) and the compiled loop (numpy's pairwise sums transcribed) -- gives the plain
    implementation's nodes, E(t) and stopping iteration bit for bit."""
    from oac_drake.memory import gng
    from oac_drake.memory.gng import GrowingNeuralGas

    monkeypatch.setattr(gng, "COMPILED", compiled)
    rng = np.random.default_rng(seed)
    X = np.concatenate([c + 0.5 * rng.normal(size=(150, 6))
                        for c in rng.uniform(-10, 10, (5, 6))])
    g = GrowingNeuralGas(e_max=e_max, r=r, window=window, delta_t=delta_t,
                         random_state=seed).fit(X)
    W, E, t = _gng_reference(X, e_max, r, window, delta_t, seed)
    assert g.n_iter_ == t and g.converged_
    np.testing.assert_array_equal(g.nodes_, W)
    np.testing.assert_array_equal(g.history_["E"], E)
    # capped before convergence: the same state after max_iter steps
    h = GrowingNeuralGas(e_max=e_max, r=r, window=window, delta_t=delta_t, max_iter=t // 2,
                         random_state=seed).fit(X)
    monkeypatch.setattr(gng, "COMPILED", "never" if compiled == "always" else "always")
    h2 = GrowingNeuralGas(e_max=e_max, r=r, window=window, delta_t=delta_t, max_iter=t // 2,
                          random_state=seed).fit(X)
    assert h.n_iter_ == h2.n_iter_ == t // 2 and not h.converged_ and not h2.converged_
    np.testing.assert_array_equal(h.nodes_, h2.nodes_)
    np.testing.assert_array_equal(h.edges_, h2.edges_)
    np.testing.assert_array_equal(h.errors_, h2.errors_)
    np.testing.assert_array_equal(h.history_["M"], h2.history_["M"])


# ---------------------------------------------------------------------------------------------
# MVBB and fit-and-split (paper C)

@pytest.mark.parametrize("cells", [3, 16, 64])
def test_grid_coreset_kernel_equals_numpy(cells):
    """The compiled core set and the ufunc.at selection keep exactly the points the sorting
    numpy selection keeps (ties on a rounded grid included)."""
    from oac_drake.grasping import _kernels as K
    from oac_drake.grasping import mvbb as M

    rng = np.random.default_rng(cells)
    for p in (rng.normal(size=(5000, 3)), np.round(rng.normal(size=(8000, 3)), 1),
              rng.uniform(-1, 1, (300, 3)) * [1.0, 0.2, 0.01]):
        q = p - p.mean(0)
        R = M.pca_frame(q)
        loc = R.T @ q.T
        lo = loc.min(axis=1, keepdims=True)
        span = np.maximum(loc.max(axis=1, keepdims=True) - lo, 1e-300)
        ref = M._grid_coreset_numpy(loc, lo, span, cells)
        assert np.array_equal(M.grid_coreset(q, R, cells), ref)
        assert np.array_equal(M._grid_coreset_at(loc, lo, span, cells), ref)
        mask = K.coreset_mask(np.ascontiguousarray(loc), lo[:, 0].copy(), span[:, 0].copy(),
                              cells)
        assert np.array_equal(np.flatnonzero(mask), ref)


def test_mvbb_root_of_an_ordinary_mesh_does_not_load_numba():
    """`oac-drake mvbb FILE --gain 0` on a mesh of a few thousand vertices runs no compiled
    kernel: loading numba and its cached code (0.3-1.5 s on the first call in a process) would
    cost more than the whole box (the slow first call trimesh does not have)."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "from oac_drake.grasping.fit_split import fit_and_split\n"
            "p = np.random.default_rng(0).normal(size=(8000, 3)) * [1, .5, .2]\n"
            "fit_and_split(p, gain=0.0); fit_and_split(p[:3000], gain=0.9)\n"
            "print('numba' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()
    assert out[-1] == "False"


#: (shape, t, leaves, sha256 of point_leaf, summed leaf volume) with the code of 8b8468d
FIT_SPLIT_BEFORE = [("bunny", 0.98, 7, "39bd53dbdc31e9c4", 0.0019520746574672922),
                    # the shipped shape files (float32), run through the code of commit 8b8468d
                    ("mug", 0.94, 3, "257939ef672533b7", 0.0005706722910215631),
                    ("duck", 0.98, 10, "193ec8a249f21ab3", 0.00035026583030338756)]


@pytest.mark.parametrize("name,t,leaves,digest,volume", FIT_SPLIT_BEFORE)
def test_fit_and_split_tree_unchanged(name, t, leaves, digest, volume):
    """The same leaves (every point in the same leaf) and leaf volumes as before."""
    from oac_drake.geometry.pointcloud_io import load_points
    from oac_drake.grasping.fit_split import fit_and_split
    from oac_drake.grasping.shapes import shape_points
    from oac_drake.resources import model_path

    # fixed inputs: the shipped shape files (the built-in objects they were sampled from may
    # change; the test is about the algorithm)
    pts = (shape_points(name) if name == "bunny"
           else load_points(model_path("shapes", f"{name}.ply")))
    tr = fit_and_split(pts, gain=t)
    got = hashlib.sha256(np.ascontiguousarray(tr.point_leaf, np.int64).tobytes()).hexdigest()
    assert tr.num_leaves == leaves and got[:16] == digest
    assert tr.volumes()[tr.leaves].sum() == pytest.approx(volume, rel=1e-9)


@pytest.mark.parametrize("kind,n", [("icosphere", 3000), ("icosphere", 30000),
                                    ("capsule", 30000), ("icosphere", 0)])
def test_mvbb_root_not_larger_than_trimesh_on_curved_inputs(kind, n):
    """The fine polish brings round clouds (and an icosphere's vertices) down to trimesh's
    face-flush optimum or below (before: up to 0.8 % larger); every point stays inside."""
    import trimesh

    from oac_drake.grasping.mvbb import mvbb

    m = (trimesh.creation.icosphere(3, radius=0.05) if kind == "icosphere"
         else trimesh.creation.capsule(0.1, 0.03))
    pts = np.asarray(m.vertices if n == 0 else trimesh.sample.sample_surface(m, n, seed=0)[0])
    box = mvbb(pts)
    _, ext = trimesh.bounds.oriented_bounds(pts)
    assert box.volume <= float(np.prod(ext)) * (1 + 1e-6)
    assert box.contains(pts, tol=1e-9).all()


# ---------------------------------------------------------------------------------------------
# pose (paper A)


def _densities(seed):
    from oac_drake.geometry import quaternion as qt
    from oac_drake.pose.density import SE3Density

    rng = np.random.default_rng(seed)
    out = []
    for n, k, s in ((40, 500.0, 0.3), (30, 30.0, 0.2), (25, 0.0, 0.5), (35, 45.0, 0.25)):
        q0 = qt.random_uniform(1, rng)
        q = qt.sample_vmf(np.repeat(q0, n, 0), 20.0, rng=rng)
        out.append(SE3Density.from_particles(rng.normal(size=(n, 3)) * 0.5, q, s, k,
                                             rng.random(n) + 0.1))
    return out


def test_pose_kernels_equal_numpy_formulas(monkeypatch):
    """Pair log weights (their orientation term interpolated in a table: within 1e-5),
    log densities, the pair mean (with and without the mean-shift window) and the density mode
    agree with the numpy code, for kappa from 0 (no orientation information) through the
    Bessel-series range (< 40) to the asymptotic range."""
    from oac_drake.pose import density as D

    ds = _densities(0)
    fast = {}
    for a in ds:
        for b in ds:
            ref = D._pair_weights(a, b)[0]
            got = D._pair_log_weights(a, b)
            keep = ref > ref.max() - 60  # pairs that carry weight
            np.testing.assert_allclose(got[keep], ref[keep], rtol=0, atol=1e-5)
            np.testing.assert_allclose(a.log_pdf(b.positions, b.quaternions),
                                       a.log_pdf_reference(b.positions, b.quaternions),
                                       rtol=0, atol=1e-10)
            fast[id(a), id(b)] = (D.product_pair_mean(a, b), D.product_pair_mean(a, b, 0.4),
                                  D.density_mode(b.positions, 0.3))
    monkeypatch.setattr(D, "_kernels", lambda: None)
    for a in ds:
        for b in ds:
            (p1, q1), (p2, q2), m = fast[id(a), id(b)]
            (r1, s1), (r2, s2) = D.product_pair_mean(a, b), D.product_pair_mean(a, b, 0.4)
            np.testing.assert_allclose(p1, r1, atol=1e-6)
            np.testing.assert_allclose(p2, r2, atol=1e-6)
            assert min(abs(q1 @ s1), abs(q2 @ s2)) > 1 - 1e-10
            np.testing.assert_allclose(m, D.density_mode(b.positions, 0.3), atol=1e-12)


def test_pose_pair_weight_table_within_1e5_of_the_formula_up_to_kappa_1e4():
    """The tabulated orientation term of the pair weights (``density._vmf_pair_table``) gives
    pair log weights within 1e-5 of the closed form for concentrations 0 … 10⁴ (equal and
    unequal, both sides of the Bessel-series / asymptotic switch at 40), for aligned and
    for random quaternion pairs."""
    from oac_drake.geometry import quaternion as qt
    from oac_drake.pose import density as D

    rng = np.random.default_rng(3)
    for ka, kb in ((300.0, 200.0), (3000.0, 3000.0), (20.0, 30.0), (0.5, 100.0),
                   (5000.0, 40.0), (1e4, 1e4), (3.0, 3.0), (40.0, 40.0), (0.0, 50.0)):
        q1 = qt.random_uniform(300, rng)
        q2 = np.concatenate([qt.sample_vmf(q1[:150], 2000.0, rng=rng),
                             qt.random_uniform(150, rng)])
        a = D.SE3Density.from_particles(rng.normal(size=(300, 3)) * 0.1, q1, 0.05, ka)
        b = D.SE3Density.from_particles(rng.normal(size=(300, 3)) * 0.1, q2, 0.07, kb)
        ref = D._pair_weights(a, b)[0]
        assert np.abs(D._pair_log_weights_uncached(a, b) - ref).max() < 1e-5, (ka, kb)


#: (experiment, translation error / size, rotation error deg, inlier fraction), 2 levels,
#: seed 0, with the code of 8b8468d
POSE_BEFORE = [("blobs", 0.023935, 1.866941, 0.496667), ("square", 0.006191, 1.393912, 0.5),
               ("triangle", 0.005364, 1.565191, 0.285714)]


@pytest.mark.parametrize("name,t_err,r_err,inliers", POSE_BEFORE)
def test_pose_estimates_unchanged(name, t_err, r_err, inliers):
    """The 2-level model's estimate in each noisy §V scene has the errors it had before."""
    from oac_drake.pose.model import HierarchicalModel
    from oac_drake.pose.synthetic import make_experiment, pose_errors

    exp = make_experiment(name, 0)
    m = HierarchicalModel(levels=2, seed=0).fit(*exp.reference.as_tuple())
    e = m.estimate_pose(*exp.noisy.as_tuple())
    te, re = pose_errors(e.transform, exp)
    assert te == pytest.approx(t_err, abs=2e-6) and re == pytest.approx(r_err, abs=2e-5)
    assert e.inlier_fraction == pytest.approx(inliers, abs=2e-6)


# ---------------------------------------------------------------------------------------------
# NIM-CLASS / NIM-CLASS^TD (paper B)

#: (top_down, rule, inhibition radius, sha256 of the packed (s, test, t) correctness array,
#: mean) of evaluate(s = 10, 40; t = 40; seed 0) on make_synthetic_ar13(5 classes, 128 px,
#: seed 3) — the data set as generated now (with the fair-protocol views) — run with the NIM
#: code of 8b8468d, before the optimisation
NIM_BEFORE = [(False, "histogram", 0.0, "6788a73e172b858b", 0.837083),
              (False, "histogram", 16.0, "a9bb8c33e1e6cba3", 0.832083),
              (False, "bayes", 0.0, "ee599391b79b7e28", 0.829167),
              (False, "bayes", 16.0, "f31e1f28ca08dee7", 0.821458),
              (True, "histogram", 0.0, "b951b7d1ccba58dc", 0.938333),
              (True, "histogram", 16.0, "897c56e97adbf361", 0.910833),
              (True, "bayes", 0.0, "68047f806b3dc9a3", 0.97125),
              (True, "bayes", 16.0, "714034a2dc8858d0", 0.911042)]


@pytest.fixture(scope="module")
def nim_synth(tmp_path_factory):
    from oac_drake.memory.ar13 import make_synthetic_ar13
    from oac_drake.memory.nim_features import FeatureParams, extract_image_features

    small = FeatureParams(patch_size=32, n_scales=3)
    ds = make_synthetic_ar13(tmp_path_factory.mktemp("nimspeed"), n_classes=5, size=128,
                             seed=3)
    study = [extract_image_features(ds.image(v), small) for v in ds.study]
    test = [extract_image_features(ds.image(v), small) for v in ds.test]
    return study, [v.label for v in ds.study], test, [v.label for v in ds.test]


@pytest.mark.parametrize("top_down,rule,radius,digest,mean", NIM_BEFORE)
def test_nim_sweep_unchanged(nim_synth, top_down, rule, radius, digest, mean):
    """Every (s, test image, t) cell of the sweep is correct or wrong exactly as before."""
    from oac_drake.memory.nim_class import NimParams, evaluate

    study, sl, test, tl = nim_synth
    out = evaluate(study, sl, test, tl, [10, 40], 40, top_down, seed=0,
                   params=NimParams(rule=rule, inhibition_radius=radius))
    assert float(out.mean()) == pytest.approx(mean, abs=1e-6)
    assert hashlib.sha256(np.packbits(out).tobytes()).hexdigest()[:16] == digest


@pytest.mark.parametrize("rule", ["histogram", "bayes"])
def test_batched_bottom_up_equals_step_by_step(nim_synth, rule):
    """NIM-CLASS's batched run gives the decisions, fixations and beliefs of t single steps."""
    from oac_drake.memory.nim_class import NimParams, NimSession, store

    study, sl, test, _ = nim_synth
    mem = store(study, sl, 30, rng=0, params=NimParams(rule=rule))
    for j, f in enumerate(test[:6]):
        a = NimSession(mem, f, False, rng=j)
        dec = a.run(35)
        b = NimSession(mem, f, False, rng=j)
        ref = []
        for _ in range(35):
            b.step()
            ref.append(b.decision)
        assert dec.tolist() == ref and a.fixations == b.fixations
        np.testing.assert_allclose(a.beliefs, b.beliefs, rtol=0, atol=1e-9)


def test_lazy_pair_plan_is_a_prefix_of_the_full_plan(nim_synth):
    """The lazily sorted plan's entries equal the full plan's (ties in ratio complete)."""
    from oac_drake.memory.nim_class import NimParams, store

    study, sl, _, _ = nim_synth
    mem = store(study, sl, 40, rng=1, params=NimParams())
    full = mem.pair_plan(1, 3)
    lazy = mem.lazy_pair_plan(3, 1)
    for n in (1, 100, 300, full.ip.size):
        lazy.ensure(n)
        k = lazy.ip.size
        assert k >= min(n, full.ip.size)
        assert np.array_equal(lazy.ip, full.ip[:k]) and np.array_equal(lazy.iq, full.iq[:k])
        assert np.array_equal(lazy.target, full.target[:k])


# ---------------------------------------------------------------------------------------------
# bench speed: the registry and its JSON


def test_speed_registry_and_strict_json(tmp_path, monkeypatch):
    """Rows are a registry a caller can extend; the report is strict JSON (NaN/inf -> null)."""
    from oac_drake.benchmarks import speed

    for name in ("mvbb", "fit_split", "cch_gng", "pose", "nim", "primitives"):
        assert name in speed.ROWS
    monkeypatch.setattr(speed, "ROWS", dict(speed.ROWS))

    @speed.register_row("dummy")
    def dummy(ctx):
        t, tp, _, out, _ = speed.timed_pair(lambda: 1, lambda: 2, ctx.repeats)
        return speed.make_row("dummy", t, "none", True, peer="p", peer_seconds=tp,
                              accuracy="x", accuracy_value=float("nan"),
                              details={"inf": float("inf"), "arr": np.arange(2)})

    out = tmp_path / "s.json"
    assert speed.main(["--rows", "dummy", "--repeats", "2", "--json", str(out)]) == 0
    d = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict {c}"))
    row = d["rows"][0]
    assert row["accuracy_value"] is None and row["details"] == {"inf": None, "arr": [0, 1]}
    assert row["ratio"] is not None and len(d["load_before"]) == 3
    assert speed.main(["--rows", "nope"]) == 2


def test_mvbb_meshes_row_times_first_calls_in_fresh_processes(tmp_path, monkeypatch):
    """The mvbb_meshes row's mesh set is fixed and in range (shipped, object, procedural and
    trimesh meshes of 300-10 000 vertices); each mesh is timed in fresh processes (the CLI's
    call), both volumes are reported, the volume ratio is ours / trimesh's, and the per-mesh
    table renders from a result."""
    from oac_drake.benchmarks import _speed_meshes as S
    from oac_drake.benchmarks import speed

    assert "_speed_meshes" in speed.load_row_modules() and callable(S.row_mvbb_meshes)
    meshes = S.mesh_set()
    kinds = {name.split("/")[0] for name in meshes}
    assert {"objects", "household", "object", "procedural", "trimesh"} <= kinds
    assert all(S.MIN_VERTICES <= len(m.vertices) <= S.MAX_VERTICES for m in meshes.values())
    assert max(len(m.vertices) for m in meshes.values()) > 5000
    files = S.write_meshes(tmp_path / "meshes")
    assert set(files) == set(meshes) and all(p.is_file() for p in files.values())
    one = {"trimesh/annulus": files["trimesh/annulus"]}
    (c,) = S.measure(one, repeats=1, seed=0)
    assert c["points"] == len(meshes["trimesh/annulus"].vertices)
    assert c["cold_seconds"] > 0 and c["trimesh_cold_seconds"] > 0
    assert c["volume_ratio"] == pytest.approx(c["volume"] / c["trimesh_volume"])
    assert c["volume_ratio"] <= 1 + 1e-6
    row = {"name": "mvbb_meshes", "accuracy_value": c["volume_ratio"],
           "details": {"cases": [c], "median_cold_ratio": c["cold_ratio"],
                       "median_warm_ratio": c["time_ratio"]}}
    table = speed.markdown({"rows": [row]}, "mvbb_meshes")
    assert "trimesh/annulus" in table and "**median**" in table
    assert "no `mvbb_meshes` row" in speed.markdown({"rows": []}, "mvbb_meshes")


def test_unseen_tables_row_projects_100_tables_from_its_sweep(monkeypatch):
    """The unseen_tables row runs bench unseen's own task on development tables with 2 workers
    and projects 100 tables from its rate: 4 tables in 600 s is 24 tables per hour, 250 min
    for 100 (goal <= 30 min not met); it counts births and born objects of the rows."""
    import itertools

    from oac_drake.benchmarks import _speed_unseen as su
    from oac_drake.benchmarks.speed import SpeedContext

    seen = {}

    def fake_run_tasks(fn, tasks, **kw):
        seen.update(fn=fn, tasks=tasks, kw=kw)
        return [dict(table=t["table"], objects=[dict(born=True), dict(born=False)],
                     births=[1], error=None) for t in tasks]

    clock = itertools.count(0.0, 600.0)
    monkeypatch.setattr("oac_drake.sweep.run_tasks", fake_run_tasks)
    monkeypatch.setattr(su.time, "perf_counter", lambda: next(clock))
    row = su.row_unseen_tables(SpeedContext())
    from oac_drake.benchmarks.unseen import unseen_table_task

    assert seen["fn"] is unseen_table_task and seen["kw"]["workers"] == 2
    assert [t["table"] for t in seen["tasks"]] == [0, 1, 2, 3]
    assert all(t["table"] < 1000 for t in seen["tasks"])          # development tables only
    assert row["seconds"] == 600.0
    assert row["accuracy_value"] == pytest.approx(24.0)
    assert row["details"]["minutes_for_100_tables"] == pytest.approx(250.0)
    assert row["passed"] is False
    assert (row["details"]["objects"], row["details"]["born"], row["details"]["births"]) == (8, 4, 4)
