"""gnss_node: the GNSS receiver driver node (NMEA / NovAtel / u-blox over serial or TCP).

    python -m mls_driver.gnss.node --ros-args -p port:=/tmp/gnss0 -p baud:=115200
    python -m mls_driver.gnss.node --ros-args -p port:=socket://192.168.0.20:3001
    python -m mls_driver.gnss.node --ros-args --params-file config/nodes.yaml

A reader thread (:class:`mls_driver.device_reader.DeviceReader`) reads the port
(:class:`~mls_driver.gnss.serial_reader.SerialLink`, pyserial: a tty, a pty or ``socket://host:port``)
and queues the bytes; a timer in the executor thread publishes them as read on /gnss/raw
(std_msgs/UInt8MultiArray, for post-processing), decodes them (:class:`~mls_driver.gnss.decoder.GnssDecoder`,
mixed NMEA + NovAtel + UBX streams) and publishes /gnss/fix, /gnss/baseline and /gnss/heading
stamped with each solution's own GNSS epoch (:func:`~mls_driver.gnss.messages.to_messages`).
/diagnostics: the link (``device not connected: ...`` at level ERROR while the port is away, with
a reconnect counter), the solution type (fixed / float / dgnss / single per source), the decode
counters, and the leap seconds in use, their source and any disagreement with the parameter.
"""
from __future__ import annotations

import sys
import time

from mls import contract
from mls import messages as M
from mls.diagnostics import RateMeter
from mls.messages import DIAG_ERROR, DIAG_OK, DIAG_WARN
from mls.ros.base import MlsNode
from mls.ros.params import Param, ParameterError
from mls.ros.runtime import BytesPublisher, run_node
from mls_driver.device_reader import DeviceReader, device_status
from mls_driver.gnss.decoder import GnssDecoder, GnssDecoderConfig
from mls_driver.gnss.messages import GnssMessageConfig, to_messages
from mls_driver.gnss.serial_reader import GnssLinkError, SerialLink
from mls_driver.gnss.solutions import BaselineSolution, PositionSolution, SolutionType

NODE_NAME = "gnss"
FORMATS = ("auto", "nmea", "novatel", "ubx")

PARAMS = [
    Param("port", "/dev/ttyUSB0", "receiver port: a tty, a pty, or socket://host:port", read_only=True),
    Param("baud", 115200, "baud rate [bit/s] (ignored by ptys and socket://)", read_only=True),
    Param("format", "auto", "expected stream: auto (any mix), nmea, novatel or ubx; decoding always accepts "
          "all three, a mismatch is a WARN in /diagnostics", read_only=True),
    Param("publish_raw", True, "publish the receiver bytes as read on /gnss/raw", read_only=True),
    Param("leap_seconds", -1, "GPS - UTC [s] when the receiver does not report it; -1 = gnss.leap_seconds "
          "of the system YAML", read_only=True),
    Param("accept_float_baseline", False, "publish RTK float baselines too (default fixed only)", read_only=True),
    Param("fix_frame_id", contract.Frame.GNSS, "frame_id of /gnss/fix", read_only=True),
    Param("baseline_frame_id", contract.Frame.GNSS_ENU, "frame_id of /gnss/baseline", read_only=True),
    Param("heading_frame_id", contract.Frame.BASE_LINK, "frame_id of /gnss/heading", read_only=True),
    Param("read_timeout_s", 0.05, "blocking read timeout of the port [s]", read_only=True),
    Param("backoff_initial_s", 0.25, "first reopen delay [s] (doubles per failure)", read_only=True),
    Param("backoff_max_s", 5.0, "longest reopen delay [s]", read_only=True),
    Param("poll_period_s", 0.01, "period of the timer that decodes and publishes queued bytes [s]",
          read_only=True),
]

_FORMAT_COUNTERS = {"nmea": ("nmea",), "novatel": ("novatel_ascii", "novatel_binary"), "ubx": ("ubx",)}


