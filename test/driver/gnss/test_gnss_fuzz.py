"""Hypothesis fuzzing of the framer and decoders: random bytes, truncation, bit flips, bad checksums
and garbage are counted and dropped, the stream resynchronises, nothing raises."""
from __future__ import annotations

import random

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mls_driver.gnss import GnssDecoder, GnssFramer
from mls_driver.gnss.checksums import novatel_crc32, ubx_fletcher
from mls_sim.emulators.gnss import SimSolution, encode

NS = 1_000_000_000
FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _frames(seed: int, n: int = 6) -> list[bytes]:
    """A mixed stream of real frames: NMEA, NovAtel ASCII + binary, UBX, for n epochs."""
    rng = random.Random(seed)
    out = []
    for k in range(n):
        s = SimSolution(1_700_000_000 * NS + k * 100_000_000, rng.uniform(-80, 80), rng.uniform(-170, 170),
                        rng.uniform(0, 900), baseline_enu_m=(rng.uniform(-1, 1), 1.0, rng.uniform(-0.1, 0.1)))
        out += encode(s, "all", novatel_binary=bool(k % 2))
    return out


def _decode_all(chunks) -> tuple[list, GnssDecoder]:
    """Decode, then check the accounting invariants: every byte is in a frame or counted as
    garbage, and every verified frame is decoded, unknown or a counted decode error."""
    dec = GnssDecoder(reference_ns=1_700_000_000 * NS)
    framer = GnssFramer()
    out, framed = [], 0
    for c in chunks:
        out += dec.feed(c)
        framed += sum(len(f.data) for f in framer.feed(c))
    out += dec.flush()
    framed += sum(len(f.data) for f in framer.flush())
    c = dec.counters
    assert framed + c.garbage_bytes == c.bytes_in == sum(len(x) for x in chunks)
    assert c.decoded + c.unknown + c.decode_errors == c.frames == framer.counters.frames
    return out, dec


def _split(data: bytes, cuts: list[int]) -> list[bytes]:
    pts = sorted({c % (len(data) + 1) for c in cuts})
    return [data[a:b] for a, b in zip([0] + pts, pts + [len(data)])]


def _frame_set(data: bytes) -> list[bytes]:
    fr = GnssFramer()
    return [f.data for f in fr.feed(data) + fr.flush()]


@FUZZ
@given(st.binary(max_size=4096), st.lists(st.integers(0, 5000), max_size=8))
def test_random_bytes_never_raise(data, cuts):
    sols, dec = _decode_all(_split(data, cuts))
    assert dec.counters.frames <= len(data) // 6 + 1
    assert set(dec.diagnostics()) >= {"checksum_errors", "truncated", "malformed", "garbage_bytes", "decode_errors"}


@FUZZ
@given(st.lists(st.sampled_from([b"$", b"#", b"\xb5\x62", b"\xaa\x44\x12", b"*", b"\r\n", b",", b"GPGGA",
                                 b"\x00", b"\xff\xff", b"12", b"*7F", b";", b"\x1c\x00"]), max_size=300),
       st.lists(st.integers(0, 5000), max_size=8))
def test_sync_soup_never_raises(tokens, cuts):
    """Streams made of sync patterns and delimiters: the framer's hard cases."""
    data = b"".join(tokens)
    _decode_all(_split(data, cuts))


@FUZZ
@given(st.integers(0, 10_000), st.lists(st.integers(0, 100_000), max_size=10))
def test_chunking_does_not_change_the_result(seed, cuts):
    data = b"".join(_frames(seed))
    whole, d1 = _decode_all([data])
    pieces, d2 = _decode_all(_split(data, cuts))
    assert whole == pieces and d1.counters == d2.counters
    assert d1.counters.dropped == 0 and d1.counters.frames == len(_frames(seed))


@FUZZ
@given(st.integers(0, 10_000), st.data())
def test_garbage_between_frames_is_counted_and_skipped(seed, data):
    frames = _frames(seed)
    junk = [data.draw(st.binary(max_size=40)) for _ in frames]
    stream = b"".join(j + f for j, f in zip(junk, frames))
    _, dec = _decode_all([stream])
    got = _frame_set(stream)
    # every real frame survives the garbage in front of it, in order
    it = iter(got)
    assert all(any(g == f for g in it) for f in frames)
    extra = sum(len(g) for g in got) - sum(len(f) for f in frames)   # junk that happens to frame
    assert dec.counters.garbage_bytes == sum(len(j) for j in junk) - extra


