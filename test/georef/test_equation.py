"""The georeferencing equation against hand-computed cases, the contract's ECEF form, per-step
timing and the slerp accuracy."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from georef_helpers import ORIGIN, T0_NS, AnalyticMotion
from mls.earth import MapOrigin, geodetic_to_ecef, rot_enu_to_ecef
from mls.trajectory import Trajectory, from_odometry_messages
from mls_georef.calibration import Calibration
from mls_georef.georef import (GeorefError, PoseTable, ScanBatch, georeference_batch, map_to_ecef, map_to_utm,
                               returns_from_batch, utm_epsg)

TI = 0.025 / 1440


def static_traj(p=(0.0, 0.0, 0.0), rot=None, origin=ORIGIN):
    """Two samples 1 s apart of a fixed pose: position in map, orientation R_b^map."""
    t = np.array([T0_NS, T0_NS + 10**9], np.int64)
    q = np.tile((Rotation.identity() if rot is None else rot).as_quat(), (2, 1))
    return from_odometry_messages(t, np.tile(np.asarray(p, float), (2, 1)), q, origin)


def one_scan(step_ranges: dict, stamp=T0_NS + 1000, k=1081):
    r = np.full(k, np.nan, np.float32)
    for i, d in step_ranges.items():
        r[i] = d
    return ScanBatch(np.array([stamp]), r[None], None, -0.75 * np.pi, 2 * np.pi / 1440, TI)


def test_identity_pose_straight_ahead_and_left():
    # map origin far from nothing special; identity R_b^map (R_b^n differs only by the convergence at 0 m: none)
    cal = Calibration(np.array([0.1, 0.2, 0.3]), np.zeros(3))
    xyz, ret = georeference_batch(one_scan({540: 5.0, 900: 4.0, 180: 2.0}), static_traj(), cal)
    np.testing.assert_array_equal(ret.step, [180, 540, 900])
    # step 180: a = -90 deg -> x_s = (0, -2, 0)
    np.testing.assert_allclose(xyz, [[0.1, -1.8, 0.3], [5.1, 0.2, 0.3], [0.1, 4.2, 0.3]], atol=1e-9)


def test_yawed_pose_and_translation():
    cal = Calibration(np.zeros(3), np.zeros(3))
    traj = static_traj((10.0, 20.0, 1.0), Rotation.from_euler("z", 90, degrees=True))
    xyz, _ = georeference_batch(one_scan({540: 5.0}), traj, cal)
    # body x points North after yaw +90 deg (ENU, counter-clockwise): 5 m north of (10, 20, 1)
    np.testing.assert_allclose(xyz, [[10.0, 25.0, 1.0]], atol=1e-9)


def test_boresight_alpha_turns_scan_plane_vertical():
    cal = Calibration(np.array([0.0, 0.0, 0.5]), np.array([90.0, 0.0, 0.0]))
    xyz, _ = georeference_batch(one_scan({900: 3.0, 540: 2.0}), static_traj(), cal)
    # Rx(90): laser y -> base_link z; laser x stays x
    np.testing.assert_allclose(xyz, [[2.0, 0.0, 0.5], [0.0, 0.0, 3.5]], atol=1e-9)


def test_nan_and_inf_are_dropped():
    cal = Calibration(np.zeros(3), np.zeros(3))
    b = one_scan({540: 5.0, 541: np.inf, 542: -np.inf, 543: 0.0})
    xyz, ret = georeference_batch(b, static_traj(), cal)
    assert ret.step.tolist() == [540] and xyz.shape == (1, 3)


def test_each_step_has_its_own_time_and_pose():
    # moving at 2 m/s east with identity attitude: step i lies 2 m/s * i * TI further east
    t = T0_NS + np.arange(0, 101) * 10_000_000
    pos = np.stack([2.0 * (t - T0_NS) / 1e9, np.zeros(101), np.zeros(101)], -1)
    traj = from_odometry_messages(t, pos, np.tile([0, 0, 0, 1.0], (101, 1)), ORIGIN)
    cal = Calibration(np.zeros(3), np.zeros(3))
    stamp = T0_NS + 123_456_789
    b = one_scan({0: 3.0, 540: 3.0, 1080: 3.0}, stamp=stamp)
    xyz, ret = georeference_batch(b, traj, cal)
    tt = (stamp + np.round(np.array([0, 540, 1080]) * TI * 1e9) - T0_NS) / 1e9
    a = (np.array([0, 540, 1080]) - 540) * 2 * np.pi / 1440
    expect = np.stack([2.0 * tt + 3 * np.cos(a), 3 * np.sin(a), np.zeros(3)], -1)
    np.testing.assert_allclose(xyz, expect, atol=1e-9)
    assert xyz[2, 0] - xyz[0, 0] - 3 * (np.cos(a[2]) - np.cos(a[0])) == pytest.approx(2.0 * 1080 * TI, abs=1e-9)
    np.testing.assert_array_equal(ret.t_ns - stamp, np.round(np.array([0, 540, 1080]) * TI * 1e9))


def test_matches_the_contracts_ecef_form_far_from_the_origin(calibration):
    """x_e = X_e,b + R_n^e(B, L)·R_b^n·(Δ + R_s^b·x_s), evaluated independently in ECEF, 3 km from
    the map origin (where R_b^n and R_b^map differ by the convergence, ~0.03 deg)."""
    origin = MapOrigin(48.0, 11.0, 500.0)
    n = 11
    t = T0_NS + np.arange(n) * 10_000_000
    pos = np.array([2500.0, -1800.0, 12.0]) + np.outer(np.arange(n) * 0.012, [1.0, 0.3, 0.0])
    att_bn = Rotation.from_euler("xyz", np.stack([0.05 + 0.01 * np.arange(n), -0.02 * np.ones(n),
                                                  1.0 + 0.003 * np.arange(n)], -1))
    traj = Trajectory(t, origin, pos, att_bn)
    rng = np.random.default_rng(0)
    b = ScanBatch(np.array([T0_NS + 5_000_000]), rng.uniform(1, 30, (1, 1081)).astype(np.float32), None,
                  -0.75 * np.pi, 2 * np.pi / 1440, TI)
    xyz, ret = georeference_batch(b, traj, calibration)
    # independent: interpolate in the n-frame form at each return time between its two samples, then ECEF
    kk = (ret.t_ns - t[0]) / 1e7
    j = np.floor(kk).astype(int)
    f = kk - j
    lat, lon, h = origin.map_to_geodetic(pos)
    X = geodetic_to_ecef(lat, lon, h)
    Xb = X[j] + f[:, None] * (X[j + 1] - X[j])                # linear in ECEF == linear in map (affine)
    lat_b, lon_b, _ = origin.map_to_geodetic(origin.ecef_to_map(Xb))
    Rne = rot_enu_to_ecef(np.radians(lat_b), np.radians(lon_b))
    # slerp of R_b^n between the samples (the convergence between them is ~1e-9 rad: negligible)
    Rbn = np.stack([Slerp([0.0, 1.0], att_bn[[jj, jj + 1]])(ff).as_matrix() for jj, ff in zip(j, f)])
    x_s = ret.xyz_laser()
    l = calibration.lever_arm_m + x_s @ calibration.R_sb.T
    xe = Xb + np.einsum("nij,njk,nk->ni", Rne, Rbn, l)
    np.testing.assert_allclose(map_to_ecef(xyz, origin), xe, atol=2e-6)
    np.testing.assert_allclose(xyz, origin.ecef_to_map(xe), atol=2e-6)
    # and a check that would catch R_b^n used as R_b^map: the two differ by millimetres here
    wrong = Xb + np.einsum("ij,njk,nk->ni", origin.r_enu_to_ecef, Rbn, l)
    assert np.abs(wrong - xe).max() > 1e-3


def test_slerp_within_0_1_mm_at_30_m():
    """Fast turns (2 rad/s about up plus a constant tilt): the interpolated R_b^map at every return
    against the analytic attitude (constant-rate rotation, for which slerp is exact) and against
    scipy's Slerp; at 30 m the point differs by far less than 0.1 mm."""
    motion = AnalyticMotion(w=2.0)
    traj = motion.trajectory(1.0, 100.0)
    pt = PoseTable.from_trajectory(traj)
    tq = T0_NS + np.sort(np.random.default_rng(1).integers(0, 10**9, 20000))
    p, R = pt.interpolate(tq)
    p_true, R_true = motion.pose(tq)
    v = np.array([30.0, 0.0, 0.0])
    assert np.abs(R.apply(v) - R_true.apply(v)).max() < 1e-4 * 0.01   # 1 µm
    np.testing.assert_allclose(p, p_true, atol=1e-9)
    sl = Slerp((traj.t_ns - T0_NS) / 1e9, traj.att_bmap())((tq - T0_NS) / 1e9)
    assert np.abs(R.apply(v) - sl.apply(v)).max() < 1e-7
    # large steps between samples (0.5 s at 2 rad/s = 57 deg): still exact slerp
    coarse = motion.trajectory(1.0, 2.0)
    p2, R2 = PoseTable.from_trajectory(coarse).interpolate(tq)
    assert np.abs(R2.apply(v) - R_true.apply(v)).max() < 1e-6


