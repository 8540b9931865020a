"""Emulate a GNSS receiver on a pseudo-terminal: NMEA, NovAtel or u-blox bytes of given solutions.

Inputs: the simulator's solutions (SimSolution: epoch as UTC Unix ns, WGS84 lat/lon [deg],
ellipsoidal height [m], ENU sigmas [m], fix type, compass baseline primary -> secondary in ENU [m]),
or --bag (/gnss/fix and /gnss/baseline of a simulated bag), or a synthetic static or
circular track around --lat/--lon. Output: the receiver's byte stream, written in real time
(--speed > 1 for faster) to a pty whose slave path is printed (and symlinked with --link),
so a driver reads it through pyserial like a USB receiver (or, with --tcp HOST:PORT, served
over TCP like a receiver's Ethernet port: the driver opens socket://HOST:PORT).

Formats: nmea (GGA GST RMC ZDA HDT), novatel (BESTPOSA + HEADING2A, or binary with
--novatel-binary), ubx (NAV-PVT + NAV-RELPOSNED v1, NAV-TIMELS once per second), all (all three
interleaved). Faults on request: bad checksums, truncated frames, garbage bytes (probabilities
per frame), and closing the pty after some seconds (device gone).

Example:
    mls emulate gnss --format ubx --rate 10 --lat 48.7733 --lon 8.9121 --radius 20 --link /tmp/gnss0
    mls emulate gnss --format nmea --bag sim_bag --speed 5 --bad-checksum 0.01

The encoders here are written independently of the driver's decoders (mls_driver.gnss), so the
round-trip tests check one against the other.
"""
from __future__ import annotations

import argparse
import datetime
import math
import os
import random
import struct
import threading
import time
import tty
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from mls.errors import MlsError
from mls.timebase import NS, unix_ns_to_gps_week_tow_ns

FORMATS = ("nmea", "novatel", "ubx", "all")
_FIX_NAMES = ("fixed", "float", "dgnss", "single", "none")


class GnssEmulatorError(MlsError):
    """A bad emulator argument or input (message names it)."""


@dataclass(frozen=True)
class SimSolution:
    """One simulated receiver epoch.

    t_ns: UTC Unix time [ns] of the epoch; lat/lon [deg] WGS84; h_m above the ellipsoid;
    sigma_enu_m: 1-sigma E, N, U [m]; fix: 'fixed' | 'float' | 'dgnss' | 'single' | 'none';
    baseline_enu_m: primary -> secondary antenna in ENU [m] or None; undulation_m: geoid
    separation (h = MSL height + undulation) [m].
    """

    t_ns: int
    lat_deg: float
    lon_deg: float
    h_m: float
    sigma_enu_m: tuple[float, float, float] = (0.01, 0.01, 0.02)
    fix: str = "fixed"
    baseline_enu_m: tuple[float, float, float] | None = None
    baseline_sigma_enu_m: tuple[float, float, float] = (0.003, 0.003, 0.006)
    baseline_fix: str = "fixed"
    undulation_m: float = 47.5
    num_sv: int = 20
    hdop: float = 0.8
    leap_seconds: int = 18


# -- checksums (independent of mls_driver) -----------------------------------------------------
def _xor(body: bytes) -> int:
    x = 0
    for b in body:
        x ^= b
    return x


def _crc32(data: bytes) -> int:
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


def _fletcher(data: bytes) -> bytes:
    a = b = 0
    for x in data:
        a = (a + x) & 0xFF
        b = (b + a) & 0xFF
    return bytes((a, b))


# -- NMEA --------------------------------------------------------------------------------------
_GGA_Q = {"fixed": 4, "float": 5, "dgnss": 2, "single": 1, "none": 0}
_RMC_MODE = {"fixed": "R", "float": "F", "dgnss": "D", "single": "A", "none": "N"}


def _utc(t_ns: int) -> tuple[datetime.datetime, int]:
    sec, frac = divmod(int(t_ns), NS)
    return datetime.datetime(1970, 1, 1) + datetime.timedelta(seconds=sec), frac


def nmea_time(t_ns: int) -> str:
    """hhmmss.ss with as many decimals (2..9) as the epoch needs to be exact."""
    dt, frac = _utc(t_ns)
    digits = f"{frac:09d}".rstrip("0").ljust(2, "0")
    return f"{dt:%H%M%S}.{digits}"


