"""Play one simulated bag through all three device emulators (bridge, Hokuyo, GNSS) on one clock.

Input: a rosbag2 bag of the simulator (``mls simulate -o BAG``) and the system YAML of the unit
(default: the one stored in the bag, key mls.system; --system to override). Output, in one
process: the trigger bridge's binary frames on a pty, a SCIP 2.0 Hokuyo UTM-30LX-EW on TCP and a
GNSS receiver (nmea, novatel, ubx or all) on a pty, all playing the bag in its own time base
(UTC Unix ns derived from GPS time), so the drivers' stamps and values reproduce the bag's.

Clock: device "true time" = bag time; bag_t = bag_start + start_offset + (wall - wall_start) * rate,
fixed when the rig starts (rate 1 = real time; the drivers' host-time heuristics assume 1).

- bridge: PPS frames at each /time/pps edge (GPS second, receiver's time tag, leap seconds from
  the system YAML), SCS frames at each /time/scs edge (rotation counter of 'scs:<n>'), IMU frames
  at each /imu/data_raw stamp (ADIS16488 words of the mean rate and specific force over the
  interval ending at the stamp, sensor axes = inverse of imu.mounting_rpy_deg), magnetometer
  frames at each /imu/mag stamp (HMC5883L counts at gain 1090 LSB/G, inverse of
  magnetometer.mounting_rpy_deg), a STATUS frame each second; ticks from an oscillator that is
  --drift-ppm off (default 20), so the driver's clock model has to work.
- hokuyo: rotations timed by the bag's SCS edges; each served scan is the bag's /scan of that
  edge (metres -> mm, NaN -> 0 = no echo), with the 24-bit timer latched at its edge, sent
  0.3 ms after its last step is measured (rotations outside the bag are not streamed; a starved
  emulator sends late scans rather than skipping them). One client at a time; clients may come
  and go (each new session starts streaming at the current rotation).
- gnss: each /gnss/fix (and /gnss/baseline) epoch of the bag, written at its bag RECEIVE time,
  epochs = the header stamps (exact to the format's resolution).

Stdout (machine-readable): ``READY bridge /dev/pts/N [link=PATH]``, ``READY hokuyo HOST:PORT``,
``READY gnss /dev/pts/M [link=PATH]``, (after --lead-in S) ``RIG RUNNING bag_start_ns=... rate=...``, and at the end
(bag played out, --duration, Ctrl-C or SIGTERM) ``RIG DONE`` with counts; exit 0.

Example:  mls emulate rig --bag sim_bag --hokuyo-port 0 --gnss-link /tmp/gnss0 --bridge-link /tmp/bridge0
"""
from __future__ import annotations

import argparse
import dataclasses
import errno
import math
import os
import random
import signal
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from mls import contract
from mls.errors import MlsError
from mls.frames import rotation_from_rpy
from mls.timebase import GPS_UNIX_OFFSET_S
from mls_driver.bridge import protocol
from mls_driver.bridge.imu import TEMP_C_PER_LSB, encode_adis, encode_hmc
from mls_sim.emulators.bridge import Oscillator
from mls_sim.emulators.gnss import FORMATS, SimSolution, encode, solutions_from_messages
from mls_sim.emulators.hokuyo import (NOMINAL_PERIOD_PS, STEPS, HokuyoEmulator, RotationTiming,
                                      scan_msg_to_steps)

NS = 1_000_000_000
HMC_GAIN_CODE = 1                 # 1090 LSB/gauss, the HMC5883L's default gain
BRIDGE_LATENCY_NS = 200_000       # event -> frame on the wire
SCAN_READY_DELAY_NS = 300_000     # last step measured -> scan leaves the sensor (RotationTiming)


class RigError(MlsError):
    """The rig cannot play the bag (missing topics, bad options, a device cannot start)."""


