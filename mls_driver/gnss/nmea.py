"""NMEA 0183 sentence decoders: GGA, GNS, GST, RMC, ZDA, HDT from any talker (GP, GN, GL, GA, GB, BD, GQ, ...).

Input: one checksum-verified sentence (``$...*HH`` with or without CR LF, see :mod:`.framer`).
Output: a small record with the sentence's fields in SI-ish units named in each field:
angles in degrees (latitude north and longitude east positive), heights in metres, times of day
as integer nanoseconds since 00:00 UTC (exact: parsed digit by digit, never through a float),
dates as (year, month, day). Empty fields become None. A field that does not parse raises
:class:`NmeaFieldError` (the stream decoder counts it and drops the sentence).
"""
from __future__ import annotations

from typing import NamedTuple

from mls.errors import MlsError

NS = 1_000_000_000


class NmeaFieldError(MlsError, ValueError):
    """A checksum-valid NMEA sentence whose field does not parse."""


class Gga(NamedTuple):
    talker: str
    tod_ns: int | None         # UTC time of day [ns]
    lat_deg: float | None
    lon_deg: float | None
    quality: int               # 0 invalid, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, 6 DR, ...
    num_sv: int | None
    hdop: float | None
    alt_msl_m: float | None    # antenna altitude above mean sea level (geoid) [m]
    geoid_sep_m: float | None  # geoid separation: ellipsoid height = alt + sep [m]
    diff_age_s: float | None


class Gns(NamedTuple):
    talker: str
    tod_ns: int | None
    lat_deg: float | None
    lon_deg: float | None
    mode: str                  # one character per constellation: N A D P R F E M S
    num_sv: int | None
    hdop: float | None
    alt_msl_m: float | None
    geoid_sep_m: float | None
    diff_age_s: float | None


class Gst(NamedTuple):
    talker: str
    tod_ns: int | None
    rms: float | None
    sigma_major_m: float | None
    sigma_minor_m: float | None
    orient_deg: float | None
    sigma_lat_m: float | None
    sigma_lon_m: float | None
    sigma_alt_m: float | None


class Rmc(NamedTuple):
    talker: str
    tod_ns: int | None
    status: str                # 'A' valid, 'V' warning
    lat_deg: float | None
    lon_deg: float | None
    speed_knots: float | None
    course_deg: float | None
    date: tuple[int, int, int] | None
    mode: str


class Zda(NamedTuple):
    talker: str
    tod_ns: int | None
    date: tuple[int, int, int] | None


class Hdt(NamedTuple):
    talker: str
    heading_deg: float | None  # true heading, clockwise from North


def _f(s: str) -> float | None:
    if not s:
        return None
    try:
        v = float(s)
    except ValueError:
        raise NmeaFieldError(f"not a number: {s!r}") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise NmeaFieldError(f"not a finite number: {s!r}")
    return v


def _i(s: str) -> int | None:
    if not s:
        return None
    if not s.isdigit():
        raise NmeaFieldError(f"not an integer: {s!r}")
    return int(s)


def parse_tod_ns(s: str) -> int | None:
    """``hhmmss[.fff...]`` -> integer ns since midnight (exact for up to 9 decimals)."""
    if not s:
        return None
    head, _, frac = s.partition(".")
    if len(head) != 6 or not head.isdigit() or (frac and (not frac.isdigit() or len(frac) > 9)):
        raise NmeaFieldError(f"bad time of day: {s!r}")
    hh, mm, ss = int(head[:2]), int(head[2:4]), int(head[4:6])
    if hh > 23 or mm > 59 or ss > 60:
        raise NmeaFieldError(f"bad time of day: {s!r}")
    return (hh * 3600 + mm * 60 + ss) * NS + (int(frac.ljust(9, "0")) if frac else 0)


