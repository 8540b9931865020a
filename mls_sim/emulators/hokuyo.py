"""Emulate a Hokuyo UTM-30LX-EW over TCP (SCIP 2.0), serving synthetic or recorded scans.

Inputs: an optional rosbag2 bag whose /scan (metres) is served back as millimetres (NaN/inf and
values below range_min -> 0, the sensor's "no echo" code); without a bag, a synthetic room.
Output: a TCP server (default 127.0.0.1:10940) answering VV, PP, II, BM, QT, RS, RT, RB (twice),
TM0/1/2, MD, ME, GD, GE with the real framing; a 25 ms rotation whose period is off by
--drift-ppm; the sensor's 24-bit millisecond timer (latched at each rotation's SCS edge).
Example: ``mls emulate hokuyo --port 10940 --drift-ppm 30 --bag run1``

The timing of rotations (true time of each SCS edge, the step times, the sensor timer) lives in
:class:`RotationTiming`, which the trigger-bridge emulator (:mod:`mls_sim.emulators.bridge`) takes
too, so SCS edges and scans agree. True time is the contract's time base (UTC Unix ns); the
emulators take it from the host clock (``time.time_ns``).
"""
from __future__ import annotations

import argparse
import math
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator

import numpy as np

from mls import contract
from mls.errors import MlsError
from mls_driver.hokuyo import scip

STEPS = contract.HOKUYO_STEPS          # 1081
ARES = contract.HOKUYO_ARES            # 1440
AFRT = contract.HOKUYO_AFRT            # 540
DMIN_MM = 23
DMAX_MM = 60000
NOMINAL_PERIOD_PS = 25_000_000_000     # 25 ms in picoseconds

VV_LINES = (("VEND", "Hokuyo Automatic Co.,Ltd."), ("PROD", "SOKUIKI Sensor TOP-URG UTM-30LX-EW"),
            ("FIRM", "1.1.0 (2011-09-30)"), ("PROT", "SCIP 2.2"), ("SERI", "H0000001"))
PP_LINES = (("MODL", "UTM-30LX-EW"), ("DMIN", "23"), ("DMAX", "60000"), ("ARES", "1440"),
            ("AMIN", "0"), ("AMAX", "1080"), ("AFRT", "540"), ("SCAN", "2400"))


class EmulatorError(MlsError):
    """The emulator cannot start (port taken, bad bag, bad option)."""


# ------------------------------------------------------------------------------------ timing
@dataclass
class RotationTiming:
    """True timing of the scanner's rotations, shared by the Hokuyo and bridge emulators.

    Rotation ``k`` (an absolute integer) has its SCS edge at ``scs_edge_ns(k)`` (true time, ns);
    step ``s`` of it is measured at ``scs_edge_ns(k) + scs_phase_s + s * period / 1440``. The
    rotation period is 25 ms * (1 + drift_ppm e-6) of true time; the sensor's millisecond timer
    runs on the same crystal, so it counts exactly 25 ms per rotation, and is latched at the SCS
    edge for the scan's timestamp.
    """

    drift_ppm: float = 0.0
    scs_phase_s: float = 0.003125
    epoch_ns: int = 0                  # true time of rotation 0's SCS edge
    boot_ns: int = 0                   # true time at which the sensor timer read 0

    @property
    def period_ps(self) -> int:
        return int(round(NOMINAL_PERIOD_PS * (1.0 + self.drift_ppm * 1e-6)))

    @property
    def period_s(self) -> float:
        return self.period_ps * 1e-12

    def scs_edge_ns(self, k: int) -> int:
        return self.epoch_ns + (int(k) * self.period_ps) // 1000

    def rotation_at(self, t_ns: int) -> int:
        """The rotation whose SCS edge is the last at or before ``t_ns``."""
        return ((int(t_ns) - self.epoch_ns) * 1000) // self.period_ps

    def step_time_ns(self, k: int, step: float) -> float:
        """True time of a step (float ns; steps may be fractional)."""
        return self.scs_edge_ns(k) + self.scs_phase_s * 1e9 + step * self.period_ps / 1000.0 / ARES

    def sensor_ms(self, t_ns: int) -> int:
        """The sensor timer (ms, not masked) at true time ``t_ns``."""
        return ((int(t_ns) - self.boot_ns) * NOMINAL_PERIOD_PS) // (self.period_ps * 1_000_000)

    def scan_timer_ms(self, k: int) -> int:
        """The 24-bit timestamp the sensor sends with rotation ``k``."""
        return self.sensor_ms(self.scs_edge_ns(k)) & scip.TIMER_MASK

    def data_ready_ns(self, k: int) -> int:
        """True time the scan data of rotation ``k`` leaves the sensor (after step 1080)."""
        return int(self.step_time_ns(k, AMAX_STEP + 1)) + 300_000