def _dm(value: float, deg_digits: int) -> tuple[str, int]:
    units = round(abs(value) * 60 * 10 ** 8)  # 1e-8 minutes
    deg, rem = divmod(units, 60 * 10 ** 8)
    mi, frac = divmod(rem, 10 ** 8)
    return f"{deg:0{deg_digits}d}{mi:02d}.{frac:08d}", (1 if value >= 0 else -1)


def _sentence(body: str) -> bytes:
    b = body.encode("ascii")
    return b"$" + b + b"*%02X\r\n" % _xor(b)


def encode_nmea(s: SimSolution, *, gst: bool = True, rmc: bool = True, zda: bool = True, hdt: bool = True,
                talker: str = "GN") -> list[bytes]:
    """GGA (+ GST, RMC, ZDA, HDT) sentences of one epoch."""
    tm = nmea_time(s.t_ns)
    lat, ls = _dm(s.lat_deg, 2)
    lon, os_ = _dm(s.lon_deg, 3)
    ns, ew = ("N" if ls > 0 else "S"), ("E" if os_ > 0 else "W")
    q = _GGA_Q[s.fix]
    msl = s.h_m - s.undulation_m
    out = [_sentence(f"{talker}GGA,{tm},{lat},{ns},{lon},{ew},{q},{s.num_sv:02d},{s.hdop:.2f},"
                     f"{msl:.4f},M,{s.undulation_m:.4f},M,{'1.0' if q in (2, 4, 5) else ''},"
                     f"{'0000' if q in (2, 4, 5) else ''}")]
    if gst:
        se, sn, su = s.sigma_enu_m
        out.append(_sentence(f"{talker}GST,{tm},{math.hypot(se, sn):.4f},{max(se, sn):.4f},{min(se, sn):.4f},"
                             f"{0.0 if sn >= se else 90.0:.1f},{sn:.4f},{se:.4f},{su:.4f}"))
    dt, _ = _utc(s.t_ns)
    if rmc:
        st = "V" if s.fix == "none" else "A"
        out.append(_sentence(f"{talker}RMC,{tm},{st},{lat},{ns},{lon},{ew},0.000,,{dt:%d%m%y},,,"
                             f"{_RMC_MODE[s.fix]},V"))
    if zda:
        out.append(_sentence(f"{talker}ZDA,{tm},{dt:%d},{dt:%m},{dt:%Y},00,00"))
    if hdt and s.baseline_enu_m is not None:
        e, n, _u = s.baseline_enu_m
        out.append(_sentence(f"GPHDT,{math.degrees(math.atan2(e, n)) % 360.0:.4f},T"))
    return out


# -- NovAtel -----------------------------------------------------------------------------------
_NOVA_POS = {"fixed": "NARROW_INT", "float": "NARROW_FLOAT", "dgnss": "PSRDIFF", "single": "SINGLE", "none": "NONE"}
_NOVA_POS_CODE = {"NONE": 0, "SINGLE": 16, "PSRDIFF": 17, "NARROW_FLOAT": 34, "NARROW_INT": 50}


def _gps_week_ms(s: SimSolution) -> tuple[int, int]:
    week, tow_ns = unix_ns_to_gps_week_tow_ns(s.t_ns, s.leap_seconds)
    ms = (tow_ns + 500_000) // 1_000_000
    if ms >= 604_800_000:
        week, ms = week + 1, ms - 604_800_000
    return week, ms


def _heading_pitch(s: SimSolution) -> tuple[float, float, float, float, float]:
    e, n, u = s.baseline_enu_m
    horiz = math.hypot(e, n)
    length = math.sqrt(e * e + n * n + u * u)
    se, sn, su = s.baseline_sigma_enu_m
    hs = math.degrees(math.hypot(se, sn) / math.sqrt(2) / max(horiz, 1e-9))
    ps = math.degrees(su / max(length, 1e-9))
    return length, math.degrees(math.atan2(e, n)) % 360.0, math.degrees(math.atan2(u, horiz)), hs, ps


