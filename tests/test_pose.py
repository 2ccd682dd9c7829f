"""Paper A: SE(3) densities, NBP messages, hierarchical model, pose estimation."""

import numpy as np
import pytest

from oac_drake.errors import InputError
from oac_drake.geometry import quaternion as qt
from oac_drake.pose.density import SE3Density, product_pair_mean, sample_product
from oac_drake.pose.model import Feature, HierarchicalModel, Potential
from oac_drake.pose.synthetic import make_experiment, pose_errors

STIFF = 1e6  # κ of (almost) fixed orientations: the position part is then purely Gaussian
FAST = 150  # particles per message in the tests (the default, 300, is twice as accurate, 4x slower)


def _gauss_density(rng, mean, sd, n, sigma):
    p = rng.normal(mean, sd, (n, 3))
    return SE3Density.from_particles(p, np.tile(qt.IDENTITY, (n, 1)), sigma, STIFF)


def test_density_evaluation_matches_gaussian():
    d = SE3Density.from_particles(np.zeros((1, 3)), [qt.IDENTITY], 0.5, 50.0)
    x = np.array([[0.3, -0.2, 0.1]])
    expect = (-0.5 * np.sum(x ** 2) / 0.25 - 1.5 * np.log(2 * np.pi * 0.25)
              + qt.vmf_log_normalizer(50.0) + 50.0 + np.log1p(np.exp(-100.0)) - np.log(2))
    assert d.log_pdf(x, [qt.IDENTITY])[0] == pytest.approx(float(expect))
    assert d.log_pdf(x, [-qt.IDENTITY])[0] == pytest.approx(float(expect))  # q ~ -q


def test_product_of_two_gaussians_is_analytic():
    rng = np.random.default_rng(0)
    a = _gauss_density(rng, [0, 0, 0], 0.5, 1500, 0.1)
    b = _gauss_density(rng, [1, 0.5, 0], 0.3, 1500, 0.1)
    va, vb = 0.5 ** 2 + 0.1 ** 2, 0.3 ** 2 + 0.1 ** 2  # particle spread + kernel
    mean = (vb * np.array([0, 0, 0]) + va * np.array([1, 0.5, 0])) / (va + vb)
    var = va * vb / (va + vb)
    s = sample_product([a, b], 4000, rng)
    assert np.allclose(s.positions.mean(0), mean, atol=0.04)
    assert np.allclose(s.positions.var(0), var, rtol=0.15)
    pm, _ = product_pair_mean(a, b)
    assert np.allclose(pm, mean, atol=0.04)
    # three factors go through importance sampling: still the analytic product
    c = _gauss_density(rng, [0.5, 0.0, 0.0], 0.4, 1500, 0.1)
    vc = 0.4 ** 2 + 0.1 ** 2
    prec = 1 / va + 1 / vb + 1 / vc
    mean3 = (np.array([1, 0.5, 0]) / vb + np.array([0.5, 0, 0]) / vc) / prec
    s3 = sample_product([a, b, c], 3000, rng, n_candidates=12000)
    assert np.allclose(s3.positions.mean(0), mean3, atol=0.05)
    assert np.allclose(s3.positions.var(0), 1 / prec, rtol=0.2)


