"""The one place for the interface contract: topic names, message types, frame ids, QoS, rates.

Every node and tool imports these names; docs/interfaces.md states the same facts in prose and a
test keeps the two in step. No rclpy here: :mod:`mls.ros.qos` turns :class:`Qos` into rclpy
profiles and :mod:`mls.bags` into rosbags profiles.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np


class Frame:
    """Default frame ids (configurable in the nodes, REP-103/105)."""

    LASER = "laser"
    BASE_LINK = "base_link"
    GNSS = "gnss"
    GNSS_ENU = "gnss_enu"
    MAP = "map"
    ODOM = "odom"
    EARTH = "earth"


class Reliability(str, Enum):
    RELIABLE = "reliable"
    BEST_EFFORT = "best_effort"


class Durability(str, Enum):
    VOLATILE = "volatile"
    TRANSIENT_LOCAL = "transient_local"


@dataclass(frozen=True)
class Qos:
    """A QoS profile as data (history is always keep-last)."""

    depth: int
    reliability: Reliability = Reliability.RELIABLE
    durability: Durability = Durability.VOLATILE

    def best_effort(self) -> "Qos":
        return Qos(self.depth, Reliability.BEST_EFFORT, self.durability)


#: Publishers: reliable keep-last, depth 10 (sensor topics 50), volatile; /tf_static transient local.
QOS_DEFAULT = Qos(10)
QOS_SENSOR = Qos(50)
QOS_STATIC = Qos(1, Reliability.RELIABLE, Durability.TRANSIENT_LOCAL)
#: Subscribers of sensor topics: best-effort by default (a reliable option exists).
QOS_SENSOR_SUB = QOS_SENSOR.best_effort()


@dataclass(frozen=True)
class Topic:
    name: str
    msgtype: str          # ROS 2 type name as rosbags spells it: 'sensor_msgs/msg/LaserScan'
    frame: str | None     # header.frame_id, None where the type has no header
    qos: Qos
    rate_hz: float | None = None  # nominal rate, for diagnostics and contract tests
    raw: bool = True      # a raw (recorded) topic, else a product


SCAN = Topic("/scan", "sensor_msgs/msg/LaserScan", Frame.LASER, QOS_SENSOR, 40.0)
IMU_RAW = Topic("/imu/data_raw", "sensor_msgs/msg/Imu", Frame.BASE_LINK, QOS_SENSOR, 200.0)
IMU_MAG = Topic("/imu/mag", "sensor_msgs/msg/MagneticField", Frame.BASE_LINK, QOS_SENSOR, 50.0)
GNSS_FIX = Topic("/gnss/fix", "sensor_msgs/msg/NavSatFix", Frame.GNSS, QOS_SENSOR, 10.0)
GNSS_BASELINE = Topic("/gnss/baseline", "geometry_msgs/msg/PoseWithCovarianceStamped",
                      Frame.GNSS_ENU, QOS_SENSOR, 10.0)
GNSS_HEADING = Topic("/gnss/heading", "sensor_msgs/msg/Imu", Frame.BASE_LINK, QOS_SENSOR, 10.0)
GNSS_RAW = Topic("/gnss/raw", "std_msgs/msg/UInt8MultiArray", None, QOS_SENSOR)
TIME_PPS = Topic("/time/pps", "sensor_msgs/msg/TimeReference", "", QOS_SENSOR, 1.0)
TIME_SCS = Topic("/time/scs", "sensor_msgs/msg/TimeReference", "", QOS_SENSOR, 40.0)
DIAGNOSTICS = Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "", QOS_DEFAULT, 1.0)

ODOMETRY = Topic("/odometry", "nav_msgs/msg/Odometry", Frame.ODOM, QOS_DEFAULT, 100.0, raw=False)
FIX = Topic("/fix", "sensor_msgs/msg/NavSatFix", Frame.BASE_LINK, QOS_DEFAULT, 100.0, raw=False)
IMU_FUSED = Topic("/imu/data", "sensor_msgs/msg/Imu", Frame.BASE_LINK, QOS_SENSOR, 200.0, raw=False)
POINTS = Topic("/points", "sensor_msgs/msg/PointCloud2", Frame.MAP, QOS_SENSOR, 40.0, raw=False)
POINTS_LASER = Topic("/points_laser", "sensor_msgs/msg/PointCloud2", Frame.LASER, QOS_SENSOR, 40.0, raw=False)
TF = Topic("/tf", "tf2_msgs/msg/TFMessage", None, Qos(100), 100.0, raw=False)
TF_STATIC = Topic("/tf_static", "tf2_msgs/msg/TFMessage", None, QOS_STATIC, raw=False)
CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", None, QOS_DEFAULT, raw=False)

#: Simulator truth (only in simulated bags).
TRUTH_ODOMETRY = Topic("/truth/odometry", "nav_msgs/msg/Odometry", Frame.MAP, QOS_DEFAULT, 200.0, raw=False)
TRUTH_POINTS = Topic("/truth/points", "sensor_msgs/msg/PointCloud2", Frame.MAP, QOS_SENSOR, 40.0, raw=False)

RAW_TOPICS = (SCAN, IMU_RAW, IMU_MAG, GNSS_FIX, GNSS_BASELINE, GNSS_HEADING, GNSS_RAW, TIME_PPS, TIME_SCS)
PRODUCT_TOPICS = (ODOMETRY, FIX, IMU_FUSED, POINTS, POINTS_LASER, TF, TF_STATIC)
TRUTH_TOPICS = (TRUTH_ODOMETRY, TRUTH_POINTS)
ALL_TOPICS = RAW_TOPICS + (DIAGNOSTICS,) + PRODUCT_TOPICS + TRUTH_TOPICS + (CLOCK,)
BY_NAME = {t.name: t for t in ALL_TOPICS}

#: Bag metadata keys (custom_data) where tools find what a bag needs.
META_SYSTEM = "mls.system"
META_CALIBRATION = "mls.calibration"
META_MAP_ORIGIN = "mls.map_origin"
META_SCENE = "mls.scene"
META_SCENARIO = "mls.scenario"
META_TRUTH_CALIBRATION = "mls.truth_calibration"

#: Hokuyo UTM-30LX-EW geometry (PP reply): 1081 steps, AFRT 540, ARES 1440, 40 Hz.
HOKUYO_STEPS = 1081
HOKUYO_AFRT = 540
HOKUYO_ARES = 1440
HOKUYO_PERIOD_S = 0.025
HOKUYO_RANGE_MIN_M = 0.023
HOKUYO_RANGE_MAX_M = 30.0

#: Fusion output grid: multiples of 10 ms of the time base.
FUSION_PERIOD_NS = 10_000_000

#: PointCloud2 layout of /points and /points_laser (point_step 24, aligned).
POINT_FIELDS = (
    ("x", 0, "f4"), ("y", 4, "f4"), ("z", 8, "f4"), ("intensity", 12, "f4"),
    ("time", 16, "f4"), ("ring", 20, "u2"), ("sigma", 24, "f4"),
)
POINT_DTYPE = np.dtype({
    "names": [f[0] for f in POINT_FIELDS],
    "formats": ["<" + f[2] for f in POINT_FIELDS],
    "offsets": [f[1] for f in POINT_FIELDS],
    "itemsize": 28,
})
#: sensor_msgs/PointField datatype codes.
POINTFIELD_DATATYPE = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8}
