"""Device I/O in a reader thread, handed to a ROS node through a thread-safe queue (pure, no rclpy).

The driver nodes run a single-threaded executor that must never block on device I/O, so each
node owns a :class:`DeviceReader`: a daemon thread that opens the device (``open_fn``), reads it
in a loop (``read_fn``, a blocking read with a short timeout) and puts what it read into a bounded
queue; a timer in the executor thread drains it with :meth:`DeviceReader.drain` and publishes.

A device that cannot be opened (no such port, connection refused) or that disappears (TCP closed,
tty gone: ``read_fn`` raises one of ``gone``) is closed and reopened with exponential back-off
(``backoff_initial_s`` doubling up to ``backoff_max_s``), forever, until :meth:`DeviceReader.stop`.
Any other exception from the device functions is treated the same way (counted as
``unexpected_errors``), so the thread never dies and nothing is printed.

:meth:`DeviceReader.status` gives what /diagnostics needs: connected or not, the last error and
the counters ``sessions`` (successful opens), ``reconnects`` (opens after the first),
``connect_failures``, ``link_drops``, ``queue_overflows`` (items dropped, oldest first, because the
executor fell behind).
"""
from __future__ import annotations

import queue
import threading
import time
from typing import Any, Callable


class DeviceReader:
    """Open/read a device in a daemon thread; items (whatever ``read_fn`` returns, None = nothing)
    are queued as ``(session, item)``; ``session`` counts successful opens (1, 2, ...)."""

    def __init__(self, name: str, open_fn: Callable[[], None], read_fn: Callable[[], Any],
                 close_fn: Callable[[], None], gone: tuple[type[BaseException], ...] = (OSError,), *,
                 backoff_initial_s: float = 0.25, backoff_max_s: float = 5.0, max_queue: int = 10_000,
                 on_stop: Callable[[], None] | None = None) -> None:
        self.name = name
        self._open, self._read, self._close, self._gone = open_fn, read_fn, close_fn, gone
        self._on_stop = on_stop
        self.backoff_initial_s = float(backoff_initial_s)
        self.backoff_max_s = float(backoff_max_s)
        self.queue: queue.Queue = queue.Queue(maxsize=max_queue)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.connected = False
        self.session = 0
        self.last_error = ""
        self.next_attempt_s = 0.0
        self.counters = {"sessions": 0, "reconnects": 0, "connect_failures": 0, "link_drops": 0,
                         "unexpected_errors": 0, "queue_overflows": 0}

    # ------------------------------------------------------------------ control
    def start(self) -> "DeviceReader":
        self._thread = threading.Thread(target=self._run, name=f"{self.name}-reader", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 3.0) -> None:
        """Stop the thread (it finishes its current read, then runs ``on_stop`` and closes)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def drain(self, max_items: int = 100_000) -> list[tuple[int, Any]]:
        """Everything queued so far (executor thread), oldest first."""
        out = []
        try:
            while len(out) < max_items:
                out.append(self.queue.get_nowait())
        except queue.Empty:
            pass
        return out

    def status(self) -> tuple[bool, str, dict[str, str]]:
        """(connected, last error, counters as strings) for /diagnostics."""
        with self._lock:
            c = {k: str(v) for k, v in self.counters.items()}
            c["session"] = str(self.session)
            if not self.connected and self.next_attempt_s:
                c["next_attempt_in_s"] = f"{max(0.0, self.next_attempt_s - time.monotonic()):.2f}"
            return self.connected, self.last_error, c

    # ------------------------------------------------------------------ thread
    def _count(self, key: str, error: str | None = None, connected: bool | None = None) -> None:
        with self._lock:
            self.counters[key] += 1
            if error is not None:
                self.last_error = error
            if connected is not None:
                self.connected = connected

    def _safe_close(self) -> None:
        try:
            self._close()
        except Exception:  # noqa: BLE001 - closing a vanished device may fail; it is closed either way
            pass

    def _put(self, item: Any) -> None:
        while True:
            try:
                self.queue.put_nowait((self.session, item))
                return
            except queue.Full:
                try:
                    self.queue.get_nowait()
                    self._count("queue_overflows")
                except queue.Empty:
                    pass

    def _run(self) -> None:
        delay = self.backoff_initial_s
        while not self._stop.is_set():
            if not self.connected:
                try:
                    self._open()
                except Exception as exc:  # noqa: BLE001 - any failure to open is retried
                    self._count("connect_failures" if isinstance(exc, self._gone) else "unexpected_errors",
                                error=str(exc) or type(exc).__name__)
                    self._safe_close()
                    with self._lock:
                        self.next_attempt_s = time.monotonic() + delay
                    self._stop.wait(delay)
                    delay = min(delay * 2, self.backoff_max_s)
                    continue
                with self._lock:
                    self.session += 1
                    self.counters["sessions"] += 1
                    if self.session > 1:
                        self.counters["reconnects"] += 1
                    self.connected = True
                    self.next_attempt_s = 0.0
                delay = self.backoff_initial_s
            try:
                item = self._read()
            except Exception as exc:  # noqa: BLE001 - the device vanished (or misbehaved): reopen
                self._count("link_drops" if isinstance(exc, self._gone) else "unexpected_errors",
                            error=str(exc) or type(exc).__name__, connected=False)
                self._safe_close()
                continue
            if item is not None:
                self._put(item)
        if self.connected and self._on_stop is not None:
            try:
                self._on_stop()
            except Exception:  # noqa: BLE001 - best-effort shutdown of the device
                pass
        self._safe_close()
        with self._lock:
            self.connected = False


def device_status(reader: DeviceReader, address: str) -> tuple[int, str, dict[str, str]]:
    """(level, message, values) of the link for a DiagnosticStatus: ERROR with
    'device not connected: <address> (<last error>)' while the device is away, else OK."""
    from mls.messages import DIAG_ERROR, DIAG_OK

    connected, err, values = reader.status()
    values = {"device": address, "connected": str(connected), "last_error": err, **values}
    if not connected:
        return DIAG_ERROR, f"device not connected: {address}" + (f" ({err})" if err else ""), values
    return DIAG_OK, f"connected: {address}", values
