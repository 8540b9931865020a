"""Delayed measurements: applied late (re-propagated) == applied on time; replays are exact."""
import math

import numpy as np
from scipy.spatial.transform import Rotation

from mls.earth import radii
from mls_fusion.filter import FusionFilter
from mls_fusion.params import FusionParams

from synth import H_M, LAT_DEG, LON_DEG, T0_NS, yaw_spin_imu

LEVER = np.array([0.1, 0.2, 0.5])
BASE = np.array([0.0, 0.9, 0.0])
PAR = FusionParams(lever_arm=LEVER, baseline_body=BASE, mag_enabled=False, zupt_enabled=False)


def scenario(seed=0, duration=6.0):
    """Spinning in place (yaw rate 10 deg/s) with a noisy IMU, 10 Hz RTK and 5 Hz baseline."""
    rng = np.random.default_rng(seed)
    yaw0, r = 0.3, math.radians(10.0)
    t, g, a = yaw_spin_imu(yaw0, r, duration, 200.0)
    g = g + rng.normal(0, 2e-3, g.shape) + 2e-5
    a = a + rng.normal(0, 2e-2, a.shape)
    lat0 = math.radians(LAT_DEG)
    rm, rn = radii(lat0)
    meas = []
    for k in range(1, int((duration - 1.0) * 10)):
        te = T0_NS + k * 100_000_000 + 3_000_000
        yaw = yaw0 + r * (te - T0_NS) * 1e-9
        ln = Rotation.from_euler("z", yaw).apply(LEVER) + rng.normal(0, [0.01, 0.01, 0.02])
        lat = LAT_DEG + math.degrees(ln[1] / (rm + H_M))
        lon = LON_DEG + math.degrees(ln[0] / ((rn + H_M) * math.cos(lat0)))
        meas.append((te, "gnss", (lat, lon, H_M + ln[2], np.diag([1e-4, 1e-4, 4e-4]))))
        if k % 2 == 0:
            b = Rotation.from_euler("z", yaw).apply(BASE) + rng.normal(0, 0.005, 3)
            meas.append((te + 1_000_000, "baseline", (b, np.eye(3) * 2.5e-5)))
    return t, g, a, meas


def run(t, g, a, meas, delay_ns, batch=True, keep=False, finish=True):
    """Feed IMU and measurements in arrival order: a measurement arrives delay_ns after its epoch."""
    f = FusionFilter(PAR, keep_history=keep)
    f.add_imu(T0_NS, g[0], a[0])
    f.initialize(T0_NS, LAT_DEG, LON_DEG, H_M, np.zeros(3), Rotation.from_euler("z", 0.3 + 0.01),
                 sigma_att_rad=(0.01, 0.01, 0.05))
    arrivals = sorted(((te + delay_ns, i) for i, (te, _, _) in enumerate(meas)))
    outs = []
    j = 0
    for ta, i in arrivals:
        je = int(np.searchsorted(t, ta, side="left"))
        if batch:
            if je > j:
                f.add_imu_batch(t[j:je], g[j:je], a[j:je])
        else:
            for q in range(j, je):
                f.add_imu(t[q], g[q], a[q])
        j = max(j, je)
        te, kind, pl = meas[i]
        if kind == "gnss":
            f.add_gnss(te, *pl)
        else:
            f.add_baseline(te, *pl)
        outs += f.poll_outputs()
    f.add_imu_batch(t[j:], g[j:], a[j:])
    outs += f.poll_outputs()
    if finish:
        f.finish()
    return f, outs