@FUZZ
@given(st.integers(0, 10_000), st.data())
def test_one_damaged_frame_drops_only_itself(seed, data):
    """Truncate, bit-flip or break the checksum of frame k: it is dropped and counted; all others decode."""
    frames = _frames(seed)
    k = data.draw(st.integers(0, len(frames) - 1))
    f = bytearray(frames[k])
    how = data.draw(st.sampled_from(["truncate", "flip", "checksum"]))
    if how == "truncate":
        f = f[:data.draw(st.integers(1, len(f) - 1))]
    elif how == "flip":
        i = data.draw(st.integers(0, len(f) - 1))
        f[i] ^= 1 << data.draw(st.integers(0, 7))
        # hex digits of an ASCII checksum are case-insensitive: 'A' <-> 'a' is no damage
        assume(not (f[:1] in (b"$", b"#") and i > f.rfind(b"*") and bytes(f).lower() == frames[k].lower()))
    else:
        if f[:1] in (b"$", b"#"):
            star = f.rfind(b"*")
            f[star + 1] = ord("0") if f[star + 1] != ord("0") else ord("1")   # a different hex value
        else:
            f[-1] ^= 0xFF
    damaged = frames[:k] + [bytes(f)] + frames[k + 1:]
    stream = b"".join(damaged)
    got = _frame_set(stream)
    others = frames[:k] + frames[k + 1:]
    it = iter(got)
    assert all(any(g == o for g in it) for o in others), how       # resynchronised, in order
    assert frames[k] not in got and bytes(f) not in got              # the damaged one is gone
    assert len(got) == len(others)
    sols, dec = _decode_all([stream])
    c = dec.counters
    assert c.garbage_bytes == len(f)                                  # all of it counted as garbage
    if how != "flip" and len(f) >= 3:                                 # and as a dropped frame
        assert c.dropped >= 1


@FUZZ
@given(st.sampled_from(["GGA", "GNS", "GST", "RMC", "ZDA", "HDT"]),
       st.lists(st.text(alphabet="0123456789.-NSEWAV+eE", max_size=14), max_size=20))
def test_checksum_valid_nmea_with_nonsense_fields(kind, fields):
    lines = []
    for talker in ("GN", "BD"):
        body = (talker + kind + "," + ",".join(fields)).encode()
        x = 0
        for b in body:
            x ^= b
        lines.append(b"$" + body + b"*%02X\r\n" % x)
    sols, dec = _decode_all(lines)
    assert dec.counters.nmea == 2 and dec.counters.unknown == 0


@FUZZ
@given(st.sampled_from([(1, 7), (1, 0x3C), (1, 0x20), (1, 0x26), (1, 0x35), (5, 1)]), st.binary(max_size=120))
def test_checksum_valid_ubx_with_random_payload(key, payload):
    body = bytes(key) + len(payload).to_bytes(2, "little") + payload
    frame = b"\xb5\x62" + body + bytes(ubx_fletcher(body))
    sols, dec = _decode_all([frame])
    c = dec.counters
    assert c.ubx == 1 and c.dropped == 0
    assert c.unknown == (key not in ((1, 7), (1, 0x3C), (1, 0x20), (1, 0x26)))
    assert c.positions + c.baselines == len(sols) <= 1


@FUZZ
@given(st.sampled_from([42, 1335, 99]), st.binary(min_size=0, max_size=100), st.integers(0, 2 ** 16 - 1))
def test_crc_valid_novatel_binary_with_random_payload(msg_id, payload, week):
    import struct
    hdr = struct.pack("<3sBHbBHHBBHIIHH", b"\xaa\x44\x12", 28, msg_id, 0, 32, len(payload), 0, 0, 180,
                      week, 0, 0, 0, 0)
    frame = hdr + payload + struct.pack("<I", novatel_crc32(hdr + payload))
    sols, dec = _decode_all([frame])
    assert dec.counters.novatel_binary == 1 and dec.counters.unknown == (msg_id == 99)
    assert len(sols) <= 1


@FUZZ
@given(st.sampled_from(["BESTPOSA", "HEADING2A", "BESTVELA"]),
       st.lists(st.text(alphabet="0123456789.-,;\"ABCDEFINSOL_", max_size=12), max_size=25))
def test_crc_valid_novatel_ascii_with_nonsense_fields(name, fields):
    body = (name + "," + ",".join(fields)).encode()
    line = b"#" + body + b"*%08x\r\n" % novatel_crc32(body)
    sols, dec = _decode_all([line])
    assert dec.counters.novatel_ascii == 1 and len(sols) <= 1
