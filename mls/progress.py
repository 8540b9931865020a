"""Progress for long work, on stderr: a live line on a terminal, a line every few seconds otherwise."""
from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress("simulating", total=60.0, unit="s") as p: p.update(done)``."""

    def __init__(self, label: str, total: float | None = None, unit: str = "", stream=None,
                 interval_s: float | None = None, enabled: bool = True) -> None:
        self.label, self.total, self.unit = label, total, unit
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.interval = interval_s if interval_s is not None else (0.2 if self.tty else 5.0)
        self.enabled = enabled
        self.t0 = time.monotonic()
        self._last = 0.0
        self.done = 0.0

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.finish(ok=exc_type is None)

    def _line(self) -> str:
        el = time.monotonic() - self.t0
        if self.total:
            pct = 100.0 * min(self.done / self.total, 1.0)
            return f"{self.label}: {self.done:.1f}/{self.total:.1f} {self.unit} ({pct:3.0f} %, {el:.1f} s)"
        return f"{self.label}: {self.done:.1f} {self.unit} ({el:.1f} s)"

    def update(self, done: float) -> None:
        self.done = done
        now = time.monotonic()
        if not self.enabled or now - self._last < self.interval:
            return
        self._last = now
        if self.tty:
            self.stream.write("\r" + self._line() + "   ")
        else:
            self.stream.write(self._line() + "\n")
        self.stream.flush()

    def finish(self, ok: bool = True) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + self._line() + ("   \n" if ok else "  (stopped)\n"))
        elif ok:
            self.stream.write(self._line() + "\n")
        self.stream.flush()
