"""The simulated bag holds what the contract says: topics, types, frames, rates, counts, metadata."""
from __future__ import annotations

import math

import numpy as np
import yaml

from mls import contract
from mls import messages as M
from mls.bags import open_bag
from mls.config import parse_system
from mls.frames import boresight_matrix
from mls.timebase import NS
from mls_sim.scene import scene_from_yaml
from mls_sim.simulate import sensor_streams, truth_motion


def _read(bag_dir, topic):
    with open_bag(bag_dir) as bag:
        return [(t, m) for _, t, m in bag.messages([topic])]


def test_topics_types_and_counts(short_bag):
    out, res = short_bag
    with open_bag(out) as bag:
        topics = bag.topics
        assert bag.damage is None
    want = [contract.SCAN, contract.IMU_RAW, contract.IMU_MAG, contract.GNSS_FIX, contract.GNSS_BASELINE,
            contract.GNSS_HEADING, contract.TIME_PPS, contract.TIME_SCS, contract.TRUTH_ODOMETRY,
            contract.TRUTH_POINTS]
    want = {t: t.rate_hz for t in want}                      # the contract's nominal rates
    for topic, rate in want.items():
        info = topics[topic.name]
        assert info.msgtype == topic.msgtype
        assert abs(info.count - rate * 4.0) <= max(2, 0.02 * rate * 4.0), (topic.name, info.count)
        assert info.count == res.counts[topic.name]


def test_frames_and_receive_order(short_bag):
    out, _ = short_bag
    frames = {}
    last = -1
    with open_bag(out) as bag:
        for topic, t, msg in bag.messages():
            assert t >= last
            last = t
            fid = msg.header.frame_id if hasattr(msg, "header") else None
            frames.setdefault(topic, set()).add(fid)
            if topic != contract.TIME_PPS.name and topic != contract.TIME_SCS.name and hasattr(msg, "header"):
                assert t >= M.stamp_ns(msg)           # received after the stamp
    for name, fids in frames.items():
        assert fids == {contract.BY_NAME[name].frame}, name


def test_scan_messages_follow_the_contract(short_bag):
    out, _ = short_bag
    scans = _read(out, contract.SCAN.name)
    scs = _read(out, contract.TIME_SCS.name)
    sc = yaml.safe_load(open_bag(out).custom_data[contract.META_SCENARIO])
    phase = sc["hokuyo"]["scs_phase_s"]
    assert phase > 0
    s0 = scans[0][1]
    assert len(s0.ranges) == 1081 and len(s0.intensities) == 1081
    assert math.isclose(s0.angle_min, -0.75 * math.pi, rel_tol=1e-6)
    assert math.isclose(s0.angle_increment, 2 * math.pi / 1440, rel_tol=1e-6)  # float32 fields
    assert math.isclose(s0.time_increment, 0.025 / 1440, rel_tol=1e-6) and math.isclose(s0.scan_time, 0.025, rel_tol=1e-6)
    r = np.concatenate([np.asarray(m.ranges) for _, m in scans])
    assert np.isnan(r).any() and np.nanmax(r) <= 30.0 and np.nanmin(r) > 0.023
    # every scan stamp = its SCS edge + scs_phase_s; SCS sources count rotations
    edges = {int(m.source.split(":")[1]): M.stamp_ns(m.time_ref) for _, m in scs}
    assert all(m.source.startswith("scs:") for _, m in scs)
    ks = sorted(edges)
    assert ks == list(range(ks[0], ks[0] + len(ks)))
    for k, (_, m) in zip(ks, scans):
        assert M.stamp_ns(m) - edges[k] == round(phase * NS)


