"""GNSS solution records -> contract messages (rosbags objects via :mod:`mls.messages`).

- PositionSolution -> ``/gnss/fix`` (NavSatFix, frame ``gnss``, ellipsoidal height, ENU covariance)
- BaselineSolution -> ``/gnss/baseline`` (PoseWithCovarianceStamped, frame ``gnss_enu``: position =
  primary -> secondary in ENU [m]) and ``/gnss/heading`` (Imu, frame ``base_link``) — only for RTK
  fixed solutions, or float too when ``accept_float_baseline``.
- HeadingSolution (NMEA HDT) -> ``/gnss/heading`` with yaw only.

``/gnss/heading`` carries the attitude R_b^n = Rz(yaw) Ry(pitch) Rx(roll) that turns the body
baseline ``gnss.baseline_body_m`` into the measured ENU vector, with the angle the baseline cannot
observe set to 0: a fore-aft baseline (|b_x| > |b_y|) observes yaw and pitch (roll unobserved), a
lateral one yaw and roll (pitch unobserved). orientation_covariance is given in (roll, pitch, yaw)
order [rad²] (the covariance about the x, y, z axes when near level): the observed angles
propagated from the baseline covariance, the unobserved one ``unobserved_variance_rad2``.
angular_velocity_covariance[0] = linear_acceleration_covariance[0] = -1 (not measured).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mls import contract, messages

from mls_driver.gnss.solutions import BaselineSolution, HeadingSolution, PositionSolution, Solution, SolutionType


@dataclass
class GnssMessageConfig:
    """How solutions become messages. ``baseline_body_m``: primary -> secondary in base_link [m]."""

    baseline_body_m: tuple[float, float, float] = (0.0, 1.0, 0.0)
    accept_float_baseline: bool = False
    unobserved_variance_rad2: float = math.pi ** 2   # sigma 180 deg, the simulator's default
    hdt_sigma_deg: float = 0.5
    fix_frame: str = contract.Frame.GNSS
    baseline_frame: str = contract.Frame.GNSS_ENU
    heading_frame: str = contract.Frame.BASE_LINK
    fix_topic: str = contract.GNSS_FIX.name
    baseline_topic: str = contract.GNSS_BASELINE.name
    heading_topic: str = contract.GNSS_HEADING.name

    @classmethod
    def from_system(cls, system, **overrides) -> "GnssMessageConfig":
        """From a :class:`mls.config.SystemConfig` (``gnss.baseline_body_m``) plus overrides."""
        return cls(baseline_body_m=tuple(float(x) for x in system["gnss"]["baseline_body_m"]), **overrides)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def attitude_from_baseline(v_enu, b_body) -> tuple[float, float, float, int]:
    """(roll, pitch, yaw, unobserved index) [rad] such that R_b^n · b̂ ∥ v̂ with the unobserved angle 0.

    Index 0 (roll) is unobserved for a fore-aft baseline (|b_x| > |b_y|), 1 (pitch) for a lateral
    one (|b_y| >= |b_x|, as the simulator's mls_sim.sensors.heading_angles decides). Closed form (pure math: this runs for every compass epoch).
    """
    ve, vn, vu = (float(x) for x in v_enu)
    bx, by, bz = (float(x) for x in b_body)
    nv = math.sqrt(ve * ve + vn * vn + vu * vu)
    nb = math.sqrt(bx * bx + by * by + bz * bz)
    if not (nv > 0.0 and nb > 0.0) or not math.isfinite(nv):
        raise ValueError("zero or non-finite baseline")
    u = vu / nv * nb  # the body vector's Up component after rotation
    if abs(bx) > abs(by):        # fore-aft: pitch observed, roll = 0
        r = math.hypot(bx, bz)
        alpha = math.atan2(bx, bz)
        c = math.acos(max(-1.0, min(1.0, u / r)))
        theta = min((_wrap(-alpha + c), _wrap(-alpha - c)), key=abs)
        hx, hy = bx * math.cos(theta) + bz * math.sin(theta), by
        roll, pitch, unobs = 0.0, theta, 0
    else:                        # lateral: roll observed, pitch = 0
        r = math.hypot(by, bz)
        beta = math.atan2(by, bz)
        c = math.acos(max(-1.0, min(1.0, u / r)))
        phi = min((_wrap(beta + c), _wrap(beta - c)), key=abs)
        hx, hy = bx, by * math.cos(phi) - bz * math.sin(phi)
        roll, pitch, unobs = phi, 0.0, 1
    yaw = _wrap(math.atan2(vn, ve) - math.atan2(hy, hx))
    return roll, pitch, yaw, unobs


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def attitude_covariance(v_enu, cov_enu, b_body, unobserved_variance: float) -> np.ndarray:
    """3x3 covariance of (roll, pitch, yaw) [rad²] from the baseline covariance (numerical Jacobian)."""
    v = [float(x) for x in v_enu]
    c = np.asarray(cov_enu, float).reshape(3, 3)
    unobs = attitude_from_baseline(v, b_body)[3]
    step = max(1e-6, 1e-6 * math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2))
    jac = np.zeros((3, 3))
    for k in range(3):
        vp, vm = list(v), list(v)
        vp[k] += step
        vm[k] -= step
        plus = attitude_from_baseline(vp, b_body)
        minus = attitude_from_baseline(vm, b_body)
        for i in range(3):
            jac[i, k] = _wrap(plus[i] - minus[i]) / (2 * step)
    out = jac @ c @ jac.T
    out[unobs, :] = 0.0
    out[:, unobs] = 0.0
    out[unobs, unobs] = unobserved_variance
    return out


def baseline_publishable(sol: BaselineSolution, config: GnssMessageConfig) -> bool:
    """RTK fixed baselines only, float too when configured."""
    if sol.solution_type is SolutionType.FIXED:
        return True
    return sol.solution_type is SolutionType.FLOAT and config.accept_float_baseline


def _scaled(sol: BaselineSolution, config: GnssMessageConfig) -> tuple[tuple, tuple]:
    v, c = sol.enu_m, sol.cov_enu
    if sol.normalized:
        n = math.sqrt(sum(x * x for x in v))
        s = math.sqrt(sum(x * x for x in config.baseline_body_m)) / n if n > 0 else 0.0
        v, c = tuple(x * s for x in v), tuple(x * s * s for x in c)
    return v, c


def heading_imu(t_ns: int, v_enu, cov_enu, config: GnssMessageConfig):
    """The baseline as a sensor_msgs/Imu attitude (see the module docstring)."""
    roll, pitch, yaw, _ = attitude_from_baseline(v_enu, config.baseline_body_m)
    cov = attitude_covariance(v_enu, cov_enu, config.baseline_body_m, config.unobserved_variance_rad2)
    q = quaternion_from_rpy(roll, pitch, yaw)
    return messages.imu(t_ns, None, None, frame_id=config.heading_frame, orientation_xyzw=q, orientation_cov=cov)


def hdt_imu(sol: HeadingSolution, config: GnssMessageConfig):
    """An HDT heading (azimuth of the baseline, clockwise from North) as an Imu with yaw only (level assumed)."""
    b = config.baseline_body_m
    az = math.radians(sol.heading_deg)
    yaw = _wrap(math.pi / 2 - az - math.atan2(b[1], b[0]))
    q = quaternion_from_rpy(0.0, 0.0, yaw)
    big = config.unobserved_variance_rad2
    cov = np.diag([big, big, math.radians(config.hdt_sigma_deg) ** 2])
    return messages.imu(sol.t_ns, None, None, frame_id=config.heading_frame, orientation_xyzw=q, orientation_cov=cov)


def to_messages(sol: Solution, config: GnssMessageConfig | None = None) -> list[tuple[str, object]]:
    """(topic, message) pairs for one solution; empty when the solution is not published."""
    cfg = config or GnssMessageConfig()
    if isinstance(sol, PositionSolution):
        return [(cfg.fix_topic, messages.nav_sat_fix(
            sol.t_ns, sol.lat_deg, sol.lon_deg, sol.h_m, sol.cov_enu, status=sol.status, service=sol.service,
            cov_type=sol.cov_type, frame_id=cfg.fix_frame))]
    if isinstance(sol, BaselineSolution):
        if not baseline_publishable(sol, cfg):
            return []
        v, c = _scaled(sol, cfg)
        if not (math.isfinite(v[0] + v[1] + v[2]) and (v[0] or v[1] or v[2])):
            return []
        return [(cfg.baseline_topic, messages.baseline(sol.t_ns, v, c, frame_id=cfg.baseline_frame)),
                (cfg.heading_topic, heading_imu(sol.t_ns, v, c, cfg))]
    if isinstance(sol, HeadingSolution):
        return [(cfg.heading_topic, hdt_imu(sol, cfg))]
    return []
