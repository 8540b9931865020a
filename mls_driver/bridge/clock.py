"""Clock model of the trigger bridge: maps bridge ticks to GPS time from the PPS edges (pure core).

Model: ``t(K) = T_a + theta + (K - K_a) * tick_ns * (1 + y)`` around an anchor (K_a ticks, T_a ns
GPS) re-set at every accepted PPS. A 2-state Kalman filter tracks theta (time error at the anchor,
ns) and y (fractional rate correction of the ticks, dimensionless; the oscillator's
frequency error ``drift_ppm`` = (1/(1+y) − 1)·1e6),
with white-FM and random-walk-FM process noise and a PPS measurement noise.

* Each PPS frame gives (ticks, GPS second from the receiver's time tag). A tag that disagrees with
  the elapsed ticks is corrected from the ticks when the model is locked (else rejected); a PPS
  whose innovation exceeds ``gate_sigma``·σ (at least ``gate_floor_ns``) is rejected as a glitch.
  ``reset_after`` consecutive rejections that agree with each other mean the model, not the PPS,
  is wrong: the filter re-initialises on them (counted in ``resets``).
* Without PPS the model holds over: it extrapolates with the last frequency estimate and its
  uncertainty (:meth:`ClockModel.uncertainty_ns`) grows with the process noise; the state is
  ``holdover`` once no PPS was accepted for ``holdover_after_s``.
* On re-lock, the Kalman update moves the mapping at the PPS by ``K_theta · innovation`` with
  ``0 < K_theta < 1``, i.e. never more than the error it had (to within the PPS noise, ~50 ns).

Times: GPS nanoseconds since 1980-01-06 (:meth:`ticks_to_gps_ns`) or the contract's time base,
UTC Unix ns (:meth:`ticks_to_time_ns`), with leap seconds from the receiver when it sends them.
"""
from __future__ import annotations

import math

import numpy as np

from mls.errors import MlsError
from mls.timebase import DEFAULT_LEAP_SECONDS, GPS_UNIX_OFFSET_S
from mls_driver.bridge.protocol import TICK_HZ, PpsEvent

NS = 1_000_000_000
UNLOCKED, ACQUIRING, LOCKED, HOLDOVER = "unlocked", "acquiring", "locked", "holdover"


class ClockError(MlsError):
    """The bridge clock has no PPS yet: bridge ticks cannot be mapped to GPS time."""


