"""A SCIP 2.0 TCP session with a Hokuyo UTM-30LX-EW (or its emulator): start-up, streaming, shutdown.

Pure Python over a socket, no rclpy: the ROS node (``hokuyo_node``) owns a :class:`HokuyoClient`,
calls :meth:`HokuyoClient.start`, then :meth:`HokuyoClient.read_scan` in a loop, and on
:class:`DeviceGone` calls :meth:`HokuyoClient.reconnect` (back-off) while it keeps running; or it
iterates :meth:`HokuyoClient.scans`, which does that itself. Parameters follow urg_node/urg_node2
(:class:`HokuyoParams`). Counters (``client.counters``) feed /diagnostics.

Start-up: QT (stop whatever a previous session left running), VV, PP, II, BM, then MD (ranges) or
ME (ranges + intensities, ``publish_intensity``) over the steps covering angle_min..angle_max with
``cluster``/``skip``, unlimited scans. Shutdown: QT then RS.
"""
from __future__ import annotations

import math
import socket
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from mls import contract
from mls.errors import MlsError
from mls_driver.hokuyo import scip


class DeviceGone(MlsError):
    """The sensor cannot be reached or the TCP link dropped (names the address)."""


class HokuyoError(MlsError):
    """The sensor refused the configuration (bad parameters, error status at start-up)."""


@dataclass
class HokuyoParams:
    """Driver parameters in the spirit of urg_node. Angles in radians (sensor frame, 0 = front,
    CCW positive), ``time_offset`` in seconds (added to every stamp, like urg_node2's)."""

    ip_address: str = "192.168.0.10"
    ip_port: int = 10940
    frame_id: str = contract.Frame.LASER
    angle_min: float = -0.75 * math.pi
    angle_max: float = 0.75 * math.pi
    cluster: int = 1
    skip: int = 0
    publish_intensity: bool = False
    time_offset: float = 0.0
    connect_timeout_s: float = 2.0
    read_timeout_s: float = 1.0
    error_limit: int = 4
    backoff_initial_s: float = 0.25
    backoff_max_s: float = 8.0

    def steps(self, amin: int = 0, amax: int = 1080, afrt: int = contract.HOKUYO_AFRT,
              ares: int = contract.HOKUYO_ARES) -> tuple[int, int]:
        """(first_step, last_step) covering angle_min..angle_max, clamped to the sensor's range."""
        inc = 2 * math.pi / ares
        first = max(amin, min(amax, afrt + math.ceil(self.angle_min / inc - 1e-9)))
        last = max(amin, min(amax, afrt + math.floor(self.angle_max / inc + 1e-9)))
        if last < first:
            raise HokuyoError(f"hokuyo: angle_min {self.angle_min} > angle_max {self.angle_max}")
        return first, last

    def check(self) -> None:
        if not 1 <= self.cluster <= 99:
            raise HokuyoError(f"hokuyo: cluster {self.cluster} out of 1..99")
        if not 0 <= self.skip <= 9:
            raise HokuyoError(f"hokuyo: skip {self.skip} out of 0..9")


@dataclass
class RawScan:
    """One scan as received: sensor timer (24-bit raw and unwrapped, ms), host receive time (ns),
    ranges in mm (uint32, sensor error codes < DMIN kept), intensities (raw) or None, and the step
    layout (first_step, cluster) needed to stamp it."""

    timer_raw_ms: int
    timer_ms: int
    host_rx_ns: int
    ranges_mm: np.ndarray
    intensities: np.ndarray | None
    first_step: int
    last_step: int
    cluster: int
    seq: int
    session: int


@dataclass
class SensorInfo:
    vv: dict = field(default_factory=dict)
    pp: dict = field(default_factory=dict)
    ii: dict = field(default_factory=dict)

    def pp_int(self, key: str, default: int) -> int:
        try:
            return int(self.pp.get(key, default))
        except ValueError:
            return default


