"""SCIP 2.0 codec against the derived golden vectors (shared/data/captures/hokuyo) and fuzzing."""
import ast
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st, HealthCheck

from mls_driver.hokuyo import scip

VECTORS = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "captures" / "hokuyo" / \
    "derived_scip_vectors.txt"


@pytest.fixture(scope="module")
def vectors() -> str:
    if not VECTORS.exists():
        pytest.skip(f"golden vectors not found at {VECTORS}")
    return VECTORS.read_text()


def _bytes_after(text: str, label: str) -> bytes:
    m = re.search(re.escape(label) + r".*?(b'[^']*')", text)
    assert m, label
    return ast.literal_eval(m.group(1))


def test_spec_value_examples(vectors):
    m = re.search(r"enc2\(1234\)=(b'\w+') enc3\(5432\)=(b'\w+') enc4\(16000000\)=(b'[^']+')", vectors)
    e2, e3, e4 = (ast.literal_eval(g) for g in m.groups())
    assert scip.encode(1234, 2) == e2 and scip.decode(e2) == 1234
    assert scip.encode(5432, 3) == e3 and scip.decode(e3) == 5432
    assert scip.encode(16000000, 4) == e4 and scip.decode(e4) == 16000000


def test_status_lines(vectors):
    for code, line in re.findall(r"status (\w\w) -> line (b'[^']+')", vectors):
        assert scip.status_line(code) == ast.literal_eval(line)
        assert scip.split_response(b"XX\n" + ast.literal_eval(line) + b"\n").status == code


def test_pp_reply_parses_to_utm_values(vectors):
    raw = _bytes_after(vectors, "PP response")
    r = scip.parse_response(raw, b"PP")
    pp = scip.parse_kv(r)
    assert pp == {"MODL": "UTM-30LX-EW", "DMIN": "23", "DMAX": "60000", "ARES": "1440", "AMIN": "0",
                  "AMAX": "1080", "AFRT": "540", "SCAN": "2400"}


def test_tm1_and_md_scan_vectors(vectors):
    tm1 = scip.parse_response(_bytes_after(vectors, "TM1 response"), b"TM1")
    assert scip.decode(tm1.lines[0][:4]) == 0x123456
    md = _bytes_after(vectors, "MD scan (3 steps")
    d = scip.decode_stream_scan(md, b"MD0000000201000", False, 3)
    assert d.timer_ms == 0x123456 and d.ranges_mm.tolist() == [1000, 5432, 60000]
    me = _bytes_after(vectors, "ME scan (3 steps")
    d = scip.decode_stream_scan(me, b"ME0000000201000", True, 3)
    assert d.ranges_mm.tolist() == [1000, 5432, 0] and d.intensities.tolist() == [3000, 120, 0]
    assert scip.decode_stream_scan(_bytes_after(vectors, "MD ack"), b"MD0000000201000", False, 3) is None


def test_full_scan_line_layout(vectors):
    m = re.search(r"MD 0..1080 full scan: (\d+) data chars -> (\d+) data lines, last line payload (\d+)", vectors)
    chars, lines, last = map(int, m.groups())
    block = scip.data_block(scip.encode_array(np.arange(1081) * 50, 3))
    ls = block.split(b"\n")[:-1]
    assert sum(len(x) - 1 for x in ls) == chars and len(ls) == lines and len(ls[-1]) - 1 == last
    m = re.search(r"ME 0..1080 full scan: (\d+) data chars -> (\d+) data lines, last line payload (\d+)", vectors)
    chars, lines, last = map(int, m.groups())
    ls = scip.data_block(scip.encode_array(np.arange(2162), 3)).split(b"\n")[:-1]
    assert len(ls) == lines and len(ls[-1]) - 1 == last


def test_values_straddling_lines_roundtrip():
    rng = np.random.default_rng(3)
    vals = rng.integers(0, 1 << 18, 1081)
    payload = scip.encode_array(vals, 3)
    lines = scip.data_block(payload).split(b"\n")[:-1]
    # 64 is not a multiple of 3: value 21 spans line 1 and 2
    assert len(lines[0]) == 65 and 64 % 3 != 0
    assert np.array_equal(scip.decode_array(scip.join_data_lines(lines), 3), vals)
    # the scalar decoder agrees with the vectorised one on the straddling value
    assert scip.decode(payload[63:66]) == vals[21]


