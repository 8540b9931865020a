"""Bridge framing: CRC, round trips of every frame type, and fuzzing of the streaming decoder."""
import random
import struct

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mls_driver.bridge import protocol as P


def test_crc16_ccitt_false_check_value():
    assert P.crc16(b"123456789") == 0x29B1


def _sample_frames():
    e = P.BridgeEncoder()
    frames = [
        e.pps(123456789012, 2390, 345600, 18, True, True, 7),
        e.scs(2**40 + 5, 4_000_000_000),
        e.imu(99, 65535, 0x0004, -1770, (-1, 2**31 - 1, -2**31), (3, 4, -5), (6, -7, 8), (9, 10, -11)),
        e.mag(1234, -4096, 2047, -2048, 1, 5),
        e.status(77, 1, 2, 3, 4, 5),
        e.pps(5, 0, 0, None, False, False, 0),
    ]
    expect = [
        P.PpsEvent(123456789012, 2390, 345600, 18, True, True, 7),
        P.ScsEvent(2**40 + 5, 4_000_000_000),
        P.ImuRawEvent(99, 65535, 4, -1770, (-1, 2**31 - 1, -2**31), (3, 4, -5), (6, -7, 8), (9, 10, -11)),
        P.MagRawEvent(1234, -4096, 2047, -2048, 1, 5),
        P.StatusEvent(77, P.TICK_HZ, 1, 2, 3, 4, 5),
        P.PpsEvent(5, 0, 0, None, False, False, 0),
    ]
    return frames, expect


def test_roundtrip_every_type_and_layout():
    frames, expect = _sample_frames()
    d = P.BridgeDecoder()
    assert d.feed(b"".join(frames)) == expect
    assert d.counters["frames"] == 6 and d.counters["bad_crc"] == 0 and d.counters["seq_gaps"] == 0
    # the documented layout, byte by byte, for the SCS frame
    scs = frames[1]
    assert scs[:2] == b"\xA5\x5A" and scs[2] == P.T_SCS and scs[3] == 1
    assert struct.unpack_from("<H", scs, 4)[0] == 12 and len(scs) == 6 + 12 + 2
    assert struct.unpack_from("<H", scs, 18)[0] == P.crc16(scs[2:18])
    # magnetometer data bytes are the register order X, Z, Y big-endian
    mag = frames[3]
    assert mag[14:20] == struct.pack(">hhh", -4096, -2048, 2047)


def test_split_feeds_give_the_same_events():
    frames, expect = _sample_frames()
    data = b"".join(frames)
    for cut in range(len(data)):
        d = P.BridgeDecoder()
        assert d.feed(data[:cut]) + d.feed(data[cut:]) == expect
        assert d.counters["skipped_bytes"] == 0


def test_garbage_bad_crc_and_lost_frames_are_counted():
    frames, expect = _sample_frames()
    bad = bytearray(frames[2])
    bad[20] ^= 0x10
    d = P.BridgeDecoder()
    out = d.feed(b"\x00\xA5garbage" + frames[0] + bytes(bad) + frames[1][:9] + frames[3] + frames[4])
    assert out == [expect[0], expect[3], expect[4]]
    assert d.counters["bad_crc"] >= 1 and d.counters["skipped_bytes"] > 0
    assert d.counters["seq_gaps"] == 1 and d.counters["frames_lost"] == 2


def _stream(n, seed):
    rng = random.Random(seed)
    e = P.BridgeEncoder()
    frames, events = [], []
    for i in range(n):
        t = rng.randrange(2**63)
        kind = rng.randrange(5)
        if kind == 0:
            frames.append(e.scs(t, i))
            events.append(P.ScsEvent(t, i))
        elif kind == 1:
            frames.append(e.pps(t, 2000, i, 18, True, True, i))
            events.append(P.PpsEvent(t, 2000, i, 18, True, True, i))
        elif kind == 2:
            frames.append(e.mag(t, i, -i, 3, 1, 1))
            events.append(P.MagRawEvent(t, i, -i, 3, 1, 1))
        else:
            v = (i, -i, 2 * i)
            frames.append(e.imu(t, i, 0, -i, v, v, v, v))
            events.append(P.ImuRawEvent(t, i, 0, -i, v, v, v, v))
    return frames, events


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=3000))
def test_fuzz_random_bytes_never_raise(data):
    d = P.BridgeDecoder()
    out = d.feed(data)
    assert isinstance(out, list)
    assert d.counters["frames"] == len(out)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.lists(st.tuples(st.integers(0, 10**9), st.sampled_from(["flip", "cut", "crc", "junk"])),
                                       max_size=8), st.integers(1, 500))
def test_fuzz_damaged_stream_resyncs_and_keeps_good_frames(seed, damage, chunk):
    frames, events = _stream(40, seed)
    rng = random.Random(seed)
    damaged = set()
    for pos, how in damage:
        i = pos % len(frames)
        f = bytearray(frames[i])
        if how == "flip" and f:
            j = pos % len(f)
            f[j] ^= 1 << (pos % 8)
        elif how == "cut" and f:
            f = f[: pos % len(f)]
        elif how == "crc" and f:
            f[-1] ^= 0x5A
        else:
            f = bytearray(rng.randbytes(pos % 50)) + f
        frames[i] = bytes(f)
        damaged.add(i)
    data = b"".join(frames)
    d = P.BridgeDecoder()
    out = []
    for k in range(0, len(data), chunk):
        out += d.feed(data[k:k + chunk])
    out += d.feed(bytes(80))     # the live stream goes on: a truncated last frame gets resolved
    intact = [events[i] for i in range(len(events)) if i not in damaged]
    # every intact frame is recovered, in order; nothing is invented (a CRC-16 collision would be 2^-16)
    it = iter(out)
    assert all(any(ev == o for o in it) for ev in intact)
    assert set(out) <= set(events)
    # a frame lost between two decoded ones is always seen (bad CRC/length, skipped bytes or a seq gap)
    got = [i for i, ev in enumerate(events) if ev in out]
    lost_inside = [i for i in damaged if events[i] not in out and got and got[0] < i < got[-1]]
    if lost_inside:
        c = d.counters
        assert c["seq_gaps"] > 0 and c["frames_lost"] >= 1