def test_quaternion_sign_flips_in_the_input_are_harmless():
    motion = AnalyticMotion(w=1.0)
    traj = motion.trajectory(1.0, 100.0)
    q = traj.att_bmap().as_quat()
    q[1::2] *= -1.0
    pt = PoseTable(traj.t_ns, traj.pos_map, q)
    tq = T0_NS + np.arange(5_000_000, 990_000_000, 7_000_000)
    _, R = pt.interpolate(tq)
    _, R_true = motion.pose(tq)
    assert (R * R_true.inv()).magnitude().max() < 1e-9


def test_many_scans_at_once_equal_one_by_one(calibration):
    motion = AnalyticMotion()
    traj = motion.trajectory(2.0)
    rng = np.random.default_rng(5)
    s = 12
    stamps = T0_NS + 4_000_000 + np.arange(s) * 25_000_000
    ranges = rng.uniform(0.5, 30, (s, 1081)).astype(np.float32)
    ranges[rng.random((s, 1081)) < 0.3] = np.nan
    xyz, ret = georeference_batch(ScanBatch(stamps, ranges), traj, calibration)
    parts = [georeference_batch(ScanBatch(stamps[i:i + 1], ranges[i:i + 1]), traj, calibration)[0] for i in range(s)]
    np.testing.assert_array_equal(xyz, np.concatenate(parts))
    assert len(ret) == np.isfinite(ranges).sum()