class HokuyoClient:
    """SCIP 2.0 session over TCP. ``clock`` gives host time in ns (default ``time.time_ns``)."""

    def __init__(self, params: HokuyoParams | None = None, clock: Callable[[], int] = time.time_ns) -> None:
        self.params = params or HokuyoParams()
        self.params.check()
        self.clock = clock
        self.sock: socket.socket | None = None
        self.info = SensorInfo()
        self.splitter = scip.ResponseSplitter()
        self._queue: deque[tuple[bytes, int]] = deque()
        self._unwrap = scip.TimerUnwrapper()
        self._stream_cmd: bytes | None = None
        self.first_step = 0
        self.last_step = 1080
        self.dmin_mm = 23
        self.session = 0
        self.seq = 0
        self._consecutive_errors = 0
        self.counters = {k: 0 for k in (
            "scans", "checksum_errors", "truncated", "format_errors", "echo_mismatch", "status_0m",
            "status_errors", "stream_restarts", "reconnects", "connect_failures", "link_drops")}
        self.last_error = ""

    # ------------------------------------------------------------------ link
    @property
    def address(self) -> str:
        return f"{self.params.ip_address}:{self.params.ip_port}"

    @property
    def connected(self) -> bool:
        return self.sock is not None

    def connect(self) -> None:
        """Open the TCP link (no start-up); DeviceGone if the sensor does not answer."""
        self.close()
        try:
            s = socket.create_connection((self.params.ip_address, self.params.ip_port),
                                         timeout=self.params.connect_timeout_s)
        except OSError as exc:
            self.counters["connect_failures"] += 1
            raise DeviceGone(f"hokuyo {self.address}: cannot connect ({exc})") from None
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.settimeout(self.params.read_timeout_s)
        self.sock = s
        self.session += 1
        self.splitter = scip.ResponseSplitter()
        self._queue.clear()
        self._unwrap.reset()

    def close(self) -> None:
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
        self.sock = None

    def _gone(self, why: str) -> DeviceGone:
        self.counters["link_drops"] += 1
        self.last_error = why
        self.close()
        return DeviceGone(f"hokuyo {self.address}: {why}")

    def _send(self, line: bytes) -> None:
        if self.sock is None:
            raise DeviceGone(f"hokuyo {self.address}: not connected")
        try:
            self.sock.sendall(line + b"\n")
        except OSError as exc:
            raise self._gone(f"send failed ({exc})") from None

    def _next_response(self, timeout_s: float) -> tuple[bytes, int]:
        deadline = time.monotonic() + timeout_s
        while not self._queue:
            if self.sock is None:
                raise DeviceGone(f"hokuyo {self.address}: not connected")
            if time.monotonic() > deadline:
                raise self._gone(f"no data for {timeout_s:.1f} s")
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            except OSError as exc:
                raise self._gone(f"link error ({exc})") from None
            if not data:
                raise self._gone("connection closed by the sensor")
            t = self.clock()
            for r in self.splitter.feed(data):
                self._queue.append((r, t))
        return self._queue.popleft()

    # ------------------------------------------------------------------ commands
    def command(self, line: bytes, timeout_s: float | None = None) -> scip.Response:
        """Send one command, return its checked response; stale responses before it are dropped."""
        timeout_s = self.params.read_timeout_s * 2 if timeout_s is None else timeout_s
        self._send(line)
        deadline = time.monotonic() + timeout_s
        while True:
            raw, _ = self._next_response(max(0.05, deadline - time.monotonic()))
            try:
                r = scip.split_response(raw)
            except scip.ScipError:
                self.counters["format_errors"] += 1
                continue
            if r.echo != line:
                self.counters["echo_mismatch"] += 1   # stale scan data of an earlier stream
                if time.monotonic() > deadline:
                    raise self._gone(f"no answer to {line!r}")
                continue
            if not scip.status_ok(r.command, r.status):
                raise HokuyoError(f"hokuyo {self.address}: {line.decode(errors='replace')} answered status "
                                  f"{r.status}")
            return r

    def start(self) -> SensorInfo:
        """Start-up: QT, VV, PP, II, BM, then MD/ME streaming. Connects first if needed."""
        if self.sock is None:
            self.connect()
        self.command(b"QT")
        try:
            self.info.vv = scip.parse_kv(self.command(b"VV"))
            self.info.pp = scip.parse_kv(self.command(b"PP"))
            self.info.ii = scip.parse_kv(self.command(b"II"))
        except scip.ScipError as exc:
            raise HokuyoError(f"hokuyo {self.address}: bad start-up answer ({exc})") from None
        self.dmin_mm = self.info.pp_int("DMIN", 23)
        self.command(b"BM")
        self.start_stream()
        return self.info

    def start_stream(self) -> None:
        p = self.params
        amin, amax = self.info.pp_int("AMIN", 0), self.info.pp_int("AMAX", 1080)
        afrt, ares = self.info.pp_int("AFRT", contract.HOKUYO_AFRT), self.info.pp_int("ARES", contract.HOKUYO_ARES)
        self.first_step, self.last_step = p.steps(amin, amax, afrt, ares)
        cmd = scip.md_command(self.first_step, self.last_step, p.cluster, p.skip, 0, p.publish_intensity)
        self.command(cmd)
        self._stream_cmd = cmd
        self._consecutive_errors = 0

    def stop(self) -> None:
        """Shutdown: QT (stop streaming, laser off) and RS; errors ignored; closes the link."""
        if self.sock is not None:
            for c in (b"QT", b"RS"):
                try:
                    self.command(c, timeout_s=1.0)
                except (DeviceGone, HokuyoError):
                    break
        self._stream_cmd = None
        self.close()

    def diagnostics(self) -> dict[str, str]:
        """Key/values for /diagnostics (urg_node-style names plus the counters)."""
        d = {"IP Address": self.params.ip_address, "IP Port": str(self.params.ip_port),
             "Connected": str(self.connected), "Vendor Name": self.info.vv.get("VEND", ""),
             "Product Name": self.info.vv.get("PROD", ""), "Firmware Version": self.info.vv.get("FIRM", ""),
             "Protocol Version": self.info.vv.get("PROT", ""), "Device ID": self.info.vv.get("SERI", ""),
             "Device Status": self.info.ii.get("STAT", ""), "User Time Offset": str(self.params.time_offset),
             "Last Error": self.last_error}
        d.update({k: str(v) for k, v in self.counters.items()})
        return d

    def time_sync_probe(self) -> tuple[int, int, int]:
        """TM0/TM1/TM2: (host ns before, sensor ms, host ns after) for a host-offset estimate."""
        self.command(b"TM0")
        t0 = self.clock()
        r = self.command(b"TM1")
        t1 = self.clock()
        self.command(b"TM2")
        if not r.lines or len(r.lines[0]) != 5 or scip.checksum(r.lines[0][:4]) != r.lines[0][4]:
            raise HokuyoError(f"hokuyo {self.address}: malformed TM1 answer")
        return t0, scip.decode(r.lines[0][:4]), t1

    # ------------------------------------------------------------------ streaming
    def read_scan(self) -> RawScan:
        """The next good scan. Bad blocks, stale echoes and '0M' are counted and skipped; after
        ``error_limit`` consecutive error statuses the stream is restarted. DeviceGone on link loss."""
        if self._stream_cmd is None:
            raise DeviceGone(f"hokuyo {self.address}: not streaming (call start())")
        p = self.params
        nsteps = scip.scan_steps(self.first_step, self.last_step, p.cluster)
        while True:
            raw, t_rx = self._next_response(max(p.read_timeout_s, 0.1))
            try:
                data = scip.decode_stream_scan(raw, self._stream_cmd, p.publish_intensity, nsteps)
            except scip.ScipError as exc:
                self.last_error = str(exc)
                if exc.kind == "status":
                    self.counters["status_errors"] += 1
                    self._consecutive_errors += 1
                    if self._consecutive_errors >= p.error_limit:
                        self._restart_stream()
                    continue
                key = {"checksum": "checksum_errors", "truncated": "truncated", "echo": "echo_mismatch",
                       "unstable": "status_0m"}.get(exc.kind, "format_errors")
                self.counters[key] += 1
                continue
            if data is None:            # the ack of a (re)started stream
                continue
            self._consecutive_errors = 0
            self.counters["scans"] += 1
            self.seq += 1
            return RawScan(data.timer_ms, self._unwrap(data.timer_ms), t_rx, data.ranges_mm, data.intensities,
                           self.first_step, self.last_step, p.cluster, self.seq, self.session)

    def _restart_stream(self) -> None:
        self.counters["stream_restarts"] += 1
        self._consecutive_errors = 0
        try:
            self.command(b"QT")
            self.start_stream()
        except HokuyoError as exc:
            self.last_error = str(exc)

    def reconnect(self, max_attempts: int | None = None, sleep: Callable[[float], None] = time.sleep) -> None:
        """Reconnect and restart streaming with exponential back-off; DeviceGone after max_attempts."""
        delay = self.params.backoff_initial_s
        attempt = 0
        while True:
            attempt += 1
            try:
                self.connect()
                self.start()
                self.counters["reconnects"] += 1
                return
            except (DeviceGone, HokuyoError) as exc:
                self.last_error = str(exc)
                self.close()
                if max_attempts is not None and attempt >= max_attempts:
                    raise DeviceGone(f"hokuyo {self.address}: gave up after {attempt} attempts ({exc})") from None
            sleep(delay)
            delay = min(delay * 2, self.params.backoff_max_s)

    def scans(self, should_run: Callable[[], bool] = lambda: True) -> Iterator[RawScan]:
        """Scans forever, reconnecting with back-off on link loss, while ``should_run()``."""
        while should_run():
            try:
                if self._stream_cmd is None or self.sock is None:
                    self.reconnect(max_attempts=1)
                yield self.read_scan()
            except DeviceGone:
                if not should_run():
                    return
                try:
                    self.reconnect(max_attempts=3)
                except DeviceGone:
                    continue
