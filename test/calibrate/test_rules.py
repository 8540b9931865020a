"""The paper's rules of thumb with only station-pose noise (the exemplary system
[σxyz σφθ σψ] = [0.01 m 0.05° 0.1°], laser and TLS nearly exact): the calibration is the mean of
#ST replicates, σ_lev,bor ≈ σ_att,pos/√#ST and r_att,pos ≈ 1 − 1/#ST."""
from dataclasses import replace

import numpy as np
import pytest

from mls_georef.calibrate.field import monte_carlo, predict

EXEMPLARY = {"pose_xyz": 0.01, "pose_rp": np.radians(0.05), "pose_yaw": np.radians(0.1),
             "laser_d": 2e-6, "laser_a": np.radians(2e-5), "tls_se": 1e-6,
             "tls_ze": np.radians(1e-5), "tls_re": np.radians(1e-5)}


def _field(paper_field, n_st):
    idx = [i % 10 for i in range(n_st)]
    fs = paper_field.with_stations(idx)
    return replace(fs, station_names=[f"ST{i + 1}" for i in range(n_st)], sigma=dict(EXEMPLARY),
                   truth_sigma=dict(EXEMPLARY), tie_yaw=False)


@pytest.mark.parametrize("n_st", [4, 10, 25])
def test_sigma_and_redundancy_rules(paper_field, n_st):
    p = predict(_field(paper_field, n_st))
    traj = np.array([0.01, 0.01, 0.01, np.radians(0.05), np.radians(0.05), np.radians(0.1)])
    ratio = p.sigma * np.sqrt(n_st) / traj
    # lever arms <-> σxyz exactly; α, β <-> σφθ and γ <-> σψ up to the stations' tilts
    # (a yaw error tilted by ~10° leaks sin(10°)·σψ into the horizontal axes)
    np.testing.assert_allclose(ratio[:3], 1.0, atol=0.01)
    np.testing.assert_allclose(ratio[3:], 1.0, atol=0.12)
    r_pose = np.concatenate([p.r_pos, p.r_att], 1)
    np.testing.assert_allclose(r_pose.mean(), 1 - 1 / n_st, atol=0.01)
    np.testing.assert_allclose(r_pose, 1 - 1 / n_st, atol=0.06)


def test_pose_noise_only_monte_carlo(paper_field):
    fs = _field(paper_field, 10)
    p = predict(fs)
    mc = monte_carlo(fs, 16, seed=3, predicted=p.sigma, noise_groups={"pose_xyz", "pose_rp", "pose_yaw"})
    assert np.all(np.abs(mc.ratio - 1) < mc.bound), mc.ratio
