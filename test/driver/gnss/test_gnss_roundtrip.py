"""Emulator encode -> driver decode: epochs exact to the ns (ms for NovAtel), positions to the format's resolution."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mls.messages import COV_DIAGONAL_KNOWN
from mls_driver.gnss import BaselineSolution, GnssDecoder, GnssDecoderConfig, HeadingSolution, PositionSolution
from mls_sim.emulators.gnss import SimSolution, encode, encode_nmea, encode_ubx

NS = 1_000_000_000
T_MIN, T_MAX = 1_600_000_000 * NS, 3_400_000_000 * NS   # 2020 .. 2077 (RMC's two-digit years)

FIX_TYPE = {"fixed": "fixed", "float": "float", "dgnss": "dgnss", "single": "single"}

solutions = st.builds(
    SimSolution,
    t_ns=st.integers(T_MIN, T_MAX),
    lat_deg=st.floats(-89.9, 89.9),
    lon_deg=st.floats(-179.9, 179.9),
    h_m=st.floats(-200.0, 6000.0),
    sigma_enu_m=st.tuples(*[st.floats(0.001, 30.0)] * 3),
    fix=st.sampled_from(list(FIX_TYPE)),
    baseline_enu_m=st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-0.3, 0.3)).filter(
        lambda v: math.hypot(v[0], v[1]) > 0.2),
    undulation_m=st.floats(-100.0, 100.0).map(lambda x: round(x, 4)),
)


def _decode(data: bytes, **kw):
    dec = GnssDecoder(**kw)
    sols = dec.feed(data) + dec.flush()
    assert dec.counters.dropped == 0 and dec.counters.decode_errors == 0 and dec.counters.untimed == 0
    return sols, dec


def _only(sols, cls):
    out = [s for s in sols if isinstance(s, cls)]
    assert len(out) == 1, sols
    return out[0]


@settings(max_examples=150, deadline=None)
@given(solutions)
def test_nmea_roundtrip(s):
    sols, _ = _decode(b"".join(encode_nmea(s)))
    p = _only(sols, PositionSolution)
    assert p.t_ns == s.t_ns                     # exact, from the sentence's own UTC time and date
    assert abs(p.lat_deg - s.lat_deg) < 1e-9 and abs(p.lon_deg - s.lon_deg) < 1e-9
    assert p.h_m == pytest.approx(s.h_m, abs=1.01e-4)
    assert p.solution_type.value == s.fix
    assert p.cov_type == COV_DIAGONAL_KNOWN     # GST sigmas, not scaled by HDOP
    se, sn, su = s.sigma_enu_m
    assert math.sqrt(p.cov_enu[0]) == pytest.approx(se, abs=5.1e-5)
    assert math.sqrt(p.cov_enu[4]) == pytest.approx(sn, abs=5.1e-5)
    assert math.sqrt(p.cov_enu[8]) == pytest.approx(su, abs=5.1e-5)
    h = _only(sols, HeadingSolution)
    e, n, _ = s.baseline_enu_m
    assert h.t_ns == s.t_ns
    d = (h.heading_deg - math.degrees(math.atan2(e, n))) % 360.0
    assert min(d, 360.0 - d) < 1e-4


@settings(max_examples=100, deadline=None)
@given(solutions, st.booleans())
def test_novatel_roundtrip(s, binary):
    sols, _ = _decode(b"".join(encode(s, "novatel", novatel_binary=binary)))
    p = _only(sols, PositionSolution)
    assert p.t_ns == (s.t_ns + 500_000) // 1_000_000 * 1_000_000   # the format carries ms
    tol = 1e-12 if binary else 1e-9
    assert abs(p.lat_deg - s.lat_deg) < tol and abs(p.lon_deg - s.lon_deg) < tol
    assert p.h_m == pytest.approx(s.h_m, abs=1e-9 if binary else 1.01e-4)
    assert p.solution_type.value == s.fix
    b = _only(sols, BaselineSolution)
    assert b.t_ns == p.t_ns
    assert b.enu_m == pytest.approx(s.baseline_enu_m, abs=2e-6 if binary else 1e-8)


@settings(max_examples=150, deadline=None)
@given(solutions)
def test_ubx_roundtrip(s):
    sols, _ = _decode(b"".join(encode_ubx(s)))
    p = _only(sols, PositionSolution)
    assert p.t_ns == s.t_ns                     # UTC fields + nano: exact to the ns
    assert abs(p.lat_deg - s.lat_deg) <= 0.5e-7 + 1e-12 and abs(p.lon_deg - s.lon_deg) <= 0.5e-7 + 1e-12
    assert p.h_m == pytest.approx(s.h_m, abs=5e-4)
    assert p.solution_type.value == s.fix
    b = _only(sols, BaselineSolution)
    assert b.t_ns == s.t_ns                     # the NAV-PVT stamp of the same iTOW
    assert b.enu_m == pytest.approx(s.baseline_enu_m, abs=5.1e-5)
    assert b.solution_type.value == "fixed"


def test_nmea_epochs_are_emitted_as_soon_as_complete():
    """10 Hz GGA+GST+RMC+ZDA+HDT: once the epoch's sentence set is learnt, each epoch comes out
    with its own last sentence (no waiting for the next epoch), stamped exactly."""
    t0 = 1_750_000_000 * NS + 123_000_000
    sims = [SimSolution(t0 + k * 100_000_000, 48.0, 9.0, 400.0, baseline_enu_m=(0.0, 1.0, 0.0)) for k in range(20)]
    dec = GnssDecoder()
    for k, s in enumerate(sims):
        out = dec.feed(b"".join(encode_nmea(s)))
        if k >= 4:
            assert [o.t_ns for o in out] == [s.t_ns, s.t_ns]
    rest = dec.flush()
    assert all(isinstance(o, (PositionSolution, HeadingSolution)) for o in rest)
    assert dec.counters.positions == 20 and dec.counters.headings == 20


def test_nmea_midnight_rollover_from_a_reference():
    """GGA only (no date in the stream): the caller's reference resolves the day, across midnight."""
    midnight = 1_750_032_000 * NS  # 2025-06-16 00:00:00 UTC
    assert midnight % (86_400 * NS) == 0
    epochs = [midnight - 300_000_000 + k * 100_000_000 for k in range(6)]   # 23:59:59.7 .. 00:00:00.2
    data = b"".join(encode_nmea(SimSolution(t, 10.0, 20.0, 30.0), gst=False, rmc=False, zda=False, hdt=False)[0]
                    for t in epochs)
    dec = GnssDecoder(reference_ns=midnight - 3_600 * NS)   # a host clock an hour off
    out = dec.feed(data) + dec.flush()
    assert [o.t_ns for o in out] == epochs
    assert GnssDecoder().feed(data) == []  # without any date or reference the epoch is unknown: counted
    d = GnssDecoder()
    d.feed(data), d.flush()
    assert d.counters.untimed == 6


