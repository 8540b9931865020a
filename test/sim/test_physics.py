"""Physics of the simulator against closed-form answers (noise off unless stated)."""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from mls import earth
from mls.frames import boresight_matrix
from mls_sim.sensors import range_sigma, step_angles
from mls_sim.simulate import sensor_streams

from sim_helpers import level_static, make


def test_level_static_imu_reads_g_up_and_the_earth_rate():
    sc = make(level_static(stand_s=3.0))
    st = sensor_streams(sc, noise=False)
    lat, lon, h = sc.origin.map_to_geodetic(np.array([0.0, 0.0, 1.35]))
    B = math.radians(float(lat))
    gam = float(earth.normal_gravity(B, float(h)))
    # base_link level with yaw 0: x East, y North, z Up (map and local level agree at the origin)
    np.testing.assert_allclose(st.imu.accel, np.tile([0.0, 0.0, gam], (len(st.imu.t_ns), 1)), atol=1e-9)
    w = earth.OMEGA_IE * np.array([0.0, math.cos(B), math.sin(B)])
    np.testing.assert_allclose(st.imu.gyro, np.tile(w, (len(st.imu.t_ns), 1)), atol=1e-12)
    assert 9.80 < gam < 9.81


def test_imu_samples_are_interval_means_stamped_at_the_end():
    """Each sample equals the mean of the instantaneous rate over (t - dt, t] (dense quadrature)."""
    sc = make({"walk": {"legs": [{"kind": "stand", "duration_s": 1.0}, {"kind": "straight", "length_m": 6.0}]}})
    st = sensor_streams(sc, noise=False)
    m, imu = st.motion, st.imu
    k = np.arange(300, 1200, 97)
    t_end = m.t_s(imu.t_ns[k])
    dt = imu.interval_s
    tq = t_end[:, None] - dt * (np.arange(2000) + 0.5)[None, :] / 2000
    g, f = m.ideal_imu(tq.ravel())
    np.testing.assert_allclose(imu.gyro[k], g.reshape(len(k), -1, 3).mean(1), atol=1e-9)
    np.testing.assert_allclose(imu.accel[k], f.reshape(len(k), -1, 3).mean(1), atol=1e-6)
    assert abs(dt - 1.0 / (200.0 * (1 + 20e-6))) < 1e-12     # synced by the bridge's clock (20 ppm)


def _strapdown(motion, imu, t0_idx, t1_idx):
    """Integrate the IMU in ECEF from the truth at sample t0_idx to t1_idx: attitude by the rotation
    vector of each mean rate (earth rate removed), velocity/position with the same gravity model."""
    org = motion.origin
    r_me = org.r_enu_to_ecef
    om = np.array([0.0, 0.0, earth.OMEGA_IE])
    t0 = motion.t_s(imu.t_ns[t0_idx])
    k = motion.kinematics(np.array([t0]))
    R = r_me @ k.r_bmap[0]                        # R_b^e
    x = org.map_to_ecef(k.pos[0])
    v = r_me @ k.vel[0]
    dt = imu.interval_s
    for i in range(t0_idx + 1, t1_idx + 1):
        # rotation vector with the classic coning correction from the previous increment
        w = imu.gyro[i] + np.cross(imu.gyro[i - 1], imu.gyro[i]) * dt / 12.0
        f = imu.accel[i]
        # mid-interval attitude for the specific force, earth rotation in the e-frame
        dR_half = Rotation.from_rotvec(w * dt / 2).as_matrix()
        Re_half = Rotation.from_rotvec(-om * dt / 2).as_matrix()
        R_mid = Re_half @ R @ dR_half
        lat, lon, h = earth.ecef_to_geodetic(x + v * dt / 2)
        up = earth.rot_enu_to_ecef(math.radians(float(lat)), math.radians(float(lon)))[:, 2]
        g = -float(earth.normal_gravity(math.radians(float(lat)), float(h))) * up
        a = R_mid @ f - 2 * np.cross(om, v) + g
        x = x + v * dt + 0.5 * a * dt * dt
        v = v + a * dt
        R = Rotation.from_rotvec(-om * dt).as_matrix() @ R @ Rotation.from_rotvec(w * dt).as_matrix()
    return R, x, v