def encode_novatel(s: SimSolution, *, binary: bool = False) -> list[bytes]:
    """BESTPOS (+ HEADING2 when a baseline is given), ASCII or binary."""
    week, ms = _gps_week_ms(s)
    sol_stat = "SOL_COMPUTED" if s.fix != "none" else "INSUFFICIENT_OBS"
    pos = _NOVA_POS[s.fix]
    se, sn, su = s.sigma_enu_m
    out = []
    if binary:
        und = struct.unpack("<f", struct.pack("<f", s.undulation_m))[0]
        payload = struct.pack("<IIdddfIfff4sffBBBBBBBB", 0 if sol_stat == "SOL_COMPUTED" else 1,
                              _NOVA_POS_CODE[pos], s.lat_deg, s.lon_deg, s.h_m - und, und, 61, sn, se, su,
                              b"0\0\0\0", 1.0, 0.0, s.num_sv, s.num_sv, s.num_sv, s.num_sv, 0, 0, 0, 0x33)
        out.append(_novatel_binary(42, week, ms, payload))
    else:
        out.append(_novatel_ascii(
            "BESTPOSA", week, ms,
            f"{sol_stat},{pos},{s.lat_deg:.11f},{s.lon_deg:.11f},{s.h_m - s.undulation_m:.4f},"
            f"{s.undulation_m:.4f},WGS84,{sn:.4f},{se:.4f},{su:.4f},\"0\",1.000,0.000,"
            f"{s.num_sv},{s.num_sv},{s.num_sv},{s.num_sv},00,00,00,33"))
    if s.baseline_enu_m is not None:
        length, hd, pt, hs, ps = _heading_pitch(s)
        bstat = "SOL_COMPUTED" if s.baseline_fix != "none" else "INSUFFICIENT_OBS"
        bpos = _NOVA_POS[s.baseline_fix]
        if binary:
            payload = struct.pack("<IIffffff4s4sBBBBBBBB", 0 if bstat == "SOL_COMPUTED" else 1,
                                  _NOVA_POS_CODE[bpos], length, hd, pt, 0.0, hs, ps, b"R222", b"AAAA",
                                  s.num_sv, s.num_sv, s.num_sv, s.num_sv, 0, 1, 0, 0x33)
            out.append(_novatel_binary(1335, week, ms, payload))
        else:
            out.append(_novatel_ascii(
                "HEADING2A", week, ms,
                f"{bstat},{bpos},{length:.9f},{hd:.9f},{pt:.10f},0,{hs:.9f},{ps:.9f},\"R222\",\"AAAA\","
                f"{s.num_sv},{s.num_sv},{s.num_sv},{s.num_sv},0,01,0,33"))
    return out


def _novatel_ascii(name: str, week: int, ms: int, fields: str) -> bytes:
    body = f"{name},COM1,0,80.0,FINESTEERING,{week},{ms // 1000}.{ms % 1000:03d},02000000,b1f6,16248;{fields}"
    b = body.encode("ascii")
    return b"#" + b + b"*%08x\r\n" % _crc32(b)


def _novatel_binary(msg_id: int, week: int, ms: int, payload: bytes) -> bytes:
    hdr = struct.pack("<3sBHbBHHBBHIIHH", b"\xaa\x44\x12", 28, msg_id, 0, 0x20, len(payload), 0, 160, 180,
                      week, ms, 0, 0, 16248)
    body = hdr + payload
    return body + struct.pack("<I", _crc32(body))


# -- UBX ---------------------------------------------------------------------------------------
_CARR = {"fixed": 2, "float": 1}


def _ubx(cls: int, mid: int, payload: bytes) -> bytes:
    body = struct.pack("<BBH", cls, mid, len(payload)) + payload
    return b"\xb5\x62" + body + _fletcher(body)


def _split_hp(x_0p1mm: int) -> tuple[int, int]:
    cm = int(x_0p1mm / 100)  # toward zero, so cm and the HP part share their sign
    return cm, x_0p1mm - cm * 100