# ------------------------------------------------------------------------------------ the clock
@dataclass
class BagClock:
    """One wall <-> bag time mapping for every device of the rig, fixed at :meth:`start`:
    bag_t = bag_start_ns + (wall - wall_start) * rate, wall = ``time.monotonic_ns``."""

    bag_start_ns: int
    rate: float = 1.0
    wall_start_ns: int | None = None
    wall: Callable[[], int] = time.monotonic_ns

    def start(self) -> "BagClock":
        if self.rate <= 0:
            raise RigError(f"rig: --rate must be > 0, got {self.rate}")
        self.wall_start_ns = self.wall()
        return self

    def now(self) -> int:
        """Bag time now, ns (the bag start until :meth:`start`)."""
        if self.wall_start_ns is None:
            return self.bag_start_ns
        return self.bag_start_ns + int((self.wall() - self.wall_start_ns) * self.rate)

    def wall_of(self, bag_ns: int) -> int:
        """The wall time (monotonic ns) at which bag time ``bag_ns`` is reached."""
        return int(self.wall_start_ns + (bag_ns - self.bag_start_ns) / self.rate)


# ------------------------------------------------------------------------------------ the bag
@dataclass
class BagPlay:
    """What the rig plays, read from the bag (times ns in the contract's time base).

    scan_ranges_mm / scan_intensities: (n, 1081) of the scan belonging to scs_counter[scan_edge[i]].
    imu_gyro / imu_accel: base_link mean rate [rad/s] / specific force [m/s²] over the interval
    ending at imu_t; mag_field: base_link [T]; gnss: (fix receive ns, baseline receive ns or None,
    SimSolution) by epoch."""

    path: str
    system: object
    pps_t: np.ndarray
    scs_t: np.ndarray
    scs_counter: np.ndarray
    scan_t: np.ndarray
    scan_edge: np.ndarray
    scan_ranges_mm: np.ndarray
    scan_intensities: np.ndarray
    imu_t: np.ndarray
    imu_gyro: np.ndarray
    imu_accel: np.ndarray
    mag_t: np.ndarray
    mag_field: np.ndarray
    gnss: list
    leap_seconds: int
    scs_phase_s: float
    start_ns: int = 0
    end_ns: int = 0


def _t(stamp) -> int:
    return int(stamp.sec) * NS + int(stamp.nanosec)


