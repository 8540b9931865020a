"""Parameters of the fusion filter: the ``fusion:`` section of the system YAML.

Every quantity carries its unit in the key name. IMU noise keys left ``null`` here take the system
YAML's ``imu.*`` values (the ADIS16488-class unit): ARW ``imu.gyro_arw_deg_rth``, VRW
``imu.accel_vrw_m_s_rth``, bias instability (the Gauss-Markov steady state) and turn-on (the initial
bias sigma), correlation time ``imu.bias_correlation_time_s``. Geometry comes from ``gnss.*`` and
``magnetometer.*``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mls.config import SystemConfig
from mls.errors import MlsError
from mls.schema import Field, SchemaError, defaults, validate


class FusionConfigError(MlsError):
    """The ``fusion:`` section of the system YAML is invalid (names the key)."""


def _nf(doc: str = "") -> Field:
    return Field("float", default=None, nullable=True, min=0.0, doc=doc + " (null: from imu.*)")


FUSION_SCHEMA: dict = {
    "output_period_s": Field("float", default=0.01, min=0.001, max=1.0, doc="output grid of the time base"),
    "output_lag_s": Field("float", default=0.0, min=0.0, max=5.0, doc="> 0: fixed-lag smoothed output"),
    "history_s": Field("float", default=1.0, min=0.05, max=30.0, doc="longest accepted measurement delay"),
    "smoother_node_s": Field("float", default=0.05, min=0.01, max=1.0, doc="RTS node spacing (besides updates)"),
    "gate_probability_pct": Field("float", default=99.99, min=50.0, max=100.0,
                                  doc="chi-square gate of RTK/baseline/ZUPT innovations"),
    "imu": {
        "gyro_arw_deg_rth": _nf("angle random walk"),
        "accel_vrw_m_s_rth": _nf("velocity random walk"),
        "gyro_bias_sigma_deg_h": _nf("Gauss-Markov steady-state sigma of the gyro bias"),
        "accel_bias_sigma_mg": _nf("Gauss-Markov steady-state sigma of the accelerometer bias"),
        "gyro_bias_initial_deg_h": _nf("initial sigma of the gyro bias"),
        "accel_bias_initial_mg": _nf("initial sigma of the accelerometer bias"),
        "bias_correlation_time_s": Field("float", default=None, nullable=True, min=1.0),
        "scale_factors": Field("bool", default=True, doc="estimate gyro and accelerometer scale factors"),
        "gyro_scale_sigma_ppm": Field("float", default=300.0, min=0.0),
        "accel_scale_sigma_ppm": Field("float", default=300.0, min=0.0),
        "scale_correlation_time_s": Field("float", default=3600.0, min=1.0),
        "max_gap_s": Field("float", default=0.1, min=0.001, doc="longer IMU gaps are bridged and counted"),
        "max_rate_deg_s": Field("float", default=2000.0, min=1.0, doc="larger rates are rejected"),
        "max_accel_m_s2": Field("float", default=200.0, min=1.0, doc="larger specific forces are rejected"),
    },
    "rtk": {
        "sigma_h_m": Field("float", default=0.01, min=1e-4, doc="used when the fix has no covariance"),
        "sigma_v_m": Field("float", default=0.02, min=1e-4),
        "sigma_min_m": Field("float", default=0.002, min=0.0, doc="floor on the reported sigma"),
        "sigma_max_m": Field("float", default=10.0, min=0.01, doc="fixes with a larger sigma are rejected"),
    },
    "baseline": {
        "enabled": Field("bool", default=True),
        "sigma_m": Field("float", default=0.005, min=1e-5, doc="per axis when the message has no covariance"),
        "sigma_min_m": Field("float", default=0.001, min=0.0),
        "length_tolerance_m": Field("float", default=0.1, min=0.001,
                                    doc="reject baselines whose length differs more from the config"),
    },
    "mag": {
        "enabled": Field("bool", default=True),
        "sigma_deg": Field("float", default=5.0, min=0.1, doc="heading noise (weighted low)"),
        "gate_probability_pct": Field("float", default=99.0, min=50.0, max=100.0),
        "min_field_t": Field("float", default=1e-6, min=0.0, doc="weaker horizontal fields are rejected"),
        "period_s": Field("float", default=0.2, min=0.0, doc="at most one heading update per period"),
    },
    "zupt": {
        "enabled": Field("bool", default=True),
        "window_s": Field("float", default=0.4, min=0.02),
        "gyro_max_deg_s": Field("float", default=1.5, min=0.0),
        "accel_std_max_m_s2": Field("float", default=0.08, min=0.0),
        "sigma_m_s": Field("float", default=0.01, min=1e-5, doc="standing still: the residual sway"),
        "max_speed_m_s": Field("float", default=0.3, min=0.0, doc="no ZUPT while the estimate moves faster"),
        "zero_rate": Field("bool", default=True, doc="also a zero angular rate update per still window"),
        "zero_rate_sigma_deg_s": Field("float", default=0.01, min=0.0, doc="residual body motion (sway) allowed"),
        "period_s": Field("float", default=0.1, min=0.005),
    },
    "init": {
        "static_s": Field("float", default=1.0, min=0.05, doc="stationary IMU time for coarse alignment"),
        "walking_s": Field("float", default=2.0, min=0.1, doc="moving: start from baseline + GNSS velocity after"),
        "sigma_vel_static_m_s": Field("float", default=0.02, min=1e-4),
        "sigma_vel_moving_m_s": Field("float", default=0.3, min=1e-4),
        "sigma_tilt_moving_deg": Field("float", default=3.0, min=0.001),
        "sigma_yaw_mag_deg": Field("float", default=10.0, min=0.01),
    },
}


@dataclass
class FusionParams:
    """Resolved parameters (SI units: rad, m, s) of one filter run."""

    output_period_ns: int = 10_000_000
    output_lag_ns: int = 0
    history_ns: int = 1_000_000_000
    smoother_node_ns: int = 50_000_000
    gate_prob: float = 0.9999
    # IMU noise
    gyro_arw: float = math.radians(0.3) / 60.0        # rad/sqrt(s)
    accel_vrw: float = 0.03 / 60.0                    # m/s/sqrt(s)
    gyro_bias_sigma: float = math.radians(5.0) / 3600  # rad/s (GM steady state)
    accel_bias_sigma: float = 0.1e-3 * 9.80665        # m/s^2
    gyro_bias_init: float = math.radians(5.0) / 3600
    accel_bias_init: float = 1.0e-3 * 9.80665
    bias_tau: float = 300.0
    scale_factors: bool = True
    gyro_scale_sigma: float = 300e-6
    accel_scale_sigma: float = 300e-6
    scale_tau: float = 3600.0
    max_gap_ns: int = 100_000_000
    imu_latency_ns: int = 0          # imu.latency_s: the IMU's filter delay, removed from its stamps
    max_rate: float = math.radians(2000.0)
    max_accel: float = 200.0
    # RTK
    rtk_sigma_h: float = 0.01
    rtk_sigma_v: float = 0.02
    rtk_sigma_min: float = 0.002
    rtk_sigma_max: float = 10.0
    # baseline / mag
    baseline_enabled: bool = True
    baseline_sigma: float = 0.005
    baseline_sigma_min: float = 0.001
    baseline_length_tol: float = 0.1
    mag_enabled: bool = True
    mag_sigma: float = math.radians(5.0)
    mag_gate_prob: float = 0.99
    mag_min_field: float = 1e-6
    mag_period_ns: int = 200_000_000
    # ZUPT
    zupt_enabled: bool = True
    zupt_window_ns: int = 400_000_000
    zupt_gyro_max: float = math.radians(1.5)
    zupt_accel_std_max: float = 0.08
    zupt_sigma: float = 0.01
    zupt_max_speed: float = 0.3
    zaru_enabled: bool = True
    zaru_sigma: float = math.radians(0.01)
    zupt_period_ns: int = 100_000_000
    # init
    init_static_ns: int = 1_000_000_000
    init_walking_ns: int = 2_000_000_000
    init_sigma_vel_static: float = 0.02
    init_sigma_vel_moving: float = 0.3
    init_sigma_tilt_moving: float = math.radians(3.0)
    init_sigma_yaw_mag: float = math.radians(10.0)
    # geometry (base_link)
    lever_arm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    baseline_body: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    declination: float = 0.0
    hard_iron: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def with_(self, **kw) -> "FusionParams":
        return replace(self, **kw)

    def prm_vector(self) -> np.ndarray:
        """The kernel's parameter vector (mls_fusion.kernels P_* layout)."""
        from mls_fusion import kernels as K

        p = np.zeros(K.NPRM)
        p[K.P_QG] = self.gyro_arw**2
        p[K.P_QA] = self.accel_vrw**2
        p[K.P_TAUG] = p[K.P_TAUA] = self.bias_tau
        p[K.P_QBG] = 2.0 * self.gyro_bias_sigma**2 / self.bias_tau
        p[K.P_QBA] = 2.0 * self.accel_bias_sigma**2 / self.bias_tau
        p[K.P_TAUSG] = p[K.P_TAUSA] = self.scale_tau
        p[K.P_QSG] = 2.0 * self.gyro_scale_sigma**2 / self.scale_tau
        p[K.P_QSA] = 2.0 * self.accel_scale_sigma**2 / self.scale_tau
        p[K.P_USESCALE] = 1.0 if self.scale_factors else 0.0
        p[K.P_NEEDPHI] = 1.0
        return p


