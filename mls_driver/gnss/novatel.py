"""NovAtel OEM6/OEM7 log decoders: BESTPOS, HEADING2 and TIME, ASCII (``#...A``) and binary (``AA 44 12``).

Input: one CRC-verified frame (see :mod:`.framer`). Output: a :class:`Header` (GPS week and
time of week as integer milliseconds, exact) and a :class:`BestPos` or :class:`Heading2` record:
degrees, metres (BESTPOS height is above **mean sea level**; ellipsoidal = hgt + undulation),
standard deviations in metres (BESTPOS) or degrees (HEADING2), enums as their NovAtel names.
A field that does not parse raises :class:`NovatelFieldError`.
Layouts: NovAtel OEM7 firmware reference as transcribed in swri-robotics/novatel_gps_driver.
"""
from __future__ import annotations

import struct
from typing import NamedTuple

from mls.errors import MlsError

ID_BESTPOS, ID_HEADING2, ID_TIME = 42, 1335, 101


class NovatelFieldError(MlsError, ValueError):
    """A CRC-valid NovAtel log whose content does not parse."""


SOL_STATUS = {0: "SOL_COMPUTED", 1: "INSUFFICIENT_OBS", 2: "NO_CONVERGENCE", 3: "SINGULARITY",
              4: "COV_TRACE", 5: "TEST_DIST", 6: "COLD_START", 7: "V_H_LIMIT", 8: "VARIANCE",
              9: "RESIDUALS", 13: "INTEGRITY_WARNING", 18: "PENDING", 19: "INVALID_FIX",
              20: "UNAUTHORIZED", 22: "INVALID_RATE"}
POS_TYPE = {0: "NONE", 1: "FIXEDPOS", 2: "FIXEDHEIGHT", 8: "DOPPLER_VELOCITY", 16: "SINGLE",
            17: "PSRDIFF", 18: "WAAS", 19: "PROPAGATED", 32: "L1_FLOAT", 33: "IONOFREE_FLOAT",
            34: "NARROW_FLOAT", 48: "L1_INT", 49: "WIDE_INT", 50: "NARROW_INT", 51: "RTK_DIRECT_INS",
            52: "INS_SBAS", 53: "INS_PSRSP", 54: "INS_PSRDIFF", 55: "INS_RTKFLOAT", 56: "INS_RTKFIXED",
            68: "PPP_CONVERGING", 69: "PPP", 70: "OPERATIONAL", 71: "WARNING", 72: "OUT_OF_BOUNDS",
            73: "INS_PPP_CONVERGING", 74: "INS_PPP", 77: "PPP_BASIC_CONVERGING", 78: "PPP_BASIC",
            79: "INS_PPP_BASIC_CONVERGING", 80: "INS_PPP_BASIC"}
DATUM = {61: "WGS84", 63: "USER"}
TIME_STATUS = {20: "UNKNOWN", 60: "APPROXIMATE", 80: "COARSEADJUSTING", 100: "COARSE",
               120: "COARSESTEERING", 130: "FREEWHEELING", 140: "FINEADJUSTING", 160: "FINE",
               170: "FINEBACKUPSTEERING", 180: "FINESTEERING", 200: "SATTIME"}
POS_TYPE_CODE = {v: k for k, v in POS_TYPE.items()}
SOL_STATUS_CODE = {v: k for k, v in SOL_STATUS.items()}
DATUM_CODE = {v: k for k, v in DATUM.items()}
TIME_STATUS_CODE = {v: k for k, v in TIME_STATUS.items()}


class Header(NamedTuple):
    name: str            # 'BESTPOS', 'HEADING2' (no A/B suffix)
    message_id: int      # 42, 1335; -1 for an ASCII log whose name has no id here
    port: str
    sequence: int
    time_status: str
    week: int
    tow_ms: int          # GPS time of week [ms], exact
    receiver_status: int
    sw_version: int


class BestPos(NamedTuple):
    sol_status: str
    pos_type: str
    lat_deg: float
    lon_deg: float
    hgt_msl_m: float
    undulation_m: float
    datum: str
    lat_sigma_m: float
    lon_sigma_m: float
    hgt_sigma_m: float
    station_id: str
    diff_age_s: float
    sol_age_s: float
    num_svs: int
    num_soln_svs: int


class Heading2(NamedTuple):
    sol_status: str
    pos_type: str
    length_m: float       # baseline length (-1 / 0: unknown)
    heading_deg: float    # 0..360 clockwise from true North, master (primary) -> rover (secondary)
    pitch_deg: float      # elevation of the baseline above the horizon
    heading_sigma_deg: float
    pitch_sigma_deg: float
    rover_id: str
    master_id: str
    num_svs: int
    num_soln_svs: int
    soln_source: int


class Time(NamedTuple):
    """TIME log: receiver clock model and GPS -> UTC (UTC = GPS + offset + utc_offset)."""

    clock_status: str        # VALID, CONVERGING, ITERATING, INVALID, ERROR
    offset_s: float          # receiver clock offset from GPS time [s]
    offset_std_s: float
    utc_offset_s: float      # UTC - GPS [s], e.g. -18.0 (= -leap seconds)
    utc: tuple[int, int, int, int, int, int]  # year, month, day, hour, minute, ms of minute
    utc_status: str          # INVALID, VALID, WARNING


CLOCK_STATUS = {0: "VALID", 1: "CONVERGING", 2: "ITERATING", 3: "INVALID", 4: "ERROR"}
UTC_STATUS = {0: "INVALID", 1: "VALID", 2: "WARNING"}