def test_imu_mag_gnss_messages(short_bag):
    out, _ = short_bag
    imu = _read(out, contract.IMU_RAW.name)
    m = imu[0][1]
    assert m.orientation_covariance[0] == -1.0
    acc = np.array([[x.linear_acceleration.x, x.linear_acceleration.y, x.linear_acceleration.z] for _, x in imu])
    assert abs(np.linalg.norm(acc, axis=1).mean() - 9.807) < 0.02       # standing still: |f| = g
    assert acc[:, 2].mean() > 9.7                                        # + g on z, nearly level
    st = np.array([M.stamp_ns(x) for _, x in imu])
    assert np.allclose(np.diff(st), 5e6 / (1 + 20e-6), atol=1)
    mag = _read(out, contract.IMU_MAG.name)
    f = np.array([[x.magnetic_field.x, x.magnetic_field.y, x.magnetic_field.z] for _, x in mag])
    assert 20e-6 < np.linalg.norm(f, axis=1).mean() < 80e-6              # tesla
    fix = _read(out, contract.GNSS_FIX.name)
    for t, x in fix:
        assert x.status.status == M.NAVSAT_STATUS_GBAS
        assert x.position_covariance_type == M.COV_DIAGONAL_KNOWN
        assert 0.03e9 <= t - M.stamp_ns(x) <= 0.08e9
        assert M.stamp_ns(x) % 100_000_000 == 0                          # GPS-aligned epochs
    base = _read(out, contract.GNSS_BASELINE.name)
    v = np.array([[x.pose.pose.position.x, x.pose.pose.position.y, x.pose.pose.position.z] for _, x in base])
    assert np.allclose(np.linalg.norm(v, axis=1), 0.9, atol=0.02)
    assert base[0][1].pose.covariance[21] == -1.0
    head = _read(out, contract.GNSS_HEADING.name)
    h = head[0][1]
    assert h.angular_velocity_covariance[0] == -1.0 and h.linear_acceleration_covariance[0] == -1.0
    assert h.orientation_covariance[4] > 1.0                             # pitch unobserved by a lateral baseline
    pps = _read(out, contract.TIME_PPS.name)
    assert all(M.stamp_ns(x.time_ref) % NS == 0 and x.source.startswith("pps:") for _, x in pps)


def test_metadata_is_what_tools_need(short_bag):
    out, _ = short_bag
    with open_bag(out) as bag:
        cd = bag.custom_data
    sysc = parse_system(cd[contract.META_SYSTEM], "bag")
    sc = yaml.safe_load(cd[contract.META_SCENARIO])
    assert sysc["hokuyo"]["scs_phase_s"] == sc["hokuyo"]["scs_phase_s"]
    assert sysc["gnss"]["antenna_lever_arm_m"] == sc["gnss"]["antenna_lever_arm_m"]
    assert sysc["calibration"] is None
    cal = yaml.safe_load(cd[contract.META_CALIBRATION])["mls_calibration"]
    truth = yaml.safe_load(cd[contract.META_TRUTH_CALIBRATION])["mls_calibration"]
    assert set(cal) == {"version", "lever_arm_m", "boresight_deg", "sigma", "correlation"}
    assert cal == truth
    assert [truth["boresight_deg"][k] for k in ("alpha", "beta", "gamma")] == sc["calibration"]["boresight_deg"]
    origin = yaml.safe_load(cd[contract.META_MAP_ORIGIN])
    assert origin == sc["map_origin"] == sysc["map"]["origin"]
    scene = scene_from_yaml(cd[contract.META_SCENE])
    assert {s.kind for s in scene.surfaces} >= {"ground", "facade", "gable", "pole", "target", "roof"}


