"""Filter records (t_ns, nominal state x, covariance P) -> map positions and mls.trajectory.Trajectory.

Map positions of the filter's states come from one compiled kernel (mls_fusion.kernels.map_point),
which the live outputs (kernels.output_row, one pose per call) and the offline trajectories (all
rows at once) both run: through ECEF the round-off is a few nm, so two different code paths would
not give the same poses to 1 nm. The kernel is the closed form of pymap3d's geodetic2ecef (a test
holds them together); pymap3d itself costs ~40 µs per call on one point, too much at 100 Hz.
"""
from __future__ import annotations

import math

import numpy as np

from mls.earth import MapOrigin
from mls.trajectory import Trajectory
from mls_fusion import kernels as K
from mls_fusion.state import att_bn


def origin_frame(origin: MapOrigin) -> tuple[np.ndarray, np.ndarray]:
    """(ECEF [m] of the origin, R_map^e) as the kernels compute them."""
    return K.origin_frame(math.radians(origin.lat_deg), math.radians(origin.lon_deg), float(origin.h_m))


def map_position(origin: MapOrigin, x: np.ndarray) -> np.ndarray:
    """Map ENU positions [m] of nominal states x (N, NX) (lat, lon [rad], h [m] in x[:, 0:3])."""
    x = np.ascontiguousarray(np.atleast_2d(np.asarray(x, float)))
    e0, r0 = origin_frame(origin)
    out = np.empty((len(x), 3))
    K.map_points(x, e0, r0, out)
    return out


def records_to_trajectory(t_ns, x, P, origin: MapOrigin, label: str = "") -> Trajectory:
    """Grid records -> Trajectory of base_link in map: pos_map, R_b^n, cov_pos (ENU) and cov_att
    (n-frame dtheta) from the error-state covariance blocks [0:3] and [6:9], vel_map (ENU at the
    point, rotated into map axes)."""
    x = np.asarray(x, float)
    P = np.asarray(P, float)
    lat, lon = np.degrees(x[:, 0]), np.degrees(x[:, 1])
    pos = map_position(origin, x)
    r = origin.r_n_to_map(lat, lon)
    vel = np.einsum("nij,nj->ni", r, x[:, 3:6])
    return Trajectory(np.asarray(t_ns, np.int64), origin, pos, att_bn(x), P[:, 0:3, 0:3].copy(),
                      P[:, 6:9, 6:9].copy(), vel, label)
