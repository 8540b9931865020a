"""Bad input is dropped and counted; the filter never outputs NaN; outages grow the covariance."""
import math

import numpy as np
from scipy.spatial.transform import Rotation

from mls_fusion.filter import FusionFilter
from mls_fusion.params import FusionParams

from synth import H_M, LAT_DEG, LON_DEG, T0_NS, static_imu

PAR = FusionParams(lever_arm=np.array([0.0, 0.0, 0.5]), baseline_body=np.array([0.0, 0.9, 0.0]))


def started(par=PAR):
    f = FusionFilter(par)
    t, g, a = static_imu(Rotation.identity(), 2.0, 200.0, arw=1e-3, vrw=1e-2, seed=5)
    f.add_imu(T0_NS, g[0], a[0])
    f.initialize(T0_NS, LAT_DEG, LON_DEG, H_M, np.zeros(3), Rotation.identity())
    f.add_imu_batch(t, g, a)
    return f, t[-1]


def all_finite(outs):
    return all(np.isfinite(o.lat_deg) and np.isfinite(o.h_m) and np.isfinite(o.quat_bn_xyzw).all()
               and np.isfinite(o.cov_pos).all() and np.isfinite(o.cov_att).all() for o in outs)


def test_bad_imu_samples_are_counted_and_dropped():
    f, t = started()
    g, a = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 9.81])
    assert not f.add_imu(t + 5_000_000, [np.nan, 0, 0], a)
    assert not f.add_imu(t + 5_000_000, g, [0, np.inf, 9.8])
    assert not f.add_imu(t, g, a)                       # duplicate stamp
    assert not f.add_imu(t - 5_000_000, g, a)           # backwards
    assert not f.add_imu(t + 5_000_000, [100.0, 0, 0], a)   # > max rate
    assert not f.add_imu(t + 5_000_000, g, [0, 0, 1e4])     # > max specific force
    assert not f.add_imu(t + 5_000_000, [0, 0], a)          # wrong shape
    assert f.add_imu(t + 5_000_000, g, a)
    c = f.counters
    assert c["imu_rejected_nan"] == 3 and c["imu_rejected_duplicate"] == 1
    assert c["imu_rejected_backwards"] == 1 and c["imu_rejected_range"] == 2
    assert all_finite(f.poll_outputs())


def test_bad_measurements_are_counted_and_dropped():
    f, t = started()
    assert not f.add_gnss(t - 100_000_000, np.nan, LON_DEG, H_M)
    assert not f.add_gnss(t - 100_000_000, LAT_DEG, LON_DEG, H_M, -np.eye(3))          # negative variance
    assert not f.add_gnss(t - 100_000_000, LAT_DEG, LON_DEG, H_M, np.full((3, 3), np.nan))
    assert not f.add_gnss(t - 100_000_000, LAT_DEG, LON_DEG, H_M, [[1, 2, 0], [2, 1, 0], [0, 0, 1]])  # indefinite
    assert not f.add_gnss(t - 100_000_000, LAT_DEG, LON_DEG, H_M, np.eye(3) * 1e6)     # impossibly large
    assert f.add_gnss(t - 100_000_000, LAT_DEG, LON_DEG, H_M + 0.5, np.eye(3) * 1e-4)
    assert not f.add_gnss(t - 100_000_000, LAT_DEG, LON_DEG, H_M + 0.5, np.eye(3) * 1e-4)  # duplicate epoch
    assert not f.add_gnss(t - 200_000_000, LAT_DEG, LON_DEG, H_M + 0.5, np.eye(3) * 1e-4)  # backwards
    assert not f.add_baseline(t - 50_000_000, [0.0, 2.0, 0.0], np.eye(3) * 1e-5)      # wrong length
    assert not f.add_baseline(t - 50_000_000, [0.0, np.nan, 0.0])
    assert not f.add_mag(t - 50_000_000, [np.nan, 0, 0])
    # an outlier is gated
    assert f.add_gnss(t - 50_000_000, LAT_DEG + 1e-4, LON_DEG, H_M + 0.5, np.eye(3) * 1e-4)
    # late fixes are applied at the next output epoch (an IMU sample reaching the next 10 ms grid point)
    assert f.add_imu(t + 5_000_000, [0, 0, 0], [0, 0, 9.81]) and f.add_imu(t + 10_000_000, [0, 0, 0], [0, 0, 9.81])
    c = f.counters
    assert c["gnss_rejected_nan"] == 1 and c["gnss_rejected_cov"] == 4
    assert c["gnss_rejected_duplicate"] == 1 and c["gnss_rejected_backwards"] == 1
    assert c["gnss_rejected_gate"] == 1 and c["gnss_used"] == 1
    assert c["baseline_rejected_length"] == 1 and c["baseline_rejected_nan"] == 1 and c["mag_rejected_nan"] == 1
    assert all_finite(f.poll_outputs())


