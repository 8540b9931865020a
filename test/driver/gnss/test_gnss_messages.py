"""Solution records -> contract messages: /gnss/fix, /gnss/baseline, /gnss/heading (closed-form truth)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mls import contract
from mls.messages import COV_DIAGONAL_KNOWN, NAVSAT_STATUS_GBAS, stamp_ns
from mls_driver.gnss import (BaselineSolution, GnssMessageConfig, HeadingSolution, PositionSolution,
                             SolutionType, to_messages)
from mls_driver.gnss.messages import attitude_covariance, attitude_from_baseline
from mls_driver.gnss.solutions import diag3

T = 1_760_000_000_123_456_789


def _baseline(enu, st_=SolutionType.FIXED, cov=diag3(1e-6, 1e-6, 4e-6), normalized=False):
    return BaselineSolution(T, tuple(enu), cov, st_, "NAV-RELPOSNED", normalized)


def test_fix_message():
    p = PositionSolution(T, 48.1, 9.2, 500.25, diag3(1e-4, 2e-4, 9e-4), COV_DIAGONAL_KNOWN, SolutionType.FLOAT,
                         NAVSAT_STATUS_GBAS, "GNGGA")
    ((topic, m),) = to_messages(p)
    assert topic == contract.GNSS_FIX.name and m.header.frame_id == contract.Frame.GNSS
    assert stamp_ns(m) == T
    assert (m.latitude, m.longitude, m.altitude) == (48.1, 9.2, 500.25)
    assert m.status.status == NAVSAT_STATUS_GBAS and m.position_covariance_type == COV_DIAGONAL_KNOWN
    assert list(m.position_covariance) == [1e-4, 0, 0, 0, 2e-4, 0, 0, 0, 9e-4]


def test_baseline_published_for_fixed_only_unless_configured():
    v = (0.1, 0.9, 0.05)
    msgs = dict(to_messages(_baseline(v)))
    b = msgs[contract.GNSS_BASELINE.name]
    assert b.header.frame_id == contract.Frame.GNSS_ENU and stamp_ns(b) == T
    p = b.pose.pose.position
    assert (p.x, p.y, p.z) == v
    cov = np.asarray(b.pose.covariance).reshape(6, 6)
    assert np.allclose(cov[:3, :3], np.diag([1e-6, 1e-6, 4e-6])) and np.all(np.diag(cov)[3:] == -1)
    assert contract.GNSS_HEADING.name in msgs
    assert to_messages(_baseline(v, SolutionType.FLOAT)) == []
    assert len(to_messages(_baseline(v, SolutionType.FLOAT), GnssMessageConfig(accept_float_baseline=True))) == 2
    assert to_messages(_baseline(v, SolutionType.NONE), GnssMessageConfig(accept_float_baseline=True)) == []


def test_normalized_baseline_scaled_by_the_body_baseline_length():
    cfg = GnssMessageConfig(baseline_body_m=(0.0, 1.2, 0.0))
    msgs = dict(to_messages(_baseline((0.6, 0.8, 0.0), normalized=True), cfg))
    p = msgs[contract.GNSS_BASELINE.name].pose.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((0.72, 0.96, 0.0))


angles = st.floats(-math.pi + 1e-3, math.pi - 1e-3)
tilt = st.floats(-0.5, 0.5)


@settings(max_examples=200, deadline=None)
@given(angles, tilt, st.sampled_from([(0.0, 1.3, 0.0), (0.0, -0.8, 0.1), (1.1, 0.0, 0.0), (-0.9, 0.2, 0.05),
                                      (0.3, 1.0, -0.2)]))
def test_attitude_recovers_the_observed_angles(yaw, t, b):
    """v = R_b^n(roll, pitch, yaw) b with the unobserved angle 0 -> the same angles back."""
    fore_aft = abs(b[0]) > abs(b[1])
    roll, pitch = (0.0, t) if fore_aft else (t, 0.0)
    r = Rotation.from_euler("xyz", [roll, pitch, yaw])   # Rz(yaw) Ry(pitch) Rx(roll)
    v = r.apply(b) * 1.7                                   # the length does not matter
    r2, p2, y2, unobs = attitude_from_baseline(v, b)
    assert unobs == (0 if fore_aft else 1)
    assert (r2, p2) == pytest.approx((roll, pitch), abs=1e-9)
    assert math.remainder(y2 - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    ((_, base), (_, imu)) = to_messages(_baseline(v), GnssMessageConfig(baseline_body_m=b))
    q = imu.orientation
    assert (Rotation.from_quat([q.x, q.y, q.z, q.w]).inv() * r).magnitude() < 1e-8
    assert imu.header.frame_id == contract.Frame.BASE_LINK and stamp_ns(imu) == T
    assert imu.angular_velocity_covariance[0] == -1 and imu.linear_acceleration_covariance[0] == -1
    assert imu.orientation_covariance.reshape(3, 3)[unobs, unobs] == GnssMessageConfig().unobserved_variance_rad2


@settings(max_examples=100, deadline=None)
@given(st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-0.5, 0.5)).filter(lambda v: math.hypot(v[0], v[1]) > 0.3),
       st.sampled_from([(0.0, 1.3, 0.0), (1.1, 0.0, 0.05), (0.7, 0.7, 0.0), (-0.3, -1.0, 0.2)]))
def test_attitude_agrees_with_the_simulators_heading_angles(v, b):
    """The driver's /gnss/heading angles == the simulator's own (mls_sim.sensors.heading_angles),
    two independent implementations of the contract's rule; isotropic sigma gives the same variances."""
    from mls_sim.sensors import heading_angles
    rpy_sim, var_sim = heading_angles(np.array([v]), b, 0.004, math.pi)
    r, p, y, unobs = attitude_from_baseline(v, b)
    d = np.array([r, p, y]) - rpy_sim[0]
    assert np.allclose((d + np.pi) % (2 * np.pi) - np.pi, 0.0, atol=1e-9)
    L = math.sqrt(sum(x * x for x in b))
    vv = np.array(v) / np.linalg.norm(v) * L            # the simulator's sigma is for a vector of length L
    cov = attitude_covariance(vv, diag3(0.004 ** 2, 0.004 ** 2, 0.004 ** 2), b, math.pi ** 2)
    assert var_sim[0][unobs] == pytest.approx(cov[unobs, unobs])
    if min(abs(b[0]), abs(b[1])) == 0.0:   # axis-aligned: the simulator's sigma/L is then exact
        for i in (i for i in range(3) if i != unobs):
            assert cov[i, i] == pytest.approx(var_sim[0][i], rel=1e-6)


