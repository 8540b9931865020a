"""Rotation conventions of the contract (docs/interfaces.md), on top of scipy.spatial.transform.

- Rotations are active, right-handed, counter-clockwise positive.
- Attitude R_b^n = Rz(yaw) Ry(pitch) Rx(roll) (ROS convention, yaw 0 = x pointing East).
- Boresight R_s^b = Rz(gamma) Ry(beta) Rx(alpha).
Both are scipy's extrinsic 'xyz' sequence, so ``Rotation.from_euler('xyz', [roll, pitch, yaw])``.
Angles in radians unless a name ends in ``_deg``.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rx(a) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], float)


def ry(a) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], float)


def rz(a) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], float)


def rotation_from_rpy(roll, pitch, yaw) -> Rotation:
    """R = Rz(yaw) Ry(pitch) Rx(roll); vectorized over equal-length arrays."""
    return Rotation.from_euler("xyz", np.stack(np.broadcast_arrays(roll, pitch, yaw), axis=-1))


def rpy_from_rotation(rot: Rotation) -> np.ndarray:
    """(roll, pitch, yaw) [rad] with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return rot.as_euler("xyz")


def boresight_matrix(alpha_deg: float, beta_deg: float, gamma_deg: float) -> np.ndarray:
    """R_s^b = Rz(gamma) Ry(beta) Rx(alpha), angles in degrees."""
    return Rotation.from_euler("xyz", [alpha_deg, beta_deg, gamma_deg], degrees=True).as_matrix()


def euler_rates_to_body_rates(roll, pitch, droll, dpitch, dyaw) -> np.ndarray:
    """Body angular rate (FLU) of R = Rz(yaw) Ry(pitch) Rx(roll) from the Euler angle rates."""
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    return np.stack([
        droll - dyaw * sp,
        dpitch * cr + dyaw * cp * sr,
        -dpitch * sr + dyaw * cp * cr,
    ], axis=-1)


def skew(v) -> np.ndarray:
    """Cross-product matrix [v]x, shape (..., 3, 3)."""
    v = np.asarray(v, float)
    z = np.zeros_like(v[..., 0])
    return np.stack([
        np.stack([z, -v[..., 2], v[..., 1]], axis=-1),
        np.stack([v[..., 2], z, -v[..., 0]], axis=-1),
        np.stack([-v[..., 1], v[..., 0], z], axis=-1),
    ], axis=-2)


def heading_deg_from_yaw(yaw_rad) -> np.ndarray:
    """Surveyor's heading (from North, clockwise) [deg] from the ENU yaw [rad]."""
    return np.mod(90.0 - np.degrees(yaw_rad), 360.0)
