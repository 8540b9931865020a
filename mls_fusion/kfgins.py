"""Adapter for data in the text formats of KF-GINS (i2Nav-WHU): forward-right-down IMU increments,
NED attitude and velocity, GNSS positions with N/E/D standard deviations.

Conversion to the contract's frames: body FRD -> base_link FLU is diag(1, -1, -1); NED -> ENU swaps
the first two axes and negates the third. Times: GPS seconds of week ``sow`` become int ns
``round(sow * 1e9)`` (the 10 ms output grid is then on whole hundredths of a second of week).
"""
from __future__ import annotations

import lzma
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mls.earth import MapOrigin
from mls.errors import MlsError
from mls.trajectory import Trajectory
from mls_fusion.params import FusionParams

FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])
NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


class KfginsDataError(MlsError):
    """A KF-GINS text file is missing or malformed (names the file)."""


def _load(path: Path, ncol: int) -> np.ndarray:
    try:
        if path.suffix == ".xz":
            with lzma.open(path, "rt") as f:
                a = np.loadtxt(f)
        else:
            a = np.loadtxt(path)
    except (OSError, ValueError, lzma.LZMAError) as exc:
        raise KfginsDataError(f"{path}: cannot read ({exc})") from None
    a = np.atleast_2d(a)
    if a.shape[1] < ncol:
        raise KfginsDataError(f"{path}: expected {ncol} columns, got {a.shape[1]}")
    return a


def sow_ns(sow) -> np.ndarray:
    return np.round(np.asarray(sow, float) * 1e9).astype(np.int64)


def frd_ned_rpy_to_bn(roll_deg, pitch_deg, yaw_deg) -> Rotation:
    """KF-GINS attitude (ZYX Euler of FRD in NED) -> R_b^n of base_link FLU in ENU."""
    r = Rotation.from_euler("xyz", np.stack(np.broadcast_arrays(roll_deg, pitch_deg, yaw_deg), -1), degrees=True)
    m = NED_TO_ENU @ r.as_matrix() @ FRD_TO_FLU
    return Rotation.from_matrix(m)


@dataclass
class KfginsData:
    imu_t_ns: np.ndarray       # (N,) end of each increment
    dtheta_flu: np.ndarray     # (N, 3) rad
    dvel_flu: np.ndarray       # (N, 3) m/s
    gnss_t_ns: np.ndarray
    gnss_lat_deg: np.ndarray
    gnss_lon_deg: np.ndarray
    gnss_h_m: np.ndarray
    gnss_cov_enu: np.ndarray   # (M, 3, 3)
    truth: np.ndarray | None   # raw truth rows (week, sow, lat, lon, h, vN, vE, vD, roll, pitch, yaw)


def load(imu_path, gnss_path, truth_path=None) -> KfginsData:
    imu = _load(Path(imu_path), 7)
    g = _load(Path(gnss_path), 7)
    tr = _load(Path(truth_path), 11) if truth_path is not None else None
    d = imu[:, 1:4] @ FRD_TO_FLU
    v = imu[:, 4:7] @ FRD_TO_FLU
    cov = np.zeros((len(g), 3, 3))
    cov[:, 0, 0] = g[:, 5] ** 2   # E
    cov[:, 1, 1] = g[:, 4] ** 2   # N
    cov[:, 2, 2] = g[:, 6] ** 2   # D
    return KfginsData(sow_ns(imu[:, 0]), d, v, sow_ns(g[:, 0]), g[:, 1], g[:, 2], g[:, 3], cov, tr)


def truth_trajectory(truth: np.ndarray, origin: MapOrigin) -> Trajectory:
    """The KF-GINS truth (IMU position and attitude) as a Trajectory of base_link in map."""
    t = sow_ns(truth[:, 1])
    pos = origin.geodetic_to_map(truth[:, 2], truth[:, 3], truth[:, 4])
    att = frd_ned_rpy_to_bn(truth[:, 8], truth[:, 9], truth[:, 10])
    vel = truth[:, [6, 5, 7]] * np.array([1.0, 1.0, -1.0])
    return Trajectory(t, origin, pos, att, None, None, vel, "truth")


