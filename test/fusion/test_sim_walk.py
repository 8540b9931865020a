"""The project's simulated walk (mls_sim): accuracy targets, bag processing, consistency."""
import numpy as np
import pytest
from scipy.stats import chi2

sim = pytest.importorskip("mls_sim.simulate")

from mls.config import parse_system  # noqa: E402
from mls_fusion.evaluation import error_series, errors_against_truth  # noqa: E402
from mls_fusion.offline import run_bag, run_events, streams_events  # noqa: E402
from mls_fusion.params import params_from_system  # noqa: E402


def walk(seed=None, duration_s=None, forward_only=False, rate_hz=20.0):
    st = sim.sensor_streams(None, seed=seed, duration_s=duration_s)
    system = parse_system(sim.system_yaml(st.scenario))
    truth = sim.truth_trajectory(st.scenario, rate_hz=rate_hz)
    res = run_events(streams_events(st), params_from_system(system), system.map_origin,
                     forward_only=forward_only, truth=truth)
    return res, truth


@pytest.mark.slow
def test_default_walk_targets():
    res, truth = walk()
    e = res.errors["forward"]
    assert e["roll_rms_deg"] <= 0.02 and e["pitch_rms_deg"] <= 0.02 and e["yaw_rms_deg"] <= 0.1
    assert e["horizontal_rms_m"] <= 0.010 and e["vertical_rms_m"] <= 0.015
    s = res.errors["smoothed"]
    for k in ("horizontal_rms_m", "vertical_rms_m", "roll_rms_deg", "pitch_rms_deg", "yaw_rms_deg"):
        assert s[k] < e[k], k
    st = res.statistics
    assert st["gnss_late"] > 500            # RTK arrives 30-80 ms late and is applied at its epoch
    assert st["init_static"] == 1 and st["zupt_used"] > 50
    assert abs(st["gnss_nis_mean"] - 3.0) < 0.5 and abs(st["baseline_nis_mean"] - 3.0) < 0.5
    t = res.forward.t_ns
    assert np.all(t % 10_000_000 == 0) and np.all(np.diff(t) == 10_000_000)


@pytest.mark.slow
def test_run_bag_forward_only_is_the_same_code_path(tmp_path):
    bag = tmp_path / "walk"
    sim.simulate(None, bag, duration_s=24.0, progress=False, truth_points=False)
    r1 = run_bag(bag, forward_only=True, progress=False)
    r2 = run_bag(bag, forward_only=False, progress=False)
    assert not r1.smoothed and r2.smoothed
    assert np.array_equal(r1.trajectory.t_ns, r2.forward.t_ns)
    assert np.array_equal(r1.trajectory.pos_map, r2.forward.pos_map)
    assert np.array_equal(r1.trajectory.att_bn.as_quat(), r2.forward.att_bn.as_quat())
    assert r1.origin_source == "system YAML"
    e = r2.errors["forward"]
    assert e["horizontal_rms_m"] < 0.02 and e["roll_rms_deg"] < 0.1
    rep = r2.report()
    assert rep["trajectory"] == "smoothed" and rep["input_counts"]["imu"] > 4000


@pytest.mark.slow
def test_monte_carlo_consistency():
    """NEES of position and attitude averaged over N = 10 seeds inside the two-sided 95 % interval of
    chi2(3N)/N at >= 90 % of the epochs."""
    N = 10
    pos, att = [], []
    for seed in range(1, N + 1):
        res, truth = walk(seed=seed, duration_s=70.0, forward_only=True, rate_hz=10.0)
        s = error_series(res.forward, truth)
        pos.append(s["nees_pos"])
        att.append(s["nees_att"])
    n = min(map(len, pos))
    P = np.mean([a[:n] for a in pos], 0)
    A = np.mean([a[:n] for a in att], 0)
    lo, hi = chi2.ppf(0.025, 3 * N) / N, chi2.ppf(0.975, 3 * N) / N
    assert n > 400
    assert np.mean((P >= lo) & (P <= hi)) >= 0.9
    assert np.mean((A >= lo) & (A <= hi)) >= 0.9