def test_bp_message_on_two_node_model_matches_analytic_gaussian():
    """m_ij of Eq. 2 for child evidence N(μ, s²) and ψ with relative translation N(d, r²):
    the parent message is N(μ - d, s² + σ_φ² + r² + σ_ψ²) (identity rotations)."""
    rng = np.random.default_rng(1)
    mu, s, d, r = np.array([1.0, 2.0, 3.0]), 0.2, np.array([0.5, -0.3, 0.1]), 0.15
    sig_phi, sig_psi = 0.05, 0.04
    m = HierarchicalModel(levels=1, n_particles=6000, seed=0)
    obs = rng.normal(mu, s, (3000, 3))
    ident = np.tile(qt.IDENTITY, (3000, 1))
    m.features = [Feature(0, 0, (), [1], 0, obs, ident, sig_phi, STIFF),
                  Feature(1, 1, (0,), [], None, obs, ident, 0.1, STIFF)]
    rel = rng.normal(d, r, (3000, 3))
    m.potentials = {(1, 0): Potential(1, 0, rel, ident, sig_psi, STIFF)}
    m.edge_bandwidth = {(0, 1): (0.1, STIFF), (1, 0): (0.1, STIFF)}
    evidence = {0: SE3Density.from_particles(obs, ident, sig_phi, STIFF)}
    msgs, stats = {}, {"min_ess": np.inf}
    m._send(0, 1, evidence, msgs, rng, stats)
    up = msgs[(0, 1)]
    assert np.allclose(up.positions.mean(0), mu - d, atol=0.02)
    assert np.allclose(up.positions.var(0), s ** 2 + sig_phi ** 2 + r ** 2 + sig_psi ** 2,
                       rtol=0.1)
    # downward message from a parent whose belief is that message: x_c = x_p ∘ r
    msgs2 = {}
    m._send(1, 0, {1: up}, msgs2, rng, stats)
    down = msgs2[(1, 0)]
    assert np.allclose(down.positions.mean(0), mu, atol=0.03)


def test_one_level_model_recovers_known_rigid_motion():
    exp = make_experiment("blobs", seed=3)
    m = HierarchicalModel(n_particles=FAST, levels=1, seed=0, refine_iterations=0)
    m.fit(*exp.reference.as_tuple())
    assert len(m.top_features) == 3
    est = m.estimate_pose(*exp.clean.as_tuple())
    te, re = pose_errors(est.transform, exp)
    assert te < 0.1 and re < 5.0
    assert est.transform.shape == (4, 4)
    assert est.rotation_spread_deg < 10.0
    # rigidly moved reference observations: BP is equivariant (same random stream, samplers
    # drawn in the particles' own frames), so only floating-point noise separates the two runs
    moved = exp.reference.transformed(exp.T)
    te2, re2 = pose_errors(m.estimate_pose(*moved.as_tuple()).transform, exp)
    assert te2 < 0.03 and re2 < 1.5


def test_seeded_runs_are_reproducible():
    exp = make_experiment("blobs", seed=1)
    a = HierarchicalModel(n_particles=FAST, levels=2, seed=5).fit(*exp.reference.as_tuple())
    b = HierarchicalModel(n_particles=FAST, levels=2, seed=5).fit(*exp.reference.as_tuple())
    ea, eb = a.estimate_pose(*exp.noisy.as_tuple()), b.estimate_pose(*exp.noisy.as_tuple())
    assert np.array_equal(ea.transform, eb.transform)
    assert np.array_equal(ea.coarse_transform, eb.coarse_transform)
    assert np.array_equal(a.estimate_pose(*exp.noisy.as_tuple()).transform, ea.transform)
    c = HierarchicalModel(n_particles=FAST, levels=2, seed=6).fit(*exp.reference.as_tuple())
    assert not np.array_equal(c.estimate_pose(*exp.noisy.as_tuple()).coarse_transform,
                              ea.coarse_transform)


def test_truncated_model_equals_model_fit_with_fewer_levels():
    exp = make_experiment("blobs", seed=2)
    full = HierarchicalModel(n_particles=FAST, levels=3, seed=1).fit(*exp.reference.as_tuple())
    small = HierarchicalModel(n_particles=FAST, levels=1, seed=1).fit(*exp.reference.as_tuple())
    t = full.truncated(1)
    assert [f.children for f in t.features] == [f.children for f in small.features]
    assert np.array_equal(t.estimate_pose(*exp.clean.as_tuple()).transform,
                          small.estimate_pose(*exp.clean.as_tuple()).transform)


