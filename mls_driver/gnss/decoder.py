"""The GNSS stream decoder: bytes in, stamped solutions out. The core under the GNSS driver node.

    dec = GnssDecoder(GnssDecoderConfig(leap_seconds=18), reference_ns=host_utc_ns)
    for sol in dec.feed(chunk):          # PositionSolution | BaselineSolution | HeadingSolution
        for topic, msg in to_messages(sol, msg_config): ...
    dec.counters                         # framing + decoding counters for /diagnostics
    dec.flush()                          # end of stream: emit what is pending

Time (all integer ns, exact): UTC Unix time of each solution's own epoch.

- NMEA: the sentence's UTC time of day; the date from the latest ZDA/RMC, else from the caller's
  ``reference_ns``, taking the day that puts the epoch nearest the latest known time (so a
  midnight roll-over resolves). No leap seconds are involved (NMEA time is UTC).
  Sentences of one epoch (same time of day) are combined: GGA (or GNS) + GST (+ HDT). An epoch is
  emitted as soon as it holds every sentence type seen in each of the last epochs, else when
  the next epoch begins or on :meth:`GnssDecoder.flush`.
- UBX: NAV-PVT from its UTC fields (y-m-d h:m:s + nano) when valid, else from iTOW; NAV-RELPOSNED
  takes the stamp of the NAV-PVT with the same iTOW, else iTOW in the GPS week nearest the latest
  known time. GPS -> UTC uses the leap seconds the receiver reports when valid (UBX NAV-TIMELS /
  NAV-TIMEGPS, NovAtel TIME), else ``GnssDecoderConfig.leap_seconds``.
- NovAtel: GPS week + milliseconds of week from the log header (resolution 1 ms).

Bad input never raises: every frame failing its checksum, framing or field parsing is counted
(:class:`GnssCounters`) and dropped.
"""
from __future__ import annotations

import datetime
from dataclasses import dataclass, field, fields

from mls.timebase import GPS_UNIX_OFFSET_S, NS, SECONDS_PER_WEEK

from mls_driver.gnss import nmea, novatel, ubx
from mls_driver.gnss.framer import NMEA, NOVATEL_ASCII, NOVATEL_BINARY, Frame, FramerCounters, GnssFramer
from mls_driver.gnss.solutions import (HeadingSolution, Solution, SolutionType, nmea_position,
                                       novatel_baseline, novatel_position, ubx_baseline, ubx_position)

DAY_NS = 86_400 * NS
WEEK_NS = SECONDS_PER_WEEK * NS
_EPOCH_ORDINAL = datetime.date(1970, 1, 1).toordinal()


@dataclass
class GnssDecoderConfig:
    """leap_seconds: GPS - UTC [s] when the receiver does not report it (``gnss.leap_seconds``);
    heading2_length_sigma_m: length sigma for NovAtel HEADING2 baselines [m]."""

    leap_seconds: int = 18
    heading2_length_sigma_m: float = 0.01

    @classmethod
    def from_system(cls, system, **overrides) -> "GnssDecoderConfig":
        """From a :class:`mls.config.SystemConfig` (``gnss.leap_seconds``) plus overrides."""
        return cls(leap_seconds=int(system["gnss"]["leap_seconds"]), **overrides)


@dataclass
class GnssCounters(FramerCounters):
    """Framer counters plus what decoding saw, for ``/diagnostics``."""

    decoded: int = 0          # verified frames decoded (decoded + unknown + decode_errors = frames)
    unknown: int = 0          # verified frames of a message type without a decoder here
    decode_errors: int = 0    # verified frames whose content does not parse
    untimed: int = 0          # solutions dropped because their epoch could not be resolved
    positions: int = 0
    baselines: int = 0
    headings: int = 0


def utc_date_to_unix_ns(y: int, m: int, d: int) -> int:
    """Midnight UTC of a calendar date -> Unix ns."""
    return (datetime.date(y, m, d).toordinal() - _EPOCH_ORDINAL) * DAY_NS


@dataclass
class _Epoch:
    tod_ns: int | None = None
    fix: object = None
    fix_source: str = ""
    gst: object = None
    hdt: object = None
    hdt_source: str = ""
    types: set = field(default_factory=set)


