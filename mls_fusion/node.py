"""The fusion node: the GNSS/IMU EKF (mls_fusion.filter) on the contract's topics, output at 100 Hz.

Subscribes /imu/data_raw, /imu/mag, /gnss/fix, /gnss/baseline; publishes /odometry (odom ->
base_link, R_b^map, on the 10 ms grid of the time base), /fix, /imu/data (the raw rates with the
fused orientation), /tf (odom -> base_link), /tf_static (map -> odom identity unless
publish_map_to_odom is false, base_link -> gnss, earth -> map) and /diagnostics.

Inputs are processed as they arrive (the lowest latency, outputs evenly spaced). With
``reorder_hold_s`` > 0 they are held that long and processed in the order they were published (the
DDS source timestamp): messages of different topics then reach the filter in publication order even
when delivery reorders them, so replaying a bag gives exactly the poses of
``mls process --forward-only`` on it (the replay test uses 1 s). Everything else (delays, gating,
outages) is the core's.
"""
from __future__ import annotations

import heapq
import math
import time
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from mls import contract
from mls import messages as M
from mls.bags import deserialize
from mls.diagnostics import RateMeter
from mls.earth import MapOrigin
from mls.ros.base import MlsNode
from mls.ros.params import Param
from mls.ros.runtime import BytesPublisher, msg_class, qos_profile, run_node
from mls.tf import FrameNames, odom_transform, static_transforms

from mls_fusion.filter import FusionFilter, FusionOutput
from mls_fusion.offline import BASELINE, FIX, IMU, MAG, event_from_cdr
from mls_fusion.params import params_from_system

NAME = "fusion"
PARAMS = [
    Param("reliable", False, "subscribe reliable (replay tests) instead of best-effort"),
    Param("publish_tf", True, "publish odom -> base_link on /tf"),
    Param("publish_map_to_odom", True, "publish the identity map -> odom on /tf_static (off: a SLAM stack owns it)"),
    Param("reorder_hold_s", 0.0, "> 0: hold inputs this long [s] and process them in publication order"),
    Param("map_frame", contract.Frame.MAP, "frame id of map"),
    Param("odom_frame", contract.Frame.ODOM, "frame id of odom"),
    Param("base_frame", contract.Frame.BASE_LINK, "frame id of base_link"),
    Param("earth_frame", contract.Frame.EARTH, "frame id of ECEF"),
    Param("gnss_frame", contract.Frame.GNSS, "frame id of the primary antenna"),
]

_TOPICS = {contract.IMU_RAW.name: IMU, contract.IMU_MAG.name: MAG, contract.GNSS_FIX.name: FIX,
           contract.GNSS_BASELINE.name: BASELINE}


