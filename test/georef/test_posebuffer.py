"""Pose buffer and scan queue of the live node: bounded, data time, same points as offline."""
import numpy as np

from georef_helpers import T0_NS, AnalyticMotion, simulate_scans
from mls import messages as M
from mls_georef.georef import PoseTable
from mls_georef.offline import georeference_scan
from mls_georef.posebuffer import PoseBuffer, ScanQueue


def _odom(traj, i):
    if getattr(traj, "_q_bmap", None) is None:
        traj._q_bmap = traj.att_bmap().as_quat()
    q = traj._q_bmap[i]
    cov = np.diag([1e-4, 1e-4, 4e-4, 1e-6, 1e-6, 4e-6])
    return M.odometry(int(traj.t_ns[i]), traj.pos_map[i], q, pose_cov=cov)


def test_buffer_is_bounded_and_tables_match_the_offline_result(calibration):
    motion = AnalyticMotion()
    traj = motion.trajectory(30.0, cov_pos=np.diag([1e-4, 1e-4, 4e-4]), cov_att=np.diag([1e-6, 1e-6, 4e-6]))
    buf = PoseBuffer(span_s=2.0)
    for i in range(len(traj)):
        assert buf.add_odometry(_odom(traj, i))
    assert len(buf) <= 201 and buf.newest_ns == traj.t_ns[-1]
    assert buf.oldest_ns >= traj.t_ns[-1] - 2 * 10**9
    assert not buf.add_odometry(_odom(traj, len(traj) - 5)) and buf.out_of_order == 1
    # a scan 0.5 s before the end: georeferenced from the buffer's table == from the whole trajectory
    stamps, ranges, *_ , ti = simulate_scans(motion, calibration, 1, t_first_ns=int(traj.t_ns[-51]) + 1_234_567)
    msg = M.laser_scan(int(stamps[0]), ranges[0], time_increment=ti)
    t1 = int(stamps[0]) + int(round(1080 * ti * 1e9))
    assert buf.covers(int(stamps[0]), t1)
    tab = buf.table(int(stamps[0]), t1)
    assert len(tab) <= 4 and isinstance(tab, PoseTable)
    a = georeference_scan(msg, tab, calibration)
    b = georeference_scan(msg, traj, calibration)
    np.testing.assert_array_equal(a["x"], b["x"])
    np.testing.assert_allclose(a["sigma"], b["sigma"], rtol=1e-6)


def test_queue_waits_for_poses_and_drops_on_timeout_in_data_time(calibration):
    motion = AnalyticMotion()
    traj = motion.trajectory(3.0)
    stamps, ranges, *_, ti = simulate_scans(motion, calibration, 40, t_first_ns=T0_NS + 500_000_000)
    scans = [M.laser_scan(int(s), r, time_increment=ti) for s, r in zip(stamps, ranges)]
    buf = PoseBuffer(span_s=5.0)
    q = ScanQueue(timeout_s=0.2)
    for i in range(60):                          # poses up to 0.59 s
        buf.add_odometry(_odom(traj, i))
    for s in scans[:4]:
        q.push(s)
    ready, dropped = q.pop_ready(buf)
    # scans at 0.5, 0.525, 0.55 s: last step ends 18.75 ms later; poses reach 0.59 s
    assert len(ready) == 3 and not dropped and len(q) == 1
    # the poses stall; scans keep coming: the waiting scan times out after 0.2 s of data time
    for s in scans[4:16]:
        q.push(s)
        ready, dropped = q.pop_ready(buf)
        assert not ready
    assert q.dropped_timeout >= 1
    # poses resume: what is still waiting and within the timeout is published, in order
    for i in range(60, 120):
        buf.add_odometry(_odom(traj, i))
    ready, dropped = q.pop_ready(buf)
    got = [M.stamp_ns(s) for s in ready]
    assert got == sorted(got) and len(ready) + q.dropped_timeout == 13


def test_table_of_uncovered_span_is_a_named_error():
    import pytest

    from mls_georef.georef import GeorefError

    buf = PoseBuffer(span_s=1.0)
    with pytest.raises(GeorefError, match="not buffered"):
        buf.table(T0_NS, T0_NS + 1)
    buf.add(T0_NS, (0, 0, 0), (0, 0, 0, 1))
    buf.add(T0_NS + 10_000_000, (0, 0, 0), (0, 0, 0, 1))
    with pytest.raises(GeorefError, match="not buffered"):
        buf.table(T0_NS + 5_000_000, T0_NS + 20_000_000)


def test_a_scan_stamped_in_another_time_base_is_dropped_without_stalling_the_rest(calibration):
    """A driver's host-clock fallback stamps a scan months off the GPS time base; it must be dropped
    as implausible and not count as data time (which would time every later scan out)."""
    motion = AnalyticMotion()
    traj = motion.trajectory(3.0)
    stamps, ranges, *_, ti = simulate_scans(motion, calibration, 8, t_first_ns=T0_NS + 500_000_000)
    scans = [M.laser_scan(int(s), r, time_increment=ti) for s, r in zip(stamps, ranges)]
    buf = PoseBuffer(span_s=5.0)
    q = ScanQueue(timeout_s=0.2)
    for i in range(40):
        buf.add_odometry(_odom(traj, i))
    q.push(M.laser_scan(int(stamps[0]) + 180 * 86_400 * 10**9, ranges[0], time_increment=ti))  # half a year on
    for s in scans:
        q.push(s)
    for i in range(40, 120):
        buf.add_odometry(_odom(traj, i))
    ready, dropped = q.pop_ready(buf)
    assert len(ready) == 8 and len(dropped) == 1 and q.dropped_implausible == 1 and q.dropped_timeout == 0
