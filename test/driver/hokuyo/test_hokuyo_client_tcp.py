"""The Hokuyo client against the emulator over real TCP (loopback): start-up, MD/ME, faults, reconnect."""
import math
import time

import numpy as np
import pytest

from mls_driver.hokuyo import scip
from mls_driver.hokuyo.client import DeviceGone, HokuyoClient, HokuyoParams
from mls_driver.hokuyo.stamping import ranges_to_m
from mls_sim.emulators.hokuyo import HokuyoEmulator, RotationTiming, synthetic_room


@pytest.fixture
def emu():
    e = HokuyoEmulator("127.0.0.1", 0, RotationTiming(drift_ppm=40.0, boot_ns=time.time_ns())).start()
    yield e
    e.stop()


def _client(emu, **kw):
    return HokuyoClient(HokuyoParams(ip_address="127.0.0.1", ip_port=emu.port, read_timeout_s=0.5, **kw))


def _rotation_of(emu, raw):
    """The rotation the emulator sent, found from the scan's own 24-bit timer."""
    for k, timer in reversed(emu.sent):
        if timer == raw.timer_raw_ms:
            return k
    raise AssertionError("scan not among the emulator's rotations")


def test_startup_and_md_streaming(emu):
    c = _client(emu)
    info = c.start()
    assert info.pp["MODL"] == "UTM-30LX-EW" and info.pp["ARES"] == "1440"
    assert info.vv["PROT"] == "SCIP 2.2" and info.ii["STAT"].startswith("Stable")
    assert (c.first_step, c.last_step) == (0, 1080)
    scans = [c.read_scan() for _ in range(8)]
    c.stop()
    for raw in scans:
        truth_mm, _ = synthetic_room(_rotation_of(emu, raw))
        assert np.array_equal(raw.ranges_mm, truth_mm)
        assert raw.intensities is None
    d = np.diff([s.timer_ms for s in scans])
    assert np.all((d >= 24) & (d <= 26))              # 25 ms rotations on the sensor's timer
    assert emu.device.stream is None and not emu.device.laser_on    # QT/RS reached the sensor


def test_me_streaming_with_angles_and_cluster(emu):
    c = _client(emu, publish_intensity=True, angle_min=-math.pi / 2, angle_max=math.pi / 2 - 2 * math.pi / 1440, cluster=3)
    c.start()
    assert (c.first_step, c.last_step) == (180, 899)
    raw = c.read_scan()
    c.stop()
    r, i = synthetic_room(_rotation_of(emu, raw))
    g = r[180:900].reshape(-1, 3)
    gi = i[180:900].reshape(-1, 3)
    valid = np.where(g >= 23, g, 1 << 30)
    j = valid.argmin(1)
    expect = np.where(valid.min(1) == 1 << 30, g.min(1), g[np.arange(len(g)), j])
    assert np.array_equal(raw.ranges_mm, expect)
    assert np.array_equal(raw.intensities, gi[np.arange(len(g)), j])


def test_faults_are_counted_and_skipped(emu):
    c = _client(emu)
    c.start()
    c.read_scan()
    emu.inject("bad_checksum")
    emu.inject("status_0m")
    emu.inject("truncated")
    good = [c.read_scan() for _ in range(4)]
    c.stop()
    assert c.counters["checksum_errors"] == 1 and c.counters["status_0m"] == 1 and c.counters["truncated"] == 1
    for raw in good:
        assert np.array_equal(raw.ranges_mm, synthetic_room(_rotation_of(emu, raw))[0])


def test_dropped_connection_and_reconnect(emu):
    c = _client(emu, backoff_initial_s=0.05)
    c.start()
    c.read_scan()
    emu.inject("drop")
    with pytest.raises(DeviceGone):
        for _ in range(10):
            c.read_scan()
    c.reconnect(max_attempts=5)
    raw = c.read_scan()
    assert raw.session == 2 and c.counters["reconnects"] == 1 and c.counters["link_drops"] >= 1
    assert np.array_equal(raw.ranges_mm, synthetic_room(_rotation_of(emu, raw))[0])
    # the iterator form keeps going across a drop by itself
    emu.inject("drop")
    it = c.scans()
    got = [next(it) for _ in range(5)]
    assert got[-1].session == 3 and emu.connections == 3
    c.stop()


def test_unreachable_sensor_raises_device_gone():
    e = HokuyoEmulator("127.0.0.1", 0).start()
    port = e.port
    e.stop()
    c = HokuyoClient(HokuyoParams(ip_address="127.0.0.1", ip_port=port, connect_timeout_s=0.3,
                                  backoff_initial_s=0.01))
    with pytest.raises(DeviceGone, match=f"127.0.0.1:{port}"):
        c.reconnect(max_attempts=2)
    assert c.counters["connect_failures"] == 2


