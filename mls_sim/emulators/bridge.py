"""Emulate the PPS/SCS trigger bridge (the paper's FPGA) on a pseudo-terminal.

Inputs: true events (IMU mean rates and specific force over each 5 ms interval from a motion
model, magnetometer field, the GNSS PPS at every GPS second, the Hokuyo's SCS edges from the shared
:class:`~mls_sim.emulators.hokuyo.RotationTiming`). Output: the bridge's binary frames
(docs/bridge-protocol.md) written to a pty whose slave path is printed, stamped with a bridge
oscillator that is off by --drift-ppm (default 20) with tick jitter; PPS dropouts, glitches and
corrupted frames on request. True time is the contract's time base (UTC Unix ns) from the host
clock. Example: ``mls emulate bridge --drift-ppm 20 --pps-dropout 30:60 --corrupt-every 500``
(with ``--hokuyo-port 10940`` it also runs the Hokuyo emulator on the same rotation timing).

:class:`BridgeSim` is the time-free core (virtual time for tests and the bench):
``frames_until(t_ns)`` returns every frame whose true time is before ``t_ns`` with its truth.
"""
from __future__ import annotations

import argparse
import math
import os
import random
import termios
import threading
import time
import tty
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from mls.errors import MlsError
from mls.timebase import GPS_UNIX_OFFSET_S
from mls_driver.bridge import protocol
from mls_driver.bridge.imu import encode_adis, encode_hmc
from mls_sim.emulators.hokuyo import RotationTiming

NS = 1_000_000_000


class BridgeEmulatorError(MlsError):
    """The bridge emulator cannot start (pty, options)."""


@dataclass
class Oscillator:
    """The bridge's tick counter: ticks(t) = f0·(t − t0)·(1 + y0 + ½·ydot·(t − t0)) + jitter,
    t in true seconds; y0 = drift_ppm·1e-6, ydot = drift_rate_ppm_s·1e-6 per second."""

    t0_ns: int
    drift_ppm: float = 20.0
    drift_rate_ppm_s: float = 0.0
    jitter_ticks: float = 0.5
    tick_hz: int = protocol.TICK_HZ
    rng: random.Random = field(default_factory=lambda: random.Random(1))
    ticks0: int = 1_000_000

    def ticks(self, t_ns: int) -> int:
        dt = (t_ns - self.t0_ns) * 1e-9
        y = self.drift_ppm * 1e-6 + 0.5 * self.drift_rate_ppm_s * 1e-6 * dt
        j = self.rng.gauss(0.0, self.jitter_ticks) if self.jitter_ticks > 0 else 0.0
        # integer part computed exactly, fractional effects in float
        whole = (t_ns - self.t0_ns) * self.tick_hz // NS
        return self.ticks0 + int(whole + math.floor(dt * self.tick_hz * y + j + 0.5))


@dataclass
class Sinusoid:
    amp: float
    freq_hz: float
    phase: float = 0.0
    offset: float = 0.0

    def mean(self, t0: float, t1: float) -> float:
        w = 2 * math.pi * self.freq_hz
        if w == 0:
            return self.offset + self.amp * math.sin(self.phase)
        return self.offset + self.amp * (math.cos(w * t0 + self.phase) - math.cos(w * t1 + self.phase)) / (w * (t1 - t0))

    def at(self, t: float) -> float:
        return self.offset + self.amp * math.sin(2 * math.pi * self.freq_hz * t + self.phase)


def default_motion() -> tuple[list[Sinusoid], list[Sinusoid]]:
    """Sensor-axis angular rate (rad/s) and specific force (m/s²) of a gently swaying backpack."""
    gyro = [Sinusoid(0.15, 0.7), Sinusoid(0.1, 0.45, 1.0), Sinusoid(0.3, 0.2, 0.3, 0.02)]
    accel = [Sinusoid(0.5, 1.7), Sinusoid(0.3, 1.1, 0.5), Sinusoid(0.8, 1.8, 0.2, 9.80665)]
    return gyro, accel


