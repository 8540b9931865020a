"""Filter records (t_ns, nominal state x, covariance P) -> mls.trajectory.Trajectory."""
from __future__ import annotations

import numpy as np

from mls.earth import MapOrigin
from mls.trajectory import Trajectory
from mls_fusion.state import att_bn


def map_position(origin: MapOrigin, x: np.ndarray) -> np.ndarray:
    """Map ENU positions [m] of nominal states x (N, NX) (lat, lon [rad], h [m] in x[:, 0:3]).

    The one conversion both the live outputs and the offline trajectories use: through ECEF the
    round-off is a few nm, so two different code paths would not agree to 1 nm."""
    x = np.atleast_2d(np.asarray(x, float))
    return origin.geodetic_to_map(np.degrees(x[:, 0]), np.degrees(x[:, 1]), x[:, 2])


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
