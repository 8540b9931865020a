"""The fusion node: the GNSS/IMU EKF (mls_fusion.filter) on the contract's topics, output at 100 Hz.

Subscribes /imu/data_raw, /imu/mag, /gnss/fix, /gnss/baseline; publishes /odometry (odom ->
base_link, R_b^map, on the 10 ms grid of the time base), /fix, /imu/data (the raw rates with the
fused orientation), /tf (odom -> base_link), /tf_static (map -> odom identity unless
publish_map_to_odom is false, base_link -> gnss, earth -> map) and /diagnostics.

Inputs are processed in arrival order. Their raw bytes are held (mls_fusion.live.InputBatcher)
until the IMU sample that completes the next output arrives, then decoded and processed in one go:
the same outputs at the same moment, with one burst of work per output instead of one per message
(code right after a wake-up runs several times slower on the shared machines). With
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

from mls import contract
from mls import messages as M
from mls.cdr import CdrTemplate
from mls.diagnostics import RateMeter
from mls.earth import MapOrigin
from mls.ros.base import MlsNode
from mls.ros.params import Param
from mls.ros.runtime import BytesPublisher, msg_class, qos_profile, run_node
from mls.tf import FrameNames, odom_transform, static_transforms

from mls_fusion import kernels as K
from mls_fusion.filter import FusionFilter, FusionOutput
from mls_fusion.live import InputBatcher
from mls_fusion.offline import BASELINE, FIX, IMU, MAG, event_from_cdr, feed_event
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
        self.batcher = InputBatcher(self.filter, contract.IMU_RAW.name)
        self.hold_ns = int(self.p["reorder_hold_s"] * 1e9)
        self._heap: list = []
        self._seq = 0
        self.bad: dict[str, int] = {}
        self.rates = {kind: RateMeter(t.rate_hz) for t, kind in
                      ((contract.IMU_RAW, IMU), (contract.IMU_MAG, MAG), (contract.GNSS_FIX, FIX),
                       (contract.GNSS_BASELINE, BASELINE))}
        self.last_gyro = np.zeros(3)
        self.last_accel = np.zeros(3)
        self.last_imu_ns = 0
        self.last_out: FusionOutput | None = None
        self.last_fix_status = M.NAVSAT_STATUS_FIX
        self.published = 0
        warm_up(self.params)
        # reliable (replay) subscriptions get a deep history so a stall of the executor loses nothing
        qos_in = contract.Qos(2000) if self.p["reliable"] else contract.QOS_SENSOR_SUB
        for topic in _TOPICS:
            if self.hold_ns > 0:   # the source timestamp is in the message info
                cb = (lambda raw, info, t=topic: self._on_raw(t, raw, info))
            else:
                cb = (lambda raw, t=topic: self._on_input(t, raw))
            self.create_subscription(msg_class(contract.BY_NAME[topic].msgtype), topic, cb, qos_profile(qos_in),
                                     raw=True)
        self.pub_odom = BytesPublisher(self, contract.ODOMETRY)
        self.pub_fix = BytesPublisher(self, contract.FIX)
        self.pub_imu = BytesPublisher(self, contract.IMU_FUSED)
        self.pub_tf = BytesPublisher(self, contract.TF) if self.p["publish_tf"] else None
        self.pub_static = BytesPublisher(self, contract.TF_STATIC)
        self._templates()
        self._send_static()
        if self.hold_ns > 0:
            self.create_timer(0.005, self._drain)

    # -- inputs ------------------------------------------------------------------------------
    def _on_input(self, topic: str, raw: bytes) -> None:
        if self.batcher.put(topic, raw):
            self._flush()

    def _flush(self) -> None:
        for topic, raw in self.batcher.take():
            self._process(topic, raw)

    def _on_raw(self, topic: str, raw: bytes, info: Any) -> None:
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
            self.last_gyro, self.last_accel, self.last_imu_ns = ev[2], ev[3], t_ns
        elif kind == FIX and self.origin is None and self._good_origin_fix(ev):
            self._set_origin(MapOrigin(ev[2], ev[3], ev[4]))
        feed_event(self.filter, ev)
        if kind == IMU:
            for out in self.filter.poll_outputs():
                self._publish(out)

    @staticmethod
    def _good_origin_fix(ev) -> bool:
        cov = ev[5]
        return cov is not None and 0 < max(cov[0, 0], cov[1, 1]) <= 0.05**2

    def _set_origin(self, origin: MapOrigin) -> None:
        self.origin = origin
        self.filter.origin = origin
        self.get_logger().info(f"map origin from the first RTK fix: {origin.as_dict()}")
        self._send_static()

    # -- outputs -----------------------------------------------------------------------------
    def _send_static(self) -> None:
        tfs = static_transforms(time.time_ns(), self.origin, None, None,
                                np.asarray(self.system["gnss"]["antenna_lever_arm_m"]), self.frames,
                                map_to_odom=self.p["publish_map_to_odom"], include=("map_odom", "gnss", "earth"))
        self.pub_static.publish(M.tf_message(tfs))

    def _templates(self) -> None:
        """CDR templates of the 100 Hz outputs (their bytes equal rosbags' serialization) and, per
        template, where its slot values are in an output row (mls_fusion.kernels O_*)."""
        f = self.frames
        cov = [f"c{i}" for i in range(36)]
        P = ["px", "py", "pz"]
        Q = ["qx", "qy", "qz", "qw"]
        self.t_odom = CdrTemplate(lambda t, v: M.odometry(
            t, [v[k] for k in P], [v[k] for k in Q], frame_id=f.odom, child_frame_id=f.base_link,
            pose_cov=np.array([v[k] for k in cov]).reshape(6, 6), linear_velocity=[v["vx"], v["vy"], v["vz"]],
            angular_velocity=[v["wx"], v["wy"], v["wz"]]), contract.ODOMETRY.msgtype,
            P + Q + cov + ["vx", "vy", "vz", "wx", "wy", "wz"])
        self.i_odom = np.r_[_idx(K.O_POS), _idx(K.O_QBMAP), _idx(K.O_COV6), _idx(K.O_VBODY), _idx(K.O_WBODY)]
        self.t_fix = CdrTemplate(lambda t, v: M.nav_sat_fix(
            t, v["lat"], v["lon"], v["h"], np.array([v[f"c{i}"] for i in range(9)]).reshape(3, 3),
            status=M.NAVSAT_STATUS_FIX, cov_type=M.COV_KNOWN, frame_id=f.base_link), contract.FIX.msgtype,
            ["lat", "lon", "h"] + [f"c{i}" for i in range(9)])
        self.i_fix = np.r_[K.O_LAT, K.O_LON, K.O_H, _idx(K.O_COVPOS)]
        self.t_tf = CdrTemplate(lambda t, v: M.tf_message([odom_transform(t, [v[k] for k in P], [v[k] for k in Q], f)]),
                                contract.TF.msgtype, P + Q)
        self.i_tf = np.r_[_idx(K.O_POS), _idx(K.O_QBMAP)]
        self.t_imu = CdrTemplate(lambda t, v: M.imu(
            t, [v["gx"], v["gy"], v["gz"]], [v["ax"], v["ay"], v["az"]], frame_id=f.base_link,
            orientation_xyzw=[v[k] for k in Q], orientation_cov=np.array([v[f"o{i}"] for i in range(9)]).reshape(3, 3)),
            contract.IMU_FUSED.msgtype, Q + [f"o{i}" for i in range(9)] + ["gx", "gy", "gz", "ax", "ay", "az"])
        att6 = np.arange(36).reshape(6, 6)[3:, 3:].ravel() + K.O_COV6.start   # attitude block of the pose covariance
        self.i_imu = np.r_[_idx(K.O_QBMAP), att6]
        self._imu_vals = np.zeros(len(self.t_imu.slots))

    def _publish(self, out: FusionOutput) -> None:
        """/odometry, /fix, /tf and /imu/data of one output (each a gather from its row and one
        template fill)."""
        if not out.has_map:
            return
        self.last_out = out
        row, t = out.row, out.t_ns
        self.pub_odom.publish(self.t_odom.encode_values(t, row[self.i_odom]))
        self.pub_fix.publish(self.t_fix.encode_values(t, row[self.i_fix]))
        if self.pub_tf is not None:
            self.pub_tf.publish(self.t_tf.encode_values(t, row[self.i_tf]))
        v = self._imu_vals
        n = len(self.i_imu)
        v[:n] = row[self.i_imu]
        v[n:n + 3] = self.last_gyro
        v[n + 3:] = self.last_accel
        self.pub_imu.publish(self.t_imu.encode_values(self.last_imu_ns, v))
        self.published += 1

    def diagnostics(self):
        self._flush()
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


def _idx(sl: slice) -> np.ndarray:
    return np.arange(sl.start, sl.stop)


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
    import sys

    from mls.ros.params import value_from_args
    from mls.ros.runtime import ros_argv

    hold = value_from_args(ros_argv(argv if argv is not None else sys.argv), NAME, "reorder_hold_s", 0.0)
    executor = "single" if isinstance(hold, (int, float)) and hold > 0 else None
    return run_node(FusionNode, argv, check_params=(NAME, PARAMS), executor=executor)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
