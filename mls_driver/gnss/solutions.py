"""The contract's GNSS solution records, independent of the wire format they came from.

- :class:`PositionSolution`: the primary antenna's position, ellipsoidal height, ENU covariance.
- :class:`BaselineSolution`: the compass vector primary -> secondary antenna in ENU (``gnss_enu``).
- :class:`HeadingSolution`: a heading without a vector (NMEA HDT).

Every record is stamped with its own epoch: ``t_ns`` = UTC as Unix time in integer nanoseconds,
derived from GPS time by the contract's formula (:mod:`mls.timebase`), never the receive time.
Covariances are 3x3 row-major tuples in ENU [m²].
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from mls.messages import (COV_APPROXIMATED, COV_DIAGONAL_KNOWN, COV_UNKNOWN, NAVSAT_STATUS_FIX,
                          NAVSAT_STATUS_GBAS, NAVSAT_STATUS_NO_FIX, NAVSAT_STATUS_SBAS)

NAN = float("nan")


class SolutionType(str, Enum):
    """The receiver's solution type, for ``/diagnostics`` and the raw log."""

    FIXED = "fixed"    # RTK, ambiguities fixed
    FLOAT = "float"    # RTK, float ambiguities
    DGNSS = "dgnss"    # code differential (RTCM DGPS, SBAS, PPP)
    SINGLE = "single"  # autonomous
    NONE = "none"      # no (usable) solution


#: NavSatStatus by solution type: RTK fixed and float -> GBAS_FIX (contract), DGNSS -> SBAS_FIX.
NAVSAT_STATUS = {SolutionType.FIXED: NAVSAT_STATUS_GBAS, SolutionType.FLOAT: NAVSAT_STATUS_GBAS,
                 SolutionType.DGNSS: NAVSAT_STATUS_SBAS, SolutionType.SINGLE: NAVSAT_STATUS_FIX,
                 SolutionType.NONE: NAVSAT_STATUS_NO_FIX}


def diag3(a: float, b: float, c: float) -> tuple[float, ...]:
    return (a, 0.0, 0.0, 0.0, b, 0.0, 0.0, 0.0, c)


@dataclass(frozen=True)
class PositionSolution:
    """Primary antenna position at epoch ``t_ns`` (UTC Unix ns).

    lat/lon [deg] and ``h_m`` above the ellipsoid (WGS84 unless ``datum`` says otherwise);
    ``cov_enu`` [m²] with ``cov_type`` a NavSatFix COVARIANCE_TYPE_*; ``status`` a NavSatStatus.
    """

    t_ns: int
    lat_deg: float
    lon_deg: float
    h_m: float
    cov_enu: tuple[float, ...]
    cov_type: int
    solution_type: SolutionType
    status: int
    source: str                     # 'GNGGA', 'BESTPOSB', 'NAV-PVT', ...
    num_sv: int | None = None
    undulation_m: float | None = None
    datum: str = "WGS84"
    service: int = 1


@dataclass(frozen=True)
class BaselineSolution:
    """Compass baseline primary -> secondary antenna at epoch ``t_ns``: ``enu_m`` [m], ``cov_enu`` [m²].

    ``normalized``: the receiver reported a direction only (unit vector, no length); consumers
    scale it by the known antenna separation. ``heading_deg`` (clockwise from North) and its
    sigma are the receiver's own figures where it reports them.
    """

    t_ns: int
    enu_m: tuple[float, float, float]
    cov_enu: tuple[float, ...]
    solution_type: SolutionType
    source: str                     # 'NAV-RELPOSNED', 'HEADING2A', ...
    normalized: bool = False
    heading_deg: float | None = None
    heading_sigma_deg: float | None = None


@dataclass(frozen=True)
class HeadingSolution:
    """True heading of the baseline (clockwise from North) [deg] at ``t_ns``, without a vector (NMEA HDT)."""

    t_ns: int
    heading_deg: float
    source: str


Solution = PositionSolution | BaselineSolution | HeadingSolution


# -- NMEA --------------------------------------------------------------------------------------
#: GGA quality -> solution type. 3 (PPS), 6 (dead reckoning), 7 (manual), 8 (simulator) are NONE.
NMEA_QUALITY = {0: SolutionType.NONE, 1: SolutionType.SINGLE, 2: SolutionType.DGNSS, 4: SolutionType.FIXED,
                5: SolutionType.FLOAT, 9: SolutionType.DGNSS}