@dataclass
class Truth:
    kind: str                 # 'imu' 'mag' 'pps' 'scs' 'status'
    t_ns: int                 # true time of the event (IMU: interval end)
    ticks: int
    data: dict


class BridgeSim:
    """Time-free bridge: true events -> frames, in true-time order (virtual or real time).

    ``pps_dropouts``: list of (start_ns, end_ns) true-time windows without PPS;
    ``pps_glitches``: true times of spurious PPS edges (tagged with the nearest second);
    ``corrupt_every``: damage every N-th frame (bit flip, truncation or a bad CRC, cycling);
    :meth:`corrupt_next` damages the next frames on request.
    ``motion``: the IMU truth, either (gyro sinusoids, accel sinusoids) per sensor axis or a callable
    ``(t0_ns, t1_ns) -> (mean rate rad/s [3], mean specific force m/s² [3])`` over each interval
    (the simulator's trajectory); ``mag_field_t``: a constant field (T, sensor axes) or a callable
    ``t_ns -> field``.
    """

    def __init__(self, t_start_ns: int, timing: RotationTiming | None = None, drift_ppm: float = 20.0,
                 drift_rate_ppm_s: float = 0.0, jitter_ticks: float = 0.5, imu_rate_hz: float = 200.0,
                 mag_rate_hz: float = 50.0, pps_jitter_ns: float = 20.0, leap_s: int = 18,
                 pps_dropouts: list[tuple[int, int]] | None = None, pps_glitches: list[int] | None = None,
                 corrupt_every: int = 0, seed: int = 1, with_scs: bool = True,
                 motion: tuple[list[Sinusoid], list[Sinusoid]] | None = None,
                 mag_field_t=(2.0e-5, 1.0e-6, -4.3e-5)) -> None:
        self.rng = random.Random(seed)
        self.timing = timing or RotationTiming()
        self.osc = Oscillator(t_start_ns, drift_ppm, drift_rate_ppm_s, jitter_ticks, rng=random.Random(seed + 1))
        self.enc = protocol.BridgeEncoder()
        self.t = int(t_start_ns)
        self.t_start = int(t_start_ns)
        self.imu_period_ns = int(round(NS / imu_rate_hz))
        self.mag_period_ns = int(round(NS / mag_rate_hz))
        self.pps_jitter_ns = pps_jitter_ns
        self.leap_s = leap_s
        self.pps_dropouts = list(pps_dropouts or [])
        self.pps_glitches = sorted(pps_glitches or [])
        self.corrupt_every = corrupt_every
        self.motion_fn = motion if callable(motion) else None
        self.gyro_model, self.accel_model = (None, None) if self.motion_fn else (motion or default_motion())
        self.mag_fn = mag_field_t if callable(mag_field_t) else None
        self.mag_field = None if self.mag_fn else np.asarray(mag_field_t, float)
        self._corrupt_pending = 0
        self.imu_seq = 0
        self.pps_count = 0
        self.frames_sent = 0
        self.corrupted = 0
        self.with_scs = with_scs
        self.rotation_base = self.timing.rotation_at(t_start_ns) + 1
        self.next_k = self.rotation_base

    # ------------------------------------------------------------------ events
    def _events(self, t0: int, t1: int) -> list[tuple[int, str, object]]:
        ev: list[tuple[int, str, object]] = []
        p = self.imu_period_ns
        i = -(-(t0 - self.t_start) // p)
        while self.t_start + i * p < t1:
            ev.append((self.t_start + i * p, "imu", i))
            i += 1
        p = self.mag_period_ns
        i = -(-(t0 - self.t_start - 1_000_000) // p)
        while self.t_start + 1_000_000 + i * p < t1:          # mag reads offset by 1 ms
            ev.append((self.t_start + 1_000_000 + i * p, "mag", i))
            i += 1
        s = -(-t0 // NS)
        while s * NS < t1:
            if not any(a <= s * NS < b for a, b in self.pps_dropouts):
                ev.append((s * NS, "pps", s))
            if s * NS + NS // 2 >= t0 and s * NS + NS // 2 < t1:
                ev.append((s * NS + NS // 2, "status", s))
            s += 1
        for g in self.pps_glitches:
            if t0 <= g < t1:
                ev.append((g, "glitch", g))
        while self.with_scs and self.timing.scs_edge_ns(self.next_k) < t1:
            k = self.next_k
            if self.timing.scs_edge_ns(k) >= t0:
                ev.append((self.timing.scs_edge_ns(k), "scs", k))
            self.next_k += 1
        ev.sort(key=lambda e: e[0])
        return ev

    def _imu(self, t_ns: int) -> tuple[bytes, dict]:
        dt = self.imu_period_ns * 1e-9
        t1 = (t_ns - self.t_start) * 1e-9
        t0 = t1 - dt
        if self.motion_fn is not None:
            g, a = self.motion_fn(t_ns - self.imu_period_ns, t_ns)
            gyro, acc = [float(x) for x in g], [float(x) for x in a]
            gi, ai = gyro, acc
        else:
            gyro = [m.mean(t0, t1) for m in self.gyro_model]
            acc = [m.mean(t0, t1) for m in self.accel_model]
            gi = [m.at(t1) for m in self.gyro_model]
            ai = [m.at(t1) for m in self.accel_model]
        w = encode_adis(gyro, acc, dt)
        wi = encode_adis(gi, ai, dt)
        temp_c = 31.0 + 0.5 * math.sin(t1 / 100.0)
        self.imu_seq = (self.imu_seq + 1) & 0xFFFF
        ticks = self.osc.ticks(t_ns)
        raw = self.enc.imu(ticks, self.imu_seq, 0, int(round((temp_c - 25.0) / 0.00565)), wi["gyro"], wi["accel"],
                           w["dang"], w["dvel"])
        return raw, {"ticks": ticks, "gyro": gyro, "accel": acc, "dt": dt, "temp_c": temp_c, "seq": self.imu_seq}

    def frames_until(self, t_ns: int) -> list[tuple[bytes, Truth]]:
        """All frames with true time in [last call, t_ns), as (bytes, Truth)."""
        out: list[tuple[bytes, Truth]] = []
        t_ns = int(t_ns)
        if t_ns <= self.t:
            return out
        for te, kind, arg in self._events(self.t, t_ns):
            if kind == "imu":
                raw, d = self._imu(te)
                tr = Truth("imu", te, d["ticks"], d)
            elif kind == "mag":
                ticks = self.osc.ticks(te)
                f = np.asarray(self.mag_fn(te), float) if self.mag_fn else self.mag_field
                xyz = encode_hmc(f, 1)
                raw = self.enc.mag(ticks, xyz[0], xyz[1], xyz[2], 1, 1)
                tr = Truth("mag", te, ticks, {"field_t": f.copy()})
            elif kind in ("pps", "glitch"):
                edge = te + (self.rng.gauss(0.0, self.pps_jitter_ns) if kind == "pps" else 0.0)
                ticks = self.osc.ticks(int(round(edge)))
                gps_s = round(te / NS) + self.leap_s - GPS_UNIX_OFFSET_S
                self.pps_count += 1
                raw = self.enc.pps(ticks, gps_s // 604800, gps_s % 604800, self.leap_s, True, True, self.pps_count)
                tr = Truth(kind, te, ticks, {"gps_seconds": gps_s})
            elif kind == "scs":
                ticks = self.osc.ticks(te)
                raw = self.enc.scs(ticks, arg - self.rotation_base)
                tr = Truth("scs", te, ticks, {"k": arg, "rotation": (arg - self.rotation_base) & 0xFFFFFFFF})
            else:
                ticks = self.osc.ticks(te)
                raw = self.enc.status(ticks, frames_sent=self.frames_sent)
                tr = Truth("status", te, ticks, {})
            self.frames_sent += 1
            if self._corrupt_pending > 0 or (self.corrupt_every and self.frames_sent % self.corrupt_every == 0):
                self._corrupt_pending = max(0, self._corrupt_pending - 1)
                raw = self._corrupt(raw)
                tr.data["corrupted"] = True
            out.append((raw, tr))
        self.t = t_ns
        return out

    def corrupt_next(self, n: int = 1) -> None:
        """Damage the next ``n`` frames (cycling bit flip, truncation, bad CRC)."""
        self._corrupt_pending += int(n)

    def _corrupt(self, raw: bytes) -> bytes:
        self.corrupted += 1
        b = bytearray(raw)
        mode = self.corrupted % 3
        if mode == 0:
            i = self.rng.randrange(2, len(b))
            b[i] ^= 1 << self.rng.randrange(8)
            return bytes(b)
        if mode == 1:
            return bytes(b[: self.rng.randrange(1, len(b))])
        b[-1] ^= 0xFF
        return bytes(b)


# ------------------------------------------------------------------------------------ pty server
class BridgeEmulator:
    """Writes :class:`BridgeSim` frames to a pty in real time (true time = ``clock()``).

    ``start()`` opens the pty (raw mode) and returns; ``port`` is the slave path for pyserial.
    ``hang_up()`` closes the master (the tty disappears), ``stop()`` ends the thread.
    """

    def __init__(self, sim: BridgeSim | None = None, clock: Callable[[], int] = time.time_ns,
                 latency_ns: int = 200_000, **sim_kwargs) -> None:
        self.clock = clock
        self.sim = sim or BridgeSim(clock(), **sim_kwargs)
        self.latency_ns = latency_ns
        self.master: int | None = None
        self.slave: int | None = None
        self.port = ""
        self.truth: list[Truth] = []
        self.keep_truth = True
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.bytes_written = 0

    def start(self) -> "BridgeEmulator":
        try:
            self.master, self.slave = os.openpty()
        except OSError as exc:
            raise BridgeEmulatorError(f"bridge emulator: cannot open a pty ({exc})") from None
        tty.setraw(self.slave, termios.TCSANOW)
        self.port = os.ttyname(self.slave)
        self.sim.t = max(self.sim.t, self.clock() - self.latency_ns)
        self._thread = threading.Thread(target=self._loop, name="bridge-emulator", daemon=True)
        self._thread.start()
        return self

    def _loop(self) -> None:
        while not self._stop.is_set():
            frames = self.sim.frames_until(self.clock() - self.latency_ns)
            if frames:
                data = b"".join(f for f, _ in frames)
                if self.keep_truth:
                    self.truth.extend(t for _, t in frames)
                try:
                    os.write(self.master, data)
                    self.bytes_written += len(data)
                except OSError:
                    return
            time.sleep(0.002)

    def hang_up(self) -> None:
        """Close the pty (the device disappears)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self.master, self.slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = None

    stop = hang_up

    def __enter__(self) -> "BridgeEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# ------------------------------------------------------------------------------------ CLI
def _window(text: str) -> tuple[float, float]:
    try:
        a, b = text.split(":")
        return float(a), float(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:DURATION in seconds, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--drift-ppm", type=float, default=20.0, help="bridge oscillator error, ppm (default 20)")
    parser.add_argument("--drift-rate", type=float, default=0.0, help="oscillator drift rate, ppm/s (default 0)")
    parser.add_argument("--jitter-ticks", type=float, default=0.5, help="tick jitter, 1-sigma ticks of 100 ns")
    parser.add_argument("--pps-dropout", type=_window, action="append", default=[],
                        help="START:DURATION (s after start) without PPS; repeatable")
    parser.add_argument("--corrupt-every", type=int, default=0, help="damage every N-th frame (0 = none)")
    parser.add_argument("--scs-phase-s", type=float, default=0.003125, help="SCS edge to step 0, s")
    parser.add_argument("--hokuyo-drift-ppm", type=float, default=0.0, help="Hokuyo rotation period error, ppm")
    parser.add_argument("--hokuyo-port", type=int, default=0,
                        help="also run the Hokuyo emulator on this TCP port with the same rotation timing")
    parser.add_argument("--hokuyo-host", default="127.0.0.1")
    parser.add_argument("--link", default=None, help="also create this symlink to the pty (e.g. /tmp/bridge)")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after N seconds (0 = until Ctrl-C)")


def run(args: argparse.Namespace) -> int:
    now = time.time_ns()
    timing = RotationTiming(drift_ppm=args.hokuyo_drift_ppm, scs_phase_s=args.scs_phase_s, boot_ns=now)
    drops = [(now + int(a * NS), now + int((a + d) * NS)) for a, d in args.pps_dropout]
    sim = BridgeSim(now, timing, args.drift_ppm, args.drift_rate, args.jitter_ticks, pps_dropouts=drops,
                    corrupt_every=args.corrupt_every)
    emu = BridgeEmulator(sim)
    emu.keep_truth = False
    emu.start()
    hok = None
    if args.hokuyo_port:
        from mls_sim.emulators.hokuyo import HokuyoEmulator
        hok = HokuyoEmulator(args.hokuyo_host, args.hokuyo_port, timing).start()
        print(f"hokuyo emulator on {hok.host}:{hok.port}", flush=True)
    if args.link:
        try:
            if os.path.islink(args.link):
                os.unlink(args.link)
            os.symlink(emu.port, args.link)
        except OSError as exc:
            emu.stop()
            raise BridgeEmulatorError(f"bridge emulator: cannot create link {args.link} ({exc})") from None
    print(f"bridge emulator: frames on {emu.port}{' (' + args.link + ')' if args.link else ''}, "
          f"drift {args.drift_ppm} ppm", flush=True)
    t_end = time.monotonic() + args.duration if args.duration > 0 else math.inf
    try:
        while time.monotonic() < t_end:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
        if hok:
            hok.stop()
        if args.link and os.path.islink(args.link):
            os.unlink(args.link)
    print(f"bridge emulator: {emu.sim.frames_sent} frames, {emu.bytes_written} bytes", flush=True)
    return 0


# ------------------------------------------------------------------------------------ virtual rig
@dataclass
class RigResult:
    """Stamp errors (ns) of a virtual session against the emulators' truth."""

    imu_err_ns: np.ndarray
    scan_err_ns: np.ndarray
    scan_modes: list
    clock_log: list           # (true ns, error ns of ticks->time at that instant, sigma ns, state)
    decoder: dict
    client: dict
    clock: object
    stamper: object


def virtual_rig(duration_s: float = 30.0, drift_ppm: float = 20.0, host_jitter_s: float = 0.001,
                hokuyo_drift_ppm: float = 30.0, pps_dropouts_s: list[tuple[float, float]] | None = None,
                with_scs: bool = True, intensity: bool = False, first_step: int = 0, last_step: int = 1080,
                corrupt_every: int = 0, drift_rate_ppm_s: float = 0.0, seed: int = 7) -> RigResult:
    """Run the bridge and Hokuyo emulator cores with the driver cores in virtual time.

    Host receive times are true time + 0.2 ms + |N(0, host_jitter_s)| on a host clock that is
    0.37 s off; bytes are processed in host-receive order, as a node would. No sockets, no sleeps.
    """
    from mls_driver.bridge.clock import ClockModel
    from mls_driver.bridge.imu import ImuConverter
    from mls_driver.hokuyo import scip
    from mls_driver.hokuyo.client import RawScan
    from mls_driver.hokuyo.stamping import ScanStamper
    from mls_sim.emulators.hokuyo import HokuyoDevice

    rng = np.random.default_rng(seed)
    t0 = 1_765_000_000 * NS + 300_000_000
    timing = RotationTiming(drift_ppm=hokuyo_drift_ppm, scs_phase_s=0.003125, epoch_ns=t0 - 777_777_777,
                            boot_ns=t0 - 1234 * NS)
    drops = [(t0 + int(a * NS), t0 + int((a + d) * NS)) for a, d in (pps_dropouts_s or [])]
    sim = BridgeSim(t0, timing, drift_ppm, drift_rate_ppm_s, pps_dropouts=drops, corrupt_every=corrupt_every,
                    seed=seed)
    dev = HokuyoDevice(timing)
    cmd = scip.md_command(first_step, last_step, 1, 0, 0, intensity)
    dev.handle(cmd, t0)
    host_off = 370_000_000

    def host(t: int) -> int:
        return t + host_off + 200_000 + int(abs(rng.normal(0.0, host_jitter_s * 1e9)))

    t_end = t0 + int(duration_s * NS)
    arrivals: list[tuple[int, int, str, object]] = []
    n = 0
    last_h = 0
    for raw, tr in sim.frames_until(t_end):        # a serial link keeps the order of the frames
        if tr.kind == "scs" and not with_scs:
            continue
        last_h = max(last_h, host(tr.t_ns))
        arrivals.append((last_h, n, "bridge", (raw, tr)))
        n += 1
    last_h = 0
    while True:
        k = dev.next_stream_rotation()
        if k is None or timing.data_ready_ns(k) >= t_end:
            break
        resp, _ = dev.scan_response()
        last_h = max(last_h, host(timing.data_ready_ns(k)))
        arrivals.append((last_h, n, "scan", (resp, k)))
        n += 1
    arrivals.sort()

    from mls_driver.bridge.protocol import BridgeDecoder, ImuRawEvent, PpsEvent, ScsEvent
    dec = BridgeDecoder()
    clock = ClockModel()
    conv = ImuConverter()
    stamper = ScanStamper(scs_phase_s=timing.scs_phase_s)
    unwrap = scip.TimerUnwrapper()
    imu_true: dict[int, int] = {}
    scs_true: dict[int, int] = {}
    imu_err, scan_err, modes, clog = [], [], [], []
    splitter = scip.ResponseSplitter()
    nsteps = scip.scan_steps(first_step, last_step, 1)
    for h, _, kind, payload in arrivals:
        if kind == "bridge":
            raw, tr = payload
            if tr.kind == "imu":
                imu_true[tr.ticks] = tr.t_ns
            elif tr.kind == "scs":
                scs_true[tr.ticks] = tr.t_ns
            for ev in dec.feed(raw):
                clock.note_ticks(ev.ticks)
                if isinstance(ev, PpsEvent):
                    clock.update_pps(ev)
                    continue
                if clock.state() == "unlocked":
                    continue
                if isinstance(ev, ImuRawEvent):
                    s = conv.convert(ev, clock)
                    if ev.ticks in imu_true and clock.state() in ("locked", "holdover"):
                        imu_err.append(s.stamp_ns - imu_true[ev.ticks])
                        clog.append((imu_true[ev.ticks], s.stamp_ns - imu_true[ev.ticks],
                                     clock.uncertainty_ns(ev.ticks), clock.state()))
                elif isinstance(ev, ScsEvent):
                    stamper.add_scs(clock.ticks_to_time_ns(ev.ticks), ev.rotation, h)
        else:
            resp, k = payload
            for r in splitter.feed(resp):
                try:
                    sr = scip.split_response(r)
                    if sr.status != "99":
                        continue
                    d = scip.decode_scan(sr, intensity, nsteps)
                except scip.ScipError:
                    continue
                rs = RawScan(d.timer_ms, unwrap(d.timer_ms), h, d.ranges_mm, d.intensities, first_step,
                             last_step, 1, k, 1)
                st, mode = stamper.stamp(rs)
                if clock.state() in ("locked", "holdover"):
                    truth = timing.step_time_ns(k, first_step)
                    scan_err.append(st - truth)
                    modes.append(mode)
    return RigResult(np.asarray(imu_err, float), np.asarray(scan_err, float), modes, clog, dict(dec.counters),
                     {}, clock, stamper)