def test_checksum_error_detected():
    lines = scip.data_block(scip.encode_array(np.full(100, 1234), 3)).split(b"\n")[:-1]
    bad = bytearray(lines[2])
    bad[5] ^= 0x01
    lines[2] = bytes(bad)
    with pytest.raises(scip.ScipError) as e:
        scip.join_data_lines(lines)
    assert e.value.kind == "checksum"


def test_status_semantics():
    assert scip.status_ok("BM", "02") and scip.status_ok("TM", "02") and scip.status_ok("MD", "99")
    assert not scip.status_ok("MD", "02") and not scip.status_ok("QT", "01") and not scip.status_ok("BM", "01")
    with pytest.raises(scip.ScipError) as e:
        scip.parse_response(b"MD0000108001000\n04T\n", b"MD0000108001000")
    assert e.value.kind == "status" and e.value.status == "04"
    with pytest.raises(scip.ScipError) as e:
        scip.decode_stream_scan(b"MD0000108001000\n0Mm\n", b"MD0000108001000", False, 1081)
    assert e.value.kind == "unstable"
    with pytest.raises(scip.ScipError) as e:
        scip.parse_response(b"VV\n00P\n", b"PP")
    assert e.value.kind == "echo"


def test_timer_unwrap_across_24_bit_wrap():
    u = scip.TimerUnwrapper()
    seq = [(0xFFFFFF - 50 + 25 * i) & 0xFFFFFF for i in range(6)]
    out = [u(v) for v in seq]
    assert np.all(np.diff(out) == 25) and u.wraps == 1
    assert out[-1] == 0xFFFFFF - 50 + 125


def test_splitter_handles_arbitrary_chunking_and_crlf():
    raw = b"VV\n00P\nVEND:x;" + bytes([scip.checksum(b"VEND:x")]) + b"\n\n" + b"QT\r\n00P\r\n\r\n"
    for cut in range(1, len(raw)):
        sp = scip.ResponseSplitter()
        got = sp.feed(raw[:cut]) + sp.feed(raw[cut:])
        assert [scip.split_response(g).echo for g in got] == [b"VV", b"QT"]


def _scan_bytes(vals, ts=123456):
    payload = scip.encode_array(vals, 3)
    return (b"MD0000108001000\n99b\n" + scip.with_sum(scip.encode(ts, 4)) + b"\n" + scip.data_block(payload) + b"\n")


VALS = np.random.default_rng(5).integers(0, 60001, 1081)
GOOD = _scan_bytes(VALS)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=4000))
def test_fuzz_random_bytes_never_raise_other_errors(data):
    sp = scip.ResponseSplitter()
    for r in sp.feed(data):
        for parse in (lambda: scip.decode_stream_scan(r, b"MD0000108001000", False, 1081),
                      lambda: scip.parse_kv(scip.split_response(r)),
                      lambda: scip.parse_response(r, b"PP")):
            try:
                parse()
            except scip.ScipError:
                pass


@settings(max_examples=300, deadline=None)
@given(st.integers(0, len(GOOD) - 1), st.integers(0, 7), st.integers(0, len(GOOD)))
def test_fuzz_bit_flip_or_truncation_is_detected_or_harmless(pos, bit, cut):
    for mutated in (GOOD[:pos] + bytes([GOOD[pos] ^ (1 << bit)]) + GOOD[pos + 1:], GOOD[:cut] + b"\n\n"):
        sp = scip.ResponseSplitter()
        for r in sp.feed(mutated):
            try:
                d = scip.decode_stream_scan(r, b"MD0000108001000", False, 1081)
            except scip.ScipError:
                continue
            if d is not None:   # accepted: then it must be the true data (flip in a non-data byte)
                assert np.array_equal(d.ranges_mm, VALS)
    # and the stream resynchronises: a good scan after garbage decodes
    sp = scip.ResponseSplitter()
    rs = sp.feed(GOOD[:cut] + b"\n\n" + GOOD)
    assert np.array_equal(scip.decode_stream_scan(rs[-1], b"MD0000108001000", False, 1081).ranges_mm, VALS)


def test_kv_lines_whose_sum_or_value_is_a_semicolon():
    # II TIME values are SCIP characters (';' included), and a sum can be ';' too
    value = next(v for v in (f"{i:04d}" for i in range(10000)) if scip.kv_line("TIME", v)[-1:] == b";")
    lines = [scip.kv_line("TIME", value), scip.kv_line("TIME", "0;0;")]
    for ln in lines:
        assert scip.parse_kv(scip.Response(b"II", "00", [ln]))["TIME"] in (value, "0;0;")
