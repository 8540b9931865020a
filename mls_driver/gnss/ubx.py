"""u-blox UBX decoders: NAV-PVT, NAV-RELPOSNED (v0, 40 B and v1, 64 B), NAV-TIMEGPS, NAV-TIMELS.

Input: one Fletcher-verified frame ``B5 62 cls id len payload ck`` (see :mod:`.framer`).
Output: records holding the receiver's integers in the receiver's units, named with the unit
(``_ms``, ``_mm``, ``_1e7deg``, ``_cm``, ``_0p1mm``, ``_1e5deg``), so nothing is rounded here;
the conversion to SI and the time base happens in :mod:`.solutions`. A payload of the wrong
length raises :class:`UbxPayloadError` (counted and dropped by the stream decoder).
Layouts: u-blox interface descriptions as transcribed in pyubx2 ``ubxtypes_get.py``.
"""
from __future__ import annotations

import struct
from typing import NamedTuple

from mls.errors import MlsError

NAV = 0x01
ID_PVT, ID_RELPOSNED, ID_TIMEGPS, ID_TIMELS = 0x07, 0x3C, 0x20, 0x26


class UbxPayloadError(MlsError, ValueError):
    """A checksum-valid UBX frame whose payload does not match its message layout."""


class NavPvt(NamedTuple):
    itow_ms: int
    year: int
    month: int
    day: int
    hour: int
    minute: int
    second: int
    valid: int            # b0 validDate, b1 validTime, b2 fullyResolved, b3 validMag
    tacc_ns: int
    nano_ns: int          # fraction of second, -1e9..1e9 (UTC = y-m-d h:m:s + nano)
    fix_type: int         # 0 none, 1 DR, 2 2D, 3 3D, 4 GNSS+DR, 5 time only
    flags: int            # b0 gnssFixOK, b1 diffSoln, b5 headVehValid, b6-7 carrSoln
    flags2: int           # b5 confirmedAvai, b6 confirmedDate, b7 confirmedTime
    num_sv: int
    lon_1e7deg: int
    lat_1e7deg: int
    height_mm: int        # above the ellipsoid
    hmsl_mm: int          # above mean sea level
    hacc_mm: int
    vacc_mm: int
    vel_n_mm_s: int
    vel_e_mm_s: int
    vel_d_mm_s: int
    gspeed_mm_s: int
    head_mot_1e5deg: int
    sacc_mm_s: int
    head_acc_1e5deg: int
    pdop_0p01: int
    flags3: int           # b0 invalidLlh
    reserved: int
    head_veh_1e5deg: int
    mag_dec_1e2deg: int
    mag_acc_1e2deg: int

    @property
    def gnss_fix_ok(self) -> bool:
        return bool(self.flags & 1)

    @property
    def diff_soln(self) -> bool:
        return bool(self.flags & 2)

    @property
    def carr_soln(self) -> int:
        return (self.flags >> 6) & 3

    @property
    def valid_date(self) -> bool:
        return bool(self.valid & 1)

    @property
    def valid_time(self) -> bool:
        return bool(self.valid & 2)

    @property
    def invalid_llh(self) -> bool:
        return bool(self.flags3 & 1)


class NavRelPosNed(NamedTuple):
    version: int                 # 0: 40-byte (M8P), 1: 64-byte (F9P)
    ref_station_id: int
    itow_ms: int
    rel_n_cm: int
    rel_e_cm: int
    rel_d_cm: int
    rel_length_cm: int | None    # v1 only
    rel_heading_1e5deg: int | None
    hp_n_0p1mm: int
    hp_e_0p1mm: int
    hp_d_0p1mm: int
    hp_length_0p1mm: int | None
    acc_n_0p1mm: int
    acc_e_0p1mm: int
    acc_d_0p1mm: int
    acc_length_0p1mm: int | None
    acc_heading_1e5deg: int | None
    flags: int

    @property
    def gnss_fix_ok(self) -> bool:
        return bool(self.flags & 1)

    @property
    def diff_soln(self) -> bool:
        return bool(self.flags & 2)

    @property
    def rel_pos_valid(self) -> bool:
        return bool(self.flags & 4)

    @property
    def carr_soln(self) -> int:
        return (self.flags >> 3) & 3

    @property
    def is_moving(self) -> bool:
        return bool(self.flags & 0x20)

    @property
    def heading_valid(self) -> bool:
        return self.version >= 1 and bool(self.flags & 0x100)

    @property
    def normalized(self) -> bool:
        return self.version >= 1 and bool(self.flags & 0x200)

    def ned_0p1mm(self) -> tuple[int, int, int]:
        """Relative position N, E, D in exact integer units of 0.1 mm (HP part folded in)."""
        return (self.rel_n_cm * 100 + self.hp_n_0p1mm, self.rel_e_cm * 100 + self.hp_e_0p1mm,
                self.rel_d_cm * 100 + self.hp_d_0p1mm)