#: Horizontal 1-sigma per GGA quality when no GST is seen [m], times HDOP; vertical = 2x horizontal
#: and the variance uses 2x that again, as nmea_navsat_driver does (its epe_quality* defaults).
NMEA_EPE_M = {0: 1_000_000.0, 1: 4.0, 2: 0.1, 4: 0.02, 5: 4.0, 9: 3.0}
#: GNS mode character -> equivalent GGA quality (best constellation wins).
GNS_MODE_QUALITY = {"R": 4, "F": 5, "D": 2, "P": 2, "A": 1, "E": 6, "M": 7, "S": 8, "N": 0}
_GNS_RANK = {4: 5, 5: 4, 2: 3, 1: 2, 6: 1, 7: 1, 8: 1, 0: 0}


def gns_quality(mode: str) -> int:
    best = 0
    for ch in mode:
        q = GNS_MODE_QUALITY.get(ch, 0)
        if _GNS_RANK.get(q, 0) > _GNS_RANK.get(best, 0):
            best = q
    return best


def nmea_position(t_ns: int, fix, gst, source: str) -> PositionSolution:
    """A GGA or GNS record (+ optional GST of the same epoch) -> PositionSolution.

    h = altitude (MSL) + geoid separation. Covariance: GST's lat/lon/alt sigmas squared, **not**
    multiplied by HDOP (DIAGONAL_KNOWN); without GST, from the fix quality and HDOP (APPROXIMATED).
    """
    q = fix.quality if hasattr(fix, "quality") else gns_quality(fix.mode)
    st = NMEA_QUALITY.get(q, SolutionType.NONE)
    if fix.lat_deg is None or fix.lon_deg is None:
        st = SolutionType.NONE
    lat = NAN if fix.lat_deg is None else fix.lat_deg
    lon = NAN if fix.lon_deg is None else fix.lon_deg
    h = NAN if fix.alt_msl_m is None else fix.alt_msl_m + (fix.geoid_sep_m or 0.0)
    if st is SolutionType.NONE:
        cov, ctype = diag3(0.0, 0.0, 0.0), COV_UNKNOWN
    elif gst is not None and None not in (gst.sigma_lat_m, gst.sigma_lon_m, gst.sigma_alt_m):
        cov, ctype = diag3(gst.sigma_lon_m ** 2, gst.sigma_lat_m ** 2, gst.sigma_alt_m ** 2), COV_DIAGONAL_KNOWN
    else:
        hdop = fix.hdop if fix.hdop is not None else 1.0
        epe = NMEA_EPE_M[q]
        cov, ctype = diag3((hdop * epe) ** 2, (hdop * epe) ** 2, (2.0 * hdop * 2.0 * epe) ** 2), COV_APPROXIMATED
    return PositionSolution(t_ns, lat, lon, h, cov, ctype, st, NAVSAT_STATUS[st], source, fix.num_sv,
                            fix.geoid_sep_m)


# -- UBX ---------------------------------------------------------------------------------------
def ubx_pvt_type(pvt) -> SolutionType:
    if not pvt.gnss_fix_ok or pvt.fix_type in (0, 1, 5) or pvt.invalid_llh:
        return SolutionType.NONE
    if pvt.carr_soln == 2:
        return SolutionType.FIXED
    if pvt.carr_soln == 1:
        return SolutionType.FLOAT
    return SolutionType.DGNSS if pvt.diff_soln else SolutionType.SINGLE


def ubx_position(t_ns: int, pvt) -> PositionSolution:
    """NAV-PVT -> PositionSolution: height above the ellipsoid, covariance diag(hAcc², hAcc², vAcc²)."""
    st = ubx_pvt_type(pvt)
    h = pvt.hacc_mm * 1e-3
    v = pvt.vacc_mm * 1e-3
    return PositionSolution(t_ns, pvt.lat_1e7deg * 1e-7, pvt.lon_1e7deg * 1e-7, pvt.height_mm * 1e-3,
                            diag3(h * h, h * h, v * v), COV_DIAGONAL_KNOWN, st, NAVSAT_STATUS[st], "NAV-PVT",
                            pvt.num_sv, (pvt.height_mm - pvt.hmsl_mm) * 1e-3)


def ubx_baseline(t_ns: int, rel) -> BaselineSolution:
    """NAV-RELPOSNED (v0 or v1) -> BaselineSolution: NED -> ENU, accuracies -> diagonal covariance."""
    n, e, d = rel.ned_0p1mm()
    if not rel.rel_pos_valid or not rel.gnss_fix_ok:
        st = SolutionType.NONE
    else:
        st = {2: SolutionType.FIXED, 1: SolutionType.FLOAT}.get(rel.carr_soln, SolutionType.DGNSS)
    ae, an, ad = rel.acc_e_0p1mm * 1e-4, rel.acc_n_0p1mm * 1e-4, rel.acc_d_0p1mm * 1e-4
    hd = hs = None
    if rel.heading_valid:
        hd = rel.rel_heading_1e5deg * 1e-5
        hs = rel.acc_heading_1e5deg * 1e-5
    return BaselineSolution(t_ns, (e * 1e-4, n * 1e-4, -d * 1e-4), diag3(ae * ae, an * an, ad * ad), st,
                            "NAV-RELPOSNED", rel.normalized, hd, hs)


