"""Builders and readers for the contract's messages, as rosbags (ROS 2 Jazzy) objects.

One message layer for live and offline: cores and the simulator build these objects, bags store
their CDR bytes, nodes publish the same bytes through rclpy (``Publisher.publish(bytes)``) and
decode what they receive with :func:`mls.bags.deserialize`. Arrays are numpy, filled whole.
Stamps are integer nanoseconds of the time base (UTC Unix time derived from GPS time).
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

import numpy as np

from mls import contract
from mls.bags import TYPESTORE

T = TYPESTORE.types
_Time = T["builtin_interfaces/msg/Time"]
_Header = T["std_msgs/msg/Header"]
_Vector3 = T["geometry_msgs/msg/Vector3"]
_Point = T["geometry_msgs/msg/Point"]
_Quat = T["geometry_msgs/msg/Quaternion"]
_Pose = T["geometry_msgs/msg/Pose"]
_PoseCov = T["geometry_msgs/msg/PoseWithCovariance"]
_Twist = T["geometry_msgs/msg/Twist"]
_TwistCov = T["geometry_msgs/msg/TwistWithCovariance"]

NAVSAT_STATUS_NO_FIX, NAVSAT_STATUS_FIX, NAVSAT_STATUS_SBAS, NAVSAT_STATUS_GBAS = -1, 0, 1, 2
COV_UNKNOWN, COV_APPROXIMATED, COV_DIAGONAL_KNOWN, COV_KNOWN = 0, 1, 2, 3
DIAG_OK, DIAG_WARN, DIAG_ERROR, DIAG_STALE = 0, 1, 2, 3


def time_msg(t_ns: int):
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return _Time(sec=sec, nanosec=nsec)


def header(t_ns: int, frame_id: str = ""):
    return _Header(stamp=time_msg(t_ns), frame_id=frame_id)


def stamp_ns(msg_or_header: Any) -> int:
    """Header stamp (or a builtin Time) -> integer nanoseconds."""
    h = getattr(msg_or_header, "header", msg_or_header)
    s = getattr(h, "stamp", h)
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _vec(v) -> Any:
    return _Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _cov(c, n: int) -> np.ndarray:
    if c is None:
        return np.zeros(n * n)
    a = np.asarray(c, float)
    if a.shape == (n,):
        a = np.diag(a)
    return a.reshape(n * n).astype(np.float64)


def laser_scan(t_ns: int, ranges: np.ndarray, intensities: np.ndarray | None = None, *,
               angle_min: float = -0.75 * np.pi, angle_increment: float = 2 * np.pi / 1440,
               time_increment: float = contract.HOKUYO_PERIOD_S / 1440, scan_time: float = contract.HOKUYO_PERIOD_S,
               range_min: float = contract.HOKUYO_RANGE_MIN_M, range_max: float = contract.HOKUYO_RANGE_MAX_M,
               frame_id: str = contract.Frame.LASER):
    r = np.ascontiguousarray(ranges, dtype=np.float32)
    i = np.zeros(0, np.float32) if intensities is None else np.ascontiguousarray(intensities, dtype=np.float32)
    return T["sensor_msgs/msg/LaserScan"](
        header=header(t_ns, frame_id), angle_min=float(angle_min),
        angle_max=float(angle_min + angle_increment * (len(r) - 1)), angle_increment=float(angle_increment),
        time_increment=float(time_increment), scan_time=float(scan_time), range_min=float(range_min),
        range_max=float(range_max), ranges=r, intensities=i)


def imu(t_ns: int, gyro, accel, *, frame_id: str = contract.Frame.BASE_LINK, orientation_xyzw=None,
        orientation_cov=None, gyro_cov=None, accel_cov=None):
    """sensor_msgs/Imu. Without an orientation, orientation_covariance[0] = -1 (REP-145)."""
    if orientation_xyzw is None:
        q = _Quat(x=0.0, y=0.0, z=0.0, w=1.0)
        ocov = np.zeros(9)
        ocov[0] = -1.0
    else:
        q = _Quat(x=float(orientation_xyzw[0]), y=float(orientation_xyzw[1]),
                  z=float(orientation_xyzw[2]), w=float(orientation_xyzw[3]))
        ocov = _cov(orientation_cov, 3)
    gcov = _cov(gyro_cov, 3)
    acov = _cov(accel_cov, 3)
    if gyro is None:
        gyro, gcov = (0.0, 0.0, 0.0), np.r_[-1.0, np.zeros(8)]
    if accel is None:
        accel, acov = (0.0, 0.0, 0.0), np.r_[-1.0, np.zeros(8)]
    return T["sensor_msgs/msg/Imu"](
        header=header(t_ns, frame_id), orientation=q, orientation_covariance=ocov,
        angular_velocity=_vec(gyro), angular_velocity_covariance=gcov,
        linear_acceleration=_vec(accel), linear_acceleration_covariance=acov)


def magnetic_field(t_ns: int, field_t, cov=None, *, frame_id: str = contract.Frame.BASE_LINK):
    return T["sensor_msgs/msg/MagneticField"](
        header=header(t_ns, frame_id), magnetic_field=_vec(field_t), magnetic_field_covariance=_cov(cov, 3))


def nav_sat_fix(t_ns: int, lat_deg: float, lon_deg: float, h_m: float, cov_enu=None, *,
                status: int = NAVSAT_STATUS_GBAS, service: int = 1, cov_type: int | None = None,
                frame_id: str = contract.Frame.GNSS):
    c = _cov(cov_enu, 3)
    if cov_type is None:
        off = c.reshape(3, 3) - np.diag(np.diag(c.reshape(3, 3)))
        cov_type = COV_UNKNOWN if cov_enu is None else (COV_KNOWN if np.any(off) else COV_DIAGONAL_KNOWN)
    st = T["sensor_msgs/msg/NavSatStatus"](status=int(status), service=int(service))
    return T["sensor_msgs/msg/NavSatFix"](
        header=header(t_ns, frame_id), status=st, latitude=float(lat_deg), longitude=float(lon_deg),
        altitude=float(h_m), position_covariance=c, position_covariance_type=int(cov_type))


def baseline(t_ns: int, vec_enu, cov_enu=None, *, frame_id: str = contract.Frame.GNSS_ENU):
    """/gnss/baseline: primary -> secondary antenna in ENU [m]; rows 0-2 of the 6x6 covariance."""
    cov6 = np.zeros((6, 6))
    cov6[:3, :3] = _cov(cov_enu, 3).reshape(3, 3)
    cov6[3, 3] = cov6[4, 4] = cov6[5, 5] = -1.0
    pose = _Pose(position=_Point(x=float(vec_enu[0]), y=float(vec_enu[1]), z=float(vec_enu[2])),
                 orientation=_Quat(x=0.0, y=0.0, z=0.0, w=1.0))
    return T["geometry_msgs/msg/PoseWithCovarianceStamped"](
        header=header(t_ns, frame_id), pose=_PoseCov(pose=pose, covariance=cov6.reshape(36)))


def time_reference(host_t_ns: int, time_ref_ns: int, source: str):
    return T["sensor_msgs/msg/TimeReference"](
        header=header(host_t_ns, ""), time_ref=time_msg(time_ref_ns), source=source)


def odometry(t_ns: int, position, orientation_xyzw, *, frame_id: str = contract.Frame.ODOM,
             child_frame_id: str = contract.Frame.BASE_LINK, pose_cov=None, linear_velocity=(0, 0, 0),
             angular_velocity=(0, 0, 0), twist_cov=None):
    q = orientation_xyzw
    pose = _Pose(position=_Point(x=float(position[0]), y=float(position[1]), z=float(position[2])),
                 orientation=_Quat(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
    twist = _Twist(linear=_vec(linear_velocity), angular=_vec(angular_velocity))
    return T["nav_msgs/msg/Odometry"](
        header=header(t_ns, frame_id), child_frame_id=child_frame_id,
        pose=_PoseCov(pose=pose, covariance=_cov(pose_cov, 6)),
        twist=_TwistCov(twist=twist, covariance=_cov(twist_cov, 6)))


def point_fields(dtype: np.dtype = contract.POINT_DTYPE) -> list:
    PF = T["sensor_msgs/msg/PointField"]
    out = []
    for name in dtype.names:
        sub, off = dtype.fields[name][:2]
        code = contract.POINTFIELD_DATATYPE[sub.kind + str(sub.itemsize)]
        out.append(PF(name=name, offset=int(off), datatype=code, count=1))
    return out


def point_cloud2(t_ns: int, points: np.ndarray, frame_id: str = contract.Frame.MAP):
    """An unordered PointCloud2 (height 1) from a structured array (default layout POINT_DTYPE)."""
    pts = np.ascontiguousarray(points)
    data = np.frombuffer(pts.tobytes(), dtype=np.uint8)
    return T["sensor_msgs/msg/PointCloud2"](
        header=header(t_ns, frame_id), height=1, width=int(len(pts)), fields=point_fields(pts.dtype),
        is_bigendian=False, point_step=int(pts.dtype.itemsize), row_step=int(pts.dtype.itemsize * len(pts)),
        data=data, is_dense=True)


_PF_CODES = {v: k for k, v in contract.POINTFIELD_DATATYPE.items()}


def cloud_to_array(msg: Any) -> np.ndarray:
    """PointCloud2 -> structured numpy array (fields by name, any layout)."""
    dtype = np.dtype({
        "names": [f.name for f in msg.fields],
        "formats": ["<" + _PF_CODES[f.datatype] for f in msg.fields],
        "offsets": [f.offset for f in msg.fields],
        "itemsize": msg.point_step,
    })
    buf = np.asarray(msg.data, dtype=np.uint8)
    return np.frombuffer(buf.tobytes(), dtype=dtype, count=msg.width * msg.height)


def uint8_multiarray(data: bytes):
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return T["std_msgs/msg/UInt8MultiArray"](layout=layout, data=np.frombuffer(bytes(data), dtype=np.uint8).copy())


def diagnostic_array(t_ns: int, statuses: Iterable[tuple[str, int, str, str, Mapping[str, Any]]]):
    """statuses: (name, level, message, hardware_id, {key: value})."""
    DS, KV = T["diagnostic_msgs/msg/DiagnosticStatus"], T["diagnostic_msgs/msg/KeyValue"]
    out = [DS(level=int(level), name=name, message=message, hardware_id=hw,
              values=[KV(key=str(k), value=str(v)) for k, v in values.items()])
           for name, level, message, hw, values in statuses]
    return T["diagnostic_msgs/msg/DiagnosticArray"](header=header(t_ns, ""), status=out)


def transform_stamped(t_ns: int, parent: str, child: str, translation, rotation_xyzw):
    TS, TF = T["geometry_msgs/msg/TransformStamped"], T["geometry_msgs/msg/Transform"]
    q = rotation_xyzw
    return TS(header=header(t_ns, parent), child_frame_id=child,
              transform=TF(translation=_vec(translation),
                           rotation=_Quat(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))))


def tf_message(transforms: list):
    return T["tf2_msgs/msg/TFMessage"](transforms=transforms)