class FusionNode(MlsNode):
    PARAMS = PARAMS
    HARDWARE_ID = "ekf"

    def __init__(self) -> None:
        super().__init__(NAME)
        self.params = params_from_system(self.system)
        self.frames = FrameNames(earth=self.p["earth_frame"], map=self.p["map_frame"], odom=self.p["odom_frame"],
                                 base_link=self.p["base_frame"], gnss=self.p["gnss_frame"])
        self.origin: MapOrigin | None = self.system.map_origin
        self.filter = FusionFilter(self.params, self.origin, keep_history=False)
        self.hold_ns = int(self.p["reorder_hold_s"] * 1e9)
        self._heap: list = []
        self._seq = 0
        self.bad: dict[str, int] = {}
        self.rates = {kind: RateMeter(t.rate_hz) for t, kind in
                      ((contract.IMU_RAW, IMU), (contract.IMU_MAG, MAG), (contract.GNSS_FIX, FIX),
                       (contract.GNSS_BASELINE, BASELINE))}
        self.last_gyro = np.zeros(3)
        self.last_out: FusionOutput | None = None
        self.last_fix_status = M.NAVSAT_STATUS_FIX
        self.published = 0
        warm_up(self.params)
        # reliable (replay) subscriptions get a deep history so a stall of the executor loses nothing
        qos_in = contract.Qos(2000) if self.p["reliable"] else contract.QOS_SENSOR_SUB
        for topic in _TOPICS:
            self.create_subscription(msg_class(contract.BY_NAME[topic].msgtype), topic,
                                     lambda raw, info, t=topic: self._on_raw(t, raw, info), qos_profile(qos_in),
                                     raw=True)
        self.pub_odom = BytesPublisher(self, contract.ODOMETRY)
        self.pub_fix = BytesPublisher(self, contract.FIX)
        self.pub_imu = BytesPublisher(self, contract.IMU_FUSED)
        self.pub_tf = BytesPublisher(self, contract.TF) if self.p["publish_tf"] else None
        self.pub_static = BytesPublisher(self, contract.TF_STATIC)
        self._static_sent_with_origin = False
        self._send_static()
        if self.hold_ns > 0:
            self.create_timer(0.005, self._drain)

    # -- inputs ------------------------------------------------------------------------------
    def _on_raw(self, topic: str, raw: bytes, info: Any) -> None:
        if self.hold_ns == 0:
            self._process(topic, raw)
            return
        src = int(info.get("source_timestamp", 0)) if isinstance(info, dict) else 0
        heapq.heappush(self._heap, (src, self._seq, topic, raw))
        self._seq += 1

    def _drain(self) -> None:
        limit = time.time_ns() - self.hold_ns
        while self._heap and self._heap[0][0] <= limit:
            _, _, topic, raw = heapq.heappop(self._heap)
            self._process(topic, raw)

    def _process(self, topic: str, raw: bytes) -> None:
        ev = event_from_cdr(topic, raw, self.bad)
        if ev is None:
            return
        kind, t_ns = ev[0], ev[1]
        self.rates[kind].tick(t_ns)
        if kind == IMU:
            self.last_gyro = ev[2]
            self.filter.add_imu(t_ns, ev[2], ev[3])
            for out in self.filter.poll_outputs():
                self._publish(out)
            if self.last_out is not None:
                self.pub_imu.publish(M.imu(t_ns, ev[2], ev[3], frame_id=self.frames.base_link,
                                           orientation_xyzw=self.last_out.quat_bmap_xyzw,
                                           orientation_cov=self.last_out.cov_att))
        elif kind == FIX:
            if self.origin is None and self._good_origin_fix(ev):
                self._set_origin(MapOrigin(ev[2], ev[3], ev[4]))
            self.filter.add_gnss(t_ns, ev[2], ev[3], ev[4], ev[5])
        elif kind == BASELINE:
            self.filter.add_baseline(t_ns, ev[2], ev[3])
        elif kind == MAG:
            self.filter.add_mag(t_ns, ev[2])

    @staticmethod
    def _good_origin_fix(ev) -> bool:
        cov = ev[5]
        return cov is not None and 0 < max(cov[0, 0], cov[1, 1]) <= 0.05**2

    def _set_origin(self, origin: MapOrigin) -> None:
        self.origin = origin
        self.filter.origin = origin
        self.filter._orig_cache = None
        self.get_logger().info(f"map origin from the first RTK fix: {origin.as_dict()}")
        self._send_static()

    # -- outputs -----------------------------------------------------------------------------
    def _send_static(self) -> None:
        tfs = static_transforms(time.time_ns(), self.origin, None, None,
                                np.asarray(self.system["gnss"]["antenna_lever_arm_m"]), self.frames,
                                map_to_odom=self.p["publish_map_to_odom"], include=("map_odom", "gnss", "earth"))
        self.pub_static.publish(M.tf_message(tfs))

    def _publish(self, out: FusionOutput) -> None:
        if out.pos_map is None:
            return
        self.last_out = out
        r_bn = Rotation.from_quat(out.quat_bn_xyzw)
        r_bmap = Rotation.from_quat(out.quat_bmap_xyzw)
        r_map_n = (r_bmap * r_bn.inv()).as_matrix()
        cov6 = np.zeros((6, 6))
        cov6[:3, :3] = out.cov_pos
        cov6[3:, 3:] = r_map_n @ out.cov_att @ r_map_n.T
        v_body = r_bn.inv().apply(out.vel_enu)
        omega_ie_n = np.array([0.0, math.cos(math.radians(out.lat_deg)), math.sin(math.radians(out.lat_deg))]) * 7.292115e-5
        w_body = self.last_gyro - out.gyro_bias - r_bn.inv().apply(omega_ie_n)
        self.pub_odom.publish(M.odometry(out.t_ns, out.pos_map, out.quat_bmap_xyzw, frame_id=self.frames.odom,
                                         child_frame_id=self.frames.base_link, pose_cov=cov6,
                                         linear_velocity=v_body, angular_velocity=w_body))
        self.pub_fix.publish(M.nav_sat_fix(out.t_ns, out.lat_deg, out.lon_deg, out.h_m, out.cov_pos,
                                           status=self.last_fix_status, frame_id=self.frames.base_link))
        if self.pub_tf is not None:
            self.pub_tf.publish(M.tf_message([odom_transform(out.t_ns, out.pos_map, out.quat_bmap_xyzw,
                                                             self.frames)]))
        self.published += 1

    def diagnostics(self):
        stats = self.filter.statistics()
        state = "running" if self.filter.initialized else "initializing"
        vals = {"state": state, "published": self.published, "pending": len(self._heap)}
        t_imu = self.rates[IMU].last_ns
        for kind, rm in self.rates.items():
            vals.update(rm.values(f"{kind}_"))
            if t_imu is not None and rm.last_ns is not None and kind != IMU:
                vals[f"{kind}_age_s"] = f"{(t_imu - rm.last_ns) / 1e9:.2f}"
        if self.last_out is not None:
            vals["gyro_bias_deg_h"] = " ".join(f"{math.degrees(b) * 3600:.2f}" for b in self.last_out.gyro_bias)
            vals["accel_bias_mg"] = " ".join(f"{b / 9.80665 * 1e3:.3f}" for b in self.last_out.accel_bias)
            sp = np.sqrt(np.diag(self.last_out.cov_pos))
            vals["sigma_pos_m"] = " ".join(f"{s:.4f}" for s in sp)
        for k, v in stats.items():
            vals[k] = v if not isinstance(v, float) else f"{v:.4g}"
        for k, v in self.bad.items():
            vals[f"rejected_{k}"] = v
        level = M.DIAG_OK if self.filter.initialized else M.DIAG_WARN
        msg = "running" if self.filter.initialized else "waiting for alignment (IMU, RTK fix, baseline)"
        return [("ekf", level, msg, "", vals)]


def warm_up(params) -> None:
    """Run the filter's compiled kernels once on synthetic data (2 s static, level, with RTK fixes
    and baselines), so loading them does not stall the first real messages."""
    origin = MapOrigin(45.0, 7.0, 100.0)
    f = FusionFilter(params, origin, keep_history=False)
    t0 = 1_000_000_000_000_000_000
    g = np.array([0.0, 7.292115e-5 * math.cos(math.radians(45.0)), 7.292115e-5 * math.sin(math.radians(45.0))])
    a = np.array([0.0, 0.0, 9.806])
    base = np.asarray(params.baseline_body, float)
    for k in range(1, 601):
        t = t0 + k * 5_000_000
        f.add_imu(t, g, a)
        if k % 20 == 0:
            f.add_gnss(t, 45.0, 7.0, 100.0, np.diag([1e-4, 1e-4, 4e-4]))
            f.add_baseline(t, base, np.eye(3) * 1e-5)
        if k % 4 == 0:
            f.add_mag(t, np.array([0.0, 2e-5, -4e-5]))
        f.poll_outputs()


def main(argv: list[str] | None = None) -> int:
    return run_node(FusionNode, argv, check_params=(NAME, PARAMS))


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
