"""Per-point propagated covariance against a Monte Carlo of the full (nonlinear) equation, closed
forms for single error sources, and the fast sigma against the full covariance."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from georef_helpers import T0_NS
from mls_georef.calibration import Calibration
from mls_georef.georef import PoseTable, ScanBatch, returns_from_batch
from mls_georef.params import NoiseModel
from mls_georef.uncertainty import consistency, point_covariance, point_sigma


def _spd(rng, scale):
    A = rng.standard_normal((3, 3))
    return scale**2 * (A @ A.T / 3 + 0.3 * np.eye(3))


def _setup(seed=0):
    rng = np.random.default_rng(seed)
    corr = np.eye(6)
    corr[0, 3] = corr[3, 0] = 0.5
    corr[2, 5] = corr[5, 2] = -0.4
    corr[4, 5] = corr[5, 4] = 0.3
    cal = Calibration(np.array([0.2563, -0.0957, -0.0653]), np.array([89.53, -0.63, 119.49]),
                      np.array([0.004, 0.003, 0.005]), np.array([0.15, 0.1, 0.2]), corr)
    t = np.array([T0_NS, T0_NS + 10_000_000], np.int64)
    q = Rotation.from_euler("xyz", [[0.05, -0.1, 0.7], [0.06, -0.1, 0.71]]).as_quat()
    cp = np.stack([_spd(rng, 0.01), _spd(rng, 0.02)])
    ca = np.stack([_spd(rng, np.radians(0.2)), _spd(rng, np.radians(0.3))])
    pt = PoseTable(t, np.array([[1.0, 2.0, 1.5], [1.012, 2.0, 1.5]]), q, cp, ca)
    noise = NoiseModel(range_sigma_m=0.005, range_knee_m=10.0, range_slope_ppm=500.0, angle_sigma_deg=0.05)
    steps = np.array([0, 100, 300, 540, 700, 900, 1080])
    r = np.full(1081, np.nan, np.float32)
    r[steps] = [2.0, 5.0, 9.0, 12.0, 20.0, 29.0, 7.0]
    ret = returns_from_batch(ScanBatch(np.array([T0_NS + 1_000_000]), r[None], None, -0.75 * np.pi,
                                       2 * np.pi / 1440, 0.025 / 1440 * 0.3))
    return cal, pt, noise, ret


def _monte_carlo(cal, pt, noise, ret, m=6000, seed=1):
    """m perturbed evaluations of the full nonlinear equation for every return (vectorized)."""
    rng = np.random.default_rng(seed)
    k, u = pt.locate(ret.t_ns)
    n = len(ret)
    p = np.tile(pt.positions(k, u), (m, 1))
    R = Rotation.from_quat(np.tile(pt.quaternions(k, u), (m, 1)))
    cp, ca = pt.covariances(k, u)
    dc = np.repeat(rng.standard_normal((m, 6)) @ np.linalg.cholesky(cal.covariance).T, n, axis=0)
    Rsb = Rotation.from_euler("xyz", cal.boresight_deg + np.degrees(dc[:, 3:]), degrees=True)
    d0, a0 = np.tile(ret.range_m, m), np.tile(ret.angle_rad, m)
    d = d0 + noise.range_sigma(d0) * rng.standard_normal(m * n)
    a = a0 + noise.angle_sigma_rad * rng.standard_normal(m * n)
    xs = np.stack([d * np.cos(a), d * np.sin(a), np.zeros(m * n)], -1)
    l = cal.lever_arm_m + dc[:, :3] + Rsb.apply(xs)
    dp = np.einsum("nij,nj->ni", np.tile(np.linalg.cholesky(cp), (m, 1, 1)), rng.standard_normal((m * n, 3)))
    dth = np.einsum("nij,nj->ni", np.tile(np.linalg.cholesky(ca), (m, 1, 1)), rng.standard_normal((m * n, 3)))
    return (p + dp + (Rotation.from_rotvec(dth) * R).apply(l)).reshape(m, n, 3)


def test_covariance_matches_monte_carlo_of_the_equation():
    cal, pt, noise, ret = _setup()
    C = point_covariance(ret, pt, cal, noise)
    samples = _monte_carlo(cal, pt, noise, ret)
    m = len(samples)
    for i in range(len(ret)):
        x = samples[:, i] - samples[:, i].mean(0)
        S = x.T @ x / (m - 1)
        # whitened scatter ≈ I (tolerance ~5 sigma of the sampling error of 6000 samples)
        L = np.linalg.cholesky(C[i])
        W = np.linalg.solve(L, np.linalg.solve(L, S).T)
        assert np.abs(W - np.eye(3)).max() < 0.1, (i, W)
        assert np.trace(S) / np.trace(C[i]) == pytest.approx(1.0, abs=0.06)


def test_fast_sigma_is_sqrt_trace_of_full_covariance():
    cal, pt, noise, _ = _setup()
    rng = np.random.default_rng(4)
    r = rng.uniform(0.5, 30, (3, 1081)).astype(np.float32)
    r[rng.random(r.shape) < 0.2] = np.nan
    ret = returns_from_batch(ScanBatch(T0_NS + np.array([0, 2_000_000, 4_000_000]), r, None, -0.75 * np.pi,
                                       2 * np.pi / 1440, 0.005 / 1440))
    C = point_covariance(ret, pt, cal, noise)
    s = point_sigma(ret, pt, cal, noise)
    np.testing.assert_allclose(s, np.sqrt(np.einsum("nii->n", C)), rtol=1e-10)
    for inc_cal in (True, False):
        for inc_traj in (True, False):
            nm = NoiseModel(angle_sigma_deg=0.02, include_calibration=inc_cal, include_trajectory=inc_traj)
            np.testing.assert_allclose(point_sigma(ret, pt, cal, nm),
                                       np.sqrt(np.einsum("nii->n", point_covariance(ret, pt, cal, nm))), rtol=1e-10)


def test_single_sources_in_closed_form():
    cal, pt, _, ret = _setup()
    # range noise only: sigma = sigma_d(d), along the beam
    nm = NoiseModel(angle_sigma_deg=0.0, include_calibration=False, include_trajectory=False)
    s = point_sigma(ret, pt, cal, nm)
    d = ret.range_m
    np.testing.assert_allclose(s, np.where(d <= 10, 0.005, 0.005 + 0.0005 * (d - 10)), rtol=1e-12)
    C = point_covariance(ret, pt, cal, nm)
    k, u = pt.locate(ret.t_ns)
    R = Rotation.from_quat(pt.quaternions(k, u))
    beam = R.apply((cal.R_sb @ np.stack([np.cos(ret.angle_rad), np.sin(ret.angle_rad), 0 * d])).T)
    np.testing.assert_allclose(C, (s**2)[:, None, None] * beam[:, :, None] * beam[:, None, :], atol=1e-15)
    # position only: the linearly interpolated cov_pos
    pt2 = PoseTable(pt.t_ns, pt.pos, pt.quat, pt.cov_pos, None)
    nm = NoiseModel(range_sigma_m=0.0, range_slope_ppm=0.0, angle_sigma_deg=0.0, include_calibration=False)
    C = point_covariance(ret, pt2, cal, nm)
    expect = pt.cov_pos[0] + u[:, None, None] * (pt.cov_pos[1] - pt.cov_pos[0])
    np.testing.assert_allclose(C, expect, atol=1e-15)
    # lever arm only: isotropic 4 mm lever arm -> sigma = 4 mm·√3 whatever the attitude
    cal_l = Calibration(cal.lever_arm_m, cal.boresight_deg, np.full(3, 0.004), np.zeros(3))
    nm = NoiseModel(range_sigma_m=0.0, range_slope_ppm=0.0, angle_sigma_deg=0.0, include_trajectory=False)
    np.testing.assert_allclose(point_sigma(ret, pt, cal_l, nm), 0.004 * np.sqrt(3), rtol=1e-12)
    # gamma only (rotation about base_link z): sigma = σγ · |e_z × v|
    cal_g = Calibration(cal.lever_arm_m, cal.boresight_deg, np.zeros(3), np.array([0, 0, 0.1]))
    v = (cal.R_sb @ np.stack([np.cos(ret.angle_rad), np.sin(ret.angle_rad), 0 * d])).T * d[:, None]
    np.testing.assert_allclose(point_sigma(ret, pt, cal_g, nm),
                               np.radians(0.1) * np.linalg.norm(np.cross([0, 0, 1.0], v), axis=1), rtol=1e-10)


def test_consistency_ratio():
    rng = np.random.default_rng(0)
    n = 20000
    sig = rng.uniform(0.005, 0.02, n)
    err = rng.standard_normal((n, 3)) * (sig / np.sqrt(3))[:, None]
    rng_m = rng.uniform(0, 30, n)
    c = consistency(err, sig, rng_m)
    assert c["ratio"] == pytest.approx(1.0, abs=0.03)
    assert all(abs(b["ratio"] - 1) < 0.06 for b in c["bins"]) and len(c["bins"]) == 5
    c2 = consistency(2 * err, sig, rng_m)
    assert c2["ratio"] == pytest.approx(2.0, abs=0.06)
