"""The georef node: one PointCloud2 per scan, in map and in the laser frame, with per-point sigma.

Subscribes /scan and /odometry; keeps a bounded pose buffer (data time); publishes /points (map)
and /points_laser (laser) for each scan as soon as the poses covering its 18.75 ms have arrived,
and the static transform base_link -> laser of the calibration on /tf_static. Scans whose poses do
not come within ``georef.pose_timeout_s`` of data time are dropped, counted and reported in
/diagnostics. The calibration file is the ``calibration_file`` parameter (empty: the system YAML's
``calibration``); setting the parameter, or calling the ``~/reload_calibration`` service
(std_srvs/Trigger), re-reads it without a restart.
"""
from __future__ import annotations

import time

from std_srvs.srv import Trigger

from mls import contract
from mls import messages as M
from mls.diagnostics import RateMeter
from mls.ros.base import MlsNode
from mls.ros.params import Param
from mls.ros.runtime import BytesPublisher, run_node, subscribe
from mls.tf import FrameNames, static_transforms

from mls_georef.calibration import Calibration, load_calibration
from mls_georef.georef import GeorefError
from mls_georef.offline import scan_point_arrays
from mls_georef.params import params_from_system
from mls_georef.posebuffer import PoseBuffer, ScanQueue

NAME = "georef"
PARAMS = [
    Param("calibration_file", "", "calibration YAML (empty: the system YAML's 'calibration')"),
    Param("reliable", False, "subscribe reliable (replay tests) instead of best-effort"),
    Param("publish_laser_cloud", True, "also publish /points_laser"),
    Param("map_frame", contract.Frame.MAP, "frame id of the /points cloud"),
    Param("base_frame", contract.Frame.BASE_LINK, "frame id of base_link"),
    Param("laser_frame", contract.Frame.LASER, "frame id of the scanner"),
]


class GeorefNode(MlsNode):
    PARAMS = PARAMS
    HARDWARE_ID = "georef"

    def __init__(self) -> None:
        super().__init__(NAME)
        self.gp = params_from_system(self.system)
        self.frames = FrameNames(map=self.p["map_frame"], base_link=self.p["base_frame"], laser=self.p["laser_frame"])
        self.calibration: Calibration = self._load_calibration(self.p["calibration_file"])
        self.calibration_loads = 1
        self.poses = PoseBuffer(span_s=self.gp["pose_buffer_s"])
        self.queue = ScanQueue(timeout_s=self.gp["pose_timeout_s"])
        self.scan_rate = RateMeter(contract.SCAN.rate_hz)
        self.pose_rate = RateMeter(contract.ODOMETRY.rate_hz)
        self.published = 0
        self.points = 0
        self.dropped_counts: dict[str, int] = {}
        self.latency_ms: list[float] = []
        self._rx: dict[int, float] = {}      # scan stamp -> monotonic receive time (latency figure)
        qos = contract.Qos(2000) if self.p["reliable"] else None
        subscribe(self, contract.SCAN, self._on_scan, reliable=self.p["reliable"], qos=qos)
        subscribe(self, contract.ODOMETRY, self._on_odom, reliable=True, qos=qos or contract.Qos(200))
        self.pub_points = BytesPublisher(self, contract.POINTS)
        self.pub_laser = BytesPublisher(self, contract.POINTS_LASER) if self.p["publish_laser_cloud"] else None
        self.pub_static = BytesPublisher(self, contract.TF_STATIC)
        self._send_static()
        self.create_service(Trigger, "~/reload_calibration", self._srv_reload)
        self.add_on_set_parameters_callback(self._on_params)

    # -- calibration ---------------------------------------------------------------------------
    def _load_calibration(self, path: str) -> Calibration:
        if path:
            return load_calibration(path)
        cal = self.system.calibration_path
        if cal is None:
            from mls_georef.calibration import CalibrationError

            raise CalibrationError(f"{self.system.source}: no 'calibration' path, and the georef node's "
                                   f"calibration_file parameter is empty")
        return load_calibration(cal)

    def _send_static(self) -> None:
        tfs = static_transforms(time.time_ns(), None, self.calibration.lever_arm_m, self.calibration.R_sb, None,
                                self.frames, include=("laser",))
        self.pub_static.publish(M.tf_message(tfs))

    def _reload(self, path: str) -> str:
        self.calibration = self._load_calibration(path)
        self.calibration_loads += 1
        self._send_static()
        return f"calibration loaded from {path or self.system.calibration_path}"

    def _srv_reload(self, request, response):
        try:
            response.message = self._reload(self.get_parameter("calibration_file").value)
            response.success = True
        except Exception as exc:  # a bad file keeps the old calibration
            response.success, response.message = False, str(exc)
        return response

    def _on_params(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            if p.name == "calibration_file":
                try:
                    self._reload(p.value)
                except Exception as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -- data ----------------------------------------------------------------------------------
    def _on_odom(self, msg) -> None:
        if self.poses.add_odometry(msg):
            self.pose_rate.tick(M.stamp_ns(msg))
        self._flush()

    def _on_scan(self, msg) -> None:
        self.scan_rate.tick(M.stamp_ns(msg))
        self._rx[M.stamp_ns(msg)] = time.monotonic()
        self.queue.push(msg)
        self._flush()

    def _flush(self) -> None:
        ready, dropped = self.queue.pop_ready(self.poses)
        for scan in dropped:
            self._rx.pop(M.stamp_ns(scan), None)
            self.dropped_counts["pose_timeout"] = self.dropped_counts.get("pose_timeout", 0) + 1
        for scan in ready:
            t0 = M.stamp_ns(scan)
            try:
                table = self.poses.table(t0, t0 + int(len(scan.ranges) * float(scan.time_increment) * 1e9))
                pts_map, pts_laser, _ = scan_point_arrays(scan, table, self.calibration, self.gp)
            except GeorefError as exc:
                self.dropped_counts["no_pose"] = self.dropped_counts.get("no_pose", 0) + 1
                self.get_logger().debug(str(exc))
                continue
            self.pub_points.publish(M.point_cloud2(t0, pts_map, self.frames.map))
            if self.pub_laser is not None:
                self.pub_laser.publish(M.point_cloud2(t0, pts_laser, self.frames.laser))
            self.published += 1
            self.points += len(pts_map)
            rx = self._rx.pop(t0, None)
            if rx is not None:
                self.latency_ms.append((time.monotonic() - rx) * 1e3)
                del self.latency_ms[:-2000]

    def diagnostics(self):
        import numpy as np

        vals = {"published": self.published, "points": self.points, "pending": len(self.queue),
                "poses_buffered": len(self.poses), "calibration_loads": self.calibration_loads,
                **self.scan_rate.values("scan_"), **self.pose_rate.values("pose_")}
        vals.update({f"dropped_{k}": v for k, v in self.dropped_counts.items()})
        vals["dropped_overflow"] = self.queue.dropped_overflow
        vals["dropped_implausible_stamp"] = self.queue.dropped_implausible
        if self.latency_ms:
            vals["latency_p99_ms"] = f"{np.percentile(self.latency_ms, 99):.2f}"
        dropped = sum(self.dropped_counts.values()) + self.queue.dropped_overflow + self.queue.dropped_implausible
        level = M.DIAG_OK if dropped == 0 else M.DIAG_WARN
        msg = "georeferencing" if self.published else "waiting for scans and poses"
        return [("clouds", level, msg, "", vals)]


def main(argv: list[str] | None = None) -> int:
    return run_node(GeorefNode, argv, check_params=(NAME, PARAMS))


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
