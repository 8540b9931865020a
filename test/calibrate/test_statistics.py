"""Redundancy bookkeeping and the statistics of the adjustment."""
import numpy as np

from mls_georef.calibrate.field import simulate_problem
from mls_georef.calibrate.ghm import OUTLIER_THRESHOLD, adjust
from mls_georef.calibrate.observations import TlsCartesianObs


def test_sum_of_partial_redundancies_equals_redundancy(paper_field):
    sim = simulate_problem(paper_field, np.random.default_rng(2))
    p = sim.problem
    # mix in Cartesian TLS points with a full covariance (correlated components)
    xyz = p.tls_polar.xyz()[::7]
    c = np.array([[4e-6, 1e-6, 0], [1e-6, 3e-6, 5e-7], [0, 5e-7, 2e-6]])
    p.tls_cart = TlsCartesianObs(xyz, c, p.tls_polar.plane[::7])
    res = adjust(p)
    b = p.laser.n + p.tls_polar.n + p.tls_cart.n + 6 * p.n_stations
    u = 6 + 4 * p.n_planes + 6 * p.n_stations
    assert res.redundancy == b - u + p.n_planes
    total = sum(o.r.sum() for o in res.obs.values())
    assert abs(total - res.redundancy) < 1e-6 * res.redundancy
    assert abs(res.sum_partial_redundancies - res.redundancy) < 1e-6 * res.redundancy
    for kind, o in res.obs.items():
        # uncorrelated observations: 0 <= r_i <= 1; correlated components (the Cartesian points'
        # full covariance) may have negative diagonal entries of Q_vv P, their sum per point may not
        r = o.r.sum(1, keepdims=True) if kind == "tls_cart" else o.r
        assert np.all(r > -1e-9) and np.all(r < 1 + 1e-9), kind
    # Hauptprobe: the conditions hold at the adjusted values
    assert res.max_misclosure < 1e-9


def test_covariance_is_consistent_and_global_test_accepts_true_model(paper_field):
    sim = simulate_problem(paper_field, np.random.default_rng(3))
    res = adjust(sim.problem)
    corr = res.correlation()
    assert np.allclose(np.diag(corr), 1) and np.all(np.abs(corr) <= 1 + 1e-12)
    assert np.all(np.linalg.eigvalsh(res.Qxx[:6, :6]) > 0)
    gt = res.global_test()
    assert gt["accepted"], gt
    assert abs(res.sigma0_sq - 1) < 4 * np.sqrt(2 / res.redundancy)


def test_gross_error_is_flagged_by_normalised_residual(paper_field):
    sim = simulate_problem(paper_field, np.random.default_rng(4))
    p = sim.problem
    i = int(np.argmax(p.laser.plane == 0))
    p.laser.d[i] += 0.02          # 25 σ range blunder
    res = adjust(p)
    nres = res.obs["laser"].nres[:, 0]
    assert np.argmax(nres) == i and nres[i] > OUTLIER_THRESHOLD
    assert res.groups["laser_d"].n_outliers >= 1
    assert not res.global_test()["accepted"]


def test_points_per_plane_and_station_are_counted(paper_field):
    sim = simulate_problem(paper_field, None)
    res = adjust(sim.problem)
    pps = res.points_per_plane_station
    assert pps.sum() == sim.problem.laser.n
    for j in range(pps.shape[0]):
        for k in range(pps.shape[1]):
            assert pps[j, k] == np.sum((sim.problem.laser.plane == j) & (sim.problem.laser.station == k))
    assert np.all((pps > 0).sum(0) >= 2)     # every station sees >= 2 planes (paper: 2-6)