def test_late_equals_on_time_after_arrival():
    t, g, a, meas = scenario()
    f0, o0 = run(t, g, a, meas, -50_000_000, keep=True)    # arrives before the IMU reaches its epoch
    f1, o1 = run(t, g, a, meas, 150_000_000, keep=True)    # 150 ms late
    assert f0.counters.get("gnss_late", 0) == 0 and f1.counters["gnss_late"] >= 45
    assert f1.counters["gnss_used"] == f0.counters["gnss_used"] >= 45
    # the final (re-processed) history is identical, bit for bit
    assert np.array_equal(np.array(f0.final_grid_t), np.array(f1.final_grid_t))
    assert np.array_equal(np.array(f0.final_grid_x), np.array(f1.final_grid_x))
    assert np.array_equal(np.array(f0.final_grid_P), np.array(f1.final_grid_P))
    assert np.array_equal(f0.x, f1.x) and np.array_equal(f0.P, f1.P)
    # live outputs: the same grid; published late poses were not revised, and differ from on-time
    t0 = np.array([o.t_ns for o in o0])
    assert np.array_equal(t0, [o.t_ns for o in o1])
    d = np.array([abs(p.lat_deg - q.lat_deg) + abs(p.h_m - q.h_m) for p, q in zip(o0, o1)])
    assert d.max() > 0
    # after the last arrival, live outputs agree exactly again
    last_arrival = max(te for te, _, _ in meas) + 150_000_000
    tail = t0 > last_arrival
    assert tail.sum() > 10 and d[tail].max() == 0.0


def test_replay_is_deterministic_and_batching_does_not_matter():
    t, g, a, meas = scenario(seed=3, duration=3.0)
    _, o1 = run(t, g, a, meas, 80_000_000, batch=True)
    _, o2 = run(t, g, a, meas, 80_000_000, batch=True)
    _, o3 = run(t, g, a, meas, 80_000_000, batch=False)
    for p, q, s in zip(o1, o2, o3):
        assert p.t_ns == q.t_ns == s.t_ns
        assert p.lat_deg == q.lat_deg == s.lat_deg and p.h_m == q.h_m == s.h_m
        assert np.array_equal(p.quat_bn_xyzw, s.quat_bn_xyzw) and np.array_equal(p.cov_pos, s.cov_pos)
    assert len(o1) == len(o3) > 250


def test_too_old_is_rejected_and_counted():
    t, g, a, meas = scenario(duration=4.0)
    f, _ = run(t, g, a, meas[:5], 0, finish=False)
    te = int(f.tk[0]) - 2_000_000_000      # older than history_s (1 s)
    assert not f.add_gnss(te, LAT_DEG, LON_DEG, H_M, np.eye(3) * 1e-4)
    assert f.counters["gnss_rejected_too_old"] == 1


def test_fixed_lag_output_is_delayed_and_better():
    t, g, a, meas = scenario(seed=7, duration=8.0)
    lag = 500_000_000

    def errs(outs):
        e = []
        for o in outs:
            if o.t_ns < T0_NS + 2_000_000_000 or o.t_ns > T0_NS + 6_500_000_000:
                continue
            ts = (o.t_ns - T0_NS) * 1e-9
            want = Rotation.from_euler("z", 0.3 + math.radians(10.0) * ts)
            e.append(((Rotation.from_quat(o.quat_bn_xyzw) * want.inv()).magnitude(),
                      math.hypot(o.lat_deg - LAT_DEG, o.lon_deg - LON_DEG) * 1.1e5))
        return np.array(e)

    global PAR
    keep = PAR
    try:
        f0, o0 = run(t, g, a, meas, 60_000_000, finish=False)
        PAR = keep.with_(output_lag_ns=lag)
        f1, o1 = run(t, g, a, meas, 60_000_000, finish=False)
    finally:
        PAR = keep
    assert o1[-1].t_ns <= f1.tk[0] - lag < o1[-1].t_ns + 10_000_000
    t1 = [o.t_ns for o in o1]
    assert t1 == [o.t_ns for o in o0][:len(t1)]
    e0, e1 = errs(o0), errs(o1)
    assert len(e1) > 300
    rms = lambda v: float(np.sqrt(np.mean(v**2)))  # noqa: E731
    assert rms(e1[:, 0]) < rms(e0[:, 0]) and rms(e1[:, 1]) < rms(e0[:, 1])