AMAX_STEP = 1080


# ------------------------------------------------------------------------------------ sources
ScanSource = Callable[[int], tuple[np.ndarray, np.ndarray]]


def synthetic_room(k: int) -> tuple[np.ndarray, np.ndarray]:
    """A 8 m x 6 m room seen from a point that sways slowly; step 0..1080 -> (mm, intensity)."""
    ang = (np.arange(STEPS) - AFRT) * (2 * np.pi / ARES)
    dx = 0.2 * math.sin(k * 0.01)
    xmin, xmax, ymin, ymax = -3.0 - dx, 5.0 - dx, -2.0, 4.0
    c, s = np.cos(ang), np.sin(ang)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, xmax / c, np.where(c < 0, xmin / c, np.inf))
        ty = np.where(s > 0, ymax / s, np.where(s < 0, ymin / s, np.inf))
    r = np.minimum(tx, ty)
    r_mm = np.clip(np.round(r * 1000.0), 0, DMAX_MM).astype(np.int64)
    r_mm[(np.arange(STEPS) % 97) == 13] = 0            # a few "no echo" returns
    inten = (1500 + 1000 * np.abs(np.where(tx < ty, c, s))).astype(np.int64)
    return r_mm, inten


def iterator_source(it: Iterable[tuple[np.ndarray, np.ndarray]]) -> ScanSource:
    """Wrap an iterator of (ranges mm, intensities) into a source; repeats the last when exhausted."""
    itr: Iterator = iter(it)
    last: list = []
    lock = threading.Lock()

    def src(k: int) -> tuple[np.ndarray, np.ndarray]:
        with lock:
            try:
                last[:] = [next(itr)]
            except StopIteration:
                if not last:
                    raise EmulatorError("hokuyo emulator: the scan source is empty") from None
            return last[0]
    return src


def scan_msg_to_steps(msg) -> tuple[np.ndarray, np.ndarray]:
    """A LaserScan (metres, any angle_min) -> what the sensor sends for steps 0..1080: ranges in mm
    (NaN/inf/below DMIN -> 0, the "no echo" code; clipped to DMAX) and raw intensities (int64);
    steps the message does not cover are 0. Shared by :func:`bag_source` and the bag-driven rig."""
    r = np.asarray(msg.ranges, dtype=np.float64)
    bad = ~np.isfinite(r) | (r < DMIN_MM / 1000.0)
    mm = np.where(bad, 0, np.clip(np.round(np.where(bad, 0.0, r) * 1000.0), 0, DMAX_MM)).astype(np.int64)
    it = np.asarray(msg.intensities, dtype=np.float64)
    inten = np.clip(np.nan_to_num(it), 0, (1 << 18) - 1).astype(np.int64) if it.size == r.size \
        else np.zeros(r.size, np.int64)
    full_r = np.zeros(STEPS, np.int64)
    full_i = np.zeros(STEPS, np.int64)
    a0 = int(round(float(msg.angle_min) / (2 * np.pi / ARES))) + AFRT
    idx = a0 + np.arange(r.size)
    ok = (idx >= 0) & (idx < STEPS)
    full_r[idx[ok]] = mm[ok]
    full_i[idx[ok]] = inten[ok]
    return full_r, full_i


def bag_source(path: str) -> ScanSource:
    """Serve /scan of a rosbag2 bag (looped): metres -> mm, NaN/inf/below range_min -> 0."""
    from mls.bags import open_bag  # local: the emulator runs without bags too

    scans: list[tuple[np.ndarray, np.ndarray]] = []
    with open_bag(path) as bag:
        if contract.SCAN.name not in bag.topics:
            raise EmulatorError(f"{path}: bag has no {contract.SCAN.name} topic")
        for _, _, msg in bag.messages([contract.SCAN.name]):
            scans.append(scan_msg_to_steps(msg))
    if not scans:
        raise EmulatorError(f"{path}: bag holds no {contract.SCAN.name} messages")
    return lambda k: scans[k % len(scans)]


