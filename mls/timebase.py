"""The time base of the contract: every header stamp is UTC as Unix time derived from GPS time.

unix = gps_seconds_since_1980-01-06 + 315 964 800 − leap_seconds (18 since 2017).
Stamps travel as integer nanoseconds wherever exactness matters (grids, pairing); floats are
seconds. LAS files carry Adjusted Standard GPS time = GPS seconds − 1e9.
"""
from __future__ import annotations

import numpy as np

GPS_UNIX_OFFSET_S = 315_964_800
DEFAULT_LEAP_SECONDS = 18
SECONDS_PER_WEEK = 604_800
NS = 1_000_000_000


def gps_to_unix(gps_seconds, leap_seconds: int = DEFAULT_LEAP_SECONDS):
    """GPS seconds since 1980-01-06 -> Unix seconds (UTC)."""
    return gps_seconds + GPS_UNIX_OFFSET_S - leap_seconds


def unix_to_gps(unix_seconds, leap_seconds: int = DEFAULT_LEAP_SECONDS):
    return unix_seconds - GPS_UNIX_OFFSET_S + leap_seconds


def gps_week_tow_to_unix_ns(week: int, tow_ns: int, leap_seconds: int = DEFAULT_LEAP_SECONDS) -> int:
    """GPS week and time of week [ns] -> Unix time [ns], exactly (integers)."""
    return (int(week) * SECONDS_PER_WEEK + GPS_UNIX_OFFSET_S - int(leap_seconds)) * NS + int(tow_ns)


def unix_ns_to_gps_week_tow_ns(unix_ns: int, leap_seconds: int = DEFAULT_LEAP_SECONDS) -> tuple[int, int]:
    gps_ns = int(unix_ns) - (GPS_UNIX_OFFSET_S - int(leap_seconds)) * NS
    week, tow = divmod(gps_ns, SECONDS_PER_WEEK * NS)
    return week, tow


def unix_to_las_gps_time(unix_seconds, leap_seconds: int = DEFAULT_LEAP_SECONDS):
    """Unix seconds -> LAS Adjusted Standard GPS time (GPS seconds − 1e9)."""
    return unix_to_gps(np.asarray(unix_seconds, float), leap_seconds) - 1e9


def stamp_to_ns(sec: int, nanosec: int) -> int:
    return int(sec) * NS + int(nanosec)


def ns_to_stamp(t_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(t_ns), NS)
    return sec, nsec


def ns_to_s(t_ns) -> float:
    return np.asarray(t_ns, dtype=np.int64) / NS if np.ndim(t_ns) else int(t_ns) / NS


def s_to_ns(t_s) -> int:
    """Seconds -> integer nanoseconds, rounded to the nearest ns."""
    return int(round(float(t_s) * NS))


def grid_ns(t_start_ns: int, t_end_ns: int, period_ns: int) -> np.ndarray:
    """Multiples of period_ns in [t_start_ns, t_end_ns] (the 100 Hz output grid uses 10 ms)."""
    first = -(-int(t_start_ns) // period_ns) * period_ns
    if first > t_end_ns:
        return np.zeros(0, dtype=np.int64)
    return np.arange(first, int(t_end_ns) + 1, period_ns, dtype=np.int64)