def test_heading_variance_from_the_baseline_covariance():
    """Level lateral baseline of length L with isotropic horizontal sigma s: var(yaw) = var(roll) = (s/L)²."""
    L, s = 1.5, 0.003
    b = (0.0, L, 0.0)
    cov = attitude_covariance((0.0, L, 0.0), diag3(s * s, s * s, s * s), b, 1e3)
    assert cov[2, 2] == pytest.approx((s / L) ** 2, rel=1e-5)
    assert cov[0, 0] == pytest.approx((s / L) ** 2, rel=1e-5)
    assert cov[1, 1] == 1e3 and cov[0, 1] == 0 and cov[1, 2] == 0


def test_hdt_heading_yaw():
    """HDT 30° (baseline azimuth from North) with a lateral body baseline: body y points 30° east of north,
    so body x points 30° south of ... east: yaw = -30°."""
    cfg = GnssMessageConfig(baseline_body_m=(0.0, 1.0, 0.0))
    ((topic, imu),) = to_messages(HeadingSolution(T, 30.0, "GPHDT"), cfg)
    q = imu.orientation
    r = Rotation.from_quat([q.x, q.y, q.z, q.w])
    y = r.apply([0.0, 1.0, 0.0])
    assert topic == contract.GNSS_HEADING.name
    assert math.degrees(math.atan2(y[0], y[1])) == pytest.approx(30.0)   # azimuth of body y
    assert r.as_euler("xyz", degrees=True)[2] == pytest.approx(-30.0)


def test_configs_from_the_system_yaml():
    from mls.config import system_from_dict
    from mls_driver.gnss import GnssDecoderConfig
    sysc = system_from_dict({"gnss": {"antenna_lever_arm_m": [0, 0, 0.3], "baseline_body_m": [0.1, 1.2, 0],
                                      "leap_seconds": 17}})
    assert GnssDecoderConfig.from_system(sysc).leap_seconds == 17
    assert GnssMessageConfig.from_system(sysc, accept_float_baseline=True).baseline_body_m == (0.1, 1.2, 0.0)