def test_truth_points_lie_on_the_scene_and_georeference_exactly(short_bag):
    """Each truth point = p(t_i) + R_b^map(t_i) (Δ + R_s^b x_s(range_true)) at its own step time,
    and lies on its surface; the measured range is within 5σ of the true one."""
    out, _ = short_bag
    with open_bag(out) as bag:
        cd = bag.custom_data
        sc = yaml.safe_load(cd[contract.META_SCENARIO])
        scans = {M.stamp_ns(m): m for _, _, m in bag.messages([contract.SCAN.name])}
        pts = [(M.stamp_ns(m), M.cloud_to_array(m)) for _, _, m in bag.messages([contract.TRUTH_POINTS.name])]
    from mls_sim.scenario import parse_scenario

    motion = truth_motion(parse_scenario(cd[contract.META_SCENARIO]))
    scene = scene_from_yaml(cd[contract.META_SCENE])
    r_sb = boresight_matrix(*sc["calibration"]["boresight_deg"])
    lever = np.array(sc["calibration"]["lever_arm_m"])
    for stamp, p in pts[::10]:
        scan = scans[stamp]
        i = p["step"].astype(int)
        a = scan.angle_min + i * scan.angle_increment
        t = motion.t_s(stamp) + i * scan.time_increment
        pos, R = motion.pose(t)
        xs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], -1) * p["range_true"].astype(float)[:, None]
        x = pos + np.einsum("nij,nj->ni", R, lever + xs @ r_sb.T)
        xyz = np.stack([p["x"], p["y"], p["z"]], -1)
        assert np.abs(x - xyz).max() < 1e-5                              # float32 range_true
        d, sid = scene.distance(xyz)
        assert np.abs(d).max() < 1e-6
        meas = np.asarray(scan.ranges)[i]
        assert np.all(np.abs(meas - p["range_true"]) < 5 * 0.0055)
        assert np.all(p["incidence"] <= math.radians(85.0) + 1e-6)


def test_truth_odometry_is_the_truth(short_bag):
    out, _ = short_bag
    with open_bag(out) as bag:
        sc_text = bag.custom_data[contract.META_SCENARIO]
        odo = [m for _, _, m in bag.messages([contract.TRUTH_ODOMETRY.name])]
    from mls_sim.scenario import parse_scenario

    motion = truth_motion(parse_scenario(sc_text))
    t = np.array([M.stamp_ns(m) for m in odo])
    assert np.all(t % 5_000_000 == 0) and odo[0].child_frame_id == "base_link"
    k = motion.kinematics(motion.t_s(t))
    p = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in odo])
    assert np.abs(p - k.pos).max() < 1e-12
    from scipy.spatial.transform import Rotation

    q = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z,
                   m.pose.pose.orientation.w] for m in odo])
    assert np.abs((Rotation.from_quat(q).inv() * Rotation.from_matrix(k.r_bmap)).magnitude()).max() < 1e-9


def test_same_seed_same_bag_other_seed_other_noise(tmp_path):
    from mls_sim.simulate import simulate

    def dump(out):
        with open_bag(out) as bag:
            return [(tp, t, bytes(raw)) for tp, t, raw in bag.messages(raw=True)]

    a = simulate(None, tmp_path / "a", duration_s=1.5, seed=11, progress=False).out
    b = simulate(None, tmp_path / "b", duration_s=1.5, seed=11, progress=False).out
    c = simulate(None, tmp_path / "c", duration_s=1.5, seed=12, progress=False).out
    da, db, dc = dump(a), dump(b), dump(c)
    assert da == db
    assert da != dc
    truth = lambda d: [x for x in d if x[0] == contract.TRUTH_ODOMETRY.name]
    assert truth(da) and truth(da) == truth(dc)                 # noise differs, truth does not


def test_a_shorter_duration_is_a_prefix_of_the_longer_run():
    from mls_sim.simulate import sensor_streams

    a = sensor_streams(None, duration_s=2.0, seed=5)
    b = sensor_streams(None, duration_s=3.3, seed=5)
    n = len(a.imu.t_ns)
    assert np.array_equal(a.imu.gyro, b.imu.gyro[:n]) and np.array_equal(a.imu.accel, b.imu.accel[:n])
    n = len(a.gnss.t_ns)
    assert np.array_equal(a.gnss.lat_deg, b.gnss.lat_deg[:n]) and np.array_equal(a.compass.recv_ns, b.compass.recv_ns[:n])
    assert np.array_equal(a.timing.scs_recv_ns, b.timing.scs_recv_ns[:len(a.timing.scs_ns)])
    sa = np.concatenate([c.ranges for c in a.scans()])
    sb = np.concatenate([c.ranges for c in b.scans()])
    assert np.array_equal(sa, sb[:len(sa)], equal_nan=True)