@pytest.mark.parametrize("name", ["square", "triangle"])
def test_noisy_scene_pose_within_goal(name):
    exp = make_experiment(name, seed=0)
    m = HierarchicalModel(n_particles=FAST, levels=2, seed=0).fit(*exp.reference.as_tuple())
    est = m.estimate_pose(*exp.noisy.as_tuple())
    te, re = pose_errors(est.transform, exp)
    assert te <= 0.05 and re <= 5.0
    assert 0.0 < est.inlier_fraction < 1.0  # the foreign object / clutter were rejected


def test_meta_features_sit_between_children():
    exp = make_experiment("square", seed=0)
    m = HierarchicalModel(n_particles=FAST, levels=1, seed=0).fit(*exp.reference.as_tuple())
    for f in m.features:
        if f.level == 1:
            a, b = (m.features[c] for c in f.children)
            mid = 0.5 * (a.positions.mean(0) + b.positions.mean(0))
            assert np.linalg.norm(f.positions.mean(0) - mid) < 0.1
            assert (f.index, a.index) in m.potentials and (f.index, b.index) in m.potentials
    assert len([f for f in m.features if f.level == 1]) == 4  # k = number of classes


def test_appearance_codebook_replaces_labels():
    rng = np.random.default_rng(0)
    exp = make_experiment("blobs", seed=0)
    centers = np.array([[0.9, 0.1, 0.1], [0.1, 0.9, 0.1], [0.1, 0.1, 0.9]])
    app_ref = centers[exp.reference.classes] + rng.normal(0, 0.03, (len(exp.reference), 3))
    app_scene = centers[exp.clean.classes] + rng.normal(0, 0.03, (len(exp.clean), 3))
    m = HierarchicalModel(n_particles=FAST, levels=1, seed=0)
    m.fit(exp.reference.positions, exp.reference.quaternions, appearance=app_ref, n_classes=3)
    assert m.codebook is not None and m.codebook.n_classes == 3
    est = m.estimate_pose(exp.clean.positions, exp.clean.quaternions, appearance=app_scene)
    te, re = pose_errors(est.transform, exp)
    assert te < 0.05 and re < 5.0


def test_bad_input_is_reported_clearly():
    exp = make_experiment("blobs", seed=0)
    p, q, c = exp.reference.as_tuple()
    m = HierarchicalModel(n_particles=FAST, levels=1)
    with pytest.raises(InputError, match="unit quaternions"):
        m.fit(p, q * 2.0, c)
    with pytest.raises(InputError, match="class 7 has 1 observation"):
        m.fit(np.vstack([p, [[0, 0, 0]]]), np.vstack([q, [qt.IDENTITY]]), np.append(c, 7))
    with pytest.raises(InputError, match="positions must have shape"):
        m.fit(p[:, :2], q, c)
    with pytest.raises(InputError, match="classes must have shape"):
        m.fit(p, q, c[:-1])
    with pytest.raises(InputError, match="at least 2 classes"):
        m.fit(p, q, np.zeros_like(c))
    with pytest.raises(InputError, match="fit"):
        m.estimate_pose(p, q, c)
    m.fit(p, q, c)
    with pytest.raises(InputError, match="no observation has a class of the model"):
        m.estimate_pose(p, q, c + 10)
    with pytest.raises(InputError, match="levels"):
        HierarchicalModel(levels=-1)
    # fewer observations than particles is fine: messages sample the kernel density of the
    # observations (with replacement + kernel jitter); here 2 observations of class 1
    sp, sq, sc = exp.clean.as_tuple()
    few = np.flatnonzero(sc == 1)[2:]
    keep2 = np.setdiff1d(np.arange(len(sc)), few)
    est = m.estimate_pose(sp[keep2], sq[keep2], sc[keep2])
    assert np.all(np.isfinite(est.transform))
    # a class missing from the scene (occluded part) is fine: it is inferred from the others
    keep = c != 0
    est = m.estimate_pose(*[a[keep] for a in exp.clean.transformed(np.eye(4)).as_tuple()])
    assert np.all(np.isfinite(est.transform))


