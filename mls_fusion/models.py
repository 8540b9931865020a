"""Measurement models of the filter: residual r = z - h(x) and Jacobian H = dh/d(error state)
(so that r(x (+) dx) ~ r(x) - H dx). Frames: n = ENU at the body, b = base_link (FLU).
Error-state layout: mls_fusion.kernels (position 0:3 [m, ENU], velocity 3:6, attitude 6:9 with
R_true = Exp(phi) R_est)."""
from __future__ import annotations

import math

import numpy as np

from mls.earth import radii
from mls_fusion.kernels import NE
from mls_fusion.state import dcm_bn


def skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def gnss_position(x: np.ndarray, lat: float, lon: float, h: float, lever_b: np.ndarray):
    """RTK antenna position (lat, lon [rad], h [m]) with the lever arm lever_b (base_link, m).
    Residual in ENU metres at the body position."""
    C = dcm_bn(x)
    rm, rn = radii(x[0])
    d = np.array([(lon - x[1]) * (rn + x[2]) * math.cos(x[0]), (lat - x[0]) * (rm + x[2]), h - x[2]])
    ln = C @ lever_b
    H = np.zeros((3, NE))
    H[:, 0:3] = np.eye(3)
    H[:, 6:9] = -skew(ln)
    return d - ln, H


def baseline_vector(x: np.ndarray, b_enu: np.ndarray, b_body: np.ndarray):
    """Compass baseline in ENU [m] against R_b^n b_body."""
    bn = dcm_bn(x) @ b_body
    H = np.zeros((3, NE))
    H[:, 6:9] = -skew(bn)
    return b_enu - bn, H


def mag_heading(x: np.ndarray, m_body: np.ndarray, declination: float):
    """Azimuth of the horizontal magnetic field (clockwise from North) against the declination
    [rad]. Returns (r (1,), H (1, NE), horizontal field strength [T])."""
    mn = dcm_bn(x) @ m_body
    hz = mn[0] ** 2 + mn[1] ** 2
    az = math.atan2(mn[0], mn[1])
    r = (declination - az + math.pi) % (2 * math.pi) - math.pi
    J = np.array([mn[1], -mn[0], 0.0]) / max(hz, 1e-300)
    H = np.zeros((1, NE))
    H[0, 6:9] = J @ (-skew(mn))
    return np.array([r]), H, math.sqrt(hz)


def zero_velocity(x: np.ndarray):
    H = np.zeros((3, NE))
    H[:, 3:6] = np.eye(3)
    return -x[3:6].copy(), H


def zero_rate(x: np.ndarray, gyro_mean: np.ndarray):
    """Zero angular rate w.r.t. the earth while stationary: the mean raw gyro [rad/s] over a still
    window against bias + (1 + scale) * R_b^n^T w_ie^n."""
    from mls.earth import OMEGA_IE

    C = dcm_bn(x)
    wie = np.array([0.0, OMEGA_IE * math.cos(x[0]), OMEGA_IE * math.sin(x[0])])
    wb = C.T @ wie
    s = 1.0 + x[16:19]
    h = x[10:13] + s * wb
    H = np.zeros((3, NE))
    H[:, 9:12] = np.eye(3)
    H[:, 15:18] = np.diag(wb)
    H[:, 6:9] = s[:, None] * (C.T @ skew(wie))
    return gyro_mean - h, H
