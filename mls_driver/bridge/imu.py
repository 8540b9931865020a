"""ADIS16488 and HMC5883L samples from the bridge -> SI units in base_link, stamped (pure core).

ADIS16488 (data sheet; Linux drivers/iio/imu/adis16480.c): gyro 0.02 °/s per LSB of the 16-bit
OUT word (32-bit OUT<<16|LOW: 0.02/2^16 °/s), accel 0.8 mg per 16-bit LSB (0.8/2^16 mg 32-bit),
delta angle 720°/2^31 per 32-bit LSB, delta velocity 200 m/s / 2^31 per 32-bit LSB, temperature
0.00565 °C per LSB with 0 = 25 °C.

Per the contract an IMU sample carries the MEAN angular rate (rad/s) and specific force (m/s²,
+g on z when level) over its sample interval, i.e. delta angle / dt and delta velocity / dt, and
is stamped at the END of the interval (its data-ready tick mapped by the clock model) minus the
filter delay ``imu.latency_s``. dt is the mapped time between consecutive data-ready ticks
(consecutive SEQ_CNT), smoothed by an exponential average (time constant ``dt_smoothing``
samples; the tick quantisation of 100 ns would otherwise put 2e-5 of noise on every mean), else
the nominal sample period.

Axes: the raw sensor axes are rotated into base_link with R = Rz(yaw) Ry(pitch) Rx(roll) of
``imu.mounting_rpy_deg`` (v_base = R · v_sensor); the magnetometer likewise with
``magnetometer.mounting_rpy_deg``. HMC5883L: raw counts / gain (LSB/gauss) · 1e-4 T; −4096 is an
overflow and the sample is dropped (counted).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mls.frames import rotation_from_rpy
from mls_driver.bridge.clock import ClockModel
from mls_driver.bridge.protocol import ImuRawEvent, MagRawEvent

G0 = 9.80665
GYRO_DPS_PER_LSB32 = 0.02 / 65536
ACCEL_G_PER_LSB32 = 0.8e-3 / 65536
DANG_DEG_PER_LSB32 = 720.0 / 2 ** 31
DVEL_MS_PER_LSB32 = 200.0 / 2 ** 31
TEMP_C_PER_LSB = 0.00565
HMC_GAIN_LSB_PER_GAUSS = (1370, 1090, 820, 660, 440, 390, 330, 230)
HMC_OVERFLOW = -4096


def mounting_matrix(rpy_deg) -> np.ndarray:
    """Sensor -> base_link rotation matrix from (roll, pitch, yaw) in degrees."""
    r, p, y = np.deg2rad(np.asarray(rpy_deg, float))
    return rotation_from_rpy(r, p, y).as_matrix()


@dataclass
class ImuSample:
    """One IMU sample in base_link: stamp (ns, interval end − latency), dt (s), mean rate (rad/s),
    mean specific force (m/s²), the instantaneous OUT rate/accel, temperature (°C)."""

    stamp_ns: int
    dt_s: float
    gyro: np.ndarray
    accel: np.ndarray
    gyro_inst: np.ndarray
    accel_inst: np.ndarray
    temp_c: float
    seq: int


class ImuConverter:
    """``convert(event, clock) -> ImuSample``; ``counters`` for /diagnostics."""

    def __init__(self, mounting_rpy_deg=(0.0, 0.0, 0.0), latency_s: float = 0.0, rate_hz: float = 200.0,
                 dt_smoothing: float = 50.0) -> None:
        self.R = mounting_matrix(mounting_rpy_deg)
        self.latency_ns = int(round(latency_s * 1e9))
        self.nominal_dt = 1.0 / rate_hz
        self._last: tuple[int, int] | None = None      # (seq, ticks)
        self._dt: float | None = None                   # smoothed interval, s
        self.alpha = 1.0 / dt_smoothing
        self.counters = {"samples": 0, "seq_gaps": 0, "dt_out_of_range": 0, "error_flags": 0}

    def convert(self, ev: ImuRawEvent, clock: ClockModel) -> ImuSample:
        t_end = clock.ticks_to_time_ns(ev.ticks)
        dt = self.nominal_dt
        if self._last is not None:
            seq0, ticks0 = self._last
            if (ev.seq_cnt - seq0) & 0xFFFF == 1:
                d = (clock.ticks_to_gps_ns(ev.ticks) - clock.ticks_to_gps_ns(ticks0)) * 1e-9
                if 0.5 * self.nominal_dt < d < 1.5 * self.nominal_dt:
                    self._dt = d if self._dt is None else self._dt + self.alpha * (d - self._dt)
                    dt = self._dt
                else:
                    self.counters["dt_out_of_range"] += 1
            else:
                self.counters["seq_gaps"] += 1
                dt = self._dt or self.nominal_dt
        self._last = (ev.seq_cnt, ev.ticks)
        if ev.sys_e_flag:
            self.counters["error_flags"] += 1
        self.counters["samples"] += 1
        dang = np.deg2rad(np.asarray(ev.delta_angle, float) * DANG_DEG_PER_LSB32)
        dvel = np.asarray(ev.delta_velocity, float) * DVEL_MS_PER_LSB32
        gyro_i = np.deg2rad(np.asarray(ev.gyro, float) * GYRO_DPS_PER_LSB32)
        acc_i = np.asarray(ev.accel, float) * ACCEL_G_PER_LSB32 * G0
        R = self.R
        return ImuSample(t_end - self.latency_ns, dt, R @ (dang / dt), R @ (dvel / dt), R @ gyro_i, R @ acc_i,
                         25.0 + ev.temp_out * TEMP_C_PER_LSB, ev.seq_cnt)


def encode_adis(gyro_rad_s, accel_m_s2, dt_s: float) -> dict:
    """Inverse of the conversion in sensor axes (for emulators and tests): mean rate (rad/s) and
    specific force (m/s²) over dt -> the 32-bit register values of gyro, accel, delta angle and
    delta velocity (rounded, saturated to int32)."""
    def q(v, lsb):
        return tuple(max(-2 ** 31, min(2 ** 31 - 1, int(round(x / lsb)))) for x in v)
    g = [math.degrees(float(x)) for x in gyro_rad_s]
    a = [float(x) for x in accel_m_s2]
    return {"gyro": q(g, GYRO_DPS_PER_LSB32), "accel": q([x / G0 for x in a], ACCEL_G_PER_LSB32),
            "dang": q([x * dt_s for x in g], DANG_DEG_PER_LSB32), "dvel": q([x * dt_s for x in a], DVEL_MS_PER_LSB32)}


class MagConverter:
    """HMC5883L counts -> tesla in base_link; ``convert(event, clock) -> (stamp_ns, field_T) | None``."""

    def __init__(self, mounting_rpy_deg=(0.0, 0.0, 0.0)) -> None:
        self.R = mounting_matrix(mounting_rpy_deg)
        self.counters = {"samples": 0, "overflows": 0, "bad_gain": 0}

    def convert(self, ev: MagRawEvent, clock: ClockModel) -> tuple[int, np.ndarray] | None:
        if not 0 <= ev.gain < len(HMC_GAIN_LSB_PER_GAUSS):
            self.counters["bad_gain"] += 1
            return None
        raw = np.array([ev.x, ev.y, ev.z], float)
        if np.any(raw == HMC_OVERFLOW):
            self.counters["overflows"] += 1
            return None
        self.counters["samples"] += 1
        field = raw / HMC_GAIN_LSB_PER_GAUSS[ev.gain] * 1e-4
        return clock.ticks_to_time_ns(ev.ticks), self.R @ field


def encode_hmc(field_t, gain: int = 1) -> tuple[int, int, int]:
    """Tesla (sensor axes) -> HMC5883L counts (x, y, z), clipped to -2048..2047 (else -4096 overflow)."""
    c = np.round(np.asarray(field_t, float) * 1e4 * HMC_GAIN_LSB_PER_GAUSS[gain]).astype(int)
    return tuple(int(v) if -2048 <= v <= 2047 else HMC_OVERFLOW for v in c)
