"""Scan stamping against emulator truth (virtual time, 20 ppm bridge drift, 1 ms host jitter) and /scan."""
import math

import numpy as np
import pytest

from mls import contract, messages
from mls_driver.hokuyo.client import HokuyoParams, RawScan
from mls_driver.hokuyo.stamping import MODE_HOST_TIMER, MODE_SCS, MODE_SCS_EXTRAPOLATED, ScanStamper, build_scan
from mls_sim.emulators.bridge import virtual_rig


@pytest.fixture(scope="module")
def rig():
    return virtual_rig(duration_s=25.0, drift_ppm=20.0, host_jitter_s=0.001, hokuyo_drift_ppm=30.0)


def test_scan_stamps_within_50us_p99(rig):
    err = np.abs(rig.scan_err_ns)
    assert err.size > 850
    assert set(rig.scan_modes) == {MODE_SCS}
    assert np.percentile(err, 99) < 50_000
    # the rotation period measured from SCS edges is the drifted one (30 ppm long)
    assert rig.stamper.period_s == pytest.approx(0.025 * (1 + 30e-6), rel=2e-6)


def test_partial_scan_stamp_is_its_first_step():
    r = virtual_rig(duration_s=12.0, first_step=300, last_step=700, intensity=True)
    assert np.percentile(np.abs(r.scan_err_ns), 99) < 50_000


def test_fallback_without_scs_maps_sensor_timer_to_host():
    r = virtual_rig(duration_s=15.0, with_scs=False)
    assert set(r.scan_modes) == {MODE_HOST_TIMER}
    # host clock is 0.37 s off the time base: the stamps are host time; after the filter has
    # settled their error against host-time truth is a fraction of the 1 ms jitter
    err = r.scan_err_ns[200:] - 370_000_000
    assert np.percentile(np.abs(err - 200_000), 90) < 1_500_000


def _raw(timer, host, session=1, first=0):
    return RawScan(timer & 0xFFFFFF, timer, host, np.zeros(1081, np.uint32), None, first, 1080, 1, 0, session)


def test_pairing_survives_missing_edges_and_timer_wrap():
    st = ScanStamper(scs_phase_s=0.002)
    period = 25_000_000
    t0 = 10**18
    timer0 = (1 << 24) - 300          # wraps after 12 rotations
    for k in range(400):
        if k % 7 == 3:
            continue                    # lost SCS frames
        st.add_scs(t0 + k * period, k, t0 + k * period + 1_000_000)
    errs = []
    for k in range(5, 400):
        stamp, mode = st.stamp(_raw(timer0 + 25 * k, t0 + k * period + 22_000_000))
        errs.append(stamp - (t0 + k * period + 2_000_000))
        assert mode == (MODE_SCS if k % 7 != 3 else MODE_SCS_EXTRAPOLATED)
    assert max(abs(e) for e in errs) < 1000


def test_build_scan_follows_the_contract():
    p = HokuyoParams(publish_intensity=True)
    rng = np.random.default_rng(1)
    mm = rng.integers(0, 30000, 1081).astype(np.uint32)
    mm[:5] = [0, 1, 22, 23, 24]
    raw = RawScan(1, 1, 0, mm, rng.integers(0, 5000, 1081).astype(np.uint32), 0, 1080, 1, 1, 1)
    msg = build_scan(raw, 1_700_000_000_123_456_789, p, 0.025)
    assert messages.stamp_ns(msg) == 1_700_000_000_123_456_789
    assert msg.header.frame_id == contract.Frame.LASER
    assert msg.angle_min == pytest.approx(-0.75 * math.pi) and msg.angle_max == pytest.approx(0.75 * math.pi)
    assert msg.angle_increment == pytest.approx(2 * math.pi / 1440)
    assert msg.time_increment == pytest.approx(0.025 / 1440) and msg.scan_time == pytest.approx(0.025)
    assert msg.range_min == pytest.approx(0.023) and msg.range_max == contract.HOKUYO_RANGE_MAX_M
    assert np.isnan(msg.ranges[:3]).all() and msg.ranges[3] == pytest.approx(0.023)
    assert np.allclose(msg.ranges[5:], mm[5:] / 1000.0)
    assert len(msg.intensities) == 1081
    assert len(build_scan(raw, 0, HokuyoParams(publish_intensity=False)).intensities) == 0
