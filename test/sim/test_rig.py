"""The bag-driven rig (mls_sim.emulators.rig): one simulated bag played by all three emulators in
real time, read back by the DRIVER CORES (no ROS) over the real links (TCP, ptys).

Truth is the bag itself: the decoded stamps must match its header stamps (scans 50 µs, IMU 20 µs,
GNSS epochs exact) and the values its values to the wire formats' resolution, through a
non-identity IMU and magnetometer mounting, a 20 ppm bridge oscillator, and a driver that drops
and re-opens every link half-way.
"""
from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from mls import contract
from mls.bags import open_bag
from mls.config import parse_system

NS = 1_000_000_000
IMU_MOUNT = [180.0, 0.0, 90.0]          # sensor axes upside down and turned: the rig must undo it
MAG_MOUNT = [0.0, 0.0, -90.0]


@pytest.fixture(scope="module")
def tiny_bag(tmp_path_factory):
    from mls_sim.simulate import simulate

    d = tmp_path_factory.mktemp("rig")
    out = d / "bag"
    simulate(Path(__file__).resolve().parents[2] / "config/scenarios/tiny.yaml", out, truth_points=False,
             progress=False)
    with open_bag(out) as bag:
        doc = yaml.safe_load(bag.custom_data[contract.META_SYSTEM])
    doc["imu"]["mounting_rpy_deg"] = IMU_MOUNT
    doc["magnetometer"]["mounting_rpy_deg"] = MAG_MOUNT
    system = d / "system.yaml"
    system.write_text(yaml.safe_dump(doc))
    return out, system


def _bag_truth(path):
    t = {"scan": [], "ranges": [], "imu": [], "imu_v": [], "mag": [], "mag_v": [], "fix": {}, "base": {}}
    with open_bag(path) as bag:
        for topic, _rx, m in bag.messages():
            st = m.header.stamp.sec * NS + m.header.stamp.nanosec if hasattr(m, "header") else None
            if topic == "/scan":
                t["scan"].append(st)
                t["ranges"].append(np.asarray(m.ranges, float))
            elif topic == "/imu/data_raw":
                w, a = m.angular_velocity, m.linear_acceleration
                t["imu"].append(st)
                t["imu_v"].append((w.x, w.y, w.z, a.x, a.y, a.z))
            elif topic == "/imu/mag":
                f = m.magnetic_field
                t["mag"].append(st)
                t["mag_v"].append((f.x, f.y, f.z))
            elif topic == "/gnss/fix":
                t["fix"][st] = (m.latitude, m.longitude, m.altitude)
            elif topic == "/gnss/baseline":
                p = m.pose.pose.position
                t["base"][st] = (p.x, p.y, p.z)
    for k in ("scan", "imu", "mag"):
        t[k] = np.asarray(t[k], np.int64)
    t["ranges"] = np.asarray(t["ranges"])
    t["imu_v"] = np.asarray(t["imu_v"])
    t["mag_v"] = np.asarray(t["mag_v"])
    return t


def _nearest(sorted_t: np.ndarray, t: np.ndarray) -> np.ndarray:
    j = np.clip(np.searchsorted(sorted_t, t), 1, len(sorted_t) - 1)
    return np.where(np.abs(sorted_t[j] - t) < np.abs(sorted_t[j - 1] - t), j, j - 1)


