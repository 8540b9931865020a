"""Offline georeferencing of bags against exact truth (analytic motion, planes), the per-scan API
of the node, products, and a truncated bag."""
import numpy as np
import pytest

from mls.errors import MlsError

from georef_helpers import ORIGIN, T0_NS, AnalyticMotion, plane_distance, simulate_scans
from mls import contract
from mls import messages as M
from mls.bags import BagWriter
from mls_georef.georef import PoseTable
from mls_georef.offline import (OfflineError, georeference_bag, georeference_scan, georeference_scan_laser,
                                pose_table_from_odometry, scan_point_arrays, truth_summary, write_products)
from mls_georef.params import georef_params

TRUTH_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("step", "<u2"), ("incidence", "<f4")])


def write_bag(path, motion, cal, n_scans=40, sigma_d=0.0, seed=0, truth=True):
    stamps, ranges, hit, idx, cosi, ti = simulate_scans(motion, cal, n_scans, sigma_d=sigma_d, seed=seed)
    inten = np.where(np.isfinite(ranges), 1000.0, 0.0).astype(np.float32)
    with BagWriter(path) as bag:
        bag.add_topic(contract.SCAN)
        if truth:
            bag.add_topic(contract.TRUTH_POINTS)
        for k, st in enumerate(stamps):
            rx = int(st + 20_000_000)
            bag.write("/scan", rx, M.laser_scan(int(st), ranges[k], inten[k], time_increment=ti))
            if truth:
                ok = np.flatnonzero(np.isfinite(ranges[k]))
                tp = np.zeros(len(ok), TRUTH_DTYPE)
                tp["x"], tp["y"], tp["z"] = hit[k, ok, 0], hit[k, ok, 1], hit[k, ok, 2]
                tp["step"] = ok
                tp["incidence"] = np.arccos(np.clip(cosi[k, ok], -1, 1))
                bag.write("/truth/points", rx, M.point_cloud2(int(st), tp, "map"))
    return stamps, ranges, hit, idx, cosi


@pytest.fixture
def motion():
    return AnalyticMotion()


def test_noise_free_bag_lands_on_the_true_hit_points(tmp_path, motion, calibration):
    write_bag(tmp_path / "b", motion, calibration)
    traj = motion.trajectory(2.0)
    cloud = georeference_bag(tmp_path / "b", traj, calibration, progress=False)
    assert cloud.counts["scans"] == 40 and len(cloud) > 20000
    err = cloud.extra["truth_error"]
    assert np.isfinite(err).all()
    # float32 ranges: quantization ≤ 1e-6 m at 30 m
    assert np.abs(err).max() < 5e-6
    ts = truth_summary(cloud)
    assert ts["matched"] == len(cloud) and ts["error_3d_m"]["rms"] < 2e-6


