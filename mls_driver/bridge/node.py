"""bridge_node: the PPS/SCS trigger bridge driver node (serial link) publishing IMU, mag, PPS and SCS.

    python -m mls_driver.bridge.node --ros-args -p port:=/tmp/bridge
    python -m mls_driver.bridge.node --ros-args --params-file config/nodes.yaml

A reader thread (:class:`mls_driver.device_reader.DeviceReader`) reads the serial port
(:class:`~mls_driver.bridge.pipeline.BridgeLink`: a tty, a pty or a pyserial URL) and queues the
bytes with their host receive time; a timer in the executor thread decodes them
(:class:`~mls_driver.bridge.pipeline.BridgeProcessor`: frames -> clock model -> messages) and
publishes /imu/data_raw, /imu/mag, /time/pps, /time/scs as the contract says. /diagnostics: the
link (``device not connected: ...`` at level ERROR while the port is away, with a reconnect
counter), the clock model (lock state, drift ppm, last PPS innovation, hold-over uncertainty,
counters) and the decoder / IMU / bridge status counters.

A new session (the port reopened after it vanished) starts a fresh clock model: the bridge may
have been power-cycled, so its tick counter is not trusted across sessions; nothing is published
until two PPS edges fixed the oscillator frequency again (lock state ``acquiring``).
"""
from __future__ import annotations

import sys
import time

from mls import contract
from mls.diagnostics import RateMeter
from mls.messages import DIAG_ERROR, DIAG_OK, DIAG_WARN
from mls.ros.base import MlsNode
from mls.ros.params import Param
from mls.ros.runtime import BytesPublisher, run_node
from mls_driver.bridge.clock import ACQUIRING, HOLDOVER, LOCKED
from mls_driver.bridge.pipeline import BridgeGone, BridgeLink, BridgeProcessor
from mls_driver.device_reader import DeviceReader, device_status

NODE_NAME = "bridge"

PARAMS = [
    Param("port", "/dev/ttyACM0", "serial port of the bridge (a tty, a pty, or a pyserial URL)", read_only=True),
    Param("baud", 921600, "baud rate [bit/s] (ignored by ptys and USB CDC)", read_only=True),
    Param("frame_id", contract.Frame.BASE_LINK, "frame_id of /imu/data_raw and /imu/mag", read_only=True),
    Param("transport_latency_s", 0.0005, "bridge -> host latency subtracted from the receive time in "
          "the header.stamp of /time/pps and /time/scs [s]", read_only=True),
    Param("read_timeout_s", 0.05, "blocking read timeout of the serial port [s]", read_only=True),
    Param("backoff_initial_s", 0.25, "first reopen delay [s] (doubles per failure)", read_only=True),
    Param("backoff_max_s", 5.0, "longest reopen delay [s]", read_only=True),
    Param("poll_period_s", 0.005, "period of the timer that decodes and publishes queued bytes [s]",
          read_only=True),
]

_TOPICS = (contract.IMU_RAW, contract.IMU_MAG, contract.TIME_PPS, contract.TIME_SCS)


class BridgeNode(MlsNode):
    PARAMS = PARAMS
    HARDWARE_ID = "mls trigger bridge"

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = self.p
        self.port = str(p["port"])
        self.link = BridgeLink(self.port, int(p["baud"]), float(p["read_timeout_s"]))
        self._new_processor()
        self.session = 0
        self.pubs = {t.name: BytesPublisher(self, t) for t in _TOPICS}
        self.rates = {t.name: RateMeter(t.rate_hz) for t in _TOPICS}
        self.reader = DeviceReader(f"bridge {self.port}", self.link.open, self._read, self.link.close,
                                   (BridgeGone, OSError), backoff_initial_s=float(p["backoff_initial_s"]),
                                   backoff_max_s=float(p["backoff_max_s"])).start()
        self.create_timer(float(p["poll_period_s"]), self._drain)
        self.get_logger().info(f"bridge on {self.port}")

    def _new_processor(self) -> None:
        self.proc = BridgeProcessor.from_config(self.system, frame_id=str(self.p["frame_id"]),
                                                transport_latency_s=float(self.p["transport_latency_s"]))

    # ---------------------------------------------------------------- device thread
    def _read(self):
        data = self.link.read()
        return (data, time.time_ns()) if data else None

    # ---------------------------------------------------------------- executor thread
    def _drain(self) -> None:
        for session, (data, host_ns) in self.reader.drain():
            if session != self.session:
                if self.session:
                    self._new_processor()     # the bridge's ticks restart with a new session
                self.session = session
            for out in self.proc.feed(data, host_ns):
                self.pubs[out.topic].publish(out.msg)
                self.rates[out.topic].tick(out.stamp_ns)

    def diagnostics(self):
        level, message, values = device_status(self.reader, self.port)
        values.update({f"link {k}": str(v) for k, v in self.link.counters.items()})
        for t in _TOPICS:
            values.update(self.rates[t.name].values(t.name.strip("/").replace("/", "_") + "_"))
        d = self.proc.diagnostics()
        state = d.get("lock state", "")
        if state == LOCKED:
            c_level, c_msg = DIAG_OK, f"locked, drift {d.get('drift ppm')} ppm"
        elif state == HOLDOVER:
            c_level, c_msg = DIAG_WARN, f"holdover (no PPS), uncertainty {d.get('uncertainty us')} us"
        elif state == ACQUIRING:
            c_level, c_msg = DIAG_WARN, "acquiring (waiting for a second PPS)"
        else:
            c_level, c_msg = DIAG_ERROR, f"{state or 'unlocked'}: no PPS yet, nothing stamped"
        if level == DIAG_OK and self.rates[contract.IMU_RAW.name].count == 0:
            level, message = DIAG_WARN, message + ", no IMU sample yet"
        d["session"] = str(self.session)
        d["device"] = self.port
        return [("device", level, message, "", values), ("clock", c_level, c_msg, "", d)]

    def close(self) -> None:
        self.reader.stop(timeout_s=2.0)


def main(argv: list[str] | None = None) -> int:
    """Entry point ``bridge_node``: run until SIGINT/SIGTERM (exit 0), 2 on a bad parameter."""
    return run_node(BridgeNode, argv, check_params=(NODE_NAME, PARAMS))


if __name__ == "__main__":
    sys.exit(main())