class GnssNode(MlsNode):
    PARAMS = PARAMS
    HARDWARE_ID = "GNSS receiver"

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = self.p
        self.port = str(p["port"])
        self.format = str(p["format"])
        if self.format not in FORMATS:
            raise ParameterError(f"node '{NODE_NAME}': format '{self.format}' is not one of {', '.join(FORMATS)}")
        leap = int(p["leap_seconds"])
        overrides = {} if leap < 0 else {"leap_seconds": leap}
        self.decoder = GnssDecoder(GnssDecoderConfig.from_system(self.system, **overrides),
                                   reference_ns=time.time_ns())
        self.msg_config = GnssMessageConfig.from_system(
            self.system, accept_float_baseline=bool(p["accept_float_baseline"]),
            fix_frame=str(p["fix_frame_id"]), baseline_frame=str(p["baseline_frame_id"]),
            heading_frame=str(p["heading_frame_id"]))
        self.publish_raw = bool(p["publish_raw"])
        self.link = SerialLink(self.port, int(p["baud"]), float(p["read_timeout_s"]))
        topics = (contract.GNSS_FIX, contract.GNSS_BASELINE, contract.GNSS_HEADING, contract.GNSS_RAW)
        self.pubs = {t.name: BytesPublisher(self, t) for t in topics}
        self.rates = {t.name: RateMeter(t.rate_hz) for t in topics[:3]}
        self.position_type: SolutionType | None = None
        self.baseline_type: SolutionType | None = None
        self.reader = DeviceReader(f"gnss {self.port}", self.link.open, self._read, self.link.close,
                                   (GnssLinkError, OSError), backoff_initial_s=float(p["backoff_initial_s"]),
                                   backoff_max_s=float(p["backoff_max_s"])).start()
        self.create_timer(float(p["poll_period_s"]), self._drain)
        self.get_logger().info(f"GNSS receiver on {self.port} ({self.format})")

    # ---------------------------------------------------------------- device thread
    def _read(self):
        data = self.link.read()
        return data or None

    # ---------------------------------------------------------------- executor thread
    def _drain(self) -> None:
        for _session, data in self.reader.drain():
            if self.publish_raw:
                self.pubs[contract.GNSS_RAW.name].publish(M.uint8_multiarray(data))
            for sol in self.decoder.feed(data):
                if isinstance(sol, PositionSolution):
                    self.position_type = sol.solution_type
                elif isinstance(sol, BaselineSolution):
                    self.baseline_type = sol.solution_type
                for topic, msg in to_messages(sol, self.msg_config):
                    self.pubs[topic].publish(msg)
                    self.rates[topic].tick(sol.t_ns)

    def diagnostics(self):
        level, message, values = device_status(self.reader, self.port)
        for name, meter in self.rates.items():
            values.update(meter.values(name.strip("/").replace("/", "_") + "_"))
        values["raw_messages"] = str(self.pubs[contract.GNSS_RAW.name].count)
        d = self.decoder.diagnostics()
        if level == DIAG_OK and self.format != "auto" and self.decoder.counters.frames > 0 and not any(
                getattr(self.decoder.counters, k) for k in _FORMAT_COUNTERS[self.format]):
            level, message = DIAG_WARN, f"{message}, but no {self.format} frames (format mismatch?)"
        pos = self.position_type.value if self.position_type else "none"
        base = self.baseline_type.value if self.baseline_type else "none"
        d.update({"device": self.port, "solution_type": pos, "baseline_solution_type": base, "format": self.format})
        if self.position_type is None:
            s_level, s_msg = DIAG_WARN, "no solution yet"
        elif self.position_type is SolutionType.NONE:
            s_level, s_msg = DIAG_ERROR, "no fix"
        else:
            s_level = DIAG_OK if self.position_type is SolutionType.FIXED else DIAG_WARN
            s_msg = f"solution {pos}, baseline {base}"
        if self.decoder.leap_seconds_disagree:
            s_level = max(s_level, DIAG_WARN)
            s_msg += f"; leap seconds: {d['leap_seconds_disagreement']}"
        return [("device", level, message, "", values), ("solution", s_level, s_msg, "", d)]

    def close(self) -> None:
        self.reader.stop(timeout_s=2.0)


def main(argv: list[str] | None = None) -> int:
    """Entry point ``gnss_node``: run until SIGINT/SIGTERM (exit 0), 2 on a bad parameter."""
    return run_node(GnssNode, argv, check_params=(NODE_NAME, PARAMS))


if __name__ == "__main__":
    sys.exit(main())