def test_true_trajectory_normal_distances_match_range_noise(tmp_path, motion, calibration):
    """With the true trajectory and calibration, the normal distances of the points to the true
    planes are the range noise projected on the normal: RMS(dist / (σ_d·|cos i|)) = 1 within 5 %."""
    stamps, ranges, hit, idx, cosi = write_bag(tmp_path / "b", motion, calibration, n_scans=40,
                                                sigma_d=0.005, seed=3)
    params = georef_params({"edge_filter": {"enabled": False}})
    cloud = georeference_bag(tmp_path / "b", motion.trajectory(2.0), calibration, params, progress=False)
    k = ((cloud.scan_stamp_ns - stamps[0]) // 25_000_000).astype(int)
    j = idx[k, cloud.step]
    c = cosi[k, cloud.step]
    m = c > 0.2                       # grazing returns have a tiny projected noise; keep the test well posed
    dist = plane_distance(cloud.xyz[m], j[m])
    ratio = np.sqrt(np.mean((dist / (0.005 * c[m])) ** 2))
    assert m.sum() > 15000
    assert ratio == pytest.approx(1.0, abs=0.05)
    assert abs(np.mean(dist)) < 4 * 0.005 / np.sqrt(m.sum())  # no bias (conventions and timing exact)
    # sigma of the range-only model equals σ_d (ranges are below 10 m in this scene mostly)
    assert np.all(cloud.sigma > 0)


def test_products_and_truth_summary(tmp_path, motion, calibration):
    import laspy

    write_bag(tmp_path / "b", motion, calibration, n_scans=20, sigma_d=0.005)
    cloud = georeference_bag(tmp_path / "b", motion.trajectory(2.0), calibration, progress=False)
    summary = write_products(cloud, tmp_path / "out", ply=True)
    for key in ("las", "ply", "topview_png", "truth_errors_png"):
        assert (tmp_path / "out").joinpath(summary["files"][key].split("/")[-1]).is_file()
    las = laspy.read(tmp_path / "out" / "cloud.las")
    assert len(las.x) == len(cloud) == summary["points"]
    tp = summary["truth_points"]
    assert tp["matched"] == len(cloud)
    # range noise of 5 mm along the beam: RMS 3-D error ≈ 5 mm
    assert 0.0045 < tp["error_3d_m"]["rms"] < 0.0055
    assert summary["map_origin"] == ORIGIN.as_dict()


def test_truncated_bag_is_processed_up_to_the_damage(tmp_path, motion, calibration, capsys):
    write_bag(tmp_path / "b", motion, calibration, n_scans=200, truth=False)
    mcap = next((tmp_path / "b").glob("*.mcap"))
    (tmp_path / "b" / "metadata.yaml").unlink()
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.6)])
    cloud = georeference_bag(tmp_path / "b", motion.trajectory(6.0), calibration, progress=True)
    assert cloud.damage and "incomplete" in cloud.damage
    assert 50 < cloud.counts["scans"] < 200 and len(cloud) > 0
    assert "covers the data up to the damage" in capsys.readouterr().err


def test_bag_without_scans_is_a_named_error(tmp_path, motion, calibration):
    with BagWriter(tmp_path / "b") as bag:
        bag.add_topic(contract.IMU_RAW)
        bag.write("/imu/data_raw", T0_NS, M.imu(T0_NS, (0, 0, 0), (0, 0, 9.8)))
    with pytest.raises(OfflineError, match="/scan"):
        georeference_bag(tmp_path / "b", motion.trajectory(1.0), calibration, progress=False)


def test_scans_outside_the_trajectory_are_counted(tmp_path, motion, calibration):
    write_bag(tmp_path / "b", motion, calibration, n_scans=40, truth=False)
    cloud = georeference_bag(tmp_path / "b", motion.trajectory(0.5), calibration, progress=False)
    assert cloud.counts["no_pose"] > 0
    assert cloud.counts["georeferenced"] == len(cloud)
    assert cloud.t_ns.max() <= T0_NS + 500_000_000
    # a trajectory that covers none of the scans is a named error, not an empty product
    with pytest.raises(OfflineError, match="no scan lies within the trajectory"):
        georeference_bag(tmp_path / "b", motion.trajectory(0.5).slice(end_ns=T0_NS + 2_000_000), calibration,
                         progress=False)


