"""Sensor models against their definitions (noise off unless stated), and the fast CDR path."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mls import contract
from mls import messages as M
from mls.bags import serialize
from mls.cdr import CdrTemplate
from mls_sim.sensors import dipole_field, earth_field_enu, heading_angles
from mls_sim.simulate import sensor_streams

from sim_helpers import make

WALK = {"legs": [{"kind": "stand", "duration_s": 2.0}, {"kind": "straight", "length_m": 4.0},
                 {"kind": "arc", "length_m": 4.0, "turn_deg": 60.0}]}


def test_cdr_template_bytes_equal_rosbags():
    tpl = CdrTemplate(lambda t, v: M.imu(t, (v["gx"], v["gy"], v["gz"]), (v["ax"], 0.5, v["az"])),
                      contract.IMU_RAW.msgtype, ["gx", "gy", "gz", "ax", "az"])
    rng = np.random.default_rng(0)
    t = 1_780_308_000_000_000_000 + rng.integers(0, 10**12, 20)
    cols = {k: rng.standard_normal(20) for k in tpl.slots}
    got = tpl.encode(t, cols)
    for i in range(20):
        ref = serialize(M.imu(int(t[i]), (cols["gx"][i], cols["gy"][i], cols["gz"][i]),
                              (cols["ax"][i], 0.5, cols["az"][i])), contract.IMU_RAW.msgtype)
        assert got[i] == ref


def test_cdr_template_encode_values_equals_rosbags():
    """The live nodes' one-message path: slot blocks (gx..gz next to each other, ax and az apart)."""
    tpl = CdrTemplate(lambda t, v: M.imu(t, (v["gx"], v["gy"], v["gz"]), (v["ax"], 0.5, v["az"])),
                      contract.IMU_RAW.msgtype, ["gx", "gy", "gz", "ax", "az"])
    assert len(tpl._runs) == 3
    rng = np.random.default_rng(1)
    for _ in range(10):
        t = int(1_780_308_000_000_000_000 + rng.integers(0, 10**12))
        v = rng.standard_normal(5)
        ref = serialize(M.imu(t, v[:3], (v[3], 0.5, v[4])), contract.IMU_RAW.msgtype)
        assert tpl.encode_values(t, v) == ref
    with pytest.raises(ValueError, match="4 values for 5 slots"):
        tpl.encode_values(0, np.zeros(4))


def test_gnss_antenna_and_compass_baseline_noise_free():
    sc = make({"walk": WALK})
    st = sensor_streams(sc, noise=False)
    m, g, c = st.motion, st.gnss, st.compass
    pos, R = m.pose(m.t_s(g.t_ns))
    lever = np.array(sc["gnss"]["antenna_lever_arm_m"])
    ant = pos + np.einsum("nij,j->ni", R, lever)
    back = sc.origin.geodetic_to_map(g.lat_deg, g.lon_deg, g.h_m)
    assert np.abs(back - ant).max() < 1e-6
    # baseline = R_n<-map R_b^map b, 0.9 m, in ENU at the antenna (differs from map by < 1e-5 rad here)
    b = np.array(sc["gnss"]["baseline_body_m"])
    assert np.allclose(np.linalg.norm(c.vec_enu_m, axis=1), 0.9)
    assert np.abs(c.vec_enu_m - np.einsum("nij,j->ni", R, b)).max() < 1e-5
    # heading angles: R(roll, 0, yaw) b = measured vector
    Rh = Rotation.from_euler("xyz", c.rpy).as_matrix()
    assert np.abs(np.einsum("nij,j->ni", Rh, b) - c.vec_enu_m).max() < 1e-9
    assert np.all(c.rpy[:, 1] == 0)
    yaw_true = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    assert np.abs(np.angle(np.exp(1j * (c.rpy[:, 2] - yaw_true)))).max() < math.radians(1.0)
    # delivered 30..80 ms after the epoch (noise off: the minimum)
    assert np.all(g.recv_ns - g.t_ns == 30_000_000)


def test_heading_angles_fore_aft_baseline():
    rng = np.random.default_rng(2)
    rpy = np.column_stack([np.zeros(50), rng.uniform(-0.3, 0.3, 50), rng.uniform(-3, 3, 50)])
    b = np.array([1.2, 0.0, 0.05])
    v = np.einsum("nij,j->ni", Rotation.from_euler("xyz", rpy).as_matrix(), b)
    got, var = heading_angles(v, b, 0.003, 3.0)
    assert np.allclose(got[:, 1:], rpy[:, 1:], atol=1e-9) and np.all(var[:, 0] == 9.0)


