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
            data = self.blink.read()
            if not data:
                continue
            host = time.time_ns()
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
    cmd = [sys.executable, "-m", "mls_sim.emulators.rig", "--bag", str(bag), "--system", str(system),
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

    # ---- /scan: stamps within 50 us, ranges to 1 mm, none dropped within a session
    scans = [s for s in readers.scans if s[1] == "scs"]
    assert len(scans) > 0.8 * len(readers.scans) and len(scans) > 200, (len(scans), len(readers.scans))
    st = np.array([s[0] for s in scans], np.int64)
    j = _nearest(truth["scan"], st)
    err_us = (st - truth["scan"][j]) / 1e3
    assert np.max(np.abs(err_us)) <= 50.0, np.max(np.abs(err_us))
    for (_, _, _, mm), k in zip(scans, j):
        got = np.where(mm < 23, np.nan, mm / 1000.0)
        want = truth["ranges"][k]
        assert np.array_equal(np.isnan(got), ~np.isfinite(want))
        ok = np.isfinite(want)
        assert np.max(np.abs(got[ok] - want[ok])) <= 0.0005 + 1e-6
    for sess in {s[2] for s in scans}:
        ks = np.sort(j[[s[2] == sess for s in scans]])
        assert np.all(np.diff(ks) == 1), f"session {sess}: scans missing or repeated"

    # ---- IMU: stamps within 20 us, values to the ADIS16488 quantization (in rotated sensor axes)
    from mls_driver.bridge.imu import DANG_DEG_PER_LSB32, DVEL_MS_PER_LSB32

    imu = np.asarray(readers.imu)
    assert len(imu) > 1000
    t_imu = imu[:, 0].astype(np.int64)
    j = _nearest(truth["imu"], t_imu)
    assert np.max(np.abs(t_imu - truth["imu"][j])) <= 20_000
    dt_bag = np.diff(truth["imu"]).mean() * 1e-9
    assert np.max(np.abs(imu[:, 1] / dt_bag - 1)) < 1e-4          # the driver's interval estimate
    # the driver divides the delta words by its own dt: undo that, then the error is quantization only
    scaled = imu[:, 2:8] * (imu[:, 1:2] / dt_bag)
    e = scaled - truth["imu_v"][j]
    q_gyro = math.sqrt(3) / 2 * math.radians(DANG_DEG_PER_LSB32) / dt_bag
    q_acc = math.sqrt(3) / 2 * DVEL_MS_PER_LSB32 / dt_bag
    assert np.max(np.linalg.norm(e[:, :3], axis=1)) <= q_gyro * 1.01
    assert np.max(np.linalg.norm(e[:, 3:], axis=1)) <= q_acc * 1.01
    gyro_scale = np.abs(truth["imu_v"][j, :3]).max()
    assert gyro_scale > 100 * q_gyro                                 # the bag moves: a real check
    first = np.searchsorted(truth["imu"], t_imu.min())
    sess_gap = 0.3 * NS + 0.2 * NS                                   # the re-open pause loses frames
    gaps = np.diff(np.sort(t_imu))
    assert np.sum(gaps > 0.0075 * NS) <= 1 and gaps.max() < sess_gap + 0.5 * NS
    assert len(np.unique(j)) == len(j) and j.max() - first + 1 - len(j) < 0.7 * len(truth["imu"]) / 10

    # ---- magnetometer: HMC5883L counts at 1090 LSB/G, through the mounting
    mag = np.asarray(readers.mag)
    jm = _nearest(truth["mag"], mag[:, 0].astype(np.int64))
    assert np.max(np.abs(mag[:, 0].astype(np.int64) - truth["mag"][jm])) <= 20_000
    assert np.max(np.linalg.norm(mag[:, 1:] - truth["mag_v"][jm], axis=1)) <= math.sqrt(3) / 2 * 1e-4 / 1090 * 1.01

    # ---- GNSS: every format's epochs exact, positions to the format's resolution, baselines to 1 mm
    res = {"GNGGA": (1e-8 / 60 * 1.01, 1.01e-4), "BESTPOSA": (0.5e-11 * 1.01, 1.01e-4),
           "NAV-PVT": (0.5e-7 * 1.01, 0.5e-3 * 1.01)}
    by_src: dict[str, list] = {}
    for s in readers.sols:
        by_src.setdefault(s.source, []).append(s)
    for src, (ang, hgt) in res.items():
        sols = by_src.get(src, [])
        assert len(sols) > 60, (src, len(sols))
        for s in sols:
            assert s.t_ns in truth["fix"], (src, s.t_ns)
            lat, lon, h = truth["fix"][s.t_ns]
            assert abs(s.lat_deg - lat) <= ang and abs(s.lon_deg - lon) <= ang, src
            assert abs(s.h_m - h) <= hgt, (src, s.h_m - h)
    for src in ("HEADING2A", "NAV-RELPOSNED"):
        sols = by_src.get(src, [])
        assert len(sols) > 60, (src, len(sols))
        for s in sols:
            assert s.t_ns in truth["base"]
            assert np.max(np.abs(np.subtract(s.enu_m, truth["base"][s.t_ns]))) <= 0.001, src
    hdt = by_src.get("GPHDT", [])
    assert len(hdt) > 60 and all(s.t_ns in truth["base"] for s in hdt)

    assert int(counts["hokuyo_connections"]) == 2
    assert int(counts["gnss_writes"]) >= 2 * len(truth["fix"]) - 5