class GnssDecoder:
    """Mixed-stream GNSS decoder: ``feed(bytes) -> list[Solution]``, ``flush()``, ``counters``."""

    def __init__(self, config: GnssDecoderConfig | None = None, reference_ns: int | None = None):
        self.config = config or GnssDecoderConfig()
        self.counters = GnssCounters()
        self._framer = GnssFramer(self.counters)
        #: latest known UTC Unix ns (a solution's epoch, a ZDA/RMC instant, or the caller's reference)
        self.reference_ns = reference_ns
        #: GPS - UTC [s] in use, and where it came from ('parameter', 'NAV-TIMELS', 'NAV-TIMEGPS', 'NovAtel TIME')
        self.leap_seconds = int(self.config.leap_seconds)
        self.leap_source = "parameter"
        self.last_solution_type: dict[str, SolutionType] = {}
        self._epoch: _Epoch | None = None
        self._recent_types: list[set] = []            # sentence types of the last epochs with a fix
        self._last_tod: int | None = None              # time of day of the last emitted epoch
        self._pvt_stamps: dict[int, int] = {}          # iTOW ms -> t_ns of recent NAV-PVTs

    # -- public ----------------------------------------------------------------------------
    def feed(self, chunk: bytes) -> list[Solution]:
        """Decode a chunk of receiver bytes; returns the solutions it completes (never raises)."""
        out: list[Solution] = []
        for fr in self._framer.feed(chunk):
            self._frame(fr, out)
        return out

    def flush(self) -> list[Solution]:
        """End of stream: drain the framer and emit the pending NMEA epoch."""
        out: list[Solution] = []
        for fr in self._framer.flush():
            self._frame(fr, out)
        if self._epoch is not None:
            self._finish_epoch(out)
        return out

    def decode_frame(self, frame: Frame) -> list[Solution]:
        """Decode one already framed and verified frame (for callers with their own framing)."""
        out: list[Solution] = []
        self._frame(frame, out)
        return out

    @property
    def leap_seconds_disagree(self) -> bool:
        """The receiver reports leap seconds that differ from the configured parameter."""
        return self.leap_source != "parameter" and self.leap_seconds != int(self.config.leap_seconds)

    def diagnostics(self) -> dict[str, str]:
        """Key/values for a DiagnosticStatus: counters, solution types, leap seconds."""
        d = {k: str(v) for k, v in self.counters.as_dict().items()}
        for src, st in self.last_solution_type.items():
            d[f"solution_type.{src}"] = st.value
        d["leap_seconds"] = str(self.leap_seconds)
        d["leap_seconds_source"] = self.leap_source
        if self.leap_seconds_disagree:
            d["leap_seconds_disagreement"] = f"receiver {self.leap_seconds} != parameter {self.config.leap_seconds}"
        return d

    # -- dispatch --------------------------------------------------------------------------
    def _frame(self, fr: Frame, out: list) -> None:
        unknown = self.counters.unknown
        try:
            if fr.kind == NMEA:
                self._nmea(fr.data, out)
            elif fr.kind == NOVATEL_ASCII:
                self._novatel(novatel.parse_ascii(fr.data), "A", out)
            elif fr.kind == NOVATEL_BINARY:
                self._novatel(novatel.parse_binary(fr.data), "B", out)
            else:
                self._ubx(fr.data, out)
        except Exception:  # noqa: BLE001 - a verified frame with unparsable content: count, drop
            self.counters.decode_errors += 1
            return
        if self.counters.unknown == unknown:
            self.counters.decoded += 1

    def _emit(self, out: list, sol: Solution) -> None:
        c = self.counters
        if isinstance(sol, HeadingSolution):
            c.headings += 1
        else:
            self.last_solution_type[sol.source] = sol.solution_type
            if hasattr(sol, "lat_deg"):
                c.positions += 1
            else:
                c.baselines += 1
        if self.reference_ns is None or sol.t_ns > self.reference_ns:
            self.reference_ns = sol.t_ns
        out.append(sol)

    # -- NMEA ------------------------------------------------------------------------------
    def _nmea(self, data: bytes, out: list) -> None:
        talker, kind = nmea.sentence_type(data)
        fn = nmea.PARSERS.get(kind)
        if fn is None:
            self.counters.unknown += 1
            return
        rec = fn(data)
        source = talker + kind
        if kind == "HDT":
            ep = self._epoch
            if ep is None or ep.hdt is not None:
                if ep is not None:
                    self._finish_epoch(out)
                ep = self._epoch = _Epoch()
            ep.hdt, ep.hdt_source = rec, source
            ep.types.add(kind)
            self._maybe_complete(out)
            return
        tod = rec.tod_ns
        if tod is None:
            if kind in ("GGA", "GNS"):
                self.counters.untimed += 1
            return
        if kind in ("RMC", "ZDA") and rec.date is not None:
            self.reference_ns = utc_date_to_unix_ns(*rec.date) + tod  # the receiver's own date wins
        ep = self._epoch
        if tod == self._last_tod and (ep is None or ep.tod_ns is None):
            return  # a straggler of the epoch already emitted (e.g. a 1 Hz ZDA after a 10 Hz set)
        if ep is not None and ep.tod_ns is not None and ep.tod_ns != tod:
            self._finish_epoch(out)
            ep = None
        if ep is None:
            ep = self._epoch = _Epoch()
        ep.tod_ns = tod
        ep.types.add(kind)
        if kind in ("GGA", "GNS"):
            if ep.fix is None or (kind == "GGA" and not ep.fix_source.endswith("GGA")):  # first GGA wins, GGA over GNS
                ep.fix, ep.fix_source = rec, source
        elif kind == "GST":
            ep.gst = rec
        self._maybe_complete(out)

    def _maybe_complete(self, out: list) -> None:
        ep = self._epoch
        if ep is None or ep.tod_ns is None or not self._recent_types:
            return
        need = set.intersection(*self._recent_types)
        if need and need <= ep.types:
            self._finish_epoch(out)

    def _finish_epoch(self, out: list) -> None:
        ep, self._epoch = self._epoch, None
        if ep is None:
            return
        if ep.fix is not None:
            self._recent_types = (self._recent_types + [ep.types])[-3:]
        if ep.tod_ns is not None:
            self._last_tod = ep.tod_ns
        if ep.tod_ns is None:
            if ep.hdt is not None:
                self.counters.untimed += 1
            return
        t_ns = self._resolve_tod(ep.tod_ns)
        if t_ns is None:
            self.counters.untimed += 1 + (ep.hdt is not None)
            return
        if ep.fix is not None:
            gst = ep.gst if ep.gst is not None and ep.gst.tod_ns == ep.tod_ns else None
            self._emit(out, nmea_position(t_ns, ep.fix, gst, ep.fix_source))
        if ep.hdt is not None and ep.hdt.heading_deg is not None:
            self._emit(out, HeadingSolution(t_ns, ep.hdt.heading_deg, ep.hdt_source))

    def _resolve_tod(self, tod_ns: int) -> int | None:
        """UTC time of day -> Unix ns on the day nearest the latest known time."""
        ref = self.reference_ns
        if ref is None:
            return None
        day = ref // DAY_NS
        t = day * DAY_NS + tod_ns
        if t - ref > DAY_NS // 2:
            t -= DAY_NS
        elif ref - t > DAY_NS // 2:
            t += DAY_NS
        return t

    # -- UBX -------------------------------------------------------------------------------
    def _gps_to_unix_ns(self, gps_ns: int) -> int:
        return gps_ns + (GPS_UNIX_OFFSET_S - self.leap_seconds) * NS

    def _tow_to_unix_ns(self, tow_ns: int, week: int | None = None) -> int | None:
        if week is None:
            if self.reference_ns is None:
                return None
            ref_gps = self.reference_ns - (GPS_UNIX_OFFSET_S - self.leap_seconds) * NS
            week = (ref_gps - tow_ns + WEEK_NS // 2) // WEEK_NS
        return self._gps_to_unix_ns(week * WEEK_NS + tow_ns)

    def _set_leap(self, leap: int, source: str) -> None:
        self.leap_seconds = int(leap)
        self.leap_source = source

    def _ubx(self, data: bytes, out: list) -> None:
        cls, mid, p = ubx.payload(data)
        key = (cls, mid)
        if key not in ubx.PARSERS:
            self.counters.unknown += 1
            return
        rec = ubx.PARSERS[key](p)
        if mid == ubx.ID_PVT:
            if rec.valid_date and rec.valid_time:
                t = (utc_date_to_unix_ns(rec.year, rec.month, rec.day)
                     + (rec.hour * 3600 + rec.minute * 60 + rec.second) * NS + rec.nano_ns)
            else:
                t = self._tow_to_unix_ns(rec.itow_ms * 1_000_000)
            if t is None:
                self.counters.untimed += 1
                return
            self._pvt_stamps[rec.itow_ms] = t
            if len(self._pvt_stamps) > 16:
                self._pvt_stamps.pop(next(iter(self._pvt_stamps)))
            self._emit(out, ubx_position(t, rec))
        elif mid == ubx.ID_RELPOSNED:
            t = self._pvt_stamps.get(rec.itow_ms)
            if t is None:
                t = self._tow_to_unix_ns(rec.itow_ms * 1_000_000)
            if t is None:
                self.counters.untimed += 1
                return
            self._emit(out, ubx_baseline(t, rec))
        elif mid == ubx.ID_TIMEGPS:
            if rec.valid & 4:
                self._set_leap(rec.leap_s, "NAV-TIMEGPS")
            if rec.valid & 3 == 3:
                t = self._gps_to_unix_ns(rec.week * WEEK_NS + rec.itow_ms * 1_000_000 + rec.ftow_ns)
                if self.reference_ns is None or t > self.reference_ns:
                    self.reference_ns = t
        elif mid == ubx.ID_TIMELS:
            if rec.valid & 1:
                self._set_leap(rec.curr_ls, "NAV-TIMELS")

    # -- NovAtel ---------------------------------------------------------------------------
    def _novatel(self, parsed, suffix: str, out: list) -> None:
        hdr, rec = parsed
        if rec is None:
            self.counters.unknown += 1
            return
        if isinstance(rec, novatel.Time):
            if rec.utc_status == "VALID":
                self._set_leap(-round(rec.utc_offset_s), "NovAtel TIME")
            return
        t = self._gps_to_unix_ns(hdr.week * WEEK_NS + hdr.tow_ms * 1_000_000)
        if isinstance(rec, novatel.BestPos):
            self._emit(out, novatel_position(t, rec, "BESTPOS" + suffix))
        else:
            self._emit(out, novatel_baseline(t, rec, "HEADING2" + suffix, self.config.heading2_length_sigma_m))


def counter_names() -> list[str]:
    return [f.name for f in fields(GnssCounters)]
