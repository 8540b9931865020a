"""The trigger bridge from bytes to contract messages: link, decoder, clock model, IMU/mag (pure core).

:class:`BridgeLink` reads the serial port (pyserial; a tty, a pty, or a pyserial URL) and raises
:class:`BridgeGone` when it disappears; :meth:`BridgeLink.reopen` retries with back-off.
:class:`BridgeProcessor` turns bytes into outputs::

    proc = BridgeProcessor.from_config(system_config)
    for out in proc.feed(link.read(), host_ns):
        publish(out.topic, out.msg)          # rosbags objects of /imu/data_raw, /imu/mag, /time/pps, /time/scs
    diagnostics = proc.diagnostics()         # lock state, drift, offset, uncertainty, counters

IMU and magnetometer messages are stamped from their bridge ticks through the clock model
(nothing is published before two PPS fixed the oscillator's frequency: ``unlocked`` /
``acquiring`` in /diagnostics); /time/pps and
/time/scs carry the GPS-derived UTC of the edge in ``time_ref`` and the host receive time minus
the modelled transport latency in ``header.stamp``, source ``pps:<n>`` / ``scs:<rotation>``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

from mls import contract, messages
from mls.errors import MlsError
from mls_driver.bridge.clock import ClockModel
from mls_driver.bridge.imu import ImuConverter, MagConverter
from mls_driver.bridge.protocol import (BridgeDecoder, ImuRawEvent, MagRawEvent, PpsEvent, ScsEvent,
                                        StatusEvent)


class BridgeGone(MlsError):
    """The bridge's serial port cannot be opened or disappeared (names the port)."""


class BridgeLink:
    """pyserial link to the bridge; ``read() -> bytes`` (may be empty), BridgeGone when it vanishes."""

    def __init__(self, port: str, baudrate: int = 921_600, timeout_s: float = 0.05) -> None:
        self.port, self.baudrate, self.timeout_s = port, baudrate, timeout_s
        self.ser = None
        self.counters = {"opens": 0, "open_failures": 0, "link_drops": 0}

    def open(self) -> "BridgeLink":
        import serial
        try:
            self.ser = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=self.timeout_s)
        except (serial.SerialException, OSError, ValueError) as exc:
            self.counters["open_failures"] += 1
            raise BridgeGone(f"bridge {self.port}: cannot open ({exc})") from None
        self.counters["opens"] += 1
        return self

    def read(self) -> bytes:
        import serial
        if self.ser is None:
            raise BridgeGone(f"bridge {self.port}: not open")
        try:
            first = self.ser.read(1)
            n = self.ser.in_waiting
            return first + (self.ser.read(n) if n else b"")
        except (serial.SerialException, OSError, TypeError) as exc:
            self.counters["link_drops"] += 1
            self.close()
            raise BridgeGone(f"bridge {self.port}: link lost ({exc})") from None

    def close(self) -> None:
        if self.ser is not None:
            try:
                self.ser.close()
            except Exception:
                pass
        self.ser = None

    def reopen(self, max_attempts: int | None = None, backoff_s: float = 0.25, backoff_max_s: float = 5.0,
               sleep: Callable[[float], None] = time.sleep) -> None:
        """Reopen with exponential back-off; BridgeGone after ``max_attempts``."""
        attempt = 0
        while True:
            attempt += 1
            try:
                self.close()
                self.open()
                return
            except BridgeGone:
                if max_attempts is not None and attempt >= max_attempts:
                    raise
            sleep(backoff_s)
            backoff_s = min(backoff_s * 2, backoff_max_s)


@dataclass
class Output:
    topic: str           # contract topic name
    msg: Any             # rosbags message object
    stamp_ns: int        # header stamp of msg
    event: Any           # the decoded bridge event (ImuRawEvent, MagRawEvent, PpsEvent, ScsEvent)
    sample: Any = None   # the converted ImuSample of an IMU output


class BridgeProcessor:
    """Bytes from the bridge -> contract messages, in order. ``feed(data, host_ns) -> list[Output]``."""

    def __init__(self, clock: ClockModel | None = None, imu_mounting_rpy_deg=(0.0, 0.0, 0.0),
                 mag_mounting_rpy_deg=(0.0, 0.0, 0.0), imu_latency_s: float = 0.0, imu_rate_hz: float = 200.0,
                 transport_latency_s: float = 0.0005, frame_id: str = contract.Frame.BASE_LINK) -> None:
        self.decoder = BridgeDecoder()
        self.clock = clock or ClockModel()
        self.imu = ImuConverter(imu_mounting_rpy_deg, imu_latency_s, imu_rate_hz)
        self.mag = MagConverter(mag_mounting_rpy_deg)
        self.transport_ns = int(transport_latency_s * 1e9)
        self.frame_id = frame_id
        self.status: StatusEvent | None = None
        self.counters = {"before_lock": 0}

    @classmethod
    def from_config(cls, cfg, **kw) -> "BridgeProcessor":
        """From a :class:`mls.config.SystemConfig` (imu.mounting_rpy_deg, imu.latency_s,
        magnetometer.mounting_rpy_deg, gnss.leap_seconds)."""
        clock = ClockModel(leap_seconds=int(cfg["gnss"]["leap_seconds"]))
        return cls(clock, cfg["imu"]["mounting_rpy_deg"], cfg["magnetometer"]["mounting_rpy_deg"],
                   float(cfg["imu"]["latency_s"]), **kw)

    def feed(self, data: bytes, host_ns: int) -> list[Output]:
        out: list[Output] = []
        host_stamp = host_ns - self.transport_ns
        for ev in self.decoder.feed(data):
            self.clock.note_ticks(ev.ticks)
            if isinstance(ev, PpsEvent):
                self.clock.update_pps(ev)
                if self.clock.usable:
                    t = self.clock.ticks_to_time_ns(ev.ticks)
                    out.append(Output(contract.TIME_PPS.name, messages.time_reference(host_stamp, t,
                                      f"pps:{ev.pps_count}"), host_stamp, ev))
                continue
            if isinstance(ev, StatusEvent):
                self.status = ev
                continue
            if not self.clock.usable:
                self.counters["before_lock"] += 1
                continue
            if isinstance(ev, ImuRawEvent):
                s = self.imu.convert(ev, self.clock)
                out.append(Output(contract.IMU_RAW.name, messages.imu(s.stamp_ns, s.gyro, s.accel,
                                                                       frame_id=self.frame_id), s.stamp_ns, ev, s))
            elif isinstance(ev, MagRawEvent):
                r = self.mag.convert(ev, self.clock)
                if r is not None:
                    out.append(Output(contract.IMU_MAG.name, messages.magnetic_field(r[0], r[1],
                                                                                     frame_id=self.frame_id), r[0], ev))
            elif isinstance(ev, ScsEvent):
                t = self.clock.ticks_to_time_ns(ev.ticks)
                out.append(Output(contract.TIME_SCS.name, messages.time_reference(host_stamp, t,
                                  f"scs:{ev.rotation}"), host_stamp, ev))
        return out

    def diagnostics(self) -> dict[str, str]:
        d = self.clock.diagnostics()
        d.update({f"decoder {k}": str(v) for k, v in self.decoder.counters.items()})
        d.update({f"imu {k}": str(v) for k, v in self.imu.counters.items()})
        d.update({f"mag {k}": str(v) for k, v in self.mag.counters.items()})
        d["frames before lock"] = str(self.counters["before_lock"])
        if self.status is not None:
            for k in ("fifo_overflows", "imu_dropped", "mag_dropped", "pps_glitches"):
                d[f"bridge {k}"] = str(getattr(self.status, k))
        return d