_BIN_HDR = struct.Struct("<3sBHbBHHBBHIIHH")
_BESTPOS = struct.Struct("<IIdddfIfff4sffBBBBBBBB")
_HEADING2 = struct.Struct("<IIffffff4s4sBBBBBBBB")
_TIME = struct.Struct("<IdddIBBBBII")
assert _BIN_HDR.size == 28 and _BESTPOS.size == 72 and _HEADING2.size == 48 and _TIME.size == 44
_NAMES_BY_ID = {ID_BESTPOS: "BESTPOS", ID_HEADING2: "HEADING2", ID_TIME: "TIME"}
_IDS_BY_NAME = {v: k for k, v in _NAMES_BY_ID.items()}


def _enum(table: dict, code: int) -> str:
    return table.get(code, f"UNKNOWN_{code}")


def _gps_ms(s: str) -> int:
    """``"202512.200"`` GPS seconds of week -> integer ms (exact)."""
    head, _, frac = s.partition(".")
    if not head.isdigit() or (frac and (not frac.isdigit() or len(frac) > 3)):
        raise NovatelFieldError(f"bad GPS seconds: {s!r}")
    return int(head) * 1000 + (int(frac.ljust(3, "0")) if frac else 0)


def _flt(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise NovatelFieldError(f"not a number: {s!r}") from None
    if v != v or abs(v) == float("inf"):
        raise NovatelFieldError(f"not a finite number: {s!r}")
    return v


def _int(s: str, base: int = 10) -> int:
    try:
        return int(s, base)
    except ValueError:
        raise NovatelFieldError(f"not an integer: {s!r}") from None


def _str(s: bytes) -> str:
    return s.split(b"\0", 1)[0].decode("ascii", "replace")


# -- binary ----------------------------------------------------------------------------------
def parse_binary(frame: bytes):
    """(Header, record or None) of a verified binary frame; record None for other message ids."""
    (_sync, hlen, mid, _mtype, port, plen, seq, _idle, tstat, week, ms, rx, _res, sw) = _BIN_HDR.unpack_from(frame)
    hdr = Header(_NAMES_BY_ID.get(mid, f"ID{mid}"), mid, str(port), seq, _enum(TIME_STATUS, tstat),
                 week, ms, rx, sw)
    p = frame[hlen:hlen + plen]
    if mid == ID_BESTPOS:
        if len(p) < 72:
            raise NovatelFieldError(f"BESTPOSB: payload {len(p)} B, 72 expected")
        v = _BESTPOS.unpack_from(p)
        return hdr, BestPos(_enum(SOL_STATUS, v[0]), _enum(POS_TYPE, v[1]), v[2], v[3], v[4], v[5],
                            _enum(DATUM, v[6]), v[7], v[8], v[9], _str(v[10]), v[11], v[12], v[13], v[14])
    if mid == ID_HEADING2:
        if len(p) < 48:
            raise NovatelFieldError(f"HEADING2B: payload {len(p)} B, 48 expected")
        v = _HEADING2.unpack_from(p)
        return hdr, Heading2(_enum(SOL_STATUS, v[0]), _enum(POS_TYPE, v[1]), v[2], v[3], v[4], v[6], v[7],
                             _str(v[8]), _str(v[9]), v[10], v[11], v[14])
    if mid == ID_TIME:
        if len(p) < 44:
            raise NovatelFieldError(f"TIMEB: payload {len(p)} B, 44 expected")
        v = _TIME.unpack_from(p)
        return hdr, Time(_enum(CLOCK_STATUS, v[0]), v[1], v[2], v[3], (v[4], v[5], v[6], v[7], v[8], v[9]),
                         _enum(UTC_STATUS, v[10]))
    return hdr, None


# -- ASCII -----------------------------------------------------------------------------------
def parse_ascii(frame: bytes):
    """(Header, record or None) of a verified ``#NAMEA,...;...*crc`` log."""
    text = frame.decode("ascii", "replace").strip()
    star = text.rfind("*")
    head, sep, body = text[1:star].partition(";")
    if not sep:
        raise NovatelFieldError("no ';' between header and fields")
    h = head.split(",")
    if len(h) < 10:
        raise NovatelFieldError(f"header has {len(h)} fields, 10 expected")
    name = h[0][:-1] if h[0].endswith("A") else h[0]
    hdr = Header(name, _IDS_BY_NAME.get(name, -1), h[1], _int(h[2]), h[4], _int(h[5]), _gps_ms(h[6]),
                 _int(h[7], 16), _int(h[9]))
    f = body.split(",")
    if name == "BESTPOS":
        if len(f) < 21:
            raise NovatelFieldError(f"BESTPOSA: {len(f)} fields, 21 expected")
        return hdr, BestPos(f[0], f[1], _flt(f[2]), _flt(f[3]), _flt(f[4]), _flt(f[5]), f[6],
                            _flt(f[7]), _flt(f[8]), _flt(f[9]), f[10].strip('"'), _flt(f[11]), _flt(f[12]),
                            _int(f[13]), _int(f[14]))
    if name == "HEADING2":
        if len(f) < 18:
            raise NovatelFieldError(f"HEADING2A: {len(f)} fields, 18 expected")
        return hdr, Heading2(f[0], f[1], _flt(f[2]), _flt(f[3]), _flt(f[4]), _flt(f[6]), _flt(f[7]),
                             f[8].strip('"'), f[9].strip('"'), _int(f[10]), _int(f[11]), _int(f[14], 16))
    if name == "TIME":
        if len(f) < 11:
            raise NovatelFieldError(f"TIMEA: {len(f)} fields, 11 expected")
        return hdr, Time(f[0], _flt(f[1]), _flt(f[2]), _flt(f[3]), tuple(_int(x) for x in f[4:10]), f[10])
    return hdr, None
