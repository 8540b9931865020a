"""Strapdown mechanization against closed-form answers (no measurements)."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mls.earth import normal_gravity, radii as earth_radii
from mls_fusion import kernels as K
from mls_fusion.filter import FusionFilter
from mls_fusion.params import FusionParams

from synth import H_M, LAT_DEG, LON_DEG, T0_NS, static_imu, yaw_spin_imu

P_FREE = FusionParams(zupt_enabled=False, baseline_enabled=False, mag_enabled=False)


def run_free(t, gyro, accel, att0, t0=T0_NS):
    f = FusionFilter(P_FREE)
    f.add_imu(t0, gyro[0], accel[0])
    f.initialize(t0, LAT_DEG, LON_DEG, H_M, np.zeros(3), att0)
    f.add_imu_batch(t, gyro, accel)
    return f, f.poll_outputs()


def enu_offset(o):
    lat0 = math.radians(LAT_DEG)
    rm, rn = earth_radii(lat0)
    return np.array([math.radians(o.lon_deg - LON_DEG) * (rn + H_M) * math.cos(lat0),
                     math.radians(o.lat_deg - LAT_DEG) * (rm + H_M), o.h_m - H_M])


def test_earth_model_matches_mls_earth():
    for lat in (-1.2, 0.0, 0.4, 0.84, 1.5):
        for h in (-100.0, 0.0, 3000.0):
            assert K.gravity(lat, h) == pytest.approx(float(normal_gravity(lat, h)), rel=1e-14)
        rm, rn = K.radii(lat)
        em, en = earth_radii(lat)
        assert rm == pytest.approx(float(em), rel=1e-14) and rn == pytest.approx(float(en), rel=1e-14)


def test_static_level_does_not_drift():
    att = Rotation.from_euler("xyz", [0.0, 0.0, math.radians(30.0)])
    t, g, a = static_imu(att, 60.0, 200.0)
    f, outs = run_free(t, g, a, att)
    assert len(outs) == 6001 and all(o.t_ns % 10_000_000 == 0 for o in outs)
    last = outs[-1]
    assert np.linalg.norm(enu_offset(last)) < 1e-3
    assert np.abs(last.vel_enu).max() < 1e-4
    err = (Rotation.from_quat(last.quat_bn_xyzw) * att.inv()).magnitude()
    assert err < math.radians(1e-5)


def test_accel_bias_gives_half_b_t_squared():
    att = Rotation.identity()          # x = East
    b = 1e-3
    t, g, a = static_imu(att, 20.0, 200.0, accel_bias=(b, 0, 0))
    f, outs = run_free(t, g, a, att)
    d = enu_offset(outs[-1])
    assert d[0] == pytest.approx(0.5 * b * 20.0**2, abs=5e-4)
    assert abs(d[1]) < 5e-4 and abs(d[2]) < 5e-4


def test_gyro_bias_gives_linear_yaw_drift():
    att = Rotation.identity()
    bz = 1e-4
    t, g, a = static_imu(att, 20.0, 200.0, gyro_bias=(0, 0, bz))
    f, outs = run_free(t, g, a, att)
    yaw = Rotation.from_quat(outs[-1].quat_bn_xyzw).as_euler("xyz")[2]
    assert yaw == pytest.approx(bz * 20.0, abs=1e-6)


@pytest.mark.parametrize("rate_hz", [100.0, 2460.0])
def test_constant_rate_rotation(rate_hz):
    yaw0, r = math.radians(20.0), math.radians(10.0)
    t, g, a = yaw_spin_imu(yaw0, r, 36.0, rate_hz)
    att0 = Rotation.from_euler("xyz", [0.0, 0.0, yaw0])
    f, outs = run_free(t, g, a, att0)
    assert len(outs) >= 3600
    for o in outs[::100]:
        ts = (o.t_ns - T0_NS) * 1e-9
        want = Rotation.from_euler("xyz", [0.0, 0.0, yaw0 + r * ts])
        assert (Rotation.from_quat(o.quat_bn_xyzw) * want.inv()).magnitude() < math.radians(1e-4)
        assert np.linalg.norm(enu_offset(o)) < 1e-3
