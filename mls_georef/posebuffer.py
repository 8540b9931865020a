"""Bounded pose buffer and scan queue for the live georef node (pure core, no rclpy).

- :class:`PoseBuffer` keeps the latest ``span_s`` of poses (data time, from ``/odometry``: base_link
  in map, orientation R_b^map, pose covariance (x, y, z, rotX, rotY, rotZ) in map axes) in
  preallocated arrays and hands out a :class:`mls_georef.georef.PoseTable` of just the samples
  that bracket a scan's 18.75 ms.
- :class:`ScanQueue` holds scans until the poses covering their last step have arrived; a scan
  whose poses have not come when the data time (the newest scan or pose stamp) has moved
  ``timeout_s`` past its last step is dropped and counted. Timeouts work in data time (stamps),
  never wall-clock time, as the contract says.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mls.messages import stamp_ns

from mls_georef.georef import GeorefError, PoseTable


class PoseBuffer:
    """Poses in stamp order over the last ``span_s`` seconds of data time."""

    def __init__(self, span_s: float = 10.0, rate_hz: float = 100.0) -> None:
        self.span_ns = int(span_s * 1e9)
        cap = max(int(span_s * rate_hz * 2) + 16, 64)
        self._t = np.zeros(cap, np.int64)
        self._p = np.zeros((cap, 3))
        self._q = np.zeros((cap, 4))
        self._cp = np.zeros((cap, 3, 3))
        self._ca = np.zeros((cap, 3, 3))
        self._n0 = 0          # first valid index
        self._n1 = 0          # one past the last valid index
        self._has_cov = False
        self.out_of_order = 0  # samples older than the newest one (dropped)

    def __len__(self) -> int:
        return self._n1 - self._n0

    @property
    def newest_ns(self) -> int | None:
        return int(self._t[self._n1 - 1]) if len(self) else None

    @property
    def oldest_ns(self) -> int | None:
        return int(self._t[self._n0]) if len(self) else None

    def clear(self) -> None:
        self._n0 = self._n1 = 0

    def add(self, t_ns: int, pos_map, quat_bmap_xyzw, pose_cov6=None) -> bool:
        """Append one pose; returns False (and counts it) when it is not newer than the newest."""
        t_ns = int(t_ns)
        if len(self) and t_ns <= self._t[self._n1 - 1]:
            if t_ns == self._t[self._n1 - 1]:
                self._n1 -= 1            # the same stamp again: the newer message replaces it
            else:
                self.out_of_order += 1
                return False
        if self._n1 == len(self._t):     # full: move the live part to the front
            n = len(self)
            for a in (self._t, self._p, self._q, self._cp, self._ca):
                a[:n] = a[self._n0:self._n1]
            self._n0, self._n1 = 0, n
        i = self._n1
        self._t[i] = t_ns
        self._p[i] = pos_map
        self._q[i] = quat_bmap_xyzw
        if pose_cov6 is not None:
            c = np.asarray(pose_cov6, float).reshape(6, 6)
            self._cp[i] = c[:3, :3]
            self._ca[i] = c[3:, 3:]
            self._has_cov = self._has_cov or bool(np.any(c))
        else:
            self._cp[i] = 0.0
            self._ca[i] = 0.0
        self._n1 += 1
        cut = t_ns - self.span_ns
        if self._t[self._n0] < cut:
            self._n0 += int(np.searchsorted(self._t[self._n0:self._n1], cut, side="left"))
            self._n0 = min(self._n0, self._n1 - 1)
        return True

    def add_odometry(self, msg: Any) -> bool:
        """Append a nav_msgs/Odometry (rosbags object or the rclpy message: same field names)."""
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        return self.add(stamp_ns(msg), (p.x, p.y, p.z), (o.x, o.y, o.z, o.w), np.asarray(msg.pose.covariance, float))

    def covers(self, t0_ns: int, t1_ns: int) -> bool:
        return len(self) > 0 and self._t[self._n0] <= t0_ns and self._t[self._n1 - 1] >= t1_ns

    def table(self, t0_ns: int, t1_ns: int) -> PoseTable:
        """A PoseTable of the samples bracketing [t0, t1]; :class:`GeorefError` when not covered."""
        if not self.covers(t0_ns, t1_ns):
            span = (f"{self.oldest_ns / 1e9:.6f}..{self.newest_ns / 1e9:.6f} s" if len(self) else "nothing")
            raise GeorefError(f"poses for {t0_ns / 1e9:.6f}..{t1_ns / 1e9:.6f} s are not buffered (buffer holds {span})")
        t = self._t[self._n0:self._n1]
        a = max(int(np.searchsorted(t, t0_ns, side="right")) - 1, 0)
        b = min(int(np.searchsorted(t, t1_ns, side="left")) + 1, len(t))
        s = slice(self._n0 + a, self._n0 + b)
        cov = self._has_cov
        return PoseTable(self._t[s], self._p[s], self._q[s], self._cp[s] if cov else None,
                         self._ca[s] if cov else None)


@dataclass
class ScanQueue:
    """Scans waiting for their poses (see the module docstring)."""

    timeout_s: float = 0.5
    max_pending: int = 400
    _q: deque = field(default_factory=deque)
    dropped_timeout: int = 0
    dropped_overflow: int = 0
    dropped_too_old: int = 0
    dropped_implausible: int = 0
    implausible_ahead_s: float = 10.0

    def push(self, scan: Any) -> None:
        """Queue a LaserScan (its step times: stamp + i·time_increment)."""
        t0 = stamp_ns(scan)
        t1 = t0 + int(round((len(scan.ranges) - 1) * float(scan.time_increment) * 1e9))
        self._q.append((t0, t1, scan))
        while len(self._q) > self.max_pending:
            self._q.popleft()
            self.dropped_overflow += 1

    def __len__(self) -> int:
        return len(self._q)

    def pop_ready(self, poses: PoseBuffer) -> tuple[list, list]:
        """(scans whose poses are in the buffer, scans dropped now), both in arrival order.

        A scan is dropped when its first step is older than the oldest buffered pose (the poses
        will never cover it) or when the data time has passed its last step by more than the
        timeout without the poses arriving."""
        ready, dropped = [], []
        newest_pose = poses.newest_ns
        # Data time: the newest pose or scan stamp. A scan stamped far ahead of every pose (a driver's
        # host-clock fallback, months off the GPS time base) must not move it: it is dropped instead.
        ahead = None if newest_pose is None else newest_pose + int(self.implausible_ahead_s * 1e9)
        stamps = [t1 for _, t1, _ in self._q if ahead is None or t1 <= ahead]
        candidates = [x for x in (newest_pose, max(stamps, default=None)) if x is not None]
        data_now = max(candidates) if candidates else None
        keep = deque()
        while self._q:
            t0, t1, scan = self._q.popleft()
            if poses.covers(t0, t1):
                ready.append(scan)
            elif ahead is not None and t0 > ahead:
                dropped.append(scan)     # far ahead of every pose: no pose will ever cover it
                self.dropped_implausible += 1
            elif len(poses) and poses.oldest_ns is not None and t0 < poses.oldest_ns and \
                    poses.newest_ns is not None and poses.newest_ns >= t1:
                dropped.append(scan)
                self.dropped_too_old += 1
            elif data_now is not None and data_now - t1 > self.timeout_s * 1e9:
                dropped.append(scan)
                self.dropped_timeout += 1
            else:
                keep.append((t0, t1, scan))
        self._q = keep
        return ready, dropped
