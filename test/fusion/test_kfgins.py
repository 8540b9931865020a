"""A short segment of the KF-GINS MEMS reference run (simulated with known truth)."""
from pathlib import Path

import numpy as np
import pytest

from mls_fusion import kfgins
from mls_fusion.evaluation import error_series, errors_against_truth

DATA = Path("/work/shared/data/gins-mems-15min")
END = 456470.0
pytestmark = pytest.mark.skipif(not (DATA / "IMU.txt.xz").exists(), reason="KF-GINS reference data not present")


@pytest.fixture(scope="module")
def data():
    return kfgins.load(DATA / "IMU.txt.xz", DATA / "GNSS-RTK.txt", DATA / "truth-10hz.nav.xz")


@pytest.fixture(scope="module")
def full(data):
    fwd, sm, f = kfgins.run(data, end_sow=END)
    truth = kfgins.truth_trajectory(data.truth, fwd.origin)
    return fwd, sm, f, truth


def test_forward_accuracy_and_consistency(full):
    fwd, sm, f, truth = full
    e = errors_against_truth(fwd, truth, start_ns=fwd.start_ns)
    assert e["epochs"] > 1600
    assert e["horizontal_rms_m"] < 0.015 and e["vertical_rms_m"] < 0.02
    assert e["roll_rms_deg"] < 0.01 and e["pitch_rms_deg"] < 0.01 and e["yaw_rms_deg"] < 0.35
    assert 1.0 < e["nees_pos_mean"] < 6.0 and 1.0 < e["nees_att_mean"] < 6.0
    assert f.counters["gnss_used"] >= 165


def test_rts_improves_on_forward(full):
    fwd, sm, f, truth = full
    ef = errors_against_truth(fwd, truth, start_ns=fwd.start_ns)
    es = errors_against_truth(sm, truth, start_ns=fwd.start_ns)
    for k in ("horizontal_rms_m", "vertical_rms_m", "roll_rms_deg", "pitch_rms_deg", "yaw_rms_deg",
              "horizontal_max_m", "yaw_max_deg"):
        assert es[k] < ef[k], k
    assert es["horizontal_rms_m"] < 0.7 * ef["horizontal_rms_m"]
    assert np.array_equal(sm.t_ns, fwd.t_ns)


def test_outage_bridged_and_smoothed(data):
    gap = (kfgins.sow_ns(456420.0), kfgins.sow_ns(456445.0))
    keep = (data.gnss_t_ns <= gap[0]) | (data.gnss_t_ns >= gap[1])
    d2 = kfgins.KfginsData(data.imu_t_ns, data.dtheta_flu, data.dvel_flu, data.gnss_t_ns[keep],
                           data.gnss_lat_deg[keep], data.gnss_lon_deg[keep], data.gnss_h_m[keep],
                           data.gnss_cov_enu[keep], data.truth)
    fwd, sm, f = kfgins.run(d2, end_sow=END)
    truth = kfgins.truth_trajectory(data.truth, fwd.origin)
    sf = error_series(fwd, truth, gap[0], gap[1] - 1)
    ss = error_series(sm, truth, gap[0], gap[1] - 1)
    hf = np.hypot(sf["dpos"][:, 0], sf["dpos"][:, 1])
    hs = np.hypot(ss["dpos"][:, 0], ss["dpos"][:, 1])
    assert hf.max() > 0.05                       # the INS drifts in the gap ...
    assert hs.max() * 4 <= hf.max()              # ... and the smoother cuts the worst drift >= 4x
    sig = np.sqrt(fwd.slice(gap[0], gap[1] - 1).cov_pos[:, 0, 0])
    assert sig[-1] > 5 * sig[0]                  # the covariance grows through the outage
    assert np.mean(sf["nees_pos"]) < 9.0
