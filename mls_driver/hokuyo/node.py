"""hokuyo_node: the Hokuyo UTM-30LX-EW driver node (SCIP 2.0 over TCP) publishing /scan.

    python -m mls_driver.hokuyo.node --ros-args -p ip_address:=127.0.0.1 -p ip_port:=10940
    python -m mls_driver.hokuyo.node --ros-args --params-file config/nodes.yaml

A reader thread (:class:`mls_driver.device_reader.DeviceReader`) runs the SCIP session
(:class:`~mls_driver.hokuyo.client.HokuyoClient`: QT VV PP II BM, then MD/ME streaming) and queues
the raw scans; a timer in the executor thread stamps them (:class:`~mls_driver.hokuyo.stamping.ScanStamper`,
fed by the trigger bridge's /time/scs edges) and publishes /scan as the contract says (frame
``frame_id``, header.stamp = time of the first step in the GPS-derived time base, ranges in metres,
NaN below DMIN). Without /time/scs the stamps fall back to the sensor timer mapped to the host
clock, and /diagnostics says so (stamp mode ``host_timer``, level WARN). A sensor that is absent or
drops the link is retried with back-off; the node keeps running and reports
``device not connected: ...`` (level ERROR) with a reconnect counter.
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque

from mls import contract
from mls.diagnostics import RateMeter
from mls.messages import DIAG_OK, DIAG_WARN, stamp_ns
from mls.ros.base import MlsNode
from mls.ros.params import Param, ParameterError
from mls.ros.runtime import BytesPublisher, run_node, subscribe
from mls_driver.device_reader import DeviceReader, device_status
from mls_driver.hokuyo.client import DeviceGone, HokuyoClient, HokuyoError, HokuyoParams
from mls_driver.hokuyo.stamping import MODE_HOST_TIMER, MODE_SCS, ScanStamper, build_scan

NODE_NAME = "hokuyo"

PARAMS = [
    Param("ip_address", "192.168.0.10", "sensor IP address (the UTM-30LX-EW default)", read_only=True),
    Param("ip_port", 10940, "sensor TCP port", read_only=True),
    Param("frame_id", contract.Frame.LASER, "frame_id of /scan", read_only=True),
    Param("angle_min", -0.75 * math.pi, "first angle to publish [rad] (sensor frame, 0 = front, CCW +)",
          read_only=True),
    Param("angle_max", 0.75 * math.pi, "last angle to publish [rad]", read_only=True),
    Param("cluster", 1, "steps merged into one range (1..99)", read_only=True),
    Param("skip", 0, "rotations skipped between scans (0..9)", read_only=True),
    Param("publish_intensity", False, "stream ME (ranges + intensities) instead of MD", read_only=True),
    Param("time_offset", 0.0, "added to every stamp [s]", read_only=True),
    Param("reliable_subscriptions", False, "subscribe /time/scs reliable (default best-effort)", read_only=True),
    Param("connect_timeout_s", 2.0, "TCP connect timeout [s]", read_only=True),
    Param("read_timeout_s", 1.0, "link declared lost after this long without data [s]", read_only=True),
    Param("backoff_initial_s", 0.25, "first reconnect delay [s] (doubles per failure)", read_only=True),
    Param("backoff_max_s", 5.0, "longest reconnect delay [s]", read_only=True),
    Param("poll_period_s", 0.01, "period of the timer that publishes queued scans [s]", read_only=True),
    Param("scs_wait_s", 0.1, "longest a scan waits for its /time/scs edge before it is stamped from the "
          "earlier edges [s]", read_only=True),
    Param("scs_timeout_s", 1.0, "without a /time/scs edge for this long, stamp from the host clock [s]",
          read_only=True),
]


class HokuyoNode(MlsNode):
    PARAMS = PARAMS
    HARDWARE_ID = "Hokuyo UTM-30LX-EW"

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = self.p
        self.params = HokuyoParams(
            ip_address=str(p["ip_address"]), ip_port=int(p["ip_port"]), frame_id=str(p["frame_id"]),
            angle_min=float(p["angle_min"]), angle_max=float(p["angle_max"]), cluster=int(p["cluster"]),
            skip=int(p["skip"]), publish_intensity=bool(p["publish_intensity"]),
            time_offset=float(p["time_offset"]), connect_timeout_s=float(p["connect_timeout_s"]),
            read_timeout_s=float(p["read_timeout_s"]), backoff_initial_s=float(p["backoff_initial_s"]),
            backoff_max_s=float(p["backoff_max_s"]))
        try:
            self.params.check()
            self.params.steps()
        except HokuyoError as exc:
            raise ParameterError(f"node '{NODE_NAME}': {exc}") from None
        self.client = HokuyoClient(self.params)
        self.stamper = ScanStamper.from_config(self.system, self.params, scs_timeout_s=float(p["scs_timeout_s"]))
        self.scan_pub = BytesPublisher(self, contract.SCAN)
        self.scs_sub = subscribe(self, contract.TIME_SCS, self._on_scs, reliable=bool(p["reliable_subscriptions"]))
        self.rate = RateMeter(contract.SCAN.rate_hz)
        self.scs_bad = 0
        self.pending: deque = deque()
        self.scs_wait_ns = int(float(p["scs_wait_s"]) * 1e9)
        self.held = 0
        # Until the first SCS edge, scans are dropped for scs_timeout_s + 2.5 s after the first scan: a
        # bridge still locking its clock (two PPS) must not make the first scans host-clock stamped
        # (months off the GPS time base). Without any bridge, host stamps follow after that.
        self.first_scan_ns: int | None = None
        self.startup_wait_ns = int((float(p["scs_timeout_s"]) + 2.5) * 1e9)
        self.dropped_before_scs = 0
        self.reader = DeviceReader(f"hokuyo {self.client.address}", self._open, self.client.read_scan,
                                   self.client.close, (DeviceGone, HokuyoError, OSError),
                                   backoff_initial_s=self.params.backoff_initial_s,
                                   backoff_max_s=self.params.backoff_max_s, max_queue=400,
                                   on_stop=self.client.stop).start()
        self.create_timer(float(p["poll_period_s"]), self._drain)
        self.get_logger().info(f"hokuyo {self.client.address}: frame '{self.params.frame_id}', "
                               f"{'ME' if self.params.publish_intensity else 'MD'}, cluster {self.params.cluster}")

    # ---------------------------------------------------------------- device thread
    def _open(self) -> None:
        self.client.connect()
        self.client.start()

    # ---------------------------------------------------------------- executor thread
    def _on_scs(self, msg) -> None:
        src = str(msg.source)
        if not src.startswith("scs:"):
            self.scs_bad += 1
            return
        try:
            rotation = int(src[4:])
        except ValueError:
            self.scs_bad += 1
            return
        t_ref = int(msg.time_ref.sec) * 1_000_000_000 + int(msg.time_ref.nanosec)
        self.stamper.add_scs(t_ref, rotation, stamp_ns(msg))
        if self.pending:
            self._publish_pending()

    def _drain(self) -> None:
        self.pending.extend(raw for _session, raw in self.reader.drain())
        self._publish_pending()

    def _publish_pending(self) -> None:
        """Stamp and publish queued scans in order; a scan whose SCS edge is still on its way
        (the bridge node lags) waits for it up to ``scs_wait_s``."""
        now = time.time_ns()
        while self.pending:
            raw = self.pending[0]
            if now - raw.host_rx_ns < self.scs_wait_ns and self.stamper.waiting_for_edge(raw):
                return
            self.pending.popleft()
            if self.first_scan_ns is None:
                self.first_scan_ns = raw.host_rx_ns
            if not self.stamper.edges and raw.host_rx_ns - self.first_scan_ns < self.startup_wait_ns:
                self.dropped_before_scs += 1        # no edge yet, the bridge may still be locking
                continue
            if now - raw.host_rx_ns >= self.scs_wait_ns and self.stamper.waiting_for_edge(raw):
                self.held += 1
            t_ns, _mode = self.stamper.stamp(raw)
            self.scan_pub.publish(build_scan(raw, t_ns, self.params, self.stamper.period_s, self.client.dmin_mm))
            self.rate.tick(t_ns)

    def diagnostics(self):
        level, message, link = device_status(self.reader, self.client.address)
        values = {**self.client.diagnostics(), **link}     # the reader's link counters win
        values.update(self.rate.values("scan_"))
        if level == DIAG_OK:
            level = self.rate.level() if self.rate.count else DIAG_WARN
            message = f"streaming from {self.client.address}" if self.rate.count else message + ", no scan yet"
        mode = self.stamper.mode
        s_values = {"device": self.client.address, **self.stamper.diagnostics(),
                    "scs_messages_bad": str(self.scs_bad), "scs_wait_expired": str(self.held),
                    "dropped_before_first_scs": str(self.dropped_before_scs)}
        if mode == MODE_SCS:
            s_level, s_msg = DIAG_OK, "stamp mode scs (GPS time base from the SCS edges)"
        elif mode == MODE_HOST_TIMER:
            s_level, s_msg = DIAG_WARN, "stamp mode host_timer fallback (no /time/scs: host clock, not GPS time)"
        else:
            s_level, s_msg = DIAG_WARN, f"stamp mode {mode} (SCS edges extrapolated)"
        if not self.rate.count:
            s_level = max(s_level, DIAG_WARN)
        return [("device", level, message, "", values), ("stamping", s_level, s_msg, "", s_values)]

    def close(self) -> None:
        """Stop the reader thread; it ends the SCIP session (QT, RS) and closes the link."""
        self.reader.stop(timeout_s=self.params.read_timeout_s + 2.0)


def main(argv: list[str] | None = None) -> int:
    """Entry point ``hokuyo_node``: run until SIGINT/SIGTERM (exit 0), 2 on a bad parameter."""
    return run_node(HokuyoNode, argv, check_params=(NODE_NAME, PARAMS))


if __name__ == "__main__":
    sys.exit(main())
