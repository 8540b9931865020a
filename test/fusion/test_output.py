"""The output kernel (one published pose per call) against the offline conversions and pymap3d."""
import math

import numpy as np
from scipy.spatial.transform import Rotation

from mls.earth import OMEGA_IE, MapOrigin
from mls_fusion import kernels as K
from mls_fusion.filter import FusionOutput
from mls_fusion.output import map_position, origin_frame
from mls_fusion.state import make_state

ORIGIN = MapOrigin(47.3769, 8.5417, 408.0)


def states(n=50, seed=0):
    rng = np.random.default_rng(seed)
    xs = []
    for _ in range(n):
        lat = math.radians(ORIGIN.lat_deg) + rng.normal(0, 2e-4)      # ~1 km around the origin
        lon = math.radians(ORIGIN.lon_deg) + rng.normal(0, 3e-4)
        x = make_state(lat, lon, ORIGIN.h_m + rng.normal(0, 30), rng.normal(0, 1.5, 3),
                       Rotation.from_euler("xyz", rng.uniform(-180, 180, 3), degrees=True),
                       rng.normal(0, 1e-4, 3), rng.normal(0, 1e-2, 3))
        x[16:22] = rng.normal(0, 1e-3, 6)
        xs.append(x)
    return np.array(xs)


def row(x, P9, gyro, origin=ORIGIN):
    e0, r0 = origin_frame(origin) if origin is not None else (np.zeros(3), np.eye(3))
    out = np.empty(K.NOUT)
    K.output_row(x, P9, gyro, e0, r0, origin is not None, out)
    return FusionOutput(1, out, origin is not None)


def test_map_positions_match_pymap3d_and_the_live_row_bit_for_bit():
    xs = states()
    pos = map_position(ORIGIN, xs)
    ref = ORIGIN.geodetic_to_map(np.degrees(xs[:, 0]), np.degrees(xs[:, 1]), xs[:, 2])
    assert np.abs(pos - ref).max() < 1e-8           # the closed form of pymap3d, to its round-off
    assert np.array_equal(map_position(ORIGIN, xs[None, 0])[0], pos[0])
    for x, p in zip(xs, pos):                       # live and offline: the same numbers
        assert np.array_equal(row(x, np.eye(9), np.zeros(3)).pos_map, p)
    o = states(1)[0]
    o[0:3] = math.radians(ORIGIN.lat_deg), math.radians(ORIGIN.lon_deg), ORIGIN.h_m
    assert np.array_equal(map_position(ORIGIN, o[None])[0], np.zeros(3))


def test_row_attitude_covariance_and_body_rates():
    rng = np.random.default_rng(1)
    for x in states(20, seed=2):
        A = rng.normal(size=(9, 9))
        P9 = A @ A.T * 1e-4
        gyro = rng.normal(0, 0.5, 3)
        out = row(x, P9, gyro)
        lat, lon = np.degrees(x[0]), np.degrees(x[1])
        r_mn = ORIGIN.r_n_to_map(lat, lon)
        R_bn = Rotation.from_quat(np.r_[x[7:10], x[6]]).as_matrix()
        assert np.allclose(Rotation.from_quat(out.quat_bmap_xyzw).as_matrix(), r_mn @ R_bn, atol=1e-12)
        assert out.quat_bmap_xyzw[3] >= 0 and abs(np.linalg.norm(out.quat_bmap_xyzw) - 1) < 1e-15
        assert np.array_equal(out.quat_bn_xyzw, np.r_[x[7:10], x[6]])
        c6 = out.cov_pose_map
        assert np.array_equal(c6[:3, :3], P9[:3, :3]) and np.all(c6[:3, 3:] == 0) and np.all(c6[3:, :3] == 0)
        assert np.allclose(c6[3:, 3:], r_mn @ P9[6:9, 6:9] @ r_mn.T, rtol=1e-12, atol=1e-20)
        assert np.array_equal(out.cov_pos, P9[:3, :3]) and np.array_equal(out.cov_att, P9[6:9, 6:9])
        assert np.allclose(out.vel_body, R_bn.T @ x[3:6], atol=1e-12)
        w_ie = np.array([0.0, math.cos(x[0]), math.sin(x[0])]) * OMEGA_IE
        assert np.allclose(out.rate_body, (gyro - x[10:13]) / (1 + x[16:19]) - R_bn.T @ w_ie, atol=1e-15)
        assert (out.lat_deg, out.lon_deg, out.h_m) == (math.degrees(x[0]), math.degrees(x[1]), x[2])
        assert np.array_equal(out.gyro_bias, x[10:13]) and np.array_equal(out.accel_bias, x[13:16])


def test_without_an_origin_there_is_no_map_pose():
    out = row(states(1)[0], np.eye(9), np.zeros(3), origin=None)
    assert out.pos_map is None and out.quat_bmap_xyzw is None and out.cov_pose_map is None
    assert np.isfinite(out.row).all()