def test_gnss_noise_float_periods_and_outages():
    sc = make({"walk": {"legs": [{"kind": "stand", "duration_s": 120.0}]},
               "gnss": {"float_periods": [{"start_s": 60.0, "end_s": 90.0, "sigma_h_m": 0.2, "sigma_v_m": 0.4}],
                        "outages": [{"start_s": 100.0, "end_s": 105.0}]}})
    st = sensor_streams(sc, noise=True)
    g = st.gnss
    t = st.motion.t_s(g.t_ns)
    assert not np.any((t >= 100.0) & (t < 105.0)) and np.any(t > 105.0)
    fixed = t < 60
    e = g.error_enu_m
    assert abs(e[fixed, :2].std() / 0.01 - 1) < 0.1 and abs(e[fixed, 2].std() / 0.02 - 1) < 0.15
    fl = (t >= 60) & (t < 90)
    assert np.all(~g.fixed[fl]) and np.all(g.fixed[fixed]) and abs(e[fl, :2].std() / 0.2 - 1) < 0.2
    assert np.allclose(g.sigma_enu_m[fl], [0.2, 0.2, 0.4])
    lat = (g.recv_ns - g.t_ns) / 1e9
    assert lat.min() >= 0.03 and lat.max() <= 0.08


def test_magnetometer_earth_field_and_dipole():
    sc = make({"walk": {"roll_deg": 0.0, "pitch_deg": 0.0, "legs": [{"kind": "stand", "duration_s": 2.0}]},
               "magnetometer": {"hard_iron_ut": [0, 0, 0], "dipole_am2": [0, 0, 0]}})
    st = sensor_streams(sc, noise=False)
    f = st.mag.field_t
    # level, yaw 0: body = ENU; 48 uT, inclination 63.5 deg (down), declination 2.5 deg (east of north)
    assert np.allclose(f, earth_field_enu(sc["magnetometer"]), atol=1e-15)
    assert np.linalg.norm(f[0]) == pytest.approx(48e-6)
    assert math.degrees(math.atan2(f[0, 0], f[0, 1])) == pytest.approx(2.5)
    assert math.degrees(math.atan2(-f[0, 2], math.hypot(f[0, 0], f[0, 1]))) == pytest.approx(63.5)
    # the disturbance grows as 1/r^3 toward the IMU
    m = np.array([0.05, 0.02, 0.08])
    far = np.linalg.norm(dipole_field(m, [0, 0.3, 0.1]))
    near = np.linalg.norm(dipole_field(m, [0, 0.15, 0.05]))
    assert near / far == pytest.approx(8.0)


def test_imu_noise_levels():
    sc = make({"walk": {"legs": [{"kind": "stand", "duration_s": 60.0}]}})
    clean = sensor_streams(sc, noise=False).imu
    noisy = sensor_streams(sc, noise=True).imu
    e = noisy.gyro - clean.gyro - noisy.gyro_bias
    sg = 0.3 * math.pi / 180 / 60 * math.sqrt(200 * (1 + 20e-6))
    assert abs(e.std() / sg - 1) < 0.05
    ea = noisy.accel - clean.accel - noisy.accel_bias
    assert abs(ea.std() / (0.03 / 60 * math.sqrt(200)) - 1) < 0.05
    assert np.abs(noisy.gyro_bias).max() < math.radians(40 / 3600)


def test_system_hard_iron_is_the_static_disturbance():
    """Noise off, no dipole variation: field - earth part = the system YAML's magnetometer.hard_iron_t."""
    from mls.config import parse_system
    from mls_sim.simulate import system_yaml

    sc = make({"walk": WALK, "magnetometer": {"dipole_variation_pct": 0.0}})
    st = sensor_streams(sc, noise=False)
    hi = np.array(parse_system(system_yaml(sc))["magnetometer"]["hard_iron_t"])
    assert np.abs(st.mag.field_t - st.mag.earth_t - hi).max() < 1e-15
    _, R = st.motion.pose(st.motion.t_s(st.mag.t_ns))
    assert np.abs(st.mag.earth_t - np.einsum("nji,j->ni", R, earth_field_enu(sc["magnetometer"]))).max() < 1e-12  # ns stamps
