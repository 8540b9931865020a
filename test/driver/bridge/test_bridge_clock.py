"""Clock model against the bridge emulator's truth: drift tracking, hold-over, glitches, re-lock."""
import numpy as np
import pytest

from mls.timebase import GPS_UNIX_OFFSET_S
from mls_driver.bridge.clock import ClockError, ClockModel, HOLDOVER, LOCKED, UNLOCKED
from mls_driver.bridge.protocol import BridgeDecoder, PpsEvent
from mls_sim.emulators.bridge import BridgeSim

NS = 1_000_000_000
T0 = 1_765_000_000 * NS + 250_000_000


def run(duration_s, clock=None, on_pps=None, **kw):
    """Feed the emulator's PPS into a clock model; return (true ns, mapping error ns, sigma ns, state)
    at every IMU sample (20 Hz here), mapped causally (with the PPS received so far)."""
    kw = {"imu_rate_hz": 20.0, "mag_rate_hz": 1.0, "with_scs": False, **kw}   # the PPS matter here
    sim = BridgeSim(T0, **kw)
    clock = clock or ClockModel()
    dec = BridgeDecoder()
    log = []
    for raw, tr in sim.frames_until(T0 + int(duration_s * NS)):
        for ev in dec.feed(raw):
            clock.note_ticks(ev.ticks)
            if isinstance(ev, PpsEvent):
                before = clock.ticks_to_time_ns(ev.ticks) if clock.state() != UNLOCKED else None
                res = clock.update_pps(ev)
                if on_pps:
                    on_pps(tr, before, res, clock)
            elif tr.kind == "imu" and clock.state() != UNLOCKED:
                log.append((tr.t_ns, clock.ticks_to_time_ns(ev.ticks) - tr.t_ns, clock.uncertainty_ns(ev.ticks),
                            clock.state()))
    return log, clock


def test_unlocked_clock_raises_named_error():
    with pytest.raises(ClockError):
        ClockModel().ticks_to_time_ns(1000)


def test_tracks_20ppm_drift_and_maps_within_a_microsecond():
    log, clock = run(30, drift_ppm=20.0)
    assert clock.state() == LOCKED
    assert clock.drift_ppm == pytest.approx(20.0, abs=0.05)
    err = np.array([e for t, e, s, st in log if t > T0 + 5 * NS])
    assert np.percentile(np.abs(err), 99) < 1000
    # the leap seconds of the PPS frames are applied: GPS -> UTC
    assert clock.leap == 18


def test_holdover_60s_within_20us_and_uncertainty_published():
    # 20 ppm plus a slow frequency ramp (a warming oscillator); PPS lost from 60 s to 120 s
    ramp = 0.002   # ppm/s
    log, clock = run(125, drift_ppm=20.0, drift_rate_ppm_s=ramp, pps_dropouts=[(T0 + 60 * NS, T0 + 120 * NS)])
    at_end = [(e, s, st) for t, e, s, st in log if T0 + 119 * NS < t < T0 + 120 * NS]
    e, s, st = at_end[-1]
    assert st == HOLDOVER
    assert abs(e) <= 20_000
    assert 100 < s < 50_000 and s > log[int(len(log) * 0.3)][2]   # the published uncertainty grew
    # not tracking the drift would be 60 s * 20 ppm = 1.2 ms off; the model is better by far
    assert abs(e) < 1_200_000 / 50
    assert clock.counters["missing_pps"] == 60


def test_relock_jump_never_exceeds_the_error_it_had():
    jumps = []

    def on_pps(tr, before, res, clock):
        if before is not None and res == "accepted" and tr.t_ns > T0 + 90 * NS:
            after = clock.ticks_to_time_ns(tr.ticks)
            jumps.append((after - before, before - tr.t_ns))
    log, clock = run(96, on_pps=on_pps, drift_ppm=20.0, drift_rate_ppm_s=0.004,
                     pps_dropouts=[(T0 + 30 * NS, T0 + 90 * NS)])
    assert jumps, "no PPS after the dropout"
    jump, err = jumps[0]
    assert abs(err) > 1000                      # the hold-over had drifted by more than a microsecond
    assert abs(jump) <= abs(err) + 200          # PPS jitter is 20 ns, ticks 100 ns
    assert np.sign(jump) == -np.sign(err)       # and it moved towards the truth
    assert clock.state() == LOCKED
    after = [e for t, e, s, st in log if t > T0 + 93 * NS]
    assert max(abs(x) for x in after) < 2000


def test_glitched_pps_is_rejected():
    glitch = T0 + 20 * NS + 437_000_000
    log, clock = run(30, drift_ppm=20.0, pps_glitches=[glitch])
    assert clock.counters["glitches"] == 1 and clock.counters["resets"] == 0
    err = np.array([e for t, e, s, st in log if t > T0 + 5 * NS])
    assert np.max(np.abs(err)) < 1500


def test_bad_time_tag_is_corrected_from_the_ticks():
    clock = ClockModel()
    hz = clock.tick_hz
    base = 2300 * 604800 + 1000
    for i in range(10):
        clock.update_pps(10**9 + i * hz, base + i)
    assert clock.update_pps(10**9 + 10 * hz, base + 15) == "accepted"       # tag off by 5 s
    assert clock.counters["tag_errors"] == 1
    unix = clock.ticks_to_time_ns(10**9 + 10 * hz)
    assert unix == (base + 10 + GPS_UNIX_OFFSET_S - 18) * NS


def test_persistent_step_resets_the_model():
    clock = ClockModel()
    hz = clock.tick_hz
    for i in range(10):
        clock.update_pps(i * hz, 1000 + i)
    # the bridge rebooted: its counter restarted far away; the PPS agree among themselves
    res = [clock.update_pps(5 * 10**12 + i * hz, 1010 + i) for i in range(5)]
    assert "reset" in res and clock.counters["resets"] == 1
    assert clock.ticks_to_gps_ns(5 * 10**12 + 10 * hz) == 1020 * NS
