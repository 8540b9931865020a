"""Nominal-state helpers (numpy, vectorized over rows): apply an error-state correction, read
attitude, position in the map frame. Layout: mls_fusion.kernels (NX = 22 nominal, NE = 21 error).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mls.earth import radii


def apply_correction(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """x (+) dx for rows of nominal states x (..., 22) and error states dx (..., 21); returns new x.

    Position error in ENU metres, velocity additive, attitude R_true = Exp(phi) R (phi in n),
    biases and scale factors additive."""
    x = np.array(x, dtype=float, copy=True)
    dx = np.asarray(dx, float)
    one = x.ndim == 1
    if one:
        x, dx = x[None], dx[None]
    lat, h = x[:, 0], x[:, 2]
    rm, rn = radii(lat)
    x[:, 0] = lat + dx[:, 1] / (rm + h)
    x[:, 1] = x[:, 1] + dx[:, 0] / ((rn + h) * np.cos(lat))
    x[:, 2] = h + dx[:, 2]
    x[:, 3:6] += dx[:, 3:6]
    q = x[:, 6:10]
    r = Rotation.from_rotvec(dx[:, 6:9]) * Rotation.from_quat(np.c_[q[:, 1:4], q[:, 0]])
    qn = r.as_quat()
    qn *= np.where(qn[:, 3:4] < 0, -1.0, 1.0)
    x[:, 6] = qn[:, 3]
    x[:, 7:10] = qn[:, 0:3]
    x[:, 10:22] += dx[:, 9:21]
    return x[0] if one else x


def att_bn(x: np.ndarray) -> Rotation:
    """R_b^n of nominal state rows."""
    x = np.atleast_2d(x)
    return Rotation.from_quat(np.c_[x[:, 7:10], x[:, 6]])


def dcm_bn(x: np.ndarray) -> np.ndarray:
    """R_b^n (3, 3) of one nominal state."""
    w, a, b, c = x[6:10]
    return np.array([
        [1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)],
        [2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)],
        [2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)]])


def make_state(lat_rad: float, lon_rad: float, h_m: float, vel_enu, att: Rotation,
               gyro_bias=(0, 0, 0), accel_bias=(0, 0, 0)) -> np.ndarray:
    x = np.zeros(22)
    x[0], x[1], x[2] = lat_rad, lon_rad, h_m
    x[3:6] = vel_enu
    q = att.as_quat()
    if q[3] < 0:
        q = -q
    x[6], x[7:10] = q[3], q[0:3]
    x[10:13] = gyro_bias
    x[13:16] = accel_bias
    return x


def difference(x1: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """dx with x1 = x0 (+) dx to first order (one state each): the inverse of apply_correction."""
    rm, rn = radii(x0[0])
    dx = np.zeros(21)
    dx[0] = (x1[1] - x0[1]) * (rn + x0[2]) * np.cos(x0[0])
    dx[1] = (x1[0] - x0[0]) * (rm + x0[2])
    dx[2] = x1[2] - x0[2]
    dx[3:6] = x1[3:6] - x0[3:6]
    dx[6:9] = (att_bn(x1)[0] * att_bn(x0)[0].inv()).as_rotvec()
    dx[9:21] = x1[10:22] - x0[10:22]
    return dx