def load_bag(path: str | Path, system_path: str | Path | None = None) -> BagPlay:
    """Read the topics the rig plays (one pass) and the system YAML (bag's mls.system by default)."""
    from mls.bags import open_bag
    from mls.config import default_system_path, load_system, parse_system

    topics = [contract.SCAN.name, contract.IMU_RAW.name, contract.IMU_MAG.name, contract.GNSS_FIX.name,
              contract.GNSS_BASELINE.name, contract.TIME_PPS.name, contract.TIME_SCS.name]
    pps, scs, scsn, imu_t, imu_v, mag_t, mag_v = [], [], [], [], [], [], []
    scans_t, scans_r, scans_i = [], [], []
    fixes, bases, fix_rx, base_rx = {}, {}, {}, {}
    try:
        bag = open_bag(path)
    except MlsError:
        raise
    except Exception as exc:  # noqa: BLE001 - any unreadable bag is a user error here
        raise RigError(f"{path}: cannot open the bag ({exc})") from None
    with bag:
        text = bag.custom_data.get(contract.META_SYSTEM)
        for topic, rx, m in bag.messages(topics):
            if topic == contract.IMU_RAW.name:
                imu_t.append(_t(m.header.stamp))
                w, a = m.angular_velocity, m.linear_acceleration
                imu_v.append((w.x, w.y, w.z, a.x, a.y, a.z))
            elif topic == contract.SCAN.name:
                scans_t.append(_t(m.header.stamp))
                r, i = scan_msg_to_steps(m)
                scans_r.append(r.astype(np.uint32))
                scans_i.append(i.astype(np.uint32))
            elif topic == contract.TIME_SCS.name:
                src = str(m.source)
                try:
                    n = int(src.split(":", 1)[1])
                except (IndexError, ValueError):
                    raise RigError(f"{path}: {topic} source {src!r} is not 'scs:<n>'") from None
                scs.append(_t(m.time_ref))
                scsn.append(n)
            elif topic == contract.IMU_MAG.name:
                mag_t.append(_t(m.header.stamp))
                f = m.magnetic_field
                mag_v.append((f.x, f.y, f.z))
            elif topic == contract.TIME_PPS.name:
                pps.append(_t(m.time_ref))
            elif topic == contract.GNSS_FIX.name:
                t = _t(m.header.stamp)
                fixes[t], fix_rx[t] = m, rx
            elif topic == contract.GNSS_BASELINE.name:
                t = _t(m.header.stamp)
                bases[t], base_rx[t] = m, rx
    if system_path is not None:
        system = load_system(system_path)
    elif text is not None:
        system = parse_system(text, f"{path}: {contract.META_SYSTEM}")
    else:
        system = load_system(default_system_path())
    leap = int(system["gnss"]["leap_seconds"])
    if scans_t and not scs:
        raise RigError(f"{path}: the bag has {contract.SCAN.name} but no {contract.TIME_SCS.name}: "
                       "scans cannot be tied to rotations")
    if not (imu_t or scans_t or fixes):
        raise RigError(f"{path}: nothing to play (no {contract.IMU_RAW.name}, {contract.SCAN.name} "
                       f"or {contract.GNSS_FIX.name})")
    o = np.argsort(scs, kind="stable")
    scs_t = np.asarray(scs, np.int64)[o]
    scs_n = np.asarray(scsn, np.int64)[o]
    phase_s = float(system["hokuyo"]["scs_phase_s"])
    scan_t = np.asarray(scans_t, np.int64)
    edge = np.zeros(len(scan_t), np.int64)
    if len(scan_t):
        # each scan belongs to the SCS edge scs_phase_s before its stamp (its step 0)
        want = scan_t - int(round(phase_s * NS))
        j = np.clip(np.searchsorted(scs_t, want), 1, max(len(scs_t) - 1, 1))
        j0 = np.clip(j - 1, 0, len(scs_t) - 1)
        j = np.where(np.abs(scs_t[np.minimum(j, len(scs_t) - 1)] - want) < np.abs(scs_t[j0] - want),
                     np.minimum(j, len(scs_t) - 1), j0)
        bad = np.abs(scs_t[j] - want) > 1_000_000
        if np.any(bad):
            raise RigError(f"{path}: {int(bad.sum())} scans have no SCS edge {phase_s * 1e3:.3f} ms before "
                           "their stamp (hokuyo.scs_phase_s of the system YAML does not fit the bag)")
        edge = j
    o = np.argsort(imu_t, kind="stable")
    imu = np.asarray(imu_v, float).reshape(-1, 6)[o]
    om = np.argsort(mag_t, kind="stable")
    gnss = []
    for sol in solutions_from_messages(fixes, bases, leap):
        gnss.append((fix_rx[sol.t_ns], base_rx.get(sol.t_ns) if sol.baseline_enu_m is not None else None, sol))
    gnss.sort(key=lambda g: g[0])
    play = BagPlay(str(path), system, np.sort(np.asarray(pps, np.int64)), scs_t, scs_n, scan_t, edge,
                   np.asarray(scans_r, np.uint32).reshape(-1, STEPS), np.asarray(scans_i, np.uint32).reshape(-1, STEPS),
                   np.asarray(imu_t, np.int64)[o], imu[:, :3], imu[:, 3:], np.asarray(mag_t, np.int64)[om],
                   np.asarray(mag_v, float).reshape(-1, 3)[om], gnss, leap, phase_s)
    firsts = [a[0] for a in (play.pps_t, play.scs_t, play.imu_t, play.mag_t) if len(a)]
    lasts = [a[-1] for a in (play.pps_t, play.scs_t, play.imu_t, play.mag_t) if len(a)]
    if gnss:
        firsts.append(min(g[2].t_ns for g in gnss))
        lasts.append(max(max(g[0], g[1] or 0) for g in gnss))
    if len(scan_t):
        lasts.append(int(scs_t[edge[-1]]) + int(phase_s * NS) + NOMINAL_PERIOD_PS // 1000 + SCAN_READY_DELAY_NS)
    play.start_ns, play.end_ns = int(min(firsts)), int(max(lasts))
    return play


# ------------------------------------------------------------------------------------ bridge
def mounting(rpy_deg) -> np.ndarray:
    """Sensor -> base_link rotation (the drivers' imu/magnetometer.mounting_rpy_deg convention)."""
    r, p, y = np.deg2rad(np.asarray(rpy_deg, float))
    return rotation_from_rpy(r, p, y).as_matrix()


class BagBridge:
    """The bridge's frames of a bag, in true-time order: ``frames_until(t_ns) -> [bytes]``.

    Event times are the bag's (PPS edges, SCS edges, IMU data-ready = sample stamps, mag reads);
    ticks come from an :class:`~mls_sim.emulators.bridge.Oscillator` ``drift_ppm`` off."""

    KINDS = ("pps", "scs", "imu", "mag", "status")

    def __init__(self, play: BagPlay, drift_ppm: float = 20.0, jitter_ticks: float = 0.5, seed: int = 1,
                 imu_rate_hz: float = 200.0) -> None:
        self.play = play
        self.osc = Oscillator(play.start_ns - 10 * NS, drift_ppm, 0.0, jitter_ticks, rng=random.Random(seed))
        self.enc = protocol.BridgeEncoder()
        self.r_imu = mounting(play.system["imu"]["mounting_rpy_deg"]).T       # base_link -> sensor
        self.r_mag = mounting(play.system["magnetometer"]["mounting_rpy_deg"]).T
        self.leap = play.leap_seconds
        status_t = play.pps_t + NS // 2
        times = [play.pps_t, play.scs_t, play.imu_t, play.mag_t, status_t]
        t = np.concatenate(times) if times else np.zeros(0, np.int64)
        kind = np.concatenate([np.full(len(a), k, np.int8) for k, a in enumerate(times)])
        idx = np.concatenate([np.arange(len(a)) for a in times])
        o = np.lexsort((kind, t))
        self.ev_t, self.ev_kind, self.ev_idx = t[o], kind[o], idx[o]
        self.pos = 0
        # the interval each IMU sample is the mean over: the bag's stamp spacing (the simulator's
        # is constant, 1/rate of the bridge clock; its ns-rounded stamps would put 2e-7 of noise
        # on each delta word, so a spacing that is constant to 10 ns is taken as its mean)
        nominal = 1.0 / imu_rate_hz
        dts = np.diff(play.imu_t).astype(float) * 1e-9
        if len(dts) and np.all(np.abs(dts - dts.mean()) < 1e-8):
            dts = np.full(len(dts), dts.mean())
        self.imu_dt = np.concatenate([[dts[0] if len(dts) else nominal], dts])
        self.imu_dt = np.where((self.imu_dt > 0.5 * nominal) & (self.imu_dt < 1.5 * nominal), self.imu_dt, nominal)
        self.imu_seq = 0
        self.pps_count = 0
        self.counts = {k: 0 for k in self.KINDS}
        self.frames_sent = 0

    def skip_until(self, t_ns: int) -> None:
        """Drop the events before ``t_ns`` (the rig starts later in the bag)."""
        self.pos = int(np.searchsorted(self.ev_t, t_ns, side="left"))

    @property
    def done(self) -> bool:
        return self.pos >= len(self.ev_t)

    def frames_until(self, t_ns: int) -> list[bytes]:
        """Frames of every event with true time < ``t_ns`` not sent yet."""
        end = int(np.searchsorted(self.ev_t, t_ns, side="left"))
        out = []
        for j in range(self.pos, end):
            out.append(self._frame(int(self.ev_t[j]), int(self.ev_kind[j]), int(self.ev_idx[j])))
        self.pos = max(self.pos, end)
        return out

    def _frame(self, t: int, kind: int, i: int) -> bytes:
        p = self.play
        ticks = self.osc.ticks(t)
        self.counts[self.KINDS[kind]] += 1
        self.frames_sent += 1
        if kind == 2:                                        # IMU: words of the interval ending at t
            dt = float(self.imu_dt[i])
            w = encode_adis(self.r_imu @ p.imu_gyro[i], self.r_imu @ p.imu_accel[i], dt)
            self.imu_seq = (self.imu_seq + 1) & 0xFFFF
            temp = int(round((31.0 - 25.0) / TEMP_C_PER_LSB))
            return self.enc.imu(ticks, self.imu_seq, 0, temp, w["gyro"], w["accel"], w["dang"], w["dvel"])
        if kind == 1:
            return self.enc.scs(ticks, int(p.scs_counter[i]))
        if kind == 0:
            gps_s = (t + NS // 2) // NS + self.leap - GPS_UNIX_OFFSET_S
            self.pps_count += 1
            return self.enc.pps(ticks, gps_s // 604800, gps_s % 604800, self.leap, True, True, self.pps_count)
        if kind == 3:
            x, y, z = encode_hmc(self.r_mag @ p.mag_field[i], HMC_GAIN_CODE)
            return self.enc.mag(ticks, x, y, z, 1, HMC_GAIN_CODE)
        return self.enc.status(ticks, frames_sent=self.frames_sent)


# ------------------------------------------------------------------------------------ hokuyo
class BagRotationTiming(RotationTiming):
    """:class:`RotationTiming` whose SCS edges are the bag's (rotation k = its 'scs:<k>' counter);
    outside the bag the rotations continue with the period fitted to the bag's edges."""

    def __init__(self, edges_ns: np.ndarray, counters: np.ndarray, scs_phase_s: float, boot_ns: int) -> None:
        if len(edges_ns) >= 2:
            slope = np.polyfit((counters - counters[0]).astype(float), (edges_ns - edges_ns[0]).astype(float), 1)[0]
            drift = (slope * 1000.0 / NOMINAL_PERIOD_PS - 1.0) * 1e6
        else:
            drift = 0.0
        super().__init__(drift_ppm=float(drift), scs_phase_s=scs_phase_s,
                         epoch_ns=int(edges_ns[0]) if len(edges_ns) else 0, boot_ns=boot_ns)
        self.edges = np.asarray(edges_ns, np.int64)
        self.counters = np.asarray(counters, np.int64)
        self.k0 = int(self.counters[0]) if len(self.counters) else 0

    def scs_edge_ns(self, k: int) -> int:
        k = int(k)
        c = self.counters
        if len(c):
            j = int(np.searchsorted(c, k))
            if j < len(c) and c[j] == k:
                return int(self.edges[j])
            if k > c[-1]:
                return int(self.edges[-1]) + ((k - int(c[-1])) * self.period_ps) // 1000
        return self.epoch_ns + ((k - self.k0) * self.period_ps) // 1000

    def rotation_at(self, t_ns: int) -> int:
        t_ns = int(t_ns)
        e = self.edges
        if len(e) and e[0] <= t_ns <= e[-1]:
            return int(self.counters[int(np.searchsorted(e, t_ns, side="right")) - 1])
        if len(e) and t_ns > e[-1]:
            return int(self.counters[-1]) + ((t_ns - int(e[-1])) * 1000) // self.period_ps
        return self.k0 + ((t_ns - self.epoch_ns) * 1000) // self.period_ps


class BagScanSource:
    """Rotation counter -> (ranges mm, intensities) of the bag's scan of that rotation. The rig's
    Hokuyo does not stream rotations without a scan (:meth:`has_scan`); a single-scan request
    (GD/GE) of one gets all "no echo" (0), counted in ``missing``."""

    def __init__(self, play: BagPlay) -> None:
        self.play = play
        self.by_k = {int(play.scs_counter[e]): i for i, e in enumerate(play.scan_edge)}
        self.zero = np.zeros(STEPS, np.int64)
        self.missing = 0
        self.served = 0

    def has_scan(self, k: int) -> bool:
        """Does the bag hold a scan of rotation ``k``? (Rotations outside it are not streamed.)"""
        return int(k) in self.by_k

    def __call__(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        i = self.by_k.get(int(k))
        if i is None:
            self.missing += 1
            return self.zero, self.zero
        self.served += 1
        return self.play.scan_ranges_mm[i].astype(np.int64), self.play.scan_intensities[i].astype(np.int64)


# ------------------------------------------------------------------------------------ ptys
class PtyPort:
    """A pseudo-terminal whose slave a driver opens with pyserial; the rig writes the master.

    The rig does not keep the slave open itself: while no driver has it open, written bytes are
    discarded by the kernel (a UART without a listener), so a driver that (re)opens the port reads
    fresh data, never a backlog. Writes never block: bytes a slow reader cannot take are dropped
    and counted (``dropped``)."""

    def __init__(self, name: str, link: str | None = None) -> None:
        self.name = name
        try:
            self.master, slave = os.openpty()
            tty.setraw(slave)
            self.path = os.ttyname(slave)
            os.close(slave)
        except OSError as exc:
            raise RigError(f"rig {name}: cannot open a pty ({exc})") from None
        os.set_blocking(self.master, False)
        self.link = Path(link) if link else None
        if self.link is not None:
            try:
                if self.link.is_symlink() or self.link.exists():
                    self.link.unlink()
                self.link.symlink_to(self.path)
            except OSError as exc:
                os.close(self.master)
                raise RigError(f"rig {name}: cannot create the link {link} ({exc})") from None
        self.written = 0
        self.dropped = 0

    def write(self, data: bytes) -> None:
        try:
            n = os.write(self.master, data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno not in (errno.EIO, errno.EAGAIN):
                raise
            n = 0
        self.written += n
        self.dropped += len(data) - n

    def close(self) -> None:
        try:
            os.close(self.master)
        except OSError:
            pass
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()


# ------------------------------------------------------------------------------------ gnss
def gnss_writes(gnss: list, fmt: str, novatel_binary: bool = False) -> list[tuple[int, bytes]]:
    """(bag receive ns, bytes) of every epoch: the position frames at the fix's receive time, the
    baseline frames (HDT / HEADING2 / NAV-RELPOSNED) at the baseline's."""
    out = []
    for k, (rx_fix, rx_base, sol) in enumerate(gnss):
        timels = k % 10 == 0
        pos = encode(dataclasses.replace(sol, baseline_enu_m=None), fmt, novatel_binary=novatel_binary, timels=timels)
        full = encode(sol, fmt, novatel_binary=novatel_binary, timels=timels)
        base = [f for f in full if f not in pos]
        out.append((rx_fix, b"".join(pos)))
        if base:
            out.append((rx_base if rx_base is not None else rx_fix, b"".join(base)))
    out.sort(key=lambda w: w[0])
    return out


# ------------------------------------------------------------------------------------ the rig
@dataclass
class RigOptions:
    rate: float = 1.0
    start_offset_s: float = 0.0
    duration_s: float = 0.0                # bag seconds to play (0 = to the end)
    drift_ppm: float = 20.0
    jitter_ticks: float = 0.5
    hokuyo_host: str = "127.0.0.1"
    hokuyo_port: int = 10940
    gnss_format: str = "nmea"
    novatel_binary: bool = False
    gnss_link: str | None = None
    bridge_link: str | None = None
    seed: int = 1


@dataclass
class Rig:
    """All three devices playing one :class:`BagPlay` on one :class:`BagClock`.

    ``start()`` opens the devices (``bridge_port``, ``gnss_port``, ``hokuyo``) and starts the clock;
    ``step()`` writes what is due (call every ~2 ms, or use :meth:`run_until_done`)."""

    play: BagPlay
    opt: RigOptions = field(default_factory=RigOptions)

    def __post_init__(self) -> None:
        if self.opt.gnss_format not in FORMATS:
            raise RigError(f"rig: unknown --gnss-format {self.opt.gnss_format!r} (one of {', '.join(FORMATS)})")
        t0 = self.play.start_ns + int(round(self.opt.start_offset_s * NS))
        if t0 >= self.play.end_ns:
            raise RigError(f"rig: --start-offset {self.opt.start_offset_s} s is past the end of the bag "
                           f"({(self.play.end_ns - self.play.start_ns) / NS:.1f} s)")
        self.t_begin = t0
        self.t_end = self.play.end_ns + 50_000_000
        if self.opt.duration_s > 0:
            self.t_end = min(self.t_end, t0 + int(self.opt.duration_s * NS))
        self.clock = BagClock(t0, self.opt.rate)
        self.bridge = BagBridge(self.play, self.opt.drift_ppm, self.opt.jitter_ticks, self.opt.seed)
        self.bridge.skip_until(t0)
        self.gnss_out = gnss_writes(self.play.gnss, self.opt.gnss_format, self.opt.novatel_binary)
        self.gnss_pos = int(np.searchsorted([w[0] for w in self.gnss_out], t0)) if self.gnss_out else 0
        self.gnss_epochs = 0
        self.timing = BagRotationTiming(self.play.scs_t, self.play.scs_counter, self.play.scs_phase_s,
                                        boot_ns=self.play.start_ns - 1234 * NS - 567_000_000)
        self.source = BagScanSource(self.play)
        self.hokuyo: HokuyoEmulator | None = None
        self.bridge_port: PtyPort | None = None
        self.gnss_port: PtyPort | None = None

    def open_devices(self) -> None:
        self.bridge_port = PtyPort("bridge", self.opt.bridge_link)
        self.gnss_port = PtyPort("gnss", self.opt.gnss_link)
        self.hokuyo = HokuyoEmulator(self.opt.hokuyo_host, self.opt.hokuyo_port, self.timing, self.source,
                                     clock=self.clock.now, has_scan=self.source.has_scan, max_behind_s=2.0)
        try:
            self.hokuyo.start()
        except MlsError as exc:
            self.close()
            raise RigError(f"rig hokuyo: {exc}") from None

    def start(self) -> "Rig":
        if self.hokuyo is None:
            self.open_devices()
        self.clock.start()
        return self

    def step(self) -> None:
        now = self.clock.now()
        frames = self.bridge.frames_until(min(now - BRIDGE_LATENCY_NS, self.t_end))
        if frames and self.bridge_port is not None:
            self.bridge_port.write(b"".join(frames))
        data = []
        while self.gnss_pos < len(self.gnss_out) and self.gnss_out[self.gnss_pos][0] <= min(now, self.t_end):
            data.append(self.gnss_out[self.gnss_pos][1])
            self.gnss_pos += 1
            self.gnss_epochs += 1
        if data and self.gnss_port is not None:
            self.gnss_port.write(b"".join(data))

    @property
    def finished(self) -> bool:
        return self.clock.now() >= self.t_end

    def run_until_done(self, stop: threading.Event | None = None, period_s: float = 0.002) -> None:
        stop = stop or threading.Event()
        while not stop.is_set() and not self.finished:
            self.step()
            stop.wait(period_s)
        self.step()

    def counts(self) -> dict[str, int]:
        c = {f"bridge_{k}": v for k, v in self.bridge.counts.items()}
        c["bridge_bytes"] = self.bridge_port.written if self.bridge_port else 0
        c["bridge_dropped_bytes"] = self.bridge_port.dropped if self.bridge_port else 0
        if self.hokuyo is not None:
            c["hokuyo_scans"] = self.hokuyo.scans_sent
            c["hokuyo_connections"] = self.hokuyo.connections
        c["hokuyo_scans_outside_bag"] = self.source.missing
        c["gnss_writes"] = self.gnss_epochs
        c["gnss_bytes"] = self.gnss_port.written if self.gnss_port else 0
        c["gnss_dropped_bytes"] = self.gnss_port.dropped if self.gnss_port else 0
        c["bag_s_played"] = round((min(self.clock.now(), self.t_end) - self.t_begin) / NS, 3)
        return c

    def close(self) -> None:
        if self.hokuyo is not None:
            self.hokuyo.stop()
        for p in (self.bridge_port, self.gnss_port):
            if p is not None:
                p.close()


# ------------------------------------------------------------------------------------ CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", required=True, help="simulated rosbag2 bag to play (mls simulate -o BAG)")
    parser.add_argument("--system", default=None,
                        help="system YAML (mounting rotations, leap seconds, scs_phase_s); default: the bag's")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="bag seconds per wall second (default 1 = real time, what drivers expect)")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                        help="start S bag seconds after the bag's first event (default 0)")
    parser.add_argument("--duration", type=float, default=0.0, metavar="S",
                        help="play S bag seconds, then stop (default 0 = to the end of the bag)")
    parser.add_argument("--lead-in", type=float, default=0.0, metavar="S",
                        help="wait S wall seconds after READY before the bag clock starts, so drivers can "
                             "connect and see the first PPS (default 0)")
    parser.add_argument("--drift-ppm", type=float, default=20.0, help="bridge oscillator error, ppm (default 20)")
    parser.add_argument("--jitter-ticks", type=float, default=0.5, help="bridge tick jitter, 1-sigma ticks of 100 ns")
    parser.add_argument("--hokuyo-host", default="127.0.0.1", help="Hokuyo TCP address (default 127.0.0.1)")
    parser.add_argument("--hokuyo-port", type=int, default=10940,
                        help="Hokuyo TCP port (default 10940, the sensor's; 0 = any free port)")
    parser.add_argument("--gnss-format", choices=FORMATS, default="nmea",
                        help="GNSS byte stream: nmea (GGA GST RMC ZDA HDT), novatel (BESTPOSA HEADING2A), "
                             "ubx (NAV-PVT NAV-RELPOSNED), all (interleaved); default nmea")
    parser.add_argument("--novatel-binary", action="store_true", help="NovAtel binary logs instead of ASCII")
    parser.add_argument("--gnss-link", default=None, metavar="PATH", help="symlink to the GNSS pty (e.g. /tmp/gnss0)")
    parser.add_argument("--bridge-link", default=None, metavar="PATH",
                        help="symlink to the bridge pty (e.g. /tmp/bridge0)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the bridge tick jitter")


def run(args: argparse.Namespace) -> int:
    play = load_bag(args.bag, args.system)
    opt = RigOptions(rate=args.rate, start_offset_s=args.start_offset, duration_s=args.duration,
                     drift_ppm=args.drift_ppm, jitter_ticks=args.jitter_ticks, hokuyo_host=args.hokuyo_host,
                     hokuyo_port=args.hokuyo_port, gnss_format=args.gnss_format,
                     novatel_binary=args.novatel_binary, gnss_link=args.gnss_link, bridge_link=args.bridge_link,
                     seed=args.seed)
    if opt.rate <= 0:
        raise RigError(f"rig: --rate must be > 0, got {opt.rate}")
    rig = Rig(play, opt)
    stop = threading.Event()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = {}
    if main_thread:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        rig.open_devices()
        b, g = rig.bridge_port, rig.gnss_port
        print(f"READY bridge {b.path}" + (f" link={b.link}" if b.link else ""), flush=True)
        print(f"READY hokuyo {rig.hokuyo.host}:{rig.hokuyo.port}", flush=True)
        print(f"READY gnss {g.path}" + (f" link={g.link}" if g.link else "") + f" format={opt.gnss_format}",
              flush=True)
        if args.lead_in > 0:
            stop.wait(args.lead_in)           # devices answer, the clock holds at the start
        rig.start()
        print(f"RIG RUNNING bag_start_ns={rig.t_begin} bag_end_ns={rig.t_end} rate={opt.rate}", flush=True)
        rig.run_until_done(stop)
    finally:
        rig.close()
        if main_thread:
            for sig, h in previous.items():
                signal.signal(sig, h)
    print("RIG DONE " + " ".join(f"{k}={v}" for k, v in rig.counts().items()), flush=True)
    return 0