class _Readers:
    """The three driver cores, each in its own thread, as the nodes would run them."""

    def __init__(self, cfg, bridge_port: str, hokuyo_addr: str, gnss_port: str, reconnect_after_s: float):
        from mls_driver.bridge.pipeline import BridgeLink, BridgeProcessor
        from mls_driver.gnss import GnssDecoder, GnssDecoderConfig
        from mls_driver.gnss.serial_reader import GnssReader, SerialLink
        from mls_driver.hokuyo.client import HokuyoClient, HokuyoParams
        from mls_driver.hokuyo.stamping import ScanStamper

        host, port = hokuyo_addr.rsplit(":", 1)
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.errors: list[str] = []
        self.reconnect_at = time.monotonic() + reconnect_after_s
        self.bridge = BridgeProcessor.from_config(cfg)
        self.blink = BridgeLink(bridge_port)
        self.stamper = ScanStamper.from_config(cfg)
        self.client = HokuyoClient(HokuyoParams(ip_address=host, ip_port=int(port), read_timeout_s=2.0))
        self.gnss = GnssReader(SerialLink(gnss_port, timeout_s=0.05),
                               GnssDecoder(GnssDecoderConfig.from_system(cfg)))
        self.imu, self.mag, self.scs, self.scans, self.sols = [], [], [], [], []
        self.bridge_upto = 0
        self.reconnected = {"bridge": 0, "hokuyo": 0, "gnss": 0}
        self.threads = [threading.Thread(target=self._guard, args=(f,), daemon=True)
                        for f in (self._bridge, self._hokuyo, self._gnss)]

    def start(self):
        for t in self.threads:
            t.start()
        return self

    def join(self):
        self.stop.set()
        for t in self.threads:
            t.join(timeout=5)

    def _guard(self, fn):
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - reported by the test (unless the rig had just ended)
            self.errors.append((time.monotonic(), f"{fn.__name__}: {exc!r}"))

    def _due(self, name: str) -> bool:
        return not self.reconnected[name] and time.monotonic() > self.reconnect_at

    def _bridge(self):
        self.blink.open()
        while not self.stop.is_set():
            if self._due("bridge"):            # the driver lets go of the tty and opens it again
                self.blink.close()
                time.sleep(0.3)
                self.blink.open()
                self.bridge.decoder.reset()
                self.reconnected["bridge"] = 1
            started = time.time_ns()
            data = self.blink.read()
            host = time.time_ns()
            if not data:
                self.bridge_upto = started
                continue
            for out in self.bridge.feed(data, host):
                if out.topic == contract.IMU_RAW.name:
                    self.imu.append((out.stamp_ns, out.sample.dt_s, *out.sample.gyro, *out.sample.accel))
                elif out.topic == contract.IMU_MAG.name:
                    f = out.msg.magnetic_field
                    self.mag.append((out.stamp_ns, f.x, f.y, f.z))
                elif out.topic == contract.TIME_SCS.name:
                    t = out.msg.time_ref.sec * NS + out.msg.time_ref.nanosec
                    with self.lock:
                        self.stamper.add_scs(t, out.event.rotation, host)
                    self.scs.append(t)
            self.bridge_upto = started          # every bridge byte written before `started` is in
        self.blink.close()

    def _hokuyo(self):
        self.client.start()
        while not self.stop.is_set():
            if self._due("hokuyo"):            # TCP client goes away and comes back
                self.client.stop()
                time.sleep(0.3)
                self.client.reconnect(max_attempts=5)
                self.reconnected["hokuyo"] = 1
            try:
                raw = self.client.read_scan()
            except Exception:  # noqa: BLE001 - the rig ended
                if self.stop.is_set():
                    break
                raise
            # a node graph delivers an SCS edge before the scan that follows it by 20 ms; threads
            # of one test process under load may not: wait (<= 0.2 s) until the bridge reader has
            # taken every byte written before this scan arrived
            t_wait = time.monotonic() + 0.2
            while self.bridge_upto < raw.host_rx_ns and time.monotonic() < t_wait:
                time.sleep(0.0005)
            with self.lock:
                stamp, mode = self.stamper.stamp(raw)
            self.scans.append((stamp, mode, raw.session, raw.ranges_mm.copy()))
        self.client.close()

    def _gnss(self):
        self.gnss.link.open()
        while not self.stop.is_set():
            if self._due("gnss"):
                self.gnss.link.close()
                time.sleep(0.3)
                self.gnss.link.open()
                self.reconnected["gnss"] = 1
            _, sols = self.gnss.poll()
            self.sols.extend(sols)
        self.gnss.link.close()