def test_uncovered_returns_raise():
    cal = Calibration(np.zeros(3), np.zeros(3))
    with pytest.raises(GeorefError, match="outside the poses"):
        georeference_batch(one_scan({540: 5.0}, stamp=T0_NS + 2 * 10**9), static_traj(), cal)


def test_utm_zone_and_central_meridian():
    o = MapOrigin(0.0, 9.0, 0.0)
    assert utm_epsg(o) == 32632
    assert utm_epsg(MapOrigin(-33.9, 18.4, 0)) == 32734
    assert utm_epsg(MapOrigin(60.0, 5.0, 0)) == 32632  # Norway exception
    enh, epsg = map_to_utm(np.array([[0.0, 0.0, 0.0], [0.0, 1000.0, 5.0]]), o)
    assert epsg == 32632
    np.testing.assert_allclose(enh[0], [500000.0, 0.0, 0.0], atol=1e-6)
    # on the central meridian the scale is k0 = 0.9996 (1000 m north -> 999.6 m of northing)
    assert enh[1, 0] == pytest.approx(500000.0, abs=1e-6)
    assert enh[1, 1] == pytest.approx(999.6, abs=0.01)
    assert enh[1, 2] == pytest.approx(5.0 + 1000.0**2 / (2 * 6.37e6), abs=0.01)   # ellipsoidal height


def test_laser_frame_points():
    b = one_scan({540: 5.0, 900: 4.0})
    ret = returns_from_batch(b)
    np.testing.assert_allclose(ret.xyz_laser(), [[5.0, 0, 0], [0, 4.0, 0]], atol=1e-12)
