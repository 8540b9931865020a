"""Synthetic IMU/GNSS data with closed-form truth for the fusion tests (exact mean rates)."""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from mls.earth import earth_rate_enu, normal_gravity

LAT_DEG, LON_DEG, H_M = 48.0, 11.0, 500.0
T0_NS = 1_700_000_000_000_000_000


def static_imu(att: Rotation, duration_s: float, rate_hz: float, lat_deg: float = LAT_DEG, h_m: float = H_M,
               t0_ns: int = T0_NS, gyro_bias=(0, 0, 0), accel_bias=(0, 0, 0), arw=0.0, vrw=0.0, seed=0):
    """A stationary IMU at attitude R_b^n: mean rates R^T w_ie^n and specific force R^T (0, 0, g).
    Returns (t_ns (N,), gyro (N, 3) rad/s, accel (N, 3) m/s^2); sample i ends at t0 + (i+1)/rate."""
    n = int(round(duration_s * rate_hz))
    dt_ns = int(round(1e9 / rate_hz))
    t = t0_ns + dt_ns * np.arange(1, n + 1, dtype=np.int64)
    lat = math.radians(lat_deg)
    w = att.inv().apply(earth_rate_enu(lat))
    f = att.inv().apply([0.0, 0.0, float(normal_gravity(lat, h_m))])
    rng = np.random.default_rng(seed)
    dt = dt_ns * 1e-9
    gyro = np.tile(w, (n, 1)) + np.asarray(gyro_bias) + rng.normal(0, arw / math.sqrt(dt) if arw else 0, (n, 3))
    accel = np.tile(f, (n, 1)) + np.asarray(accel_bias) + rng.normal(0, vrw / math.sqrt(dt) if vrw else 0, (n, 3))
    return t, gyro, accel


def yaw_spin_imu(yaw0: float, rate: float, duration_s: float, rate_hz: float, lat_deg: float = LAT_DEG,
                 h_m: float = H_M, t0_ns: int = T0_NS):
    """Stationary position, level, yaw(t) = yaw0 + rate t [rad, rad/s]: exact mean body rates
    (the earth rate integrated in closed form) and specific force."""
    n = int(round(duration_s * rate_hz))
    dt_ns = int(round(1e9 / rate_hz))
    t = t0_ns + dt_ns * np.arange(1, n + 1, dtype=np.int64)
    dt = dt_ns * 1e-9
    lat = math.radians(lat_deg)
    wn, wu = 7.292115e-5 * math.cos(lat), 7.292115e-5 * math.sin(lat)
    ts = (t - t0_ns) * 1e-9
    p1 = yaw0 + rate * ts
    p0 = p1 - rate * dt
    # body components of w_ie: Rz(-psi) (0, wn, wu) = (sin psi wn, cos psi wn, wu)
    sx = (np.cos(p0) - np.cos(p1)) / rate / dt
    cx = (np.sin(p1) - np.sin(p0)) / rate / dt
    gyro = np.stack([sx * wn, cx * wn, np.full(n, wu + rate)], -1)
    g = float(normal_gravity(lat, h_m))
    accel = np.tile([0.0, 0.0, g], (n, 1))
    return t, gyro, accel