class NavTimeGps(NamedTuple):
    itow_ms: int
    ftow_ns: int
    week: int
    leap_s: int
    valid: int            # b0 towValid, b1 weekValid, b2 leapSValid
    tacc_ns: int


class NavTimeLs(NamedTuple):
    itow_ms: int
    version: int
    src_of_curr_ls: int
    curr_ls: int
    src_of_ls_change: int
    ls_change: int
    time_to_ls_event_s: int
    date_of_ls_gps_wn: int
    date_of_ls_gps_dn: int
    valid: int            # b0 validCurrLs, b1 validTimeToLsEvent


_PVT = struct.Struct("<IHBBBBBBIiBBBBiiiiIIiiiiiIIHHIihH")
_REL1 = struct.Struct("<BBHIiiiiiIbbbbIIIIIII")
_REL0 = struct.Struct("<BBHIiiibbbBIIII")
_TGPS = struct.Struct("<IihbBI")
_TLS = struct.Struct("<IB3xBbBbiHH3xB")
assert _PVT.size == 92 and _REL1.size == 64 and _REL0.size == 40 and _TGPS.size == 16 and _TLS.size == 24


def payload(frame: bytes) -> tuple[int, int, bytes]:
    """(class, id, payload) of a verified frame."""
    n = frame[4] | (frame[5] << 8)
    return frame[2], frame[3], frame[6:6 + n]


def parse_nav_pvt(p: bytes) -> NavPvt:
    if len(p) != 92:
        raise UbxPayloadError(f"NAV-PVT: payload {len(p)} B, 92 expected")
    return NavPvt(*_PVT.unpack(p))


def parse_nav_relposned(p: bytes) -> NavRelPosNed:
    if len(p) == 64 and p[0] == 1:
        (v, _r, ref, itow, n, e, d, length, heading, _r1, hpn, hpe, hpd, hpl,
         an, ae, ad, al, ah, _r2, flags) = _REL1.unpack(p)
        return NavRelPosNed(v, ref, itow, n, e, d, length, heading, hpn, hpe, hpd, hpl, an, ae, ad, al, ah, flags)
    if len(p) == 40 and p[0] == 0:
        v, _r, ref, itow, n, e, d, hpn, hpe, hpd, _r1, an, ae, ad, flags = _REL0.unpack(p)
        return NavRelPosNed(v, ref, itow, n, e, d, None, None, hpn, hpe, hpd, None, an, ae, ad, None, None, flags)
    raise UbxPayloadError(f"NAV-RELPOSNED: version {p[0] if p else '?'} with {len(p)} B "
                          "(v0 = 40 B, v1 = 64 B expected)")


def parse_nav_timegps(p: bytes) -> NavTimeGps:
    if len(p) != 16:
        raise UbxPayloadError(f"NAV-TIMEGPS: payload {len(p)} B, 16 expected")
    return NavTimeGps(*_TGPS.unpack(p))


def parse_nav_timels(p: bytes) -> NavTimeLs:
    if len(p) != 24:
        raise UbxPayloadError(f"NAV-TIMELS: payload {len(p)} B, 24 expected")
    return NavTimeLs(*_TLS.unpack(p))


PARSERS = {(NAV, ID_PVT): parse_nav_pvt, (NAV, ID_RELPOSNED): parse_nav_relposned,
           (NAV, ID_TIMEGPS): parse_nav_timegps, (NAV, ID_TIMELS): parse_nav_timels}
NAMES = {(NAV, ID_PVT): "NAV-PVT", (NAV, ID_RELPOSNED): "NAV-RELPOSNED",
         (NAV, ID_TIMEGPS): "NAV-TIMEGPS", (NAV, ID_TIMELS): "NAV-TIMELS"}


def parse(frame: bytes):
    """Decode a verified UBX frame; None for a message without a decoder here."""
    cls, mid, p = payload(frame)
    fn = PARSERS.get((cls, mid))
    return None if fn is None else fn(p)