G0 = 9.80665


def _ns(s: float) -> int:
    return int(round(s * 1e9))


def params_from_system(system: SystemConfig | None, source: str | None = None) -> FusionParams:
    """Resolve FusionParams from a SystemConfig (its ``fusion`` section validated against
    FUSION_SCHEMA, IMU noise defaults from ``imu.*``, geometry from ``gnss.*``/``magnetometer.*``)."""
    if system is None:
        return FusionParams()
    src = source or system.source
    try:
        f = validate(system.data.get("fusion") or {}, FUSION_SCHEMA, src, "fusion")
    except SchemaError as exc:
        raise FusionConfigError(str(exc)) from None
    imu = system.data["imu"]
    fi = f["imu"]

    def pick(v, default):
        return default if v is None else v

    p = FusionParams(
        output_period_ns=_ns(f["output_period_s"]), output_lag_ns=_ns(f["output_lag_s"]),
        history_ns=_ns(f["history_s"]), smoother_node_ns=_ns(f["smoother_node_s"]),
        gate_prob=f["gate_probability_pct"] / 100.0,
        gyro_arw=math.radians(pick(fi["gyro_arw_deg_rth"], imu["gyro_arw_deg_rth"])) / 60.0,
        accel_vrw=pick(fi["accel_vrw_m_s_rth"], imu["accel_vrw_m_s_rth"]) / 60.0,
        gyro_bias_sigma=math.radians(pick(fi["gyro_bias_sigma_deg_h"], imu["gyro_bias_instability_deg_h"])) / 3600,
        accel_bias_sigma=pick(fi["accel_bias_sigma_mg"], imu["accel_bias_instability_mg"]) * 1e-3 * G0,
        gyro_bias_init=math.radians(pick(fi["gyro_bias_initial_deg_h"], imu["gyro_bias_turn_on_deg_h"])) / 3600,
        accel_bias_init=pick(fi["accel_bias_initial_mg"], imu["accel_bias_turn_on_mg"]) * 1e-3 * G0,
        bias_tau=pick(fi["bias_correlation_time_s"], imu["bias_correlation_time_s"]),
        scale_factors=fi["scale_factors"], gyro_scale_sigma=fi["gyro_scale_sigma_ppm"] * 1e-6,
        accel_scale_sigma=fi["accel_scale_sigma_ppm"] * 1e-6, scale_tau=fi["scale_correlation_time_s"],
        max_gap_ns=_ns(fi["max_gap_s"]), imu_latency_ns=_ns(imu["latency_s"]), max_rate=math.radians(fi["max_rate_deg_s"]), max_accel=fi["max_accel_m_s2"],
        rtk_sigma_h=f["rtk"]["sigma_h_m"], rtk_sigma_v=f["rtk"]["sigma_v_m"],
        rtk_sigma_min=f["rtk"]["sigma_min_m"], rtk_sigma_max=f["rtk"]["sigma_max_m"],
        baseline_enabled=f["baseline"]["enabled"], baseline_sigma=f["baseline"]["sigma_m"],
        baseline_sigma_min=f["baseline"]["sigma_min_m"], baseline_length_tol=f["baseline"]["length_tolerance_m"],
        mag_enabled=f["mag"]["enabled"], mag_sigma=math.radians(f["mag"]["sigma_deg"]),
        mag_gate_prob=f["mag"]["gate_probability_pct"] / 100.0, mag_min_field=f["mag"]["min_field_t"],
        mag_period_ns=_ns(f["mag"]["period_s"]),
        zupt_enabled=f["zupt"]["enabled"], zupt_window_ns=_ns(f["zupt"]["window_s"]),
        zupt_gyro_max=math.radians(f["zupt"]["gyro_max_deg_s"]), zupt_accel_std_max=f["zupt"]["accel_std_max_m_s2"],
        zupt_sigma=f["zupt"]["sigma_m_s"], zupt_max_speed=f["zupt"]["max_speed_m_s"],
        zaru_enabled=f["zupt"]["zero_rate"], zaru_sigma=math.radians(f["zupt"]["zero_rate_sigma_deg_s"]),
        zupt_period_ns=_ns(f["zupt"]["period_s"]),
        init_static_ns=_ns(f["init"]["static_s"]), init_walking_ns=_ns(f["init"]["walking_s"]),
        init_sigma_vel_static=f["init"]["sigma_vel_static_m_s"], init_sigma_vel_moving=f["init"]["sigma_vel_moving_m_s"],
        init_sigma_tilt_moving=math.radians(f["init"]["sigma_tilt_moving_deg"]),
        init_sigma_yaw_mag=math.radians(f["init"]["sigma_yaw_mag_deg"]),
        lever_arm=np.asarray(system.data["gnss"]["antenna_lever_arm_m"], float)
        + np.asarray(system.data["gnss"]["phase_centre_offset_m"], float),
        baseline_body=np.asarray(system.data["gnss"]["baseline_body_m"], float),
        declination=math.radians(system.data["magnetometer"]["declination_deg"]),
        hard_iron=np.asarray(system.data["magnetometer"]["hard_iron_t"], float),
    )
    if p.output_period_ns <= 0 or (1_000_000_000 % p.output_period_ns) != 0:
        raise FusionConfigError(f"{src}: 'fusion.output_period_s' must divide one second into whole ns")
    if p.smoother_node_ns % p.output_period_ns != 0:
        raise FusionConfigError(f"{src}: 'fusion.smoother_node_s' must be a multiple of 'fusion.output_period_s'")
    return p


def fusion_defaults() -> dict:
    """The ``fusion:`` document with every default filled in."""
    return defaults(FUSION_SCHEMA)