def test_per_scan_arrays_for_the_node(motion, calibration):
    stamps, ranges, hit, idx, cosi, ti = simulate_scans(motion, calibration, 2)
    msg = M.laser_scan(int(stamps[1]), ranges[1], np.full(1081, 700.0, np.float32), time_increment=ti)
    traj = motion.trajectory(1.0)
    pts = georeference_scan(msg, traj, calibration)
    assert pts.dtype == contract.POINT_DTYPE and len(pts) > 500
    ok = np.flatnonzero(np.isfinite(ranges[1]))
    pmap, plaser, counts = scan_point_arrays(msg, traj, calibration, georef_params({"edge_filter": {"enabled": False}}))
    assert len(pmap) == len(ok) == counts["kept"]
    np.testing.assert_allclose(np.stack([pmap["x"], pmap["y"], pmap["z"]], -1), hit[1, ok], atol=2e-5)  # float32
    np.testing.assert_allclose(pmap["time"], np.round(ok * ti * 1e9) * 1e-9, atol=1e-9)
    assert (pmap["ring"] == 0).all() and (pmap["intensity"] == 700.0).all() and (pmap["sigma"] > 0).all()
    a = (ok - 540) * 2 * np.pi / 1440
    d = ranges[1, ok].astype(float)
    np.testing.assert_allclose(plaser["x"], d * np.cos(a), atol=1e-5)
    np.testing.assert_allclose(plaser["y"], d * np.sin(a), atol=1e-5)
    np.testing.assert_array_equal(plaser["sigma"], pmap["sigma"])
    # PointCloud2 round trip of the contract's layout
    back = M.cloud_to_array(M.point_cloud2(int(stamps[1]), pmap, "map"))
    np.testing.assert_array_equal(back["x"], pmap["x"])
    # laser-only variant (no pose): same returns
    lo = georeference_scan_laser(msg, calibration, georef_params({"edge_filter": {"enabled": False}}))
    np.testing.assert_array_equal(lo["x"], plaser["x"])
    # poses that end before the scan does: a named error
    from mls_georef.georef import GeorefError

    short = traj.slice(end_ns=int(stamps[1]) + 5_000_000)
    with pytest.raises(GeorefError, match="poses cover"):
        georeference_scan(msg, short, calibration)


def test_pose_table_from_odometry_messages(motion, calibration):
    traj = motion.trajectory(1.0)
    q = traj.att_bmap().as_quat()
    cov = np.zeros((len(traj), 6, 6))
    cov[:, :3, :3] = np.eye(3) * 1e-4
    cov[:, 3:, 3:] = np.eye(3) * 1e-6
    msgs = [M.odometry(int(t), p, qq, pose_cov=c) for t, p, qq, c in zip(traj.t_ns, traj.pos_map, q, cov)]
    pt = pose_table_from_odometry(msgs[::-1])   # any order
    ref = PoseTable.from_trajectory(traj)
    tq = T0_NS + np.arange(1_000_000, 990_000_000, 3_333_333)
    p1, r1 = pt.interpolate(tq)
    p2, r2 = ref.interpolate(tq)
    np.testing.assert_allclose(p1, p2, atol=1e-12)
    assert (r1 * r2.inv()).magnitude().max() < 1e-12
    np.testing.assert_allclose(pt.cov_att, cov[:, 3:, 3:])


def test_calibration_lookup_order(tmp_path, motion, calibration):
    from mls.bags import open_bag
    from mls.config import system_from_dict
    from mls_georef.calibration import Calibration, dump_calibration
    from mls_georef.offline import resolve_calibration

    other = Calibration(np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]))
    meta = Calibration(np.array([0.3, 0.2, 0.1]), np.array([3.0, 2.0, 1.0]))
    dump_calibration(other, tmp_path / "flag.yaml")
    with BagWriter(tmp_path / "b", custom_data={contract.META_CALIBRATION: dump_calibration(meta)}) as bag:
        bag.add_topic(contract.SCAN)
    b = open_bag(tmp_path / "b")
    sysc = system_from_dict({"gnss": {"antenna_lever_arm_m": [0, 0, 0.5], "baseline_body_m": [0, 0.9, 0]},
                             "calibration": str(tmp_path / "flag.yaml")})
    bare = system_from_dict({"gnss": {"antenna_lever_arm_m": [0, 0, 0.5], "baseline_body_m": [0, 0.9, 0]}})
    assert resolve_calibration(tmp_path / "flag.yaml", bare, b)[0].boresight_deg.tolist() == [1.0, 2.0, 3.0]
    assert resolve_calibration(None, sysc, b)[1] == str(tmp_path / "flag.yaml")
    cal, src = resolve_calibration(None, bare, b)
    assert cal.boresight_deg.tolist() == [3.0, 2.0, 1.0] and contract.META_CALIBRATION in src
    with pytest.raises(MlsError, match="--calibration"):
        resolve_calibration(None, bare, None)