# ------------------------------------------------------------------------------------ faults
@dataclass
class Faults:
    """Faults to inject into the next streamed scans (counts), thread-safe enough for tests."""

    bad_checksum: int = 0
    status_0m: int = 0
    truncated: int = 0
    drop: int = 0
    injected: dict = field(default_factory=lambda: {"bad_checksum": 0, "status_0m": 0, "truncated": 0, "drop": 0})

    def take(self, kind: str) -> bool:
        n = getattr(self, kind)
        if n > 0:
            setattr(self, kind, n - 1)
            self.injected[kind] += 1
            return True
        return False


# ------------------------------------------------------------------------------------ device core
@dataclass
class Stream:
    intensity: bool
    start: int
    end: int
    cluster: int
    skip: int
    remaining: int | None       # None = unlimited
    echo_base: bytes            # MDsssseeeecci (13 chars)
    tag: bytes                  # b'' or b';tag'
    next_k: int = 0


def _group(values: np.ndarray, inten: np.ndarray, start: int, end: int, cluster: int):
    """Cluster steps start..end: per group the min of the valid (>= DMIN) ranges, else 0."""
    r = np.asarray(values[start:end + 1], dtype=np.int64)
    i = np.asarray(inten[start:end + 1], dtype=np.int64)
    if cluster == 1:
        return r, i
    n = scip.scan_steps(start, end, cluster)
    pad = n * cluster - r.size
    rr = np.concatenate([r, np.zeros(pad, np.int64)]).reshape(n, cluster)
    ii = np.concatenate([i, np.zeros(pad, np.int64)]).reshape(n, cluster)
    masked = np.where(rr >= DMIN_MM, rr, np.iinfo(np.int64).max)
    j = masked.argmin(axis=1)
    best = rr[np.arange(n), j]
    best = np.where(masked[np.arange(n), j] == np.iinfo(np.int64).max, rr.min(axis=1), best)
    return best, ii[np.arange(n), j]


