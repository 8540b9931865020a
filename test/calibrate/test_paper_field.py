"""The paper-like field (8 planes, 10 stations, Table 1 variance factors as truth): estimates,
their σ against the network simulator's prediction and the paper's level, VCE, Monte Carlo."""
import numpy as np
import pytest

from mls_georef.calibrate.field import monte_carlo, predict, simulate_problem
from mls_georef.calibrate.ghm import adjust
from mls_georef.calibrate.vce import estimate_variance_components

DEG = np.degrees(1.0)


@pytest.fixture(scope="module")
def prediction(paper_field):
    return predict(paper_field)


def test_prediction_is_at_the_papers_level(prediction):
    s = prediction.sigma
    assert np.all(s[:3] <= 0.0045), s[:3]              # lever arms <= 4.5 mm
    assert np.all(s[3:] * DEG <= 0.12), s[3:] * DEG    # boresight <= 0.12°
    # the paper: correlations of the calibration parameters below ~35 % in a good field
    off = prediction.corr - np.eye(6)
    assert np.max(np.abs(off)) < 0.5


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_estimates_within_3_sigma_and_sigma_as_predicted(paper_field, prediction, seed):
    sim = simulate_problem(paper_field, np.random.default_rng(seed))
    res = adjust(sim.problem)
    est_sigma = res.sigma_calib(aposteriori=True)
    z = (res.calib - sim.truth_calib) / est_sigma
    assert np.all(np.abs(z) < 3), z
    ratio = est_sigma / prediction.sigma
    assert np.all(ratio < 1.1) and np.all(ratio > 1 / 1.1), ratio
    assert np.all(est_sigma[:3] <= 0.0045) and np.all(est_sigma[3:] * DEG <= 0.12)


def test_monte_carlo_matches_prediction_small(paper_field, prediction):
    n = 16
    mc = monte_carlo(paper_field, n, seed=5, predicted=prediction.sigma)
    assert np.all(np.abs(mc.ratio - 1) < mc.bound), (mc.ratio, mc.bound)
    assert np.all(np.abs(mc.bias_z) < 3.5), mc.bias_z


@pytest.mark.slow
def test_monte_carlo_matches_prediction_100(paper_field, prediction):
    mc = monte_carlo(paper_field, 100, seed=6, predicted=prediction.sigma)
    assert np.all(np.abs(mc.ratio - 1) < mc.bound), (mc.ratio, mc.bound)
