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


# ---------------------------------------------------------------------------------------------
# MVBB and fit-and-split (paper C)

@pytest.mark.parametrize("cells", [3, 16, 64])
def test_grid_coreset_kernel_equals_numpy(cells):
    """The compiled core set keeps exactly the points the numpy selection keeps (ties on a
    rounded grid included)."""
    from oac_drake.grasping import mvbb as M

    rng = np.random.default_rng(cells)
    for p in (rng.normal(size=(5000, 3)), np.round(rng.normal(size=(8000, 3)), 1),
              rng.uniform(-1, 1, (300, 3)) * [1.0, 0.2, 0.01]):
        q = p - p.mean(0)
        R = M.pca_frame(q)
        loc = R.T @ q.T
        lo = loc.min(axis=1, keepdims=True)
        span = np.maximum(loc.max(axis=1, keepdims=True) - lo, 1e-300)
        assert np.array_equal(M.grid_coreset(q, R, cells),
                              M._grid_coreset_numpy(loc, lo, span, cells))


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