#: The run of /work/shared/data/gins-mems-15min (README there): noise and initial state.
GINS_MEMS_INIT = dict(
    sow=456300.002, lat_deg=30.4447873701, lon_deg=114.4718632047, h_m=20.899,
    rpy_deg_kfgins=(0.427169018, -1.002464198, 185.565282402),
    sigma_att_deg_ned=(0.05, 0.05, 0.5), sigma_pos_ned_m=(0.005, 0.004, 0.008),
    sigma_vel_ned_m_s=(0.003, 0.004, 0.004),
)
GINS_MEMS_LEVER_FRD_M = (0.136, -0.301, -0.184)


def gins_mems_params(**over) -> FusionParams:
    """Filter parameters for the MEMS run: the simulation's IMU error model (README)."""
    p = FusionParams(
        gyro_arw=math.radians(0.1) / 60.0, accel_vrw=0.1 / 60.0,
        gyro_bias_sigma=math.radians(10.0) / 3600.0, accel_bias_sigma=100e-5,
        gyro_bias_init=math.radians(10.0) / 3600.0, accel_bias_init=100e-5,
        bias_tau=3600.0, scale_factors=True, gyro_scale_sigma=500e-6, accel_scale_sigma=500e-6,
        scale_tau=3600.0, lever_arm=FRD_TO_FLU @ np.array(GINS_MEMS_LEVER_FRD_M),
        baseline_enabled=False, mag_enabled=False, history_ns=300_000_000,
    )
    return p.with_(**over) if over else p


def run(data: KfginsData, params: FusionParams | None = None, start_sow: float = GINS_MEMS_INIT["sow"],
        end_sow: float | None = None, smooth: bool = True, init: dict | None = None):
    """Run the filter on KF-GINS data from the README's initial state; GNSS fed on time (before the
    IMU sample that passes its epoch). Returns (forward Trajectory, smoothed Trajectory or None,
    the FusionFilter)."""
    from mls_fusion.filter import FusionFilter
    from mls_fusion.output import records_to_trajectory
    from mls_fusion import smoother

    ini = dict(GINS_MEMS_INIT, **(init or {}))
    p = params or gins_mems_params()
    origin = MapOrigin(ini["lat_deg"], ini["lon_deg"], ini["h_m"])
    f = FusionFilter(p, origin, keep_history=smooth, keep_outputs=True)
    t0 = int(sow_ns(start_sow))
    t1 = int(sow_ns(end_sow)) if end_sow is not None else int(data.imu_t_ns[-1])
    i0 = int(np.searchsorted(data.imu_t_ns, t0, side="left"))   # the sample ending at t0 starts time
    i1 = int(np.searchsorted(data.imu_t_ns, t1, side="right"))
    rpy = ini["rpy_deg_kfgins"]
    att = frd_ned_rpy_to_bn(*rpy)
    sa = np.radians(ini["sigma_att_deg_ned"])
    sp, sv = ini["sigma_pos_ned_m"], ini["sigma_vel_ned_m_s"]
    f.add_imu_increments(int(data.imu_t_ns[i0]), data.dtheta_flu[i0], data.dvel_flu[i0])
    f.initialize(int(data.imu_t_ns[i0]), ini["lat_deg"], ini["lon_deg"], ini["h_m"], np.zeros(3), att,
                 sigma_pos_m=(sp[1], sp[0], sp[2]), sigma_vel_m_s=(sv[1], sv[0], sv[2]),
                 sigma_att_rad=(sa[1], sa[0], sa[2]))
    g = np.flatnonzero((data.gnss_t_ns > data.imu_t_ns[i0]) & (data.gnss_t_ns <= t1))
    j = i0 + 1
    for gi in g:
        tg = data.gnss_t_ns[gi]
        je = int(np.searchsorted(data.imu_t_ns, tg, side="left"))
        if je > j:
            f.add_imu_batch(data.imu_t_ns[j:je], data.dtheta_flu[j:je], data.dvel_flu[j:je], increments=True)
            j = je
        f.add_gnss(int(tg), data.gnss_lat_deg[gi], data.gnss_lon_deg[gi], data.gnss_h_m[gi], data.gnss_cov_enu[gi])
    if i1 > j:
        f.add_imu_batch(data.imu_t_ns[j:i1], data.dtheta_flu[j:i1], data.dvel_flu[j:i1], increments=True)
    f.finish()
    t, x, P = f.forward_records()
    fwd = records_to_trajectory(t, x, P, origin, "forward")
    sm = None
    if smooth:
        ts, xs, Ps = smoother.smooth(f)
        sm = records_to_trajectory(ts, xs, Ps, origin, "smoothed")
    return fwd, sm, f
