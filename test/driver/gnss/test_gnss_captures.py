"""Real receiver captures decode to the values of independent decoders (pynmeagps, pyubx2,
nmea_navsat_driver, swri novatel_gps_driver) recorded in /work/shared/data/captures."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from mls.messages import COV_APPROXIMATED, COV_DIAGONAL_KNOWN
from mls.timebase import gps_week_tow_to_unix_ns
from mls_driver.gnss import BaselineSolution, GnssDecoder, GnssDecoderConfig, GnssFramer, PositionSolution, SolutionType
from mls_driver.gnss import nmea, novatel, ubx
from mls_driver.gnss.framer import NMEA, NOVATEL_ASCII, NOVATEL_BINARY, UBX

CAP = Path("/work/shared/data/captures")
pytestmark = pytest.mark.skipif(not CAP.is_dir(), reason="captures not available")


def _load(name: str) -> dict:
    return json.loads((CAP / name).read_text())


def _one_frame(raw: bytes, kind: str) -> bytes:
    fr = GnssFramer()
    frames = fr.feed(raw) + fr.flush()
    assert [f.kind for f in frames] == [kind], (raw, frames, fr.counters)
    assert fr.counters.dropped == 0
    return frames[0].data


def _nmea_rows(kind: str):
    exp = _load("expected_pynmeagps_nmea.json")["files"]
    rows = [(f, r) for f, lst in exp.items() for r in lst if r["msgID"] == kind]
    assert rows, kind
    return rows


def _hms(tod_ns: int) -> str:
    """As Python's datetime.time prints it (pynmeagps' time field): HH:MM:SS[.ffffff]."""
    s, us = divmod(tod_ns // 1000, 1_000_000)
    return f"{s // 3600:02d}:{s // 60 % 60:02d}:{s % 60:02d}" + (f".{us:06d}" if us else "")


def test_nmea_gga_matches_pynmeagps():
    for _f, r in _nmea_rows("GGA"):
        g = nmea.parse(_one_frame((r["raw"] + "\r\n").encode(), NMEA))
        e = r["fields"]
        assert g.talker == r["talker"]
        assert _hms(g.tod_ns) == e["time"]
        assert g.lat_deg == pytest.approx(e["lat"], abs=1e-9)
        assert g.lon_deg == pytest.approx(e["lon"], abs=1e-9)
        assert (g.quality, g.num_sv) == (e["quality"], e["numSV"])
        assert g.hdop == pytest.approx(e["HDOP"])
        assert g.alt_msl_m == pytest.approx(e["alt"]) and g.geoid_sep_m == pytest.approx(e["sep"])


def test_nmea_rmc_gst_hdt_match_pynmeagps():
    for _f, r in _nmea_rows("RMC"):
        m = nmea.parse(_one_frame((r["raw"] + "\r\n").encode(), NMEA))
        e = r["fields"]
        assert _hms(m.tod_ns) == e["time"] and m.status == e["status"]
        assert m.lat_deg == pytest.approx(e["lat"], abs=1e-9) and m.lon_deg == pytest.approx(e["lon"], abs=1e-9)
        assert "%04d-%02d-%02d" % m.date == e["date"]
        assert m.speed_knots == pytest.approx(e["spd"])
    for _f, r in _nmea_rows("GST"):
        g = nmea.parse(_one_frame((r["raw"] + "\r\n").encode(), NMEA))
        e = r["fields"]
        assert (g.rms, g.sigma_major_m, g.sigma_minor_m, g.orient_deg) == (
            e["rangeRms"], e["stdMajor"], e["stdMinor"], e["orient"])
        assert (g.sigma_lat_m, g.sigma_lon_m, g.sigma_alt_m) == (e["stdLat"], e["stdLong"], e["stdAlt"])
    for _f, r in _nmea_rows("HDT"):
        h = nmea.parse(_one_frame((r["raw"] + "\r\n").encode(), NMEA))
        assert h.heading_deg == r["fields"]["headingT"]


def test_nmea_gst_sigmas_are_not_scaled_by_hdop():
    """The nmea4 log has GGA (HDOP 5.88) + GST (lat 15, lon 24, alt 31 m) in one epoch."""
    dec = GnssDecoder(reference_ns=1_615_000_000 * 10 ** 9)
    sols = dec.feed((CAP / "pynmeagps/pygpsdata-nmea4.log").read_bytes()) + dec.flush()
    fix = [s for s in sols if isinstance(s, PositionSolution)][0]
    assert fix.cov_type == COV_DIAGONAL_KNOWN
    assert fix.cov_enu[0] == 24.0 ** 2 and fix.cov_enu[4] == 15.0 ** 2 and fix.cov_enu[8] == 31.0 ** 2
    # the date comes from the log's own ZDA/RMC (2021-03-06), not from the reference
    assert fix.t_ns == (1_614_988_800 + 10 * 3600 + 36 * 60 + 7) * 10 ** 9
    assert fix.h_m == pytest.approx(56.0 + 48.5)


def test_nmea_navsat_driver_log_gives_its_120_fixes():
    """nmea.log through our stream decoder == the ROS 2 nmea_navsat_driver's published fixes
    (no GST in this log, so the HDOP-scaled fallback covariance applies to both)."""
    rows = _load("nmea_navsat_driver/expected_ros2_driver_outputs.json")["rows"]
    expected = [p for r in rows for p in r["published"] if p["topic"] == "fix"]
    dec = GnssDecoder()  # no reference: the RMC dates resolve every GGA
    sols = dec.feed((CAP / "nmea_navsat_driver/nmea.log").read_bytes()) + dec.flush()
    fixes = [s for s in sols if isinstance(s, PositionSolution)]
    assert len(fixes) == len(expected) == 120
    for s, e in zip(fixes, expected):
        assert 48.7733 <= s.lat_deg <= 48.7734  # config_log.yaml
        assert s.lat_deg == pytest.approx(e["latitude"], abs=1e-12)
        assert s.lon_deg == pytest.approx(e["longitude"], abs=1e-12)
        assert s.h_m == pytest.approx(e["altitude"], abs=1e-9)
        assert s.status == e["status"] and s.service == e["service"]
        assert s.cov_type == e["position_covariance_type"] == COV_APPROXIMATED
        assert list(s.cov_enu) == pytest.approx(e["position_covariance"], rel=1e-12)
    # epochs: 2020-04-20 09:25:42.00 + k * 0.5 s, exact
    t0 = (1_587_340_800 + 9 * 3600 + 25 * 60 + 42) * 10 ** 9
    assert [s.t_ns for s in fixes] == [t0 + k * 500_000_000 for k in range(120)]
    assert dec.counters.dropped == 0 and dec.counters.decode_errors == 0


# -- UBX ---------------------------------------------------------------------------------------
def _ubx_rows():
    exp = _load("pyubx2/expected_pyubx2_nav_pvt_relposned.json")["files"]
    return [(f, r) for f, lst in exp.items() for r in lst]


def test_ubx_frames_match_pyubx2():
    rows = _ubx_rows()
    assert len(rows) == 48
    for _f, r in rows:
        rec = ubx.parse(_one_frame(bytes.fromhex(r["raw_hex"]), UBX))
        e = r["fields"]
        if r["identity"] == "NAV-PVT":
            assert (rec.itow_ms, rec.year, rec.month, rec.day, rec.hour, rec.minute, rec.second) == (
                e["iTOW"], e["year"], e["month"], e["day"], e["hour"], e["min"], e["second"])
            assert (rec.nano_ns, rec.tacc_ns, rec.fix_type, rec.num_sv) == (e["nano"], e["tAcc"], e["fixType"], e["numSV"])
            assert (rec.gnss_fix_ok, rec.diff_soln, rec.carr_soln) == (bool(e["gnssFixOk"]), bool(e["diffSoln"]), e["carrSoln"])
            assert rec.lat_1e7deg * 1e-7 == pytest.approx(e["lat"], abs=1e-12)
            assert rec.lon_1e7deg * 1e-7 == pytest.approx(e["lon"], abs=1e-12)
            assert (rec.height_mm, rec.hmsl_mm, rec.hacc_mm, rec.vacc_mm) == (e["height"], e["hMSL"], e["hAcc"], e["vAcc"])
            assert (rec.vel_n_mm_s, rec.vel_e_mm_s, rec.vel_d_mm_s) == (e["velN"], e["velE"], e["velD"])
            assert rec.pdop_0p01 * 0.01 == pytest.approx(e["pDOP"])
            assert rec.head_acc_1e5deg * 1e-5 == pytest.approx(e["headAcc"])
        else:
            assert r["identity"] == "NAV-RELPOSNED"
            assert (rec.version, rec.itow_ms, rec.ref_station_id) == (e["version"], e["iTOW"], e["refStationID"])
            n, ee, d = rec.ned_0p1mm()
            assert (n * 0.01, ee * 0.01, d * 0.01) == pytest.approx((e["relPosN"], e["relPosE"], e["relPosD"]))
            assert rec.acc_n_0p1mm * 0.1 == pytest.approx(e["accN"]) and rec.acc_d_0p1mm * 0.1 == pytest.approx(e["accD"])
            assert (rec.gnss_fix_ok, rec.rel_pos_valid, rec.carr_soln, rec.heading_valid, rec.normalized) == (
                bool(e["gnssFixOK"]), bool(e["relPosValid"]), e["carrSoln"], bool(e["relPosHeadingValid"]),
                bool(e["relPosNormalized"]))


@pytest.mark.parametrize("name", ["pygpsdata-NAV-ZED-X20P.log", "ucenter-ZEDF9P-configdebug.log",
                                  "pygpsdata-MIXED.log", "pygpsdata-NAV.log"])
def test_ubx_logs_stream_decode(name):
    rows = [r for f, r in _ubx_rows() if f.endswith(name)]
    dec = GnssDecoder()
    sols = dec.feed((CAP / "pyubx2" / name).read_bytes()) + dec.flush()
    pvts = [s for s in sols if isinstance(s, PositionSolution)]
    rels = [s for s in sols if isinstance(s, BaselineSolution)]
    exp_pvt = [r["fields"] for r in rows if r["identity"] == "NAV-PVT"]
    exp_rel = [r["fields"] for r in rows if r["identity"] == "NAV-RELPOSNED"]
    assert len(pvts) == len(exp_pvt) and len(rels) == len(exp_rel)
    assert dec.counters.checksum_errors == 0 and dec.counters.decode_errors == 0
    for s, e in zip(pvts, exp_pvt):
        # UTC fields + nano, exact integer ns
        sec = (e["year"], e["month"], e["day"], e["hour"], e["min"], e["second"])
        import calendar
        assert s.t_ns == calendar.timegm(sec) * 10 ** 9 + e["nano"]
        assert s.h_m == pytest.approx(e["height"] / 1000) and s.undulation_m == pytest.approx((e["height"] - e["hMSL"]) / 1000)
        assert s.cov_enu[0] == pytest.approx((e["hAcc"] / 1000) ** 2) and s.cov_enu[8] == pytest.approx((e["vAcc"] / 1000) ** 2)
    for s in rels:  # no base in these captures: relPosValid = 0 -> no usable baseline
        assert s.solution_type is SolutionType.NONE
        # stamped like the NAV-PVT of the same iTOW when there is one
    pvt_by_itow = {r["fields"]["iTOW"]: p.t_ns for r, p in zip([r for r in rows if r["identity"] == "NAV-PVT"], pvts)}
    for s, e in zip(rels, exp_rel):
        if e["iTOW"] in pvt_by_itow:
            assert s.t_ns == pvt_by_itow[e["iTOW"]]


# -- NovAtel -----------------------------------------------------------------------------------
def test_novatel_binary_matches_swri_decode():
    exp = _load("novatel/swri_binary_decoded.json")["records"]
    dec = GnssDecoder()
    sols = dec.feed((CAP / "novatel/swri_bestpos_bestvel_psrdop2_first5.bin").read_bytes()) + dec.flush()
    assert dec.counters.novatel_binary == 15 and dec.counters.dropped == 0
    assert dec.counters.unknown == 10  # BESTVELB and PSRDOP2B have no decoder here
    bestpos = [r for r in exp if r["msg_id"] == 42]
    assert len(sols) == len(bestpos) == 5
    for s, r in zip(sols, bestpos):
        b, h = r["BESTPOS"], r["header"]
        hdr, rec = novatel.parse_binary(_one_frame(bytes.fromhex(r["hex"]), NOVATEL_BINARY))
        assert (hdr.week, hdr.tow_ms, hdr.time_status) == (h["week"], h["gps_ms"], "FINESTEERING")
        assert (rec.lat_deg, rec.lon_deg, rec.hgt_msl_m) == (b["lat"], b["lon"], b["hgt_msl"])
        assert (rec.lat_sigma_m, rec.lon_sigma_m, rec.hgt_sigma_m) == (b["lat_sd"], b["lon_sd"], b["hgt_sd"])
        assert rec.pos_type == "SINGLE" and b["pos_type"] == 16 and rec.datum == "WGS84"
        assert s.t_ns == gps_week_tow_to_unix_ns(h["week"], h["gps_ms"] * 1_000_000, 18)
        assert s.h_m == b["hgt_msl"] + b["undulation"]
        assert s.cov_enu[0] == b["lon_sd"] ** 2 and s.cov_enu[4] == b["lat_sd"] ** 2 and s.cov_enu[8] == b["hgt_sd"] ** 2
        assert s.solution_type is SolutionType.SINGLE and s.status == 0


def test_novatel_ascii_samples():
    lines = (CAP / "novatel/ascii_samples.txt").read_bytes().splitlines(keepends=True)
    parsed = [novatel.parse_ascii(_one_frame(l if l.endswith(b"\n") else l + b"\r\n", NOVATEL_ASCII))
              for l in lines if l.strip()]
    assert len(parsed) == 8
    hdr, bp = parsed[0]   # novatel_edie bestpos.asc
    assert (hdr.name, hdr.week, hdr.tow_ms, hdr.time_status) == ("BESTPOS", 2000, 202_512_000, "FINESTEERING")
    assert (bp.sol_status, bp.pos_type, bp.lat_deg, bp.lon_deg) == ("SOL_COMPUTED", "SINGLE", 17.44306884140, 78.37411522222)
    assert (bp.hgt_msl_m, bp.undulation_m, bp.lat_sigma_m, bp.lon_sigma_m, bp.hgt_sigma_m) == (
        649.8119, -76.8, 0.9206, 1.0236, 1.9887)
    assert parsed[4][1].pos_type == "NARROW_INT" and parsed[2][1].pos_type == "WAAS"
    # swri parser_tests.cpp testHeading2AsciiParsing asserts
    for (hdr, h2), source in zip(parsed[5:7], (0, 4)):
        assert (h2.sol_status, h2.pos_type) == ("SOL_COMPUTED", "NARROW_INT")
        assert h2.length_m == pytest.approx(0.927607417) and h2.heading_deg == pytest.approx(178.347869873)
        assert h2.pitch_deg == pytest.approx(-1.3037414550)
        assert h2.heading_sigma_deg == pytest.approx(0.261901051) and h2.pitch_sigma_deg == pytest.approx(0.391376048)
        assert (h2.rover_id, h2.master_id, h2.num_svs, h2.num_soln_svs, h2.soln_source) == ("R222", "AAAA", 18, 17, source)
        assert (hdr.week, hdr.tow_ms) == (1622, 422_892_200)
    assert parsed[7][1] is None  # DUALANTENNAHEADINGA: no decoder, counted as unknown by the stream decoder


def test_novatel_heading2_baseline_vector():
    line = (CAP / "novatel/ascii_samples.txt").read_bytes().splitlines()[5] + b"\r\n"
    dec = GnssDecoder()
    (b,) = dec.feed(line)
    L, hd, pt = 0.927607417, math.radians(178.347869873), math.radians(-1.3037414550)
    assert b.enu_m == pytest.approx((L * math.cos(pt) * math.sin(hd), L * math.cos(pt) * math.cos(hd), L * math.sin(pt)),
                                    abs=1e-9)
    assert b.solution_type is SolutionType.FIXED and not b.normalized
    assert b.t_ns == gps_week_tow_to_unix_ns(1622, 422_892_200_000_000, 18)


# Real TIME logs (CRC-valid) quoted in public test code: an OEM7 TIMEA (novmsg ascii header test) and a
# Unicore UM980's NovAtel-compatible TIMEA / TIMEB pair (novmsg timeTestCases).
TIME_OEM7 = (b"#TIMEA,COM1,0,52.5,FINESTEERING,2209,507000.000,02000020,ec21,16809;VALID,1.0e-08,0.0,"
             b"-18.00000000000,2022,5,13,20,49,42000,VALID*ab9d81e7\r\n")
TIME_UM980_A = (b"#TIMEA,COM1,13504,97.0,FINE,2380,442654.000,562843644,14,18;VALID,-6.244420740e-05,"
                b"9.075413271e-09,-18.00000000000,2025,8,22,2,57,16000,VALID*70144497\r\n")
TIME_UM980_B = bytes.fromhex("aa44121c650000012c00c03461a04c09305d621afc4f8c212499120000000000a84d81508f5e10bf9ac2"
                             "98de427d433e00000000000032c0e907000008160239803e000001000000b3265817")


@pytest.mark.parametrize("raw", [TIME_OEM7, TIME_UM980_A, TIME_UM980_B])
def test_novatel_time_gives_the_leap_seconds(raw):
    import calendar
    parsed = (novatel.parse_ascii if raw[:1] == b"#" else novatel.parse_binary)(raw)
    hdr, t = parsed
    y, mo, d, h, mi, ms = t.utc
    utc_ns = (calendar.timegm((y, mo, d, h, mi, 0)) * 1000 + ms) * 1_000_000
    # the receiver's UTC fields are its GPS time tag + utc_offset (-18 s)
    assert utc_ns == gps_week_tow_to_unix_ns(hdr.week, hdr.tow_ms * 1_000_000, 18)
    assert t.utc_offset_s == -18.0 and t.utc_status == "VALID"
    dec = GnssDecoder(GnssDecoderConfig(leap_seconds=17))
    assert dec.feed(raw) == [] and dec.counters.decoded == 1
    assert (dec.leap_seconds, dec.leap_source, dec.leap_seconds_disagree) == (18, "NovAtel TIME", True)


def test_um980_time_ascii_and_binary_agree():
    a, b = novatel.parse_ascii(TIME_UM980_A)[1], novatel.parse_binary(TIME_UM980_B)[1]
    assert (a.clock_status, a.utc_offset_s, a.utc, a.utc_status) == (b.clock_status, b.utc_offset_s, b.utc, b.utc_status)
    assert a.offset_s == pytest.approx(b.offset_s, rel=1e-9) and a.offset_std_s == pytest.approx(b.offset_std_s, rel=1e-9)