class HokuyoDevice:
    """The sensor's state machine, time-free except for the true time passed in (pure core).

    ``handle(line, now_ns) -> bytes`` answers one request line; :meth:`scan_response` renders the
    streamed scan of a rotation. The TCP server and the virtual-time tests both drive it.
    """

    def __init__(self, timing: RotationTiming, source: ScanSource = synthetic_room,
                 faults: Faults | None = None) -> None:
        self.timing = timing
        self.source = source
        self.faults = faults or Faults()
        self.laser_on = False
        self.adjust_mode = False
        self.stream: Stream | None = None
        self.rb_pending_ns: int | None = None
        self.reboot_requested = False

    # -- helpers
    @staticmethod
    def _resp(echo: bytes, status: str, lines: Iterable[bytes] = ()) -> bytes:
        body = echo + b"\n" + scip.status_line(status) + b"\n"
        for ln in lines:
            body += ln + b"\n"
        return body + b"\n"

    def _scan_payload(self, k: int, start: int, end: int, cluster: int, intensity: bool) -> bytes:
        r, i = self.source(k)
        vr, vi = _group(np.clip(r, 0, (1 << 18) - 1), np.clip(i, 0, (1 << 18) - 1), start, end, cluster)
        if intensity:
            vals = np.empty(vr.size * 2, np.int64)
            vals[0::2], vals[1::2] = vr, vi
        else:
            vals = vr
        return scip.encode_array(vals, 3)

    def _ts_line(self, k: int) -> bytes:
        return scip.with_sum(scip.encode(self.timing.scan_timer_ms(k), 4))

    # -- commands
    def handle(self, line: bytes, now_ns: int) -> bytes:
        line = line.rstrip(b"\r\n")
        cmd, _, tag = line.partition(b";")
        name = cmd[:2]
        if len(tag) > 16:
            return self._resp(line, "0G")
        if name not in (b"RB",):
            self.rb_pending_ns = None
        if name in (b"VV", b"PP", b"II", b"BM", b"QT", b"RS", b"RT", b"RB") and len(cmd) != 2:
            return self._resp(line, "0D" if len(cmd) > 2 else "0C")
        if name == b"VV":
            return self._resp(line, "00", [scip.kv_line(k, v) for k, v in VV_LINES])
        if name == b"PP":
            return self._resp(line, "00", [scip.kv_line(k, v) for k, v in PP_LINES])
        if name == b"II":
            mesm = "004 Multi_scan" if self.stream else ("003 Single_scan" if self.laser_on else "000 Idle")
            t = scip.encode(self.timing.sensor_ms(now_ns) & scip.TIMER_MASK, 4).decode()
            return self._resp(line, "00", [scip.kv_line(k, v) for k, v in (
                ("MODL", "UTM-30LX-EW"), ("LASR", "ON" if self.laser_on else "OFF"), ("SCSP", "2400[rpm]"),
                ("MESM", mesm), ("SBPS", "Ethernet 100 [Mbps]"), ("TIME", t), ("STAT", "Stable 000 no error."))])
        if name == b"BM":
            was = self.laser_on
            self.laser_on = True
            return self._resp(line, "02" if was else "00")
        if name == b"QT":
            self.stream = None
            self.laser_on = False
            return self._resp(line, "00")
        if name in (b"RS", b"RT"):
            self.stream = None
            self.laser_on = False
            self.adjust_mode = False
            self.timing.boot_ns = int(now_ns)
            return self._resp(line, "00")
        if name == b"RB":
            if self.rb_pending_ns is not None and now_ns - self.rb_pending_ns <= 1_000_000_000:
                self.rb_pending_ns = None
                self.stream = None
                self.laser_on = False
                self.reboot_requested = True
                return self._resp(line, "00")
            self.rb_pending_ns = int(now_ns)
            return self._resp(line, "01")
        if name == b"TM":
            if len(cmd) != 3 or cmd[2:3] not in (b"0", b"1", b"2"):
                return self._resp(line, "01")
            c = cmd[2:3]
            if c == b"0":
                st = "02" if self.adjust_mode else "00"
                self.adjust_mode = True
                self.stream = None
                return self._resp(line, st)
            if c == b"1":   # real sensors answer TM1 outside adjust mode too (urg_sim)
                t = scip.encode(self.timing.sensor_ms(now_ns) & scip.TIMER_MASK, 4)
                return self._resp(line, "00", [scip.with_sum(t)])
            st = "00" if self.adjust_mode else "03"
            self.adjust_mode = False
            return self._resp(line, st)
        if name in (b"MD", b"ME", b"MS"):
            return self._start_stream(line, cmd, tag, now_ns)
        if name in (b"GD", b"GE", b"GS"):
            return self._single(line, cmd, now_ns)
        return self._resp(line, "0E")

    @staticmethod
    def _range_params(cmd: bytes) -> tuple[str, tuple[int, int, int]]:
        p = cmd[2:12]
        if not p[0:4].isdigit():
            return "01", (0, 0, 0)
        if not p[4:8].isdigit():
            return "02", (0, 0, 0)
        if not p[8:10].isdigit():
            return "03", (0, 0, 0)
        start, end, cluster = int(p[0:4]), int(p[4:8]), int(p[8:10])
        if end > AMAX_STEP:
            return "04", (0, 0, 0)
        if end < start:
            return "05", (0, 0, 0)
        if cluster < 1:
            return "03", (0, 0, 0)
        return "00", (start, end, cluster)

    def _start_stream(self, line: bytes, cmd: bytes, tag: bytes, now_ns: int) -> bytes:
        if len(cmd) < 15:
            return self._resp(line, "0C")
        if len(cmd) > 15:
            return self._resp(line, "0D")
        st, (start, end, cluster) = self._range_params(cmd)
        if st != "00":
            return self._resp(line, st)
        if not cmd[12:13].isdigit():
            return self._resp(line, "06")
        if not cmd[13:15].isdigit():
            return self._resp(line, "07")
        skip, n = int(cmd[12:13]), int(cmd[13:15])
        self.laser_on = True
        self.adjust_mode = False
        self.stream = Stream(cmd[:2] == b"ME", start, end, cluster, skip, n if n else None, cmd[:13],
                             (b";" + tag) if tag else b"", self.timing.rotation_at(now_ns) + 1)
        return self._resp(line, "00")

    def _single(self, line: bytes, cmd: bytes, now_ns: int) -> bytes:
        if len(cmd) != 12:
            return self._resp(line, "0C" if len(cmd) < 12 else "0D")
        st, (start, end, cluster) = self._range_params(cmd)
        if st != "00":
            return self._resp(line, st)
        if not self.laser_on:
            return self._resp(line, "10")
        k = self.timing.rotation_at(now_ns) - 1           # the last complete rotation
        payload = self._scan_payload(k, start, end, cluster, cmd[:2] == b"GE")
        return self._resp(line, "00", [self._ts_line(k)]) [:-1] + scip.data_block(payload) + b"\n"

    def next_stream_rotation(self) -> int | None:
        """The rotation whose scan the stream sends next (None when not streaming)."""
        return None if self.stream is None else self.stream.next_k

    def scan_response(self) -> tuple[bytes, bool]:
        """Render the stream's next scan; returns (bytes, drop_connection_after)."""
        s = self.stream
        assert s is not None
        k = s.next_k
        s.next_k += s.skip + 1
        if s.remaining is not None:
            s.remaining -= 1
            rem = s.remaining
        else:
            rem = 0
        echo = s.echo_base + f"{rem:02d}".encode() + s.tag
        if s.remaining is not None and s.remaining <= 0:
            self.stream = None
        drop = self.faults.take("drop")
        fault = "" if drop else next((f for f in ("status_0m", "bad_checksum", "truncated") if self.faults.take(f)), "")
        if fault == "status_0m":
            return echo + b"\n" + scip.status_line("0M") + b"\n\n", drop
        payload = self._scan_payload(k, s.start, s.end, s.cluster, s.intensity)
        block = scip.data_block(payload)
        if fault == "bad_checksum":
            lines = block.split(b"\n")
            j = min(3, len(lines) - 2)
            ln = bytearray(lines[j])
            ln[-1] = 0x30 + ((ln[-1] - 0x30 + 1) & 0x3F)
            lines[j] = bytes(ln)
            block = b"\n".join(lines)
        elif fault == "truncated":
            lines = block.split(b"\n")
            block = b"\n".join(lines[: max(1, len(lines) // 2)]) + b"\n"
        out = echo + b"\n" + scip.status_line("99") + b"\n" + self._ts_line(k) + b"\n" + block + b"\n"
        if drop:
            out = out[: len(out) // 2]
        return out, drop


# ------------------------------------------------------------------------------------ TCP server
class HokuyoEmulator:
    """TCP server around :class:`HokuyoDevice`, paced by the host clock (true time = time.time_ns).

    One client at a time (like the sensor). ``start()`` returns once listening; ``port`` is the
    bound port (pass 0 for an ephemeral one); ``stop()`` closes everything.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 10940, timing: RotationTiming | None = None,
                 source: ScanSource = synthetic_room, faults: Faults | None = None,
                 clock: Callable[[], int] = time.time_ns, has_scan: Callable[[int], bool] | None = None,
                 max_behind_s: float | None = None) -> None:
        self.host = host
        #: a stream more than this late (the emulator was starved) skips to the current rotation;
        #: None = 5 rotations. A bag player sets it high: late scans are sent, not lost.
        self.max_behind_s = max_behind_s
        #: rotations for which ``has_scan(k)`` is False are not streamed (a recording has no scan
        #: there: before or after a bag); None = every rotation has one
        self.has_scan = has_scan
        self.port = port
        self.timing = timing or RotationTiming()
        self.source = source
        self.faults = faults or Faults()
        self.clock = clock
        self.device = HokuyoDevice(self.timing, source, self.faults)
        self._srv: socket.socket | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._conn: socket.socket | None = None
        self._wlock = threading.Lock()
        self.connections = 0
        self.scans_sent = 0
        self.sent: list[tuple[int, int]] = []      # (rotation, 24-bit timer) of each streamed scan

    def start(self) -> "HokuyoEmulator":
        try:
            self._srv = socket.create_server((self.host, self.port), reuse_port=False)
        except OSError as exc:
            raise EmulatorError(f"hokuyo emulator: cannot listen on {self.host}:{self.port} ({exc})") from None
        self.port = self._srv.getsockname()[1]
        self._srv.settimeout(0.2)
        t = threading.Thread(target=self._accept_loop, name="hokuyo-accept", daemon=True)
        t.start()
        self._threads.append(t)
        return self

    def inject(self, kind: str, count: int = 1) -> None:
        """Inject a fault into the next streamed scans: bad_checksum, status_0m, truncated, drop."""
        if kind not in ("bad_checksum", "status_0m", "truncated", "drop"):
            raise EmulatorError(f"hokuyo emulator: unknown fault {kind!r}")
        setattr(self.faults, kind, getattr(self.faults, kind) + count)

    def drop_connection(self) -> None:
        c = self._conn
        if c is not None:
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def stop(self) -> None:
        self._stop.set()
        self.drop_connection()
        if self._srv is not None:
            self._srv.close()
        for t in self._threads:
            t.join(timeout=2.0)

    def __enter__(self) -> "HokuyoEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _accept_loop(self) -> None:
        assert self._srv is not None
        while not self._stop.is_set():
            try:
                conn, _ = self._srv.accept()
            except (socket.timeout, OSError):
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.connections += 1
            self._conn = conn
            self.device.stream = None
            self.device.laser_on = False
            streamer = threading.Thread(target=self._stream_loop, args=(conn,), daemon=True)
            streamer.start()
            self._serve(conn)
            streamer.join(timeout=1.0)
            self._conn = None

    def _send(self, conn: socket.socket, data: bytes) -> bool:
        try:
            with self._wlock:
                conn.sendall(data)
            return True
        except OSError:
            return False

    def _close(self, conn: socket.socket) -> None:
        try:
            conn.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        conn.close()

    def _serve(self, conn: socket.socket) -> None:
        buf = bytearray()
        conn.settimeout(0.2)
        while not self._stop.is_set():
            try:
                data = conn.recv(4096)
            except socket.timeout:
                continue
            except OSError:
                break
            if not data:
                break
            buf += data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
            while b"\n" in buf:
                i = buf.index(b"\n")
                line = bytes(buf[:i])
                del buf[:i + 1]
                if not line:
                    continue
                with self._wlock:
                    resp = self.device.handle(line, self.clock())
                    try:
                        conn.sendall(resp)
                    except OSError:
                        break
                if self.device.reboot_requested:
                    self.device.reboot_requested = False
                    self.timing.boot_ns = self.clock()
                    self._close(conn)
                    return
        self._close(conn)

    def _stream_loop(self, conn: socket.socket) -> None:
        while not self._stop.is_set() and conn.fileno() >= 0:
            k = self.device.next_stream_rotation()
            if k is None:
                time.sleep(0.002)
                continue
            due = self.timing.data_ready_ns(k)
            now = self.clock()
            if due > now:
                time.sleep(min((due - now) / 1e9, 0.01))
                continue
            behind = 5 * self.timing.period_ps // 1000 if self.max_behind_s is None else self.max_behind_s * 1e9
            if now - due > behind:   # fell behind: skip to current rotation
                with self._wlock:
                    if self.device.stream is not None:
                        self.device.stream.next_k = self.timing.rotation_at(now) - 1
                continue
            with self._wlock:
                if self.device.stream is None or self.device.stream.next_k != k:
                    continue
                if self.has_scan is not None and not self.has_scan(k):
                    self.device.stream.next_k += self.device.stream.skip + 1
                    continue
                data, drop = self.device.scan_response()
                self.sent.append((k, self.timing.scan_timer_ms(k)))
                try:
                    conn.sendall(data)
                except OSError:
                    return
            self.scans_sent += 1
            if drop:
                self._close(conn)
                return


# ------------------------------------------------------------------------------------ CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=10940, help="TCP port (default 10940, the sensor's)")
    parser.add_argument("--bag", default=None, help="rosbag2 bag whose /scan to serve (metres -> mm); "
                        "default: a synthetic room")
    parser.add_argument("--drift-ppm", type=float, default=0.0,
                        help="rotation period error in ppm (the period is 25 ms * (1 + ppm 1e-6))")
    parser.add_argument("--scs-phase-s", type=float, default=0.003125,
                        help="time from the SCS edge to step 0, s (default 0.003125)")
    parser.add_argument("--fault-every", type=int, default=0,
                        help="inject one fault (cycling bad checksum, 0M, truncated) every N scans; 0 = none")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0 = run until Ctrl-C)")


def run(args: argparse.Namespace) -> int:
    source = bag_source(args.bag) if args.bag else synthetic_room
    timing = RotationTiming(drift_ppm=args.drift_ppm, scs_phase_s=args.scs_phase_s, boot_ns=time.time_ns())
    emu = HokuyoEmulator(args.host, args.port, timing, source).start()
    print(f"hokuyo emulator: UTM-30LX-EW on {emu.host}:{emu.port}, period {timing.period_s * 1e3:.6f} ms"
          f"{', bag ' + args.bag if args.bag else ', synthetic room'}", flush=True)
    kinds = ("bad_checksum", "status_0m", "truncated")
    t_end = time.monotonic() + args.duration if args.duration > 0 else math.inf
    n_faults = 0
    try:
        while time.monotonic() < t_end:
            time.sleep(0.05)
            if args.fault_every > 0 and emu.scans_sent >= (n_faults + 1) * args.fault_every:
                emu.inject(kinds[n_faults % len(kinds)])
                n_faults += 1
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    print(f"hokuyo emulator: {emu.connections} connection(s), {emu.scans_sent} scans sent", flush=True)
    return 0