def encode_ubx(s: SimSolution, *, timels: bool = False) -> list[bytes]:
    """NAV-PVT (+ NAV-RELPOSNED v1 when a baseline is given, + NAV-TIMELS on request)."""
    _, tow_ns = unix_ns_to_gps_week_tow_ns(s.t_ns, s.leap_seconds)
    itow = ((tow_ns + 500_000) // 1_000_000) % 604_800_000
    dt, nano = _utc(s.t_ns)
    none = s.fix == "none"
    flags = (0 if none else 1) | (2 if s.fix in ("fixed", "float", "dgnss") else 0) | (_CARR.get(s.fix, 0) << 6)
    se, sn, su = s.sigma_enu_m
    hacc = round(1000 * math.sqrt((se * se + sn * sn) / 2))
    out = [_ubx(1, 7, struct.pack(
        "<IHBBBBBBIiBBBBiiiiIIiiiiiIIHHIihH", itow, dt.year, dt.month, dt.day, dt.hour, dt.minute, dt.second,
        0x07, 20, nano, 0 if none else 3, flags, 0xE0, s.num_sv, round(s.lon_deg * 1e7), round(s.lat_deg * 1e7),
        round(s.h_m * 1000), round((s.h_m - s.undulation_m) * 1000), hacc, round(su * 1000),
        0, 0, 0, 0, 0, 100, 18_000_000, round(s.hdop * 150), 0, 0, 0, 0, 0))]
    if s.baseline_enu_m is not None:
        e, n, u = s.baseline_enu_m
        nn, ee, dd = round(n * 1e4), round(e * 1e4), round(-u * 1e4)
        length = round(math.sqrt(e * e + n * n + u * u) * 1e4)
        (ncm, nhp), (ecm, ehp), (dcm, dhp), (lcm, lhp) = (_split_hp(x) for x in (nn, ee, dd, length))
        bse, bsn, bsu = s.baseline_sigma_enu_m
        bnone = s.baseline_fix == "none"
        heading = round((math.degrees(math.atan2(e, n)) % 360.0) * 1e5)
        hs = _heading_pitch(s)[3]
        bflags = ((0 if bnone else 0x1 | 0x2 | 0x4) | (_CARR.get(s.baseline_fix, 0) << 3) | 0x20
                  | (0 if bnone else 0x100))
        out.append(_ubx(1, 0x3C, struct.pack(
            "<BBHIiiiiiIbbbbIIIIIII", 1, 0, 0, itow, ncm, ecm, dcm, lcm, heading, 0, nhp, ehp, dhp, lhp,
            round(bsn * 1e4), round(bse * 1e4), round(bsu * 1e4), round(math.sqrt(bse * bsn) * 1e4),
            round(hs * 1e5), 0, bflags)))
    if timels:
        out.append(_ubx(1, 0x26, struct.pack("<IB3xBbBbiHH3xB", itow, 0, 2, s.leap_seconds, 0, 0, 0, 0, 0, 0x01)))
    return out


def encode(s: SimSolution, fmt: str, *, novatel_binary: bool = False, timels: bool = False) -> list[bytes]:
    """The frames of one epoch in ``fmt`` ('nmea', 'novatel', 'ubx', 'all')."""
    if fmt == "nmea":
        return encode_nmea(s)
    if fmt == "novatel":
        return encode_novatel(s, binary=novatel_binary)
    if fmt == "ubx":
        return encode_ubx(s, timels=timels)
    if fmt == "all":
        return encode_nmea(s) + encode_novatel(s, binary=novatel_binary) + encode_ubx(s, timels=timels)
    raise GnssEmulatorError(f"unknown GNSS format {fmt!r} (one of {', '.join(FORMATS)})")


# -- faults ------------------------------------------------------------------------------------
@dataclass
class FaultPlan:
    """Per-frame fault probabilities and a device-gone time (seconds after the first write)."""

    bad_checksum: float = 0.0
    truncate: float = 0.0
    garbage: float = 0.0
    close_after_s: float | None = None
    seed: int = 0


@dataclass
class FaultCounts:
    bad_checksum: int = 0
    truncated: int = 0
    garbage: int = 0


def apply_faults(frames: list[bytes], plan: FaultPlan, rng: random.Random, counts: FaultCounts) -> bytes:
    """Join frames, corrupting some: a flipped checksum byte, a cut-off tail, inserted garbage."""
    out = bytearray()
    for fr in frames:
        if plan.garbage and rng.random() < plan.garbage:
            out += bytes(rng.choice(b"0123456789ABCDEFxyz,.\r\n\x00\xff") for _ in range(rng.randint(1, 24)))
            counts.garbage += 1
        r = rng.random()
        if plan.bad_checksum and r < plan.bad_checksum:
            b = bytearray(fr)
            if fr[:1] in (b"$", b"#"):
                star = b.rfind(b"*")
                b[star + 1] = ord("0") if b[star + 1] != ord("0") else ord("1")
            else:
                b[-1] ^= 0x5A
            fr = bytes(b)
            counts.bad_checksum += 1
        elif plan.truncate and r < plan.bad_checksum + plan.truncate:
            fr = fr[:rng.randint(1, len(fr) - 1)]
            counts.truncated += 1
        out += fr
    return bytes(out)


# -- solution sources --------------------------------------------------------------------------
def synthetic_solutions(lat_deg: float, lon_deg: float, h_m: float = 300.0, *, rate_hz: float = 10.0,
                        radius_m: float = 0.0, period_s: float = 60.0, start_ns: int | None = None,
                        duration_s: float | None = None, baseline_body_m=(0.0, 1.0, 0.0),
                        fix: str = "fixed") -> Iterator[SimSolution]:
    """A static (radius 0) or circular track around (lat, lon), baseline turning with the motion.

    Epochs on the grid of 1/rate_hz from ``start_ns`` (default: the next whole second of the host clock).
    """
    from mls.earth import MapOrigin

    if rate_hz <= 0:
        raise GnssEmulatorError(f"--rate must be > 0 Hz, got {rate_hz}")
    origin = MapOrigin(lat_deg, lon_deg, h_m)
    period_ns = round(NS / rate_hz)
    t0 = start_ns if start_ns is not None else (time.time_ns() // NS + 1) * NS
    k = 0
    bx, by, bz = baseline_body_m
    while duration_s is None or k * period_ns <= duration_s * NS:
        t = k * period_ns
        w = 2 * math.pi * (t / NS) / period_s
        e, n = radius_m * math.cos(w), radius_m * math.sin(w)
        yaw = w + math.pi / 2 if radius_m > 0 else 0.0
        la, lo, hh = origin.map_to_geodetic([e, n, 0.0])
        c, s_ = math.cos(yaw), math.sin(yaw)
        base = (c * bx - s_ * by, s_ * bx + c * by, bz)
        yield SimSolution(t0 + t, float(la), float(lo), float(hh), fix=fix, baseline_enu_m=base)
        k += 1


_STATUS_FIX = {2: "fixed", 1: "dgnss", 0: "single", -1: "none"}


def solutions_from_bag(path: str | Path) -> list[SimSolution]:
    """``/gnss/fix`` (+ ``/gnss/baseline`` with the same stamp) of a bag -> SimSolutions, by epoch."""
    from mls.bags import open_bag
    from mls.messages import stamp_ns

    fixes: dict[int, object] = {}
    bases: dict[int, object] = {}
    with open_bag(path) as bag:
        for topic, _t, msg in bag.messages(["/gnss/fix", "/gnss/baseline"]):
            (fixes if topic == "/gnss/fix" else bases)[stamp_ns(msg)] = msg
    if not fixes:
        raise GnssEmulatorError(f"{path}: no /gnss/fix messages to emulate")
    return solutions_from_messages(fixes, bases)


def solutions_from_messages(fixes: dict, bases: dict, leap_seconds: int = 18) -> list[SimSolution]:
    """NavSatFix and baseline messages keyed by header stamp (ns) -> SimSolutions by epoch; a
    baseline joins the fix with the same stamp. ``leap_seconds``: GPS - UTC of the epochs [s]."""
    out = []
    for t in sorted(fixes):
        f = fixes[t]
        cov = list(f.position_covariance)
        sig = tuple(math.sqrt(max(cov[i], 0.0)) for i in (0, 4, 8))
        b = bases.get(t)
        base = bsig = None
        if b is not None:
            p = b.pose.pose.position
            base = (p.x, p.y, p.z)
            bc = list(b.pose.covariance)
            bsig = tuple(math.sqrt(max(bc[i], 0.0)) for i in (0, 7, 14))
        out.append(SimSolution(t, f.latitude, f.longitude, f.altitude, sig, _STATUS_FIX.get(f.status.status, "none"),
                               base, bsig or (0.003, 0.003, 0.006), leap_seconds=leap_seconds))
    return out


# -- the pty device ----------------------------------------------------------------------------
@dataclass
class EmulatorStats:
    epochs: int = 0
    frames: int = 0
    bytes_written: int = 0
    bytes_dropped: int = 0   # the reader did not keep up (pty buffer full), as a UART would lose them
    faults: FaultCounts = field(default_factory=FaultCounts)


class PtyGnssEmulator:
    """Writes the frames of ``solutions`` to a pty in (scaled) real time from a background thread.

    ``device`` is the slave path a driver opens with pyserial. ``speed`` scales time (2 = twice as
    fast; 0 = as fast as possible). ``close_device()`` (or ``FaultPlan.close_after_s``) closes the
    pty: the reader then sees the device vanish. With ``tcp=(host, port)`` (port 0: any free one)
    the stream is served over TCP instead (every connected client gets it, like a receiver's
    Ethernet port) and ``device`` is the pyserial URL ``socket://host:port``.
    """

    def __init__(self, solutions: Iterable[SimSolution], fmt: str = "nmea", *, speed: float = 1.0,
                 novatel_binary: bool = False, faults: FaultPlan | None = None, link: str | Path | None = None,
                 start_delay_s: float = 0.0, tcp: tuple[str, int] | None = None):
        if fmt not in FORMATS:
            raise GnssEmulatorError(f"unknown GNSS format {fmt!r} (one of {', '.join(FORMATS)})")
        if speed < 0:
            raise GnssEmulatorError(f"--speed must be >= 0, got {speed}")
        self.fmt = fmt
        self.speed = float(speed)
        self.novatel_binary = novatel_binary
        self.faults = faults or FaultPlan()
        self.stats = EmulatorStats()
        self._solutions = iter(solutions)
        self._start_delay = start_delay_s
        self._server = None
        self._clients: list = []
        if tcp is not None:
            import socket

            try:
                self._server = socket.create_server((tcp[0], int(tcp[1])))
            except OSError as exc:
                raise GnssEmulatorError(f"--tcp {tcp[0]}:{tcp[1]}: cannot listen ({exc})") from None
            self._server.setblocking(False)
            self._master, self._slave = self._server, None
            self.device = f"socket://{tcp[0]}:{self._server.getsockname()[1]}"
            link = None
        else:
            self._master, self._slave = os.openpty()
            tty.setraw(self._slave)
            os.set_blocking(self._master, False)
            self.device = os.ttyname(self._slave)
        self.link = Path(link) if link else None
        if self.link is not None:
            if self.link.is_symlink() or self.link.exists():
                self.link.unlink()
            self.link.symlink_to(self.device)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="gnss-emulator", daemon=True)
        self.done = threading.Event()

    def start(self) -> "PtyGnssEmulator":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5)
        self.close_device()

    def close_device(self) -> None:
        """Close the pty (both ends): the device is gone."""
        with self._lock:
            if self._server is not None:
                for c in self._clients + [self._server]:
                    c.close()
                self._clients = []
                self._server = None
            else:
                for fd in (self._master, self._slave):
                    if fd is not None:
                        try:
                            os.close(fd)
                        except OSError:
                            pass
            self._master = self._slave = None
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()

    @property
    def closed(self) -> bool:
        return self._master is None

    def write(self, data: bytes) -> None:
        """Write bytes now (non-blocking; bytes the pty cannot take are dropped and counted)."""
        with self._lock:
            if self._master is None:
                return
            if self._server is not None:
                n = self._send_tcp(data)
            else:
                try:
                    n = os.write(self._master, data)
                except OSError:  # BlockingIOError: the reader is not keeping up
                    n = 0
            self.stats.bytes_written += n
            self.stats.bytes_dropped += len(data) - n

    def _send_tcp(self, data: bytes) -> int:
        while True:
            try:
                conn, _ = self._server.accept()
            except (BlockingIOError, OSError):
                break
            conn.setblocking(False)
            self._clients.append(conn)
        sent = 0
        for c in list(self._clients):
            try:
                sent = max(sent, c.send(data))
            except BlockingIOError:
                pass
            except OSError:
                self._clients.remove(c)
                c.close()
        return sent

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until every solution is written (or the device closed)."""
        return self.done.wait(timeout)

    def __enter__(self) -> "PtyGnssEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        rng = random.Random(self.faults.seed)
        wall0 = None
        epoch0 = None
        try:
            if self._start_delay:
                self._stop.wait(self._start_delay)
            for k, sol in enumerate(self._solutions):
                if self._stop.is_set() or self.closed:
                    break
                now = time.monotonic()
                if wall0 is None:
                    wall0, epoch0 = now, sol.t_ns
                if self.faults.close_after_s is not None and now - wall0 >= self.faults.close_after_s:
                    self.close_device()
                    break
                if self.speed > 0:
                    due = wall0 + (sol.t_ns - epoch0) / NS / self.speed
                    if due > now and self._stop.wait(due - now):
                        break
                frames = encode(sol, self.fmt, novatel_binary=self.novatel_binary, timels=(k % 10 == 0))
                data = apply_faults(frames, self.faults, rng, self.stats.faults)
                self.write(data)
                self.stats.epochs += 1
                self.stats.frames += len(frames)
        finally:
            self.done.set()


# -- CLI (mls emulate gnss) --------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = __doc__.split("\n\n", 1)[1] if parser.description is None else parser.description
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--format", choices=FORMATS, default="nmea",
                        help="byte stream: nmea (GGA GST RMC ZDA HDT), novatel (BESTPOS HEADING2), "
                             "ubx (NAV-PVT NAV-RELPOSNED v1), all (interleaved); default nmea")
    parser.add_argument("--novatel-binary", action="store_true", help="NovAtel binary logs (BESTPOSB, HEADING2B)")
    parser.add_argument("--bag", metavar="PATH", help="emulate the /gnss/fix and /gnss/baseline of this bag")
    parser.add_argument("--rate", type=float, default=10.0, help="synthetic solution rate [Hz] (default 10)")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="time scale: 1 = real time, 5 = five times faster, 0 = as fast as possible")
    parser.add_argument("--lat", type=float, default=48.7733, help="synthetic track centre latitude [deg]")
    parser.add_argument("--lon", type=float, default=8.9121, help="synthetic track centre longitude [deg]")
    parser.add_argument("--height", type=float, default=466.7, help="synthetic ellipsoidal height [m]")
    parser.add_argument("--radius", type=float, default=0.0, help="synthetic circle radius [m] (0 = static)")
    parser.add_argument("--period", type=float, default=60.0, help="synthetic circle period [s]")
    parser.add_argument("--fix", choices=_FIX_NAMES, default="fixed", help="synthetic solution type")
    parser.add_argument("--duration", type=float, default=None, help="synthetic stream length [s] (default: endless)")
    parser.add_argument("--link", metavar="PATH", help="also expose the pty as this symlink (e.g. /tmp/gnss0)")
    parser.add_argument("--tcp", metavar="HOST:PORT",
                        help="serve the stream over TCP instead of a pty (driver port socket://HOST:PORT)")
    parser.add_argument("--bad-checksum", type=float, default=0.0, metavar="P", help="per-frame probability")
    parser.add_argument("--truncate", type=float, default=0.0, metavar="P", help="per-frame probability")
    parser.add_argument("--garbage", type=float, default=0.0, metavar="P", help="per-frame probability")
    parser.add_argument("--close-after", type=float, default=None, metavar="S",
                        help="close the pty after S seconds (device gone)")
    parser.add_argument("--seed", type=int, default=0, help="fault random seed")


def run(args: argparse.Namespace) -> int:
    for name in ("bad_checksum", "truncate", "garbage"):
        p = getattr(args, name)
        if not 0.0 <= p <= 1.0:
            raise GnssEmulatorError(f"--{name.replace('_', '-')} must be a probability in [0, 1], got {p}")
    if args.bag:
        sols: Iterable[SimSolution] = solutions_from_bag(args.bag)
    else:
        sols = synthetic_solutions(args.lat, args.lon, args.height, rate_hz=args.rate, radius_m=args.radius,
                                   period_s=args.period, duration_s=args.duration, fix=args.fix)
    faults = FaultPlan(args.bad_checksum, args.truncate, args.garbage, args.close_after, args.seed)
    tcp = None
    if args.tcp:
        host, _, port = args.tcp.rpartition(":")
        if not host or not port.isdigit():
            raise GnssEmulatorError(f"--tcp {args.tcp}: expected HOST:PORT, e.g. 127.0.0.1:5017")
        tcp = (host, int(port))
    emu = PtyGnssEmulator(sols, args.format, speed=args.speed, novatel_binary=args.novatel_binary,
                          faults=faults, link=args.link, tcp=tcp)
    where = f"{emu.device}" + (f" (link {emu.link})" if emu.link else "")
    print(f"GNSS emulator ({args.format}) on {where}; Ctrl-C to stop", flush=True)
    import signal

    def _term(*_):  # SIGTERM (a test harness, systemd) stops like Ctrl-C: the link is removed
        raise KeyboardInterrupt

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _term) if main_thread else None
    emu.start()
    try:
        while not emu.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    st = emu.stats
    print(f"wrote {st.epochs} epochs, {st.frames} frames, {st.bytes_written} B ({st.bytes_dropped} B dropped); "
          f"faults: {st.faults.bad_checksum} bad checksum, {st.faults.truncated} truncated, {st.faults.garbage} garbage",
          flush=True)
    return 0
