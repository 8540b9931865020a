"""Earth model and time base against independent values."""
import numpy as np
from scipy.spatial.transform import Rotation

from mls import earth, timebase
from mls.earth import MapOrigin
from mls.trajectory import Trajectory


def test_normal_gravity_matches_published_values():
    # WGS84 normal gravity at the equator and pole (NIMA TR8350.2)
    assert abs(earth.normal_gravity(0.0, 0.0) - 9.7803253359) < 1e-9
    assert abs(earth.normal_gravity(np.pi / 2, 0.0) - 9.8321849378) < 1e-8
    # free-air gradient about -3.086e-6 s^-2
    g0, g1 = earth.normal_gravity(0.8, 0.0), earth.normal_gravity(0.8, 100.0)
    assert abs((g1 - g0) / 100 + 3.086e-6) < 0.01e-6


def test_enu_rotation_is_orthonormal_and_up_is_the_ellipsoid_normal():
    r = earth.rot_enu_to_ecef(np.radians(50.7), np.radians(7.1))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
    x0 = earth.geodetic_to_ecef(50.7, 7.1, 0.0)
    x1 = earth.geodetic_to_ecef(50.7, 7.1, 10.0)
    np.testing.assert_allclose((x1 - x0) / 10, r[:, 2], atol=1e-12)


def test_map_frame_round_trip_and_convergence():
    o = MapOrigin(50.7264, 7.0870, 115.0)
    enu = np.array([[100.0, -50.0, 3.0], [0, 0, 0]])
    np.testing.assert_allclose(o.ecef_to_map(o.map_to_ecef(enu)), enu, atol=1e-9)
    lat, lon, h = o.map_to_geodetic(enu)
    np.testing.assert_allclose(o.geodetic_to_map(lat, lon, h), enu, atol=1e-8)
    # 1 km east: R_map<-n differs from identity by ~0.009 deg (meridian convergence + curvature)
    lat, lon, _ = o.map_to_geodetic([1000.0, 0, 0])
    ang = np.degrees(Rotation.from_matrix(o.r_n_to_map(lat, lon)).magnitude())
    assert 0.005 < ang < 0.015


def test_gps_unix_conversion_is_exact():
    # GPS week 2080, 412623.4 s (a NovAtel capture) with 18 leap seconds
    t = timebase.gps_week_tow_to_unix_ns(2080, 412_623_400_000_000)
    assert t == (2080 * 604800 + 315964800 - 18) * 10**9 + 412_623_400_000_000
    assert timebase.unix_ns_to_gps_week_tow_ns(t) == (2080, 412_623_400_000_000)
    assert list(timebase.grid_ns(5, 35_000_001, 10_000_000)) == [10_000_000, 20_000_000, 30_000_000]


def test_trajectory_csv_round_trip_and_interpolation(tmp_path):
    o = MapOrigin(50.7, 7.1, 100.0)
    t = 1_700_000_000_000_000_000 + np.arange(11) * 10_000_000
    pos = np.c_[np.arange(11) * 0.012, np.zeros(11), np.zeros(11)]
    att = Rotation.from_euler("xyz", np.c_[np.zeros(11), np.zeros(11), np.linspace(0, 0.1, 11)])
    tr = Trajectory(t, o, pos, att, np.tile(np.eye(3) * 1e-4, (11, 1, 1)), np.tile(np.eye(3) * 1e-6, (11, 1, 1)))
    p, r = tr.interpolate([t[0] + 5_000_000])
    np.testing.assert_allclose(p[0], [0.006, 0, 0], atol=1e-12)
    tr.write_csv(tmp_path / "t.csv")
    back = Trajectory.read_csv(tmp_path / "t.csv", o)
    np.testing.assert_allclose(back.pos_map, pos, atol=1e-5)
    np.testing.assert_allclose(back.rpy_deg(), tr.rpy_deg(), atol=1e-6)
    np.testing.assert_allclose(back.sigmas()[0], 0.01, atol=1e-6)
