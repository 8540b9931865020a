"""Pure helpers for /diagnostics: rates in data time against their expected value, and counters.

A node collects :class:`RateMeter` and counter dicts and turns them into DiagnosticStatus tuples
(name, level, message, hardware_id, values) that :func:`mls.messages.diagnostic_array` builds.
"""
from __future__ import annotations

from collections import deque

from mls.messages import DIAG_ERROR, DIAG_OK, DIAG_WARN


class RateMeter:
    """Message rate over the last ``window_s`` of stamps (data time) [Hz]."""

    def __init__(self, expected_hz: float | None, window_s: float = 5.0, tolerance: float = 0.1) -> None:
        self.expected = expected_hz
        self.window_ns = int(window_s * 1e9)
        self.tol = tolerance
        self.stamps: deque[int] = deque()
        self.count = 0
        self.last_ns: int | None = None

    def tick(self, t_ns: int) -> None:
        self.count += 1
        self.last_ns = t_ns
        self.stamps.append(t_ns)
        while self.stamps and self.stamps[0] < t_ns - self.window_ns:
            self.stamps.popleft()

    @property
    def rate_hz(self) -> float:
        if len(self.stamps) < 2:
            return 0.0
        span = (self.stamps[-1] - self.stamps[0]) / 1e9
        return (len(self.stamps) - 1) / span if span > 0 else 0.0

    def level(self) -> int:
        if self.expected is None:
            return DIAG_OK
        if self.count == 0:
            return DIAG_ERROR
        r = self.rate_hz
        return DIAG_OK if abs(r - self.expected) <= self.tol * self.expected else DIAG_WARN

    def values(self, prefix: str = "") -> dict[str, str]:
        out = {f"{prefix}rate_hz": f"{self.rate_hz:.2f}", f"{prefix}count": str(self.count)}
        if self.expected is not None:
            out[f"{prefix}expected_hz"] = f"{self.expected:.2f}"
        return out