def test_ubx_leap_seconds_from_the_receiver():
    """NAV-TIMELS (valid) sets GPS-UTC; a RELPOSNED without its PVT is stamped from iTOW with it."""
    t = 1_760_000_000 * NS + 200_000_000
    s = SimSolution(t, 1.0, 2.0, 3.0, baseline_enu_m=(0.5, 0.5, 0.0), leap_seconds=17)
    pvt, rel, tls = encode_ubx(s, timels=True)
    dec = GnssDecoder(GnssDecoderConfig(leap_seconds=18), reference_ns=t - 10 * NS)
    assert dec.feed(tls) == [] and dec.leap_seconds == 17 and dec.leap_source == "NAV-TIMELS"
    assert dec.leap_seconds_disagree and "leap_seconds_disagreement" in dec.diagnostics()
    (b,) = dec.feed(rel)
    assert b.t_ns == t  # iTOW (whole ms here) in the GPS week nearest the reference, GPS - 17 s
    dec2 = GnssDecoder(GnssDecoderConfig(leap_seconds=18), reference_ns=t - 10 * NS)
    (b2,) = dec2.feed(rel)
    assert b2.t_ns == t - NS  # the parameter (18) where the receiver says nothing
    assert not dec2.leap_seconds_disagree


def test_relposned_v0_decodes_like_v1():
    """A 40-byte (M8P) RELPOSNED built from the v1 frame's fields gives the same baseline."""
    import struct
    from mls_driver.gnss.checksums import ubx_fletcher
    s = SimSolution(1_760_000_000 * NS, 1.0, 2.0, 3.0, baseline_enu_m=(-0.1234, 0.98765, -0.0456))
    pvt, rel1 = encode_ubx(s)
    v = struct.unpack("<BBHIiiiiiIbbbbIIIIIII", rel1[6:70])
    p0 = struct.pack("<BBHIiiibbbBIIII", 0, 0, v[2], v[3], v[4], v[5], v[6], v[10], v[11], v[12], 0,
                     v[14], v[15], v[16], v[20] & 0xFF)
    body = b"\x01\x3c" + struct.pack("<H", 40) + p0
    rel0 = b"\xb5\x62" + body + bytes(ubx_fletcher(body))
    a, _ = _decode(pvt + rel1)
    b, _ = _decode(pvt + rel0)
    ba, bb = _only(a, BaselineSolution), _only(b, BaselineSolution)
    assert ba.enu_m == bb.enu_m and ba.cov_enu == bb.cov_enu and ba.t_ns == bb.t_ns
    assert bb.solution_type.value == "fixed" and bb.heading_deg is None
    np.testing.assert_allclose(bb.enu_m, s.baseline_enu_m, atol=5e-5)


def test_nmea_1hz_zda_in_a_10hz_stream_does_not_delay_epochs():
    """ZDA (and RMC) only once per second: every GGA+GST epoch still comes out with its own last
    sentence, and the straggling ZDA neither delays nor duplicates an epoch."""
    t0 = 1_750_000_000 * NS
    dec = GnssDecoder(reference_ns=t0)
    n_out = 0
    for k in range(40):
        s = SimSolution(t0 + k * 100_000_000, 48.0, 9.0, 400.0, baseline_enu_m=(0.0, 1.0, 0.0))
        whole = k % 10 == 0
        frames = encode_nmea(s, rmc=whole, zda=whole)
        frames = [f for f in frames if b"ZDA" not in f] + [f for f in frames if b"ZDA" in f]  # ZDA last
        out = dec.feed(b"".join(frames))
        n_out += len(out)
        if k >= 4:
            assert [o.t_ns for o in out] == [s.t_ns, s.t_ns], k
            assert all(o.cov_type == COV_DIAGONAL_KNOWN for o in out if isinstance(o, PositionSolution))
    n_out += len(dec.flush())
    assert n_out == 80 and dec.counters.positions == 40 and dec.counters.untimed == 0