@pytest.mark.slow
def test_rig_plays_the_bag_through_the_driver_cores(tiny_bag, tmp_path):
    bag, system = tiny_bag
    cfg = parse_system(system.read_text(), str(system))
    cmd = [sys.executable, "-m", "mls", "emulate", "rig", "--bag", str(bag), "--system", str(system),
           "--hokuyo-port", "0", "--gnss-format", "all", "--bridge-link", str(tmp_path / "bridge0"),
           "--gnss-link", str(tmp_path / "gnss0")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[2])
    ready = {}
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line, f"rig ended early: {proc.stderr.read()}"
            if line.startswith("READY"):
                parts = line.split()
                ready[parts[1]] = parts[2:]
            if line.startswith("RIG RUNNING"):
                break
        assert set(ready) == {"bridge", "hokuyo", "gnss"}
        assert (tmp_path / "bridge0").resolve() == Path(ready["bridge"][0]).resolve()
        assert f"link={tmp_path / 'gnss0'}" in ready["gnss"]
        readers = _Readers(cfg, str(tmp_path / "bridge0"), ready["hokuyo"][0], str(tmp_path / "gnss0"),
                           reconnect_after_s=5.0).start()
        out, err = proc.communicate(timeout=40)
        t_rig_end = time.monotonic()
        readers.join()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    errors = [e for t, e in readers.errors if t < t_rig_end - 1.0]     # links vanish when the rig ends
    assert not errors, errors
    done = next(ln for ln in out.splitlines() if ln.startswith("RIG DONE"))
    counts = dict(kv.split("=") for kv in done.split()[2:])
    assert all(readers.reconnected.values()), readers.reconnected
    truth = _bag_truth(bag)
    # ---- /scan: each served scan is a bag scan (found by its ranges, to 1 mm), none dropped
    # within a TCP session; stamped from its SCS edge within 50 us once the bridge clock is usable
    key = {tuple(np.round(np.nan_to_num(r, nan=0.0) * 1000).astype(int)): k for k, r in enumerate(truth["ranges"])}
    idx, st, modes, sess = [], [], [], []
    for stamp, mode, session, mm in readers.scans:
        k = key.get(tuple(np.where(mm < 23, 0, mm).astype(int)))
        assert k is not None, "a served scan is not one of the bag's (ranges differ by more than 1 mm)"
        got = np.where(mm < 23, np.nan, mm / 1000.0)
        want = truth["ranges"][k]
        assert np.array_equal(np.isnan(got), ~np.isfinite(want))
        assert np.nanmax(np.abs(got - want)) <= 0.0005 + 1e-6
        idx.append(k), st.append(stamp), modes.append(mode), sess.append(session)
    idx, st, modes, sess = np.array(idx), np.array(st, np.int64), np.array(modes), np.array(sess)
    assert set(sess) == {1, 2}
    for n in (1, 2):
        ks = idx[sess == n]
        assert np.all(np.diff(ks) == 1), (f"session {n}: scans missing or repeated",
                                          ks[:-1][np.diff(ks) != 1], readers.client.counters, done)
    assert idx[sess == 2][-1] == len(truth["scan"]) - 1                 # played to the last scan
    gps = np.isin(modes, ["scs", "scs_extrapolated"])
    err_us = (st[gps] - truth["scan"][idx[gps]]) / 1e3
    bad = np.flatnonzero(gps & (np.abs(st - truth["scan"][idx]) > 50_000))
    assert not np.any(np.abs(err_us) > 50.0), [(int(idx[b]), modes[b], int(sess[b]), int(st[b] - truth["scan"][idx[b]]))
                                               for b in bad[:12]]
    # host-timer stamps only while the bridge clock locks (2 PPS) and while its tty was re-opened
    assert np.sum(~gps) <= 100 and gps.sum() > 280, (np.sum(~gps), gps.sum())
    print(f"\nrig /scan: {len(idx)} scans, {gps.sum()} SCS-stamped, |stamp error| p50/p99/max "
          f"{np.percentile(np.abs(err_us), 50):.2f}/{np.percentile(np.abs(err_us), 99):.2f}/"
          f"{np.max(np.abs(err_us)):.2f} us")

    # ---- IMU: stamps within 20 us, values to the ADIS16488 quantization (in rotated sensor axes)
    from mls_driver.bridge.imu import DANG_DEG_PER_LSB32, DVEL_MS_PER_LSB32

    imu = np.asarray(readers.imu)
    t_imu = imu[:, 0].astype(np.int64)
    j = _nearest(truth["imu"], t_imu)
    err_ns = t_imu - truth["imu"][j]
    assert np.max(np.abs(err_ns)) <= 20_000
    # every bag sample from the clock lock on, once, except one run while the tty was re-opened
    assert len(np.unique(j)) == len(j) and j.max() == len(truth["imu"]) - 1 and j.min() <= 2.5 * 200
    miss = np.setdiff1d(np.arange(j.min(), j.max() + 1), j)
    assert len(miss) <= 0.6 * 200 and (len(miss) == 0 or np.all(np.diff(miss) == 1)), miss
    dt_bag = np.diff(truth["imu"]).mean() * 1e-9
    assert np.max(np.abs(imu[:, 1] / dt_bag - 1)) < 1e-4          # the driver's interval estimate
    # the driver divides the delta words by its own dt: undo that, then the error is quantization only
    scaled = imu[:, 2:8] * (imu[:, 1:2] / dt_bag)
    e = scaled - truth["imu_v"][j]
    # half an LSB of the delta words per axis (the mounting only permutes and flips axes)
    q_gyro = 0.5 * math.radians(DANG_DEG_PER_LSB32) / dt_bag
    q_acc = 0.5 * DVEL_MS_PER_LSB32 / dt_bag
    eg, ea = np.abs(e[:, :3]).max(axis=1), np.abs(e[:, 3:]).max(axis=1)
    assert np.max(eg) <= q_gyro * 1.001 and np.max(ea) <= q_acc * 1.001, (np.max(eg) / q_gyro, np.max(ea) / q_acc)
    assert np.abs(truth["imu_v"][j, :3]).max() > 1000 * q_gyro           # the bag moves: a real check
    raw = np.linalg.norm(imu[:, 2:8] - truth["imu_v"][j], axis=1)
    print(f"rig /imu/data_raw: {len(imu)} samples ({len(miss)} lost while re-opened), |stamp error| "
          f"p50/p99/max {np.percentile(np.abs(err_ns), 50) / 1e3:.3f}/{np.percentile(np.abs(err_ns), 99) / 1e3:.3f}/"
          f"{np.max(np.abs(err_ns)) / 1e3:.3f} us; value error / half LSB: gyro {np.max(eg) / q_gyro:.2f}, "
          f"accel {np.max(ea) / q_acc:.2f}; as published (with the driver's dt) max {raw.max():.2e}")

    # ---- magnetometer: HMC5883L counts at 1090 LSB/G, through the mounting
    mag = np.asarray(readers.mag)
    jm = _nearest(truth["mag"], mag[:, 0].astype(np.int64))
    assert np.max(np.abs(mag[:, 0].astype(np.int64) - truth["mag"][jm])) <= 20_000
    em = np.linalg.norm(mag[:, 1:] - truth["mag_v"][jm], axis=1)
    assert len(np.unique(jm)) == len(jm) > 300
    assert np.max(np.abs(mag[:, 1:] - truth["mag_v"][jm])) <= 0.5 * 1e-4 / 1090 * 1.001
    print(f"rig /imu/mag: {len(mag)} samples, max |error| {np.max(em) * 1e9:.1f} nT (LSB {1e5 / 1090:.1f} nT)")

    # ---- GNSS: every format's epochs exact, positions to the format's resolution, baselines to 1 mm
    res = {"GNGGA": (1e-8 / 60 * 1.01, 1.01e-4), "BESTPOSA": (0.5e-11 * 1.01, 1.01e-4),
           "NAV-PVT": (0.5e-7 * 1.01, 0.5e-3 * 1.01)}
    by_src: dict[str, list] = {}
    for s in readers.sols:
        by_src.setdefault(s.source, []).append(s)
    epochs = np.array(sorted(truth["fix"]), np.int64)
    worst = {}
    for src, (ang, hgt) in res.items():
        sols = by_src.get(src, [])
        got = np.array(sorted(s.t_ns for s in sols), np.int64)
        # every epoch from the first decoded to the bag's last, except while the tty was re-opened
        lost = np.setdiff1d(epochs[epochs >= got[0]], got)
        assert len(lost) <= 6 and got[-1] == epochs[-1] and got[0] <= epochs[0] + 2 * NS, (src, lost)
        worst[src] = [0.0, 0.0]
        for s in sols:
            assert s.t_ns in truth["fix"], (src, s.t_ns)
            lat, lon, h = truth["fix"][s.t_ns]
            assert abs(s.lat_deg - lat) <= ang and abs(s.lon_deg - lon) <= ang, src
            assert abs(s.h_m - h) <= hgt, (src, s.h_m - h)
            worst[src] = [max(worst[src][0], abs(s.lat_deg - lat), abs(s.lon_deg - lon)),
                          max(worst[src][1], abs(s.h_m - h))]
    for src in ("HEADING2A", "NAV-RELPOSNED"):
        sols = by_src.get(src, [])
        assert len(sols) > 60, (src, len(sols))
        for s in sols:
            assert s.t_ns in truth["base"]
            d = np.max(np.abs(np.subtract(s.enu_m, truth["base"][s.t_ns])))
            assert d <= 0.001, src
            worst[src] = max(worst.get(src, 0.0), d)
    hdt = by_src.get("GPHDT", [])
    assert len(hdt) > 60 and all(s.t_ns in truth["base"] for s in hdt)

    print("rig GNSS: epochs exact; worst |lat/lon| deg, |h| m, |baseline| m: "
          + ", ".join(f"{k} {v[0]:.1e}/{v[1]:.1e}" if isinstance(v, list) else f"{k} {v:.1e}" for k, v in worst.items()))
    assert int(counts["hokuyo_connections"]) == 2
    assert int(counts["gnss_writes"]) >= 2 * len(truth["fix"]) - 5