def test_truth_derivatives_match_the_noise_free_imu():
    """Integrating the noise-free IMU over 8 s of walking reproduces the truth trajectory."""
    sc = make({"walk": {"legs": [{"kind": "stand", "duration_s": 1.0}, {"kind": "straight", "length_m": 5.0},
                                 {"kind": "arc", "length_m": 5.0, "turn_deg": 40.0}]},
               "gnss": {}, "scene": {}})
    st = sensor_streams(sc, noise=False)
    m, imu = st.motion, st.imu
    i0, i1 = 100, 100 + 1600                        # 0.5 s .. 8.5 s
    R, x, v = _strapdown(m, imu, i0, i1)
    k = m.kinematics(np.array([m.t_s(imu.t_ns[i1])]))
    r_me = m.origin.r_enu_to_ecef
    R_true = r_me @ k.r_bmap[0]
    ang = np.linalg.norm(Rotation.from_matrix(R_true.T @ R).as_rotvec())
    # tolerances: the integrator's own error (no sculling correction); a missing or flipped
    # earth-rate term would leave 6e-4 rad, a Coriolis error 1.4e-3 m/s and 5 mm, 1e-5 g 0.8e-3 m/s
    assert ang < 2e-6                                                   # rad
    assert np.linalg.norm(v - r_me @ k.vel[0]) < 4e-4                  # m/s
    assert np.linalg.norm(x - m.origin.map_to_ecef(k.pos[0])) < 1.5e-3  # m
    moved = np.linalg.norm(k.pos[0] - m.kinematics(np.array([m.t_s(imu.t_ns[i0])])).pos[0])
    assert moved > 7.0


def _ground_scene():
    return {"ground": {"z_m": 0.0, "x_min_m": -100, "x_max_m": 100, "y_min_m": -100, "y_max_m": 100}}


def test_scan_of_the_ground_plane_returns_the_analytic_ranges():
    sc = make(level_static(scene=_ground_scene(), stand_s=1.0, height_m=1.5))
    st = sensor_streams(sc, noise=False)
    ch = next(iter(st.scans()))
    cal = sc["calibration"]
    r_sb = boresight_matrix(*cal["boresight_deg"])
    a = step_angles()
    dir_b = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], -1) @ r_sb.T   # R_b^map = I here
    z0 = 1.5 + cal["lever_arm_m"][2]
    with np.errstate(divide="ignore"):
        expect = np.where(dir_b[:, 2] < 0, z0 / -dir_b[:, 2], np.inf)
    # incidence: cos = -dir_z; beyond 85 degrees or 30 m: no return
    inc_ok = np.degrees(np.arccos(np.clip(-dir_b[:, 2], -1, 1))) <= 85.0
    ok = np.isfinite(expect) & (expect <= 30.0) & inc_ok
    got = ch.ranges[0]
    assert np.array_equal(np.isfinite(got), ok)
    np.testing.assert_allclose(got[ok], expect[ok], rtol=2e-7)          # float32
    assert ok.sum() > 300


def test_range_noise_has_the_data_sheet_sigma():
    scene = _ground_scene() | {"walls": [{"from_m": [100.0, 22.0], "to_m": [-100.0, 22.0], "height_m": 40.0}]}
    sc = make(level_static(scene=scene, stand_s=12.0, height_m=1.5))
    st = sensor_streams(sc, noise=True)
    res, rt = [], []
    for ch in st.scans():
        f = np.isfinite(ch.ranges)
        res.append((ch.ranges[f] - ch.range_true[f]))
        rt.append(ch.range_true[f])
    res, rt = np.concatenate(res), np.concatenate(rt)
    near = rt < 8.0
    assert abs(res[near].std() / 0.005 - 1) < 0.05
    far = (rt > 20) & (rt < 30)
    expect = range_sigma(rt[far], sc["hokuyo"])
    assert far.sum() > 1000
    assert abs(np.sqrt(np.mean((res[far] / expect) ** 2)) - 1) < 0.08


def test_default_mounting_gives_vertical_profiles_with_the_blind_sector_right(default_scenario):
    cal = default_scenario["calibration"]
    r_sb = boresight_matrix(*cal["boresight_deg"])
    normal = r_sb @ [0.0, 0.0, 1.0]                     # the profile plane's normal in base_link
    assert abs(normal[2]) < 0.02                          # vertical profiles
    yaw_off = math.degrees(math.atan2(normal[1], normal[0]))
    assert 25.0 < yaw_off < 35.0                          # ~30 deg off across-track
    a = step_angles()
    dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], -1) @ r_sb.T
    blind = r_sb @ [-1.0, 0.0, 0.0]                       # the middle of the 90 deg blind sector
    assert blind[1] < -0.8 and abs(blind[2]) < 0.02       # horizontally to the right
    assert np.max(dirs @ blind) < math.cos(math.radians(44.9))
    assert dirs[:, 2].max() > 0.99 and dirs[:, 2].min() < -0.99   # straight up and down are scanned