# -- NovAtel -----------------------------------------------------------------------------------
_NOVATEL_TYPE = {
    "NONE": SolutionType.NONE, "FIXEDPOS": SolutionType.SINGLE, "FIXEDHEIGHT": SolutionType.SINGLE,
    "DOPPLER_VELOCITY": SolutionType.NONE, "SINGLE": SolutionType.SINGLE, "PSRDIFF": SolutionType.DGNSS,
    "WAAS": SolutionType.DGNSS, "PROPAGATED": SolutionType.SINGLE, "L1_FLOAT": SolutionType.FLOAT,
    "IONOFREE_FLOAT": SolutionType.FLOAT, "NARROW_FLOAT": SolutionType.FLOAT, "L1_INT": SolutionType.FIXED,
    "WIDE_INT": SolutionType.FIXED, "NARROW_INT": SolutionType.FIXED, "RTK_DIRECT_INS": SolutionType.FIXED,
    "INS_SBAS": SolutionType.DGNSS, "INS_PSRSP": SolutionType.SINGLE, "INS_PSRDIFF": SolutionType.DGNSS,
    "INS_RTKFLOAT": SolutionType.FLOAT, "INS_RTKFIXED": SolutionType.FIXED,
    "PPP_CONVERGING": SolutionType.DGNSS, "PPP": SolutionType.DGNSS, "INS_PPP_CONVERGING": SolutionType.DGNSS,
    "INS_PPP": SolutionType.DGNSS, "PPP_BASIC_CONVERGING": SolutionType.DGNSS, "PPP_BASIC": SolutionType.DGNSS,
    "INS_PPP_BASIC_CONVERGING": SolutionType.DGNSS, "INS_PPP_BASIC": SolutionType.DGNSS,
}
#: Code-differential from a ground station is GBAS (as novatel_oem7_driver maps PSRDIFF).
_NOVATEL_GBAS = {"PSRDIFF", "INS_PSRDIFF"}


def novatel_type(sol_status: str, pos_type: str) -> SolutionType:
    if sol_status != "SOL_COMPUTED":
        return SolutionType.NONE
    return _NOVATEL_TYPE.get(pos_type, SolutionType.NONE)


def novatel_position(t_ns: int, bp, source: str) -> PositionSolution:
    """BESTPOS -> PositionSolution: h = hgt (MSL) + undulation; covariance diag(lon σ², lat σ², hgt σ²)."""
    st = novatel_type(bp.sol_status, bp.pos_type)
    status = NAVSAT_STATUS_GBAS if (bp.pos_type in _NOVATEL_GBAS and st is not SolutionType.NONE) else NAVSAT_STATUS[st]
    cov = diag3(bp.lon_sigma_m ** 2, bp.lat_sigma_m ** 2, bp.hgt_sigma_m ** 2)
    return PositionSolution(t_ns, bp.lat_deg, bp.lon_deg, bp.hgt_msl_m + bp.undulation_m, cov,
                            COV_DIAGONAL_KNOWN, st, status, source, bp.num_soln_svs, bp.undulation_m, bp.datum)


def novatel_baseline(t_ns: int, h2, source: str, length_sigma_m: float = 0.01) -> BaselineSolution:
    """HEADING2 -> BaselineSolution from length, heading (from North, clockwise) and pitch.

    ENU = L (cos p sin h, cos p cos h, sin p); covariance = J diag(σL², σh², σp²) Jᵀ, σL a
    parameter (HEADING2 reports no length sigma). A length <= 0 (unknown) gives a unit vector
    flagged ``normalized``.
    """
    st = novatel_type(h2.sol_status, h2.pos_type)
    length = h2.length_m
    normalized = not length > 0.0
    if normalized:
        length = 1.0
    h, p = math.radians(h2.heading_deg), math.radians(h2.pitch_deg)
    sh, ch, sp, cp = math.sin(h), math.cos(h), math.sin(p), math.cos(p)
    enu = (length * cp * sh, length * cp * ch, length * sp)
    jac = ((cp * sh, length * cp * ch, -length * sp * sh),
           (cp * ch, -length * cp * sh, -length * sp * ch),
           (sp, 0.0, length * cp))
    var = (0.0 if normalized else length_sigma_m ** 2, math.radians(h2.heading_sigma_deg) ** 2,
           math.radians(h2.pitch_sigma_deg) ** 2)
    cov = tuple(sum(jac[i][k] * var[k] * jac[j][k] for k in range(3)) for i in range(3) for j in range(3))
    return BaselineSolution(t_ns, enu, cov, st, source, normalized, h2.heading_deg, h2.heading_sigma_deg)