# ------------------------------------------------------------------------------ fast, no links
def test_bag_clock_maps_wall_to_bag_time_by_one_offset_and_rate():
    from mls_sim.emulators.rig import BagClock, RigError

    wall = [5_000_000_000]
    c = BagClock(1_780_308_000 * NS, rate=2.0, wall=lambda: wall[0])
    assert c.now() == 1_780_308_000 * NS                      # not started: the bag start
    c.start()
    wall[0] += 1_500_000_000
    assert c.now() == 1_780_308_003 * NS                      # 1.5 s of wall at rate 2
    assert c.wall_of(1_780_308_003 * NS) == wall[0]
    with pytest.raises(RigError):
        BagClock(0, rate=0.0).start()


def test_rotation_timing_is_the_bags_edges(tiny_bag):
    from mls_sim.emulators.rig import BagRotationTiming, load_bag

    play = load_bag(tiny_bag[0], tiny_bag[1])
    tm = BagRotationTiming(play.scs_t, play.scs_counter, play.scs_phase_s, boot_ns=play.start_ns - 7 * NS)
    for i in (0, 1, 200, len(play.scs_t) - 1):
        k = int(play.scs_counter[i])
        assert tm.scs_edge_ns(k) == play.scs_t[i]
        assert tm.rotation_at(int(play.scs_t[i])) == k and tm.rotation_at(int(play.scs_t[i]) - 1) == k - 1
        # the scan of this edge: its step 0 is the bag scan's stamp (to rounding), its timer latched at the edge
        assert abs(tm.step_time_ns(k, 0) - play.scan_t[i]) <= 1
        assert tm.scan_timer_ms(k + 1) - tm.scan_timer_ms(k) in (24, 25, 26)
    last = int(play.scs_counter[-1])
    p = np.diff(play.scs_t).mean()
    assert abs(tm.scs_edge_ns(last + 40) - (play.scs_t[-1] + 40 * p)) < 1000   # continues past the bag


