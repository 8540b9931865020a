"""Errors of a trajectory against a truth trajectory (both base_link in the same map frame).

Errors are estimate - truth, at the truth stamps the estimate covers (the estimate interpolated
there: position linearly, attitude by slerp). Horizontal/vertical in the local ENU axes; roll,
pitch, yaw of R_b^n (local level, the contract's Euler convention), wrapped to +-180 deg. NEES of
position (cov_pos, ENU) and attitude (cov_att of dtheta with R_true = Exp(dtheta) R_est, n-frame),
each with 3 degrees of freedom, using the covariance of the nearest estimate stamp.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mls.trajectory import Trajectory


def _wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def error_series(traj: Trajectory, truth: Trajectory, start_ns: int | None = None,
                 end_ns: int | None = None) -> dict:
    """Per-epoch errors (arrays) at the covered truth stamps."""
    m = traj.covers(truth.t_ns)
    if start_ns is not None:
        m &= truth.t_ns >= start_ns
    if end_ns is not None:
        m &= truth.t_ns <= end_ns
    idx = np.flatnonzero(m)
    t = truth.t_ns[idx]
    if len(t) == 0:
        raise ValueError("the trajectory does not cover any truth stamp")
    pos, att_bmap = traj.interpolate(t)
    tpos = truth.pos_map[idx]
    r_nmap = Rotation.from_matrix(truth.origin.r_n_to_map(*truth.origin.map_to_geodetic(tpos)[:2]))
    att_bn = r_nmap.inv() * att_bmap
    tatt = truth.att_bn[idx]
    dp = pos - tpos
    rpy_e = att_bn.as_euler("xyz", degrees=True)
    rpy_t = tatt.as_euler("xyz", degrees=True)
    drpy = _wrap_deg(rpy_e - rpy_t)
    dth = (tatt * att_bn.inv()).as_rotvec()  # R_true = Exp(dth) R_est, n-frame
    out = {"t_ns": t, "dpos": dp, "drpy_deg": drpy, "dtheta": dth}
    j = np.clip(np.searchsorted(traj.t_ns, t), 0, len(traj) - 1)
    jm = np.clip(j - 1, 0, len(traj) - 1)
    j = np.where(np.abs(traj.t_ns[jm] - t) < np.abs(traj.t_ns[j] - t), jm, j)
    if traj.cov_pos is not None:
        out["nees_pos"] = np.einsum("ni,ni->n", dp, np.linalg.solve(traj.cov_pos[j], dp[..., None])[..., 0])
    if traj.cov_att is not None:
        out["nees_att"] = np.einsum("ni,ni->n", dth, np.linalg.solve(traj.cov_att[j], dth[..., None])[..., 0])
    return out


def errors_against_truth(traj: Trajectory, truth: Trajectory, start_ns: int | None = None,
                         end_ns: int | None = None) -> dict:
    """RMS and max of the horizontal, vertical, roll, pitch and yaw errors [m, deg]; mean NEES of
    position and attitude (3 dof each: 3.0 when consistent); number of compared epochs."""
    s = error_series(traj, truth, start_ns, end_ns)
    dp, dr = s["dpos"], s["drpy_deg"]
    hz = np.hypot(dp[:, 0], dp[:, 1])
    vt = np.abs(dp[:, 2])

    def rms(a):
        return float(np.sqrt(np.mean(np.square(a))))

    out = {
        "epochs": int(len(hz)),
        "horizontal_rms_m": rms(hz), "horizontal_max_m": float(hz.max()),
        "vertical_rms_m": rms(vt), "vertical_max_m": float(vt.max()),
        "roll_rms_deg": rms(dr[:, 0]), "roll_max_deg": float(np.abs(dr[:, 0]).max()),
        "pitch_rms_deg": rms(dr[:, 1]), "pitch_max_deg": float(np.abs(dr[:, 1]).max()),
        "yaw_rms_deg": rms(dr[:, 2]), "yaw_max_deg": float(np.abs(dr[:, 2]).max()),
    }
    if "nees_pos" in s:
        out["nees_pos_mean"] = float(np.mean(s["nees_pos"]))
    if "nees_att" in s:
        out["nees_att_mean"] = float(np.mean(s["nees_att"]))
    return out