def test_emulator_commands_framing(emu):
    c = _client(emu)
    c.connect()
    assert c.command(b"BM").status == "00" and c.command(b"BM").status == "02"
    r = c.command(b"GD0000108001")
    d = scip.decode_scan(r, False, 1081)
    assert d.ranges_mm.size == 1081
    assert c.command(b"TM0").status == "00"
    t0, ms, t1 = None, scip.decode(c.command(b"TM1").lines[0][:4]), None
    assert 0 <= ms < 1 << 24
    assert c.command(b"TM2").status == "00"
    assert c.command(b"RB").status == "01"
    with pytest.raises(Exception):
        c.command(b"XX")           # undefined command: error status 0E
    assert c.command(b"QT").status == "00"
    with pytest.raises(Exception):
        c.command(b"GD0000108001")     # laser off: status 10
    c.close()


def test_ranges_below_dmin_are_nan():
    r = ranges_to_m(np.array([0, 1, 22, 23, 1000, 60000]))
    assert np.isnan(r[:3]).all() and np.allclose(r[3:], [0.023, 1.0, 60.0])


def test_ge_single_scan_and_rb_twice_reboots(emu):
    c = _client(emu)
    c.connect()
    c.command(b"BM")
    d = scip.decode_scan(c.command(b"GE0000108001"), True, 1081)
    k = emu.timing.rotation_at(time.time_ns()) - 1
    r, i = synthetic_room(k)
    assert d.ranges_mm.size == 1081 and d.intensities.size == 1081
    assert np.array_equal(d.intensities, i) or np.array_equal(d.intensities, synthetic_room(k - 1)[1])
    assert c.command(b"RB").status == "01"
    assert c.command(b"RB").status == "00"          # second RB within 1 s: reboot, link drops
    with pytest.raises(DeviceGone):
        c.command(b"VV", timeout_s=1.0)
    c.reconnect(max_attempts=5)                      # the sensor is back after its reboot
    assert c.info.pp["MODL"] == "UTM-30LX-EW"
    c.stop()


def test_client_survives_a_hostile_stream():
    """A fake sensor that interleaves garbage, stale echoes and bad sums with good scans over TCP."""
    import socket as so
    import threading

    vals = np.arange(1081) * 7 % 60000
    payload = scip.data_block(scip.encode_array(vals, 3))
    cmd = scip.md_command(0, 1080)
    good = cmd + b"\n99b\n" + scip.with_sum(scip.encode(1000, 4)) + b"\n" + payload + b"\n"
    rng = np.random.default_rng(0)
    junk = [bytes(rng.integers(0, 256, 300, dtype=np.uint8)) + b"\n\n",
            b"GD0000108001\n00P\n\n",                               # stale echo
            good.replace(b"99b", b"99c"),                           # bad status sum
            good[:200] + b"\n\n",                                   # truncated
            b"\xff\xfe\n\n\n"]
    srv = so.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]

    def fake():
        conn, _ = srv.accept()
        f = conn.makefile("rb")
        while True:
            line = f.readline().rstrip(b"\n")
            if not line:
                break
            if line.startswith(b"MD"):
                conn.sendall(line + b"\n00P\n\n")
                for i in range(6):
                    conn.sendall(junk[i % len(junk)] + good.replace(scip.with_sum(scip.encode(1000, 4)),
                                                                    scip.with_sum(scip.encode(1000 + 25 * i, 4))))
                conn.close()
                return
            pp = b"".join(scip.kv_line(k, v) + b"\n" for k, v in (("DMIN", "23"), ("AMIN", "0"), ("AMAX", "1080")))
            body = pp if line == b"PP" else b""
            conn.sendall(line + b"\n00P\n" + body + b"\n")
    th = threading.Thread(target=fake, daemon=True)
    th.start()
    c = HokuyoClient(HokuyoParams(ip_address="127.0.0.1", ip_port=port, read_timeout_s=1.0))
    c.start()
    got = []
    with pytest.raises(DeviceGone):
        while True:
            got.append(c.read_scan())
    srv.close()
    assert len(got) == 6 and all(np.array_equal(g.ranges_mm, vals) for g in got)
    assert [g.timer_ms for g in got] == [1000 + 25 * i for i in range(6)]
    bad = sum(c.counters[k] for k in ("format_errors", "echo_mismatch", "checksum_errors", "truncated"))
    assert bad >= 5