def test_cli_pose_writes_json(tmp_path):
    import json

    from oac_drake.cli import main

    out = tmp_path / "pose.json"
    assert main(["pose", "--experiment", "blobs", "--levels", "1", "--particles", "150",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["translation_error"] < 0.05 and len(d["transform"]) == 4


def test_fpfh_baselines_geometry_only_vs_with_classes():
    """The positions-only FPFH + RANSAC + ICP baseline recovers a non-symmetric object from its
    clean scene but confuses the square with itself turned (its four edges look alike without
    classes); given the classes, the same pipeline (class-restricted RANSAC, class-aware ICP)
    recovers the square in noisy scenes within 5 % of its size and 5°.

    Run in a child process with one OpenMP thread: Open3D's RANSAC draws its samples from one
    shared generator in parallel threads, so with several threads its result depends on their
    scheduling (a loaded machine gave the labelled square a 5.9 m error once) even with a
    seed; with one thread it is the same on every run."""
    import os
    import subprocess
    import sys

    code = "import test_pose; test_pose._fpfh_checks()"
    r = subprocess.run([sys.executable, "-c", code], cwd=os.path.dirname(__file__),
                       env={**os.environ, "OMP_NUM_THREADS": "1"}, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]


def _fpfh_checks():
    from oac_drake.benchmarks.pose import make_scene
    from oac_drake.pose.baseline import fpfh_ransac_icp
    from oac_drake.registration import labelled_fpfh_ransac_icp

    e = make_scene("lshape", 2)
    r = fpfh_ransac_icp(e.reference.positions, e.clean.positions, 0.1 * e.size, seed=0)
    t, a = pose_errors(r.transform, e)
    assert t < 0.06 and a < 5.0
    assert np.allclose(r.transform[:3, :3] @ r.transform[:3, :3].T, np.eye(3), atol=1e-6)
    for seed in (3, 4):
        e = make_scene("square", seed)
        plain = fpfh_ransac_icp(e.reference.positions, e.noisy.positions, 0.1 * e.size, seed=0)
        assert pose_errors(plain.transform, e)[1] > 45.0          # a turned square
        lab = labelled_fpfh_ransac_icp(e.reference.positions, e.reference.classes,
                                       e.noisy.positions, e.noisy.classes, 0.1 * e.size, seed=0)
        t, a = pose_errors(lab.transform, e)
        assert t < 0.05 and a < 5.0
    with pytest.raises(InputError, match="one label per point"):
        labelled_fpfh_ransac_icp(e.reference.positions, e.reference.classes[:-1],
                                 e.noisy.positions, e.noisy.classes, 0.1)


def test_non_symmetric_objects_have_no_rotational_symmetry():
    """lshape and hook do not map onto themselves under a half turn about any of their
    principal axes (so geometry alone determines their pose), while the square does: the mean
    distance of the turned points to the originals, in units of the points' own spacing."""
    from oac_drake.benchmarks.pose import make_scene
    from scipy.spatial import cKDTree

    def best_self_match(X):
        c = X.mean(0)
        _, _, Vt = np.linalg.svd(X - c)
        scores = []
        for ax in Vt:
            R = 2 * np.outer(ax, ax) - np.eye(3)             # half turn about ax
            Y = (X - c) @ R.T + c
            scores.append(np.mean(cKDTree(X).query(Y)[0]))
        return min(scores)

    def spacing(X):
        return np.mean(cKDTree(X).query(X, k=2)[0][:, 1])

    for name in ("lshape", "hook"):
        X = make_scene(name, 1).reference.positions
        assert best_self_match(X) > 2.5 * spacing(X)
    X = make_scene("square", 1).reference.positions
    assert best_self_match(X) < 1.5 * spacing(X)