def test_bridge_frames_decode_to_the_bag_in_virtual_time(tiny_bag):
    """The rig's bridge frames through the bridge driver core without a pty: stamps and values of
    every IMU sample after the lock, and the 20 ppm oscillator the clock model has to estimate."""
    from mls_driver.bridge.pipeline import BridgeProcessor
    from mls_sim.emulators.rig import BagBridge, load_bag

    play = load_bag(tiny_bag[0], tiny_bag[1])
    cfg = parse_system(tiny_bag[1].read_text())
    br = BagBridge(play, drift_ppm=20.0)
    proc = BridgeProcessor.from_config(cfg)
    imu, scs = [], []
    t = play.start_ns
    while not br.done:
        t += 2_000_000
        for out in proc.feed(b"".join(br.frames_until(t)), t):
            if out.topic == contract.IMU_RAW.name:
                imu.append((out.stamp_ns, out.sample.dt_s, *out.sample.gyro))
            elif out.topic == contract.TIME_SCS.name:
                scs.append((out.msg.time_ref.sec * NS + out.msg.time_ref.nanosec, out.event.rotation))
    imu = np.asarray(imu)
    assert len(imu) >= len(play.imu_t) - 1.1 * 200                   # all but the second before the lock
    j = _nearest(play.imu_t, imu[:, 0].astype(np.int64))
    assert np.max(np.abs(imu[:, 0] - play.imu_t[j])) <= 1_000
    assert abs(proc.clock.drift_ppm - 20.0) < 0.05
    from mls_driver.bridge.imu import DANG_DEG_PER_LSB32
    dt = np.diff(play.imu_t).mean() * 1e-9
    e = imu[:, 2:5] * (imu[:, 1:2] / dt) - play.imu_gyro[j]
    assert np.abs(e).max() <= 0.5 * math.radians(DANG_DEG_PER_LSB32) / dt * 1.001
    scs = np.asarray(scs)
    js = _nearest(play.scs_t, scs[:, 0])
    assert np.max(np.abs(scs[:, 0] - play.scs_t[js])) <= 1_000
    assert np.array_equal(scs[:, 1], play.scs_counter[js])


