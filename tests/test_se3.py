"""SE(3) / quaternion helpers (oac_drake.geometry.se3, .quaternion)."""

import numpy as np
import pytest

from oac_drake.errors import InputError
from oac_drake.geometry import quaternion as qt
from oac_drake.geometry import se3


def test_matrix_roundtrip_and_product():
    rng = np.random.default_rng(0)
    q1, q2 = qt.random_uniform(50, rng), qt.random_uniform(50, rng)
    R1, R2 = qt.to_matrix(q1), qt.to_matrix(q2)
    assert np.allclose(np.einsum("nij,nkj->nik", R1, R1), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R1), 1.0)
    assert np.allclose(qt.to_matrix(qt.from_matrix(R1)), R1, atol=1e-12)
    assert np.allclose(qt.to_matrix(qt.multiply(q1, q2)), R1 @ R2, atol=1e-12)
    v = rng.normal(size=(50, 3))
    assert np.allclose(qt.rotate(q1, v), np.einsum("nij,nj->ni", R1, v), atol=1e-12)


def test_matches_drake_convention():
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    q = qt.normalize([0.3, -0.5, 0.2, 0.7])
    R = RotationMatrix(Quaternion(q)).matrix()
    assert np.allclose(qt.to_matrix(q), R, atol=1e-12)


def test_distance_is_a_metric_on_samples():
    rng = np.random.default_rng(1)
    a, b, c = (qt.random_uniform(2000, rng) for _ in range(3))
    dab, dbc, dac = qt.distance(a, b), qt.distance(b, c), qt.distance(a, c)
    assert np.all(dab >= 0) and np.all(dab <= np.pi + 1e-12)
    assert np.allclose(dab, qt.distance(b, a))
    assert np.allclose(qt.distance(a, a), 0, atol=1e-6)
    assert np.allclose(qt.distance(a, -a), 0, atol=1e-6)  # antipodal: same rotation
    assert np.all(dac <= dab + dbc + 1e-9)  # triangle inequality
    # distance equals the angle of the relative rotation matrix
    R = np.einsum("nji,njk->nik", qt.to_matrix(a), qt.to_matrix(b))
    ang = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert np.allclose(dab, ang, atol=1e-6)


@pytest.mark.parametrize("kappa", [2.0, 20.0, 200.0, 2000.0])
def test_vmf_concentrates_as_theory_says(kappa):
    rng = np.random.default_rng(2)
    mu = qt.normalize([0.2, 0.4, -0.1, 0.9])
    s = qt.sample_vmf(mu, kappa, 20000, rng, antipodal=False)
    assert np.allclose(np.linalg.norm(s, axis=1), 1.0)
    m = np.mean(s @ mu)
    assert m == pytest.approx(float(qt.vmf_mean_resultant(kappa)), abs=0.01)
    # antipodal samples give the same rotations
    s2 = qt.sample_vmf(mu, kappa, 20000, rng, antipodal=True)
    assert np.mean(np.abs(s2 @ mu)) == pytest.approx(np.mean(np.abs(s @ mu)), abs=0.01)


def test_vmf_normalizer_integrates_to_one():
    rng = np.random.default_rng(3)
    u = qt.random_uniform(200000, rng)  # uniform on S^3, surface area 2 pi^2
    for kappa in (0.0, 1.0, 10.0):
        mu = np.array([1.0, 0, 0, 0])
        val = np.mean(np.exp(qt.vmf_log_normalizer(kappa) + kappa * np.abs(u @ mu)
                             + np.log1p(np.exp(-2 * kappa * np.abs(u @ mu))) - np.log(2)))
        assert val * 2 * np.pi ** 2 == pytest.approx(1.0, rel=0.03)


def test_vmf_normalizer_asymptotic_branch_matches_bessel():
    from scipy import special

    k = np.array([41.0, 80.0, 500.0, 5e4])
    exact = np.log(k) - np.log(4 * np.pi ** 2) - (np.log(special.ive(1, k)) + k)
    assert np.allclose(qt.vmf_log_normalizer(k), exact, atol=1e-6)


def test_kappa_for_angle_gives_per_axis_spread():
    rng = np.random.default_rng(4)
    k = qt.kappa_for_angle(np.radians(5))
    s = qt.sample_vmf(qt.IDENTITY, k, 20000, rng)
    rv = qt.log_map(s)
    assert np.degrees(rv.std(0)).mean() == pytest.approx(5.0, rel=0.05)


def test_compose_invert_relative():
    rng = np.random.default_rng(5)
    p1, p2 = rng.normal(size=(10, 3)), rng.normal(size=(10, 3))
    q1, q2 = qt.random_uniform(10, rng), qt.random_uniform(10, rng)
    T1, T2 = se3.to_matrix(p1, q1), se3.to_matrix(p2, q2)
    pc, qc = se3.compose(p1, q1, p2, q2)
    assert np.allclose(se3.to_matrix(pc, qc), T1 @ T2)
    pi, qi = se3.invert(p1, q1)
    assert np.allclose(se3.to_matrix(pi, qi), np.linalg.inv(T1))
    pr, qr = se3.relative(p1, q1, p2, q2)
    assert np.allclose(se3.to_matrix(pr, qr), np.linalg.inv(T1) @ T2)
    p, q = se3.from_matrix(T1)
    assert np.allclose(se3.to_matrix(p, q), T1)


def test_average_is_antipodal_symmetric():
    rng = np.random.default_rng(6)
    mu = qt.normalize([0.5, 0.5, 0.5, -0.5])
    s = qt.sample_vmf(mu, 400.0, 500, rng, antipodal=True)
    assert qt.distance(qt.average(s), mu) < np.radians(1.0)
    m = qt.midpoint(qt.IDENTITY, qt.from_axis_angle([0, 0, 1], np.pi / 2))
    assert np.degrees(qt.distance(m, qt.IDENTITY)) == pytest.approx(45.0)


def test_bad_quaternions_raise():
    with pytest.raises(InputError, match="unit"):
        qt.as_quaternions([[1.0, 1.0, 0, 0]])
    with pytest.raises(InputError, match="zero"):
        qt.normalize([0, 0, 0, 0])
    with pytest.raises(InputError, match="NaN"):
        qt.as_quaternions([[np.nan, 0, 0, 0]])
    with pytest.raises(InputError, match="orthonormal"):
        se3.from_matrix(np.diag([2.0, 1, 1, 1]))
