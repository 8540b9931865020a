"""Scenario files: clear errors naming the key; the default loads and meets its figures."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from mls_sim.scenario import ScenarioError, load_scenario
from mls_sim.simulate import sensor_streams


def _write(tmp_path, doc) -> str:
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(doc))
    return str(p)


@pytest.mark.parametrize("doc, key, what", [
    ({"imu": {"rate_hz": 200.0, "gyro_noise": 1.0}}, "imu.gyro_noise", "unknown key"),
    ({"imu": {"rate_khz": 0.2}}, "imu.rate_khz", "wrong unit"),
    ({"gnss": {"sigma_h_cm": 1.0}}, "gnss.sigma_h_cm", "wrong unit"),
    ({"imu": {"rate_hz": -5.0}}, "imu.rate_hz", "below the minimum"),
    ({"magnetometer": {"rate_hz": 0.0}}, "magnetometer.rate_hz", "below the minimum"),
    ({"hokuyo": {"range_noise_m": -0.001}}, "hokuyo.range_noise_m", "below the minimum"),
    ({"walk": {"legs": [{"kind": "stand"}]}}, "walk.legs[0].duration_s", "positive duration"),
    ({"walk": {"legs": [{"kind": "jump", "duration_s": 1.0}]}}, "walk.legs[0].kind", "not one of"),
    ({"scene": {"poles": [{"x_m": 0, "y_m": 0, "radius_m": 0.1, "height_cm": 300}]}},
     "poles[0].height_cm", "wrong unit"),
    ({"gnss": {"outages": [{"start_s": 10.0, "end_s": 5.0}]}}, "gnss.outages[0].end_s", "after start_s"),
    ({"start_utc": "yesterday"}, "start_utc", "ISO 8601"),
    ({"walk": {"legs": []}}, "walk.legs", "at least 1"),
    ({"gnss": {"baseline_body_m": [0, 0, 0]}}, "gnss.baseline_body_m", "at least 0.1 m"),
    ({"imu": {"rate_hz": "200 Hz"}}, "imu.rate_hz", "units belong in the key"),
])
def test_bad_scenario_names_the_key(tmp_path, doc, key, what):
    path = _write(tmp_path, doc)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert key in msg and what in msg and path in msg, msg


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "nope.yaml")


def test_default_scenario_is_the_documented_walk(default_scenario):
    sc = default_scenario
    st = sensor_streams(sc, noise=False)
    m = st.motion
    assert 100.0 <= m.duration_s <= 120.0
    t = np.arange(0.0, m.duration_s, 0.05)
    k = m.kinematics(t)
    still = t < 20.0
    assert np.abs(k.vel[still]).max() < 1e-6 and np.abs(k.rpy_dot[still]).max() < 1e-6
    assert np.degrees(np.abs(k.rpy[still, :2])).max() < 5.0          # within a few degrees of level
    speed = np.linalg.norm(k.vel[:, :2], axis=1)
    walking = speed > 0.5
    assert 1.1 < np.median(speed[walking]) < 1.3
    yaw = np.unwrap(k.rpy[:, 2])
    assert abs(abs(yaw[-1] - yaw[0]) - np.pi) < 0.2                     # turned and walked back
    bob = k.pos[walking, 2]
    assert 0.02 < bob.max() - bob.min() < 0.15                          # step bobbing of a few cm


def test_default_figures_mean_range_and_returns(default_scenario):
    """Over the whole default walk (every 8th rotation): mean range < 10 m, >= 40 % returns."""
    st = sensor_streams(default_scenario, noise=True)
    n = ok = 0
    s = 0.0
    for ch in st.scans(scans_per_chunk=40, every=8):
        f = np.isfinite(ch.ranges)
        n += f.size
        ok += f.sum()
        s += ch.ranges[f].sum(dtype=np.float64)
    assert n > 400 * 1081
    assert s / ok < 10.0
    assert ok / n >= 0.40


def test_shipped_scenarios_load_and_extend_the_default(tmp_path):
    from mls_sim.scenario import default_scenario_path

    d = default_scenario_path().parent
    base = load_scenario(d / "default.yaml")
    deg = load_scenario(d / "gnss_degraded.yaml")
    assert deg["gnss"]["gm_sigma_h_m"] == 0.015 and deg["gnss"]["outages"]
    assert deg["scene"] == base["scene"] and deg["imu"] == base["imu"]
    mis = load_scenario(d / "miscalibrated.yaml")
    assert mis["calibration"]["believed_boresight_deg"] != mis["calibration"]["boresight_deg"]
    tiny = load_scenario(d / "tiny.yaml")
    assert len(tiny["walk"]["legs"]) == 3 and tiny["walk"]["gait"] == base["walk"]["gait"]
    loop = tmp_path / "loop.yaml"
    loop.write_text("extends: loop.yaml\n")
    with pytest.raises(ScenarioError, match="cycle"):
        load_scenario(loop)
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"extends: {d / 'default.yaml'}\nimu: {{rate_hz: -2.0}}\n")
    with pytest.raises(ScenarioError, match=r"imu.rate_hz"):
        load_scenario(bad)


def test_believed_calibration_goes_to_the_bag_metadata():
    from mls_sim.scenario import default_scenario_path
    from mls_sim.simulate import custom_data
    from mls import contract

    mis = load_scenario(default_scenario_path().parent / "miscalibrated.yaml")
    cd = custom_data(mis)
    bel = yaml.safe_load(cd[contract.META_CALIBRATION])["mls_calibration"]
    tru = yaml.safe_load(cd[contract.META_TRUTH_CALIBRATION])["mls_calibration"]
    assert bel["boresight_deg"]["gamma"] == 119.99 and tru["boresight_deg"]["gamma"] == 119.49
    assert bel["lever_arm_m"]["x"] == 0.2763 and tru["lever_arm_m"]["x"] == 0.2563