def _latlon(v: str, hemi: str, deg_digits: int) -> float | None:
    """``(d)ddmm.mmmm`` + hemisphere -> signed degrees."""
    if not v:
        return None
    head, dot, frac = v.partition(".")
    if len(head) != deg_digits + 2 or not head.isdigit() or (frac and not frac.isdigit()):
        raise NmeaFieldError(f"bad coordinate: {v!r}")
    deg = int(head[:deg_digits])
    minutes = float(v[deg_digits:])
    if minutes >= 60.0 or deg > (90 if deg_digits == 2 else 180):
        raise NmeaFieldError(f"bad coordinate: {v!r}")
    val = deg + minutes / 60.0
    if hemi in ("S", "W"):
        return -val
    if hemi in ("N", "E"):
        return val
    raise NmeaFieldError(f"bad hemisphere: {hemi!r}")


def _fields(sentence: bytes, n_min: int) -> list[str]:
    text = sentence.decode("ascii", "replace").strip()
    star = text.rfind("*")
    body = text[1:star] if star > 0 else text[1:]
    parts = body.split(",")
    if len(parts) < n_min:
        raise NmeaFieldError(f"{parts[0]}: {len(parts) - 1} fields, at least {n_min - 1} expected")
    return parts


def sentence_type(sentence: bytes) -> tuple[str, str]:
    """(talker, type) of ``$TTXXX,...``; proprietary ``$P...`` gives ('P', rest)."""
    comma = sentence.find(b",")
    addr = sentence[1:comma if comma > 0 else len(sentence)].decode("ascii", "replace")
    if addr.startswith("P"):
        return "P", addr[1:]
    return addr[:-3], addr[-3:]


def parse_gga(s: bytes) -> Gga:
    p = _fields(s, 15)
    q = _i(p[6])
    return Gga(p[0][:-3], parse_tod_ns(p[1]), _latlon(p[2], p[3], 2), _latlon(p[4], p[5], 3),
               0 if q is None else q, _i(p[7]), _f(p[8]), _f(p[9]), _f(p[11]), _f(p[13]))


def parse_gns(s: bytes) -> Gns:
    p = _fields(s, 13)
    return Gns(p[0][:-3], parse_tod_ns(p[1]), _latlon(p[2], p[3], 2), _latlon(p[4], p[5], 3),
               p[6], _i(p[7]), _f(p[8]), _f(p[9]), _f(p[10]), _f(p[11]))


def parse_gst(s: bytes) -> Gst:
    p = _fields(s, 9)
    return Gst(p[0][:-3], parse_tod_ns(p[1]), *(_f(x) for x in p[2:9]))


def _date_ddmmyy(s: str) -> tuple[int, int, int] | None:
    if not s:
        return None
    if len(s) != 6 or not s.isdigit():
        raise NmeaFieldError(f"bad date: {s!r}")
    d, m, y = int(s[:2]), int(s[2:4]), int(s[4:])
    return _check_date(2000 + y if y < 80 else 1900 + y, m, d)


def _check_date(y: int, m: int, d: int) -> tuple[int, int, int]:
    import datetime

    try:
        datetime.date(y, m, d)
    except ValueError:
        raise NmeaFieldError(f"bad date: {y:04d}-{m:02d}-{d:02d}") from None
    return y, m, d


def parse_rmc(s: bytes) -> Rmc:
    p = _fields(s, 10)
    return Rmc(p[0][:-3], parse_tod_ns(p[1]), p[2], _latlon(p[3], p[4], 2), _latlon(p[5], p[6], 3),
               _f(p[7]), _f(p[8]), _date_ddmmyy(p[9]), p[12] if len(p) > 12 else "")


def parse_zda(s: bytes) -> Zda:
    p = _fields(s, 5)
    d, m, y = _i(p[2]), _i(p[3]), _i(p[4])
    date = None if None in (d, m, y) else _check_date(y, m, d)
    return Zda(p[0][:-3], parse_tod_ns(p[1]), date)


def parse_hdt(s: bytes) -> Hdt:
    p = _fields(s, 2)
    return Hdt(p[0][:-3], _f(p[1]))


PARSERS = {"GGA": parse_gga, "GNS": parse_gns, "GST": parse_gst, "RMC": parse_rmc,
           "ZDA": parse_zda, "HDT": parse_hdt}


def parse(sentence: bytes):
    """Decode a verified sentence; None for a sentence type without a decoder here."""
    _, kind = sentence_type(sentence)
    fn = PARSERS.get(kind)
    return None if fn is None else fn(sentence)