def test_gnss_positions_at_fix_receive_and_baselines_at_baseline_receive(tiny_bag):
    from mls_sim.emulators.rig import gnss_writes, load_bag

    play = load_bag(tiny_bag[0], tiny_bag[1])
    w = gnss_writes(play.gnss, "ubx")
    rx_fix = {g[0] for g in play.gnss}
    rx_base = {g[1] for g in play.gnss}
    assert len(w) == 2 * len(play.gnss)
    for t, data in w:
        if data[2:4] == b"\x01\x07":                                  # NAV-PVT
            assert t in rx_fix
        else:
            assert data[2:4] == b"\x01\x3c" and t in rx_base        # NAV-RELPOSNED
    assert [t for t, _ in w] == sorted(t for t, _ in w)
    assert all(rx > sol.t_ns for rx, _, sol in play.gnss)          # received after the epoch


def _run_rig(args, timeout=20):
    return subprocess.run([sys.executable, "-m", "mls", "emulate", "rig", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=Path(__file__).resolve().parents[2])


def test_rig_user_errors_are_one_line(tiny_bag, tmp_path):
    r = _run_rig(["--bag", str(tmp_path / "nope")])
    assert r.returncode == 2 and "nope" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = _run_rig(["--bag", str(tiny_bag[0]), "--start-offset", "999", "--hokuyo-port", "0"])
    assert r.returncode == 2 and "--start-offset" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_rig_stops_cleanly_on_sigterm(tiny_bag, tmp_path):
    import signal

    link = tmp_path / "gnss0"
    proc = subprocess.Popen([sys.executable, "-m", "mls", "emulate", "rig", "--bag", str(tiny_bag[0]),
                             "--hokuyo-port", "0", "--gnss-link", str(link), "--start-offset", "3",
                             "--lead-in", "0.3"],
                            stdout=subprocess.PIPE, text=True, cwd=Path(__file__).resolve().parents[2])
    try:
        lines = []
        while not lines or not lines[-1].startswith("RIG RUNNING"):
            lines.append(proc.stdout.readline())
            assert lines[-1], lines
        assert link.is_symlink()
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    done = [ln for ln in out.splitlines() if ln.startswith("RIG DONE")]
    assert done and "bridge_imu=" in done[0]
    played = float(done[0].split("bag_s_played=")[1].split()[0])
    assert 0.3 < played < 3.0                                    # stopped by the signal, not the bag end
    assert not link.exists() and not link.is_symlink()