class ClockModel:
    """Bridge ticks -> GPS time. ``update_pps(...)``, ``ticks_to_time_ns(ticks)``, ``state()``."""

    def __init__(self, tick_hz: int = TICK_HZ, leap_seconds: int = DEFAULT_LEAP_SECONDS,
                 pps_sigma_ns: float = 50.0, white_fm: float = 1e-9, rw_fm: float = 1e-25,
                 initial_ppm_sigma: float = 100.0, gate_sigma: float = 6.0, gate_floor_ns: float = 10_000.0,
                 reset_after: int = 4, lock_after: int = 3, holdover_after_s: float = 1.5) -> None:
        self.tick_hz = tick_hz
        self.tick_ns = NS / tick_hz
        self.leap_seconds = leap_seconds
        self.leap_from_receiver: int | None = None
        self.R = pps_sigma_ns ** 2
        self.q1, self.q2 = white_fm, rw_fm          # ns²/ns, 1/ns
        self.p_y0 = (initial_ppm_sigma * 1e-6) ** 2
        self.gate_sigma, self.gate_floor_ns = gate_sigma, gate_floor_ns
        self.reset_after, self.lock_after = reset_after, lock_after
        self.holdover_after_ticks = holdover_after_s * tick_hz
        self.anchor_ticks: int | None = None
        self.anchor_ns = 0                           # GPS ns at the anchor (integer part)
        self.x = np.zeros(2)                         # theta (ns), y
        self.P = np.zeros((2, 2))
        self.accepted = 0
        self.last_seconds: int | None = None
        self.latest_ticks: int | None = None
        self._rejects: list[tuple[int, int]] = []
        self._tag_mismatch: list[tuple[int, int]] = []
        self.last_innovation_ns = 0.0
        self.last_jump_ns = 0.0
        self.counters = {"pps": 0, "accepted": 0, "glitches": 0, "tag_errors": 0, "resets": 0,
                         "leap_disagreements": 0, "missing_pps": 0}

    # ------------------------------------------------------------------ filter
    def _predict(self, ticks: int) -> tuple[np.ndarray, np.ndarray, float]:
        d = (ticks - self.anchor_ticks) * self.tick_ns             # nominal ns since the anchor
        F = np.array([[1.0, d], [0.0, 1.0]])
        ad = abs(d)
        Q = np.array([[self.q1 * ad + self.q2 * ad ** 3 / 3, self.q2 * d * ad / 2],
                      [self.q2 * d * ad / 2, self.q2 * ad]])
        return F @ self.x, F @ self.P @ F.T + Q, d

    def _init(self, ticks: int, gps_ns: int) -> None:
        self.anchor_ticks, self.anchor_ns = ticks, gps_ns
        self.x = np.zeros(2)
        self.P = np.diag([self.R, self.p_y0])
        self.accepted = 1
        self._rejects.clear()

    def update_pps(self, ticks: int | PpsEvent, gps_seconds: int | None = None, tag_valid: bool = True,
                   leap_s: int | None = None) -> str:
        """One PPS edge: its bridge ticks and the GPS second it marks (or a PpsEvent).

        Returns 'init', 'accepted', 'glitch', 'tag_error' or 'reset'."""
        if isinstance(ticks, PpsEvent):
            ev = ticks
            ticks, gps_seconds, tag_valid, leap_s = ev.ticks, ev.gps_seconds, ev.tag_valid, ev.leap_s
        ticks = int(ticks)
        self.counters["pps"] += 1
        self.note_ticks(ticks)
        if leap_s is not None:
            if leap_s != self.leap_seconds:
                self.counters["leap_disagreements"] += 1
            self.leap_from_receiver = int(leap_s)
        if self.anchor_ticks is None:
            if not tag_valid or gps_seconds is None:
                self.counters["tag_errors"] += 1
                return "tag_error"
            self._init(ticks, int(gps_seconds) * NS)
            self.last_seconds = int(gps_seconds)
            return "init"
        xp, Pp, d = self._predict(ticks)
        pred_ns = self.anchor_ns + d + xp[0] + d * xp[1]    # mapped GPS ns of this edge
        pred_s = round(pred_ns / NS)
        if not tag_valid or gps_seconds is None or abs(int(gps_seconds) * NS - pred_ns) > 0.4 * NS:
            self.counters["tag_errors"] += 1
            if tag_valid and gps_seconds is not None:
                self._tag_mismatch.append((ticks, int(gps_seconds)))
                self._rejects = self._tag_mismatch
                if len(self._tag_mismatch) >= self.reset_after and self._rejects_agree():
                    y = self._rejects_rate_correction()
                    self._init(ticks, int(gps_seconds) * NS)       # the ticks jumped (bridge restart)
                    self.x[1], self.P[1, 1] = y, (0.05e-6) ** 2
                    self._tag_mismatch = []
                    self.counters["resets"] += 1
                    self.last_seconds = int(gps_seconds)
                    return "reset"
                self._rejects = []
            if self.accepted >= self.lock_after and abs(pred_ns - pred_s * NS) < 0.1 * NS:
                gps_seconds = pred_s                         # trust the ticks over one bad time tag
            else:
                return "tag_error"
        else:
            self._tag_mismatch = []
        gps_seconds = int(gps_seconds)
        z = gps_seconds * NS - (self.anchor_ns + d)          # measured theta at this edge
        nu = z - xp[0]
        S = Pp[0, 0] + self.R
        if abs(nu) > max(self.gate_sigma * math.sqrt(S), self.gate_floor_ns):
            self.counters["glitches"] += 1
            self._rejects.append((ticks, gps_seconds))
            if len(self._rejects) >= self.reset_after and self._rejects_agree():
                y = self._rejects_rate_correction()
                self._init(ticks, gps_seconds * NS)
                self.x[1] = y
                self.P[1, 1] = (0.05e-6) ** 2
                self.counters["resets"] += 1
                self.last_seconds = gps_seconds
                return "reset"
            return "glitch"
        self._rejects.clear()
        if self.last_seconds is not None and gps_seconds - self.last_seconds > 1:
            self.counters["missing_pps"] += gps_seconds - self.last_seconds - 1
        K = Pp[:, 0] / S
        x = xp + K * nu
        P = (np.eye(2) - np.outer(K, [1.0, 0.0])) @ Pp
        self.last_innovation_ns = float(nu)
        self.last_jump_ns = float(K[0] * nu)
        # re-anchor at this edge: fold the nominal step into the integer anchor
        d_int = int(round(d))
        self.anchor_ticks = ticks
        self.anchor_ns += d_int
        x[0] += d - d_int
        self.x, self.P = x, 0.5 * (P + P.T)
        self.accepted += 1
        self.counters["accepted"] += 1
        self.last_seconds = gps_seconds
        return "accepted"

    def _rejects_agree(self) -> bool:
        """Do the last rejected PPS agree among themselves (1 s per second of ticks, ±20 µs)?"""
        r = self._rejects[-self.reset_after:]
        for (k0, s0), (k1, s1) in zip(r, r[1:]):
            if s1 <= s0:
                return False
            rate = (k1 - k0) * self.tick_ns / ((s1 - s0) * NS)
            if abs(rate - 1) > 2e-4:
                return False
        t = np.array([(k - r[0][0]) * self.tick_ns for k, _ in r])
        s = np.array([(sec - r[0][1]) * NS for _, sec in r], float)
        b, a = np.polyfit(t, s, 1)
        return float(np.max(np.abs(s - (a + b * t)))) < 20_000

    def _rejects_rate_correction(self) -> float:
        """y from a line through the rejected PPS (ticks -> GPS ns)."""
        r = self._rejects[-self.reset_after:]
        t = np.array([(k - r[0][0]) * self.tick_ns for k, _ in r])
        s = np.array([(sec - r[0][1]) * NS for _, sec in r], float)
        return float(np.polyfit(t, s, 1)[0] - 1.0)

    # ------------------------------------------------------------------ mapping
    def note_ticks(self, ticks: int) -> None:
        """Tell the model the latest tick seen (any frame), for the lock/hold-over state."""
        if self.latest_ticks is None or ticks > self.latest_ticks:
            self.latest_ticks = int(ticks)

    def ticks_to_gps_ns(self, ticks: int) -> int:
        """GPS nanoseconds since 1980-01-06 of a bridge tick count; ClockError before any PPS."""
        if self.anchor_ticks is None:
            raise ClockError("bridge clock: no PPS received yet, ticks cannot be mapped to GPS time")
        d = (int(ticks) - self.anchor_ticks) * self.tick_ns
        return self.anchor_ns + int(round(d + self.x[0] + d * self.x[1]))

    @property
    def leap(self) -> int:
        return self.leap_from_receiver if self.leap_from_receiver is not None else self.leap_seconds

    def ticks_to_time_ns(self, ticks: int) -> int:
        """The contract's time base (UTC Unix ns, derived from GPS time) of a bridge tick count."""
        return self.ticks_to_gps_ns(ticks) + (GPS_UNIX_OFFSET_S - self.leap) * NS

    def uncertainty_ns(self, ticks: int | None = None) -> float:
        """1-sigma error of the mapping at ``ticks`` (default: the latest tick seen), ns."""
        if self.anchor_ticks is None:
            return math.inf
        t = self.latest_ticks if ticks is None else int(ticks)
        _, Pp, _ = self._predict(t)
        return float(math.sqrt(max(Pp[0, 0], 0.0)))

    @property
    def drift_ppm(self) -> float:
        """Estimated frequency error of the bridge oscillator, ppm (+ = ticks run fast)."""
        return float((1.0 / (1.0 + self.x[1]) - 1.0) * 1e6)

    @property
    def usable(self) -> bool:
        """True once two PPS fixed the frequency (before that a 20 ppm oscillator is 20 µs/s off)."""
        return self.anchor_ticks is not None and self.accepted >= 2

    def state(self, ticks: int | None = None) -> str:
        if self.anchor_ticks is None:
            return UNLOCKED
        t = self.latest_ticks if ticks is None else int(ticks)
        if t is not None and t - self.anchor_ticks > self.holdover_after_ticks:
            return HOLDOVER
        if self.accepted < self.lock_after:
            return ACQUIRING
        return LOCKED

    def diagnostics(self) -> dict[str, str]:
        """Key/values for /diagnostics (lock state, drift, offset, uncertainty, counters)."""
        return {"lock state": self.state(), "drift ppm": f"{self.drift_ppm:.4f}",
                "last PPS innovation us": f"{self.last_innovation_ns / 1e3:.3f}",
                "uncertainty us": f"{self.uncertainty_ns() / 1e3:.3f}",
                "leap seconds": str(self.leap), **{k: str(v) for k, v in self.counters.items()}}
