"""Coarse alignment: static (accelerometers + baseline, or magnetometer) and while walking."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mls.earth import radii
from mls_fusion.filter import FusionFilter
from mls_fusion.params import FusionParams

from synth import H_M, LAT_DEG, LON_DEG, T0_NS, static_imu

LEVER = np.array([-0.1, 0.05, 0.55])
BASE = np.array([0.0, -0.9, 0.0])
ATT = Rotation.from_euler("xyz", np.radians([1.5, -2.0, 40.0]))
DECL = math.radians(2.5)


def feed_static(f, with_baseline=True, with_mag=False, seed=0):
    rng = np.random.default_rng(seed)
    t, g, a = static_imu(ATT, 3.0, 200.0, accel_bias=(2e-3, -1e-3, 0.0), arw=math.radians(0.3) / 60,
                         vrw=0.03 / 60, seed=seed)
    lat0 = math.radians(LAT_DEG)
    rm, rn = radii(lat0)
    ln = ATT.apply(LEVER)
    inc = math.radians(63.5)
    m_enu = 48e-6 * np.array([math.cos(inc) * math.sin(DECL), math.cos(inc) * math.cos(DECL), -math.sin(inc)])
    j = 0
    for k in range(1, 30):
        te = T0_NS + k * 100_000_000
        je = int(np.searchsorted(t, te + 40_000_000))
        f.add_imu_batch(t[j:je], g[j:je], a[j:je])
        j = je
        e = ln + rng.normal(0, [0.01, 0.01, 0.02])
        f.add_gnss(te, LAT_DEG + math.degrees(e[1] / (rm + H_M)),
                   LON_DEG + math.degrees(e[0] / ((rn + H_M) * math.cos(lat0))), H_M + e[2], np.diag([1e-4, 1e-4, 4e-4]))
        if with_baseline:
            f.add_baseline(te, ATT.apply(BASE) + rng.normal(0, 0.003, 3), np.eye(3) * 0.003**2)
        if with_mag:
            f.add_mag(te, ATT.inv().apply(m_enu) + rng.normal(0, 0.2e-6, 3))
    return f


def first_pose_errors(f):
    o = f.output_at(f._forward_t[0])
    err = (ATT * Rotation.from_quat(o.quat_bn_xyzw).inv()).as_rotvec()   # R_true = Exp(err) R_est
    return err, np.sqrt(np.diag(o.cov_att)), o


def test_static_alignment_with_baseline():
    f = feed_static(FusionFilter(FusionParams(lever_arm=LEVER, baseline_body=BASE)))
    assert f.counters["init_static"] == 1 and f.counters["init_yaw_baseline"] == 1
    err, sig, o = first_pose_errors(f)
    assert np.all(np.abs(err) < 3.5 * sig)              # honest covariance
    assert sig[2] < math.radians(0.5) and sig[0] < math.radians(0.2)
    assert np.linalg.norm(o.vel_enu) < 0.05
    # after 3 s: attitude within 0.1 deg (roll/pitch observed through the accelerometers)
    last = f.output_at(f._forward_t[-1])
    e2 = (ATT * Rotation.from_quat(last.quat_bn_xyzw).inv()).as_rotvec()
    assert np.degrees(np.abs(e2)).max() < 0.15


def test_static_alignment_with_magnetometer():
    par = FusionParams(lever_arm=LEVER, baseline_body=BASE, baseline_enabled=False, declination=DECL)
    f = feed_static(FusionFilter(par), with_baseline=False, with_mag=True)
    assert f.counters["init_yaw_mag"] == 1
    err, sig, _ = first_pose_errors(f)
    assert abs(err[2]) < math.radians(1.0) and abs(err[2]) < 3 * sig[2]


def test_no_heading_source_waits():
    par = FusionParams(lever_arm=LEVER, baseline_body=BASE, mag_enabled=False)
    f = feed_static(FusionFilter(par), with_baseline=False)
    assert not f.initialized and f.poll_outputs() == []


def test_walking_start_from_baseline_and_gnss_velocity():
    sim = pytest.importorskip("mls_sim.simulate")
    from mls.config import parse_system
    from mls_fusion.evaluation import errors_against_truth
    from mls_fusion.offline import run_events, streams_events
    from mls_fusion.params import params_from_system

    st = sim.sensor_streams(None, seed=2, duration_s=50.0)
    system = parse_system(sim.system_yaml(st.scenario))
    ev = [e for e in streams_events(st) if e[1] >= st.motion.start_ns + 26_000_000_000]   # walking already
    truth = sim.truth_trajectory(st.scenario, rate_hz=50.0)
    res = run_events(ev, params_from_system(system), system.map_origin, forward_only=True, truth=truth)
    assert res.statistics["init_walking"] == 1
    e = errors_against_truth(res.forward, truth, start_ns=res.forward.start_ns + 10_000_000_000)
    assert e["horizontal_rms_m"] < 0.015 and e["yaw_rms_deg"] < 0.3 and e["roll_rms_deg"] < 0.1