def test_gap_is_bridged_and_outage_grows_covariance():
    f, t = started(PAR.with_(zupt_enabled=False))
    f.poll_outputs()
    g, a = static_imu(Rotation.identity(), 1.0, 200.0)[1:]
    # a 0.5 s IMU gap
    tt = t + 500_000_000 + 5_000_000 * np.arange(1, 201)
    f.add_imu_batch(tt, g, a)
    assert f.counters["imu_gaps"] == 1
    outs = f.poll_outputs()
    assert all_finite(outs)
    ts = np.array([o.t_ns for o in outs])
    assert np.all(np.diff(ts) == 10_000_000)            # the grid continues through the gap
    sig = np.array([math.sqrt(o.cov_pos[0, 0]) for o in outs])
    assert np.all(np.diff(sig) > 0) and sig[-1] > sig[0]   # no fixes: the position sigma grows


def test_never_nan_under_garbage_stream():
    rng = np.random.default_rng(0)
    f, t = started()
    for i in range(2000):
        t += int(rng.integers(-3_000_000, 8_000_000))
        g = rng.normal(0, 0.01, 3)
        a = np.array([0, 0, 9.81]) + rng.normal(0, 0.05, 3)
        if rng.random() < 0.05:
            g[rng.integers(3)] = np.nan
        f.add_imu(t, g, a)
        if i % 20 == 0:
            f.add_gnss(t - int(rng.integers(0, 300_000_000)), LAT_DEG + rng.normal(0, 1e-7),
                       LON_DEG + rng.normal(0, 1e-7), H_M + 0.5 + rng.normal(0, 0.02),
                       np.eye(3) * rng.choice([1e-4, -1.0, np.nan]))
        if i % 13 == 0:
            f.add_baseline(t - int(rng.integers(0, 200_000_000)), rng.normal(0, 0.01, 3) + [0, 0.9, 0],
                           np.eye(3) * 1e-4)
    outs = f.poll_outputs()
    assert len(outs) > 500 and all_finite(outs)
    assert np.isfinite(f.x).all() and np.isfinite(f.P).all()


def test_batch_with_bad_samples_equals_one_by_one():
    f1, t = started()
    f2, _ = started()
    g, a = static_imu(Rotation.identity(), 0.5, 200.0, arw=1e-3, vrw=1e-2, seed=9)[1:]
    tt = t + 5_000_000 * np.arange(1, 101)
    tt[10] = tt[9]            # duplicate
    tt[20] = tt[18]           # backwards
    g = g.copy()
    g[30, 1] = np.nan
    f1.add_imu_batch(tt, g, a)
    for i in range(len(tt)):
        f2.add_imu(tt[i], g[i], a[i])
    assert f1.counters == f2.counters
    assert f1.counters["imu_rejected_duplicate"] == 1 and f1.counters["imu_rejected_backwards"] == 1
    o1, o2 = f1.poll_outputs(), f2.poll_outputs()
    assert len(o1) == len(o2) > 40
    assert all(p.t_ns == q.t_ns and p.lat_deg == q.lat_deg and np.array_equal(p.quat_bn_xyzw, q.quat_bn_xyzw)
               for p, q in zip(o1, o2))
