"""Stamp Hokuyo scans in the contract's time base and build /scan (pure core, no rclpy).

Time base (/work/shared/design/interfaces.md "Time base"): a scan is stamped from its SCS edge,

    header.stamp = t_SCS + hokuyo.scs_phase_s + first_step * time_increment (+ time_offset)

with t_SCS the GPS-derived UTC time (ns) of the edge from the trigger bridge's clock model, and
time_increment = rotation period / 1440 (period measured from the SCS edges). Each scan is paired
with its edge through the sensor's own 24-bit millisecond timer (latched once per rotation): a
windowed linear fit maps the unwrapped timer to SCS time, and the edge nearest to the mapped
timer is taken; until that fit exists, the pairing bootstraps from host receive times.

Without SCS edges (bridge absent, or none for ``scs_timeout_s``) the stamper falls back to a
filtered mapping of the sensor timer to the host clock (mode ``host_timer``), which
/diagnostics must report: those stamps are host time, not GPS time.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from mls import contract, messages
from mls_driver.hokuyo.client import HokuyoParams, RawScan

MODE_SCS = "scs"                     # paired with its SCS edge (GPS time base)
MODE_SCS_EXTRAPOLATED = "scs_extrapolated"   # edge not (yet) received: extrapolated from recent edges
MODE_HOST_TIMER = "host_timer"       # fallback: sensor timer mapped to the host clock
ROT_MOD = 1 << 32


@dataclass
class ScsEdge:
    time_ns: int        # GPS-derived UTC of the edge (from the bridge clock model)
    rotation: int       # the bridge's rotation counter (mod 2**32)
    host_ns: int        # host receive time of the edge (for bootstrap pairing)


def ranges_to_m(ranges_mm: np.ndarray, dmin_mm: int = 23) -> np.ndarray:
    """mm -> metres (float32); values below DMIN (the sensor's error codes) -> NaN."""
    r = np.asarray(ranges_mm, dtype=np.float64)
    out = (r / 1000.0).astype(np.float32)
    out[r < dmin_mm] = np.nan
    return out


class ScanStamper:
    """Pairs scans with SCS edges and stamps them; ``stamp(raw) -> (stamp_ns, mode)``.

    Feed every SCS edge with :meth:`add_scs` (from /time/scs or straight from the bridge decoder +
    clock model). ``period_s`` / ``time_increment_s`` give the rotation period measured from the
    edges (nominal 25 ms until measured). ``counters`` for /diagnostics.
    """

    def __init__(self, scs_phase_s: float = 0.0, time_offset_s: float = 0.0,
                 nominal_period_s: float = contract.HOKUYO_PERIOD_S, rx_delay_s: float = 0.0005,
                 fit_window: int = 400, edge_window: int = 400, scs_timeout_s: float = 1.0) -> None:
        self.scs_phase_s = scs_phase_s
        self.time_offset_s = time_offset_s
        self.nominal_period_s = nominal_period_s
        self.rx_delay_s = rx_delay_s
        self.scs_timeout_ns = int(scs_timeout_s * 1e9)
        self.edges: deque[ScsEdge] = deque(maxlen=edge_window)
        self._fit: deque[tuple[int, int]] = deque(maxlen=fit_window)      # (timer ms, edge ns)
        self._host: deque[tuple[int, int]] = deque(maxlen=fit_window)     # (timer ms, host rx ns)
        self._session: int | None = None
        self._misses = 0
        self.mode = MODE_HOST_TIMER
        self.counters = {"stamped_scs": 0, "stamped_extrapolated": 0, "stamped_host": 0,
                         "pair_misses": 0, "fit_resets": 0, "edges": 0}

    @classmethod
    def from_config(cls, cfg, params: HokuyoParams | None = None, **kw) -> "ScanStamper":
        """From a :class:`mls.config.SystemConfig` (hokuyo.scs_phase_s) and the driver's time_offset."""
        return cls(scs_phase_s=float(cfg["hokuyo"]["scs_phase_s"]),
                   time_offset_s=params.time_offset if params else 0.0, **kw)

    # ---------------------------------------------------------------- edges
    def add_scs(self, time_ns: int, rotation: int, host_ns: int) -> None:
        if self.edges and time_ns <= self.edges[-1].time_ns:
            return                                # duplicate or reordered: keep the series monotonic
        self.edges.append(ScsEdge(int(time_ns), int(rotation) % ROT_MOD, int(host_ns)))
        self.counters["edges"] += 1

    @property
    def period_s(self) -> float:
        """Rotation period from the edges (counter differences cover dropped edges)."""
        if len(self.edges) < 2:
            return self.nominal_period_s
        a, b = self.edges[0], self.edges[-1]
        n = (b.rotation - a.rotation) % ROT_MOD
        if n == 0:
            return self.nominal_period_s
        p = (b.time_ns - a.time_ns) / n * 1e-9
        return p if abs(p / self.nominal_period_s - 1) < 0.01 else self.nominal_period_s

    @property
    def time_increment_s(self) -> float:
        return self.period_s / contract.HOKUYO_ARES

    def _scs_alive(self, host_ns: int) -> bool:
        return bool(self.edges) and host_ns - self.edges[-1].host_ns <= self.scs_timeout_ns

    # ---------------------------------------------------------------- pairing
    def _nearest_edge(self, t_ns: float) -> tuple[ScsEdge | None, float]:
        best, dist = None, math.inf
        for e in reversed(self.edges):
            d = abs(e.time_ns - t_ns)
            if d < dist:
                best, dist = e, d
            elif e.time_ns < t_ns:
                break
        return best, dist

    def _fit_predict(self, timer_ms: int) -> float | None:
        if len(self._fit) < 3:
            return None
        x0, y0 = self._fit[0]
        x = np.fromiter((p[0] - x0 for p in self._fit), float, len(self._fit))
        y = np.fromiter((p[1] - y0 for p in self._fit), float, len(self._fit))
        if np.ptp(x) < 1:
            return None
        b, a = np.polyfit(x, y, 1)
        return y0 + a + b * (timer_ms - x0)

    def _reset_fit(self) -> None:
        if self._fit:
            self.counters["fit_resets"] += 1
        self._fit.clear()
        self._host.clear()
        self._misses = 0

    def _pair(self, raw: RawScan) -> tuple[int | None, str]:
        period_ns = self.period_s * 1e9
        pred = self._fit_predict(raw.timer_ms)
        if pred is None:       # bootstrap from host times
            lag = (self.scs_phase_s + 0.75 * self.period_s + self.rx_delay_s) * 1e9
            target_host = raw.host_rx_ns - lag
            best, dist = None, math.inf
            for e in reversed(self.edges):
                d = abs(e.host_ns - target_host)
                if d < dist:
                    best, dist = e, d
            if best is None or dist > 0.4 * period_ns:
                return None, ""
            return best.time_ns, MODE_SCS
        edge, dist = self._nearest_edge(pred)
        if edge is not None and dist < period_ns / 3:
            self._misses = 0
            return edge.time_ns, MODE_SCS
        if edge is not None:      # its edge was lost or is not received yet: whole rotations from the nearest
            n = round((pred - edge.time_ns) / period_ns)
            if abs(n) <= 3 and abs(pred - edge.time_ns - n * period_ns) < period_ns / 3:
                return int(round(edge.time_ns + n * period_ns)), MODE_SCS_EXTRAPOLATED
        self._misses += 1
        self.counters["pair_misses"] += 1
        if self._misses >= 5:
            self._reset_fit()
        return None, ""

    def waiting_for_edge(self, raw: RawScan) -> bool:
        """True while SCS is alive and the timer fit puts this scan's edge after the newest edge
        received (its /time/scs message is still on the way): a caller may hold the scan briefly
        so that it is paired with its own edge instead of an extrapolated one."""
        if self._session != raw.session or not self.edges or not self._scs_alive(raw.host_rx_ns):
            return False
        pred = self._fit_predict(raw.timer_ms)
        return pred is not None and pred > self.edges[-1].time_ns + self.period_s * 1e9 / 3

    # ---------------------------------------------------------------- stamping
    def stamp(self, raw: RawScan) -> tuple[int, str]:
        """(header stamp ns, mode) of a scan: the time of its first step."""
        if self._session != raw.session:       # new TCP session (sensor may have reset its timer)
            self._session = raw.session
            self._reset_fit()
        self._host.append((raw.timer_ms, raw.host_rx_ns))
        edge_ns, mode = (None, "")
        if self._scs_alive(raw.host_rx_ns):
            edge_ns, mode = self._pair(raw)
        if edge_ns is not None:
            if mode == MODE_SCS:
                if self._fit and abs((raw.timer_ms - self._fit[-1][0]) * 1e6 - (edge_ns - self._fit[-1][1])) > 5e6:
                    self._reset_fit()     # inconsistent with the fit window: timer or edge series jumped
                self._fit.append((raw.timer_ms, edge_ns))
                self.counters["stamped_scs"] += 1
            else:
                self.counters["stamped_extrapolated"] += 1
            t_edge = edge_ns
        else:
            mode = MODE_HOST_TIMER
            t_edge = self._host_time_of_timer(raw) - (self.scs_phase_s + 0.75 * self.period_s
                                                      + self.rx_delay_s) * 1e9
            self.counters["stamped_host"] += 1
        self.mode = mode
        # integer ns + the offset: a float sum at ~1.8e18 ns would round to 256 ns
        offset_ns = round((self.scs_phase_s + raw.first_step * self.time_increment_s + self.time_offset_s) * 1e9)
        return int(round(t_edge)) + int(offset_ns), mode

    def _host_time_of_timer(self, raw: RawScan) -> float:
        """Filtered map sensor timer -> host receive time: slope by least squares over the window,
        offset at the 10th percentile of the residuals (network delay is one-sided)."""
        if len(self._host) < 3:
            return float(raw.host_rx_ns)
        x0, y0 = self._host[0]
        x = np.fromiter((p[0] - x0 for p in self._host), float, len(self._host))
        y = np.fromiter((p[1] - y0 for p in self._host), float, len(self._host))
        if np.ptp(x) < 1:
            return float(raw.host_rx_ns)
        b, a = np.polyfit(x, y, 1)
        if abs(b / 1e6 - 1) > 1e-3:             # implausible slope (timer reset): identity rate
            b = 1e6
            a = float(np.median(y - b * x))
        res = y - (a + b * x)
        return y0 + a + float(np.percentile(res, 10)) + b * (raw.timer_ms - x0)

    def diagnostics(self) -> dict[str, str]:
        return {"stamp mode": self.mode, "rotation period s": f"{self.period_s:.9f}",
                **{k: str(v) for k, v in self.counters.items()}}


def build_scan(raw: RawScan, stamp_ns: int, params: HokuyoParams, period_s: float = contract.HOKUYO_PERIOD_S,
               dmin_mm: int = 23):
    """The /scan LaserScan (rosbags object) of a stamped scan, as the contract says: stamp = time of
    the first step, angle_min = (first_step - AFRT) * 2pi/1440, angle_increment = cluster * 2pi/1440,
    time_increment = cluster * period / 1440, scan_time = rotation period, ranges in metres with
    values below DMIN as NaN, intensities only when ME (publish_intensity) is used."""
    inc = 2 * math.pi / contract.HOKUYO_ARES
    inten = None
    if params.publish_intensity and raw.intensities is not None:
        inten = np.asarray(raw.intensities, dtype=np.float32)
    return messages.laser_scan(
        stamp_ns, ranges_to_m(raw.ranges_mm, dmin_mm), inten,
        angle_min=(raw.first_step - contract.HOKUYO_AFRT) * inc, angle_increment=raw.cluster * inc,
        time_increment=raw.cluster * period_s / contract.HOKUYO_ARES, scan_time=period_s,
        range_min=dmin_mm / 1000.0, range_max=contract.HOKUYO_RANGE_MAX_M, frame_id=params.frame_id)
