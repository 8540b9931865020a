"""The georeferencing equation of the contract, vectorized over whole scans or many scans at once.

    x_e = X_e,b(t) + R_n^e(B, L) · R_b^n(t) · (Δ + R_s^b · x_s)

evaluated in ``map`` (local ENU at the map origin) as

    x_map = p_map(t) + R_b^map(t) · (Δ + R_s^b · x_s),

which is the same point: R_b^map = R_map←n(B, L)·R_b^n carries the meridian convergence and the
curvature between the origin and the current position, and ECEF = origin + R_map^e · x_map.

- x_s = d·(cos a, sin a, 0) in the ``laser`` frame [m], a = angle_min + i·angle_increment [rad].
- Each return i has its own time t = stamp + i·time_increment and its own pose: position
  interpolated linearly, attitude by slerp of R_b^map (exact slerp, per trajectory interval).
- Δ [m] and R_s^b come from :class:`mls_georef.calibration.Calibration`.
- NaN (no return) and ±inf (REP-117) ranges are dropped before the equation (see filters).

Units: metres, radians, integer nanoseconds of the time base (UTC Unix time from GPS time).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from mls.earth import MapOrigin
from mls.errors import MlsError
from mls.trajectory import Trajectory

from mls_georef.calibration import Calibration

#: Points per chunk in the vectorized kernels (keeps the temporaries in cache).
CHUNK = 32768


class GeorefError(MlsError):
    """Scans cannot be georeferenced (no pose covering them, inconsistent scan fields)."""


# --------------------------------------------------------------------------------------------
# Scans and returns
# --------------------------------------------------------------------------------------------
@dataclass
class ScanBatch:
    """S scans of K steps each, as stacked arrays.

    stamp_ns (S,) int64: time of step 0 of each scan; ranges (S, K) [m] (NaN/inf = no return);
    intensities (S, K) or None; angle_min, angle_increment [rad], time_increment [s]: (S,).
    """

    stamp_ns: np.ndarray
    ranges: np.ndarray
    intensities: np.ndarray | None = None
    angle_min: np.ndarray | float = -0.75 * np.pi
    angle_increment: np.ndarray | float = 2 * np.pi / 1440
    time_increment: np.ndarray | float = 0.025 / 1440

    def __post_init__(self) -> None:
        self.stamp_ns = np.atleast_1d(np.asarray(self.stamp_ns, dtype=np.int64))
        self.ranges = np.atleast_2d(np.asarray(self.ranges, dtype=np.float32))
        s, k = self.ranges.shape
        if len(self.stamp_ns) != s:
            raise GeorefError(f"scan batch: {len(self.stamp_ns)} stamps for {s} rows of ranges")
        if self.intensities is not None:
            self.intensities = np.atleast_2d(np.asarray(self.intensities, dtype=np.float32))
            if self.intensities.shape != (s, k):
                raise GeorefError(f"scan batch: intensities {self.intensities.shape} do not match ranges {(s, k)}")
        for name in ("angle_min", "angle_increment", "time_increment"):
            v = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (s,)).copy()
            if not np.all(np.isfinite(v)):
                raise GeorefError(f"scan batch: {name} is not finite")
            setattr(self, name, v)

    @property
    def n_scans(self) -> int:
        return self.ranges.shape[0]

    @property
    def n_steps(self) -> int:
        return self.ranges.shape[1]

    def end_ns(self) -> np.ndarray:
        """(S,) time of the last step of each scan [ns]."""
        return self.stamp_ns + np.round((self.n_steps - 1) * self.time_increment * 1e9).astype(np.int64)

    @classmethod
    def from_messages(cls, msgs: Sequence[Any]) -> "ScanBatch":
        """Stack LaserScan messages (rosbags objects) that have the same number of steps."""
        from mls.messages import stamp_ns

        if not msgs:
            raise GeorefError("scan batch: no scans")
        k = len(msgs[0].ranges)
        if any(len(m.ranges) != k for m in msgs):
            raise GeorefError("scan batch: scans differ in their number of steps; group them first")
        ranges = np.stack([np.asarray(m.ranges, np.float32) for m in msgs])
        have_i = all(len(m.intensities) == k for m in msgs)
        inten = np.stack([np.asarray(m.intensities, np.float32) for m in msgs]) if have_i and k else None
        return cls(np.array([stamp_ns(m) for m in msgs], np.int64), ranges, inten,
                   np.array([m.angle_min for m in msgs]), np.array([m.angle_increment for m in msgs]),
                   np.array([m.time_increment for m in msgs]))


@dataclass
class Returns:
    """The kept returns of a :class:`ScanBatch`, flattened (N points).

    scan (N,) index of the scan in its batch; step (N,) step index i; t_ns (N,) time of the return;
    range_m (N,) [m]; angle_rad (N,) laser angle a [rad]; intensity (N,) (NaN when the scan has none).
    """

    scan: np.ndarray
    step: np.ndarray
    t_ns: np.ndarray
    range_m: np.ndarray
    angle_rad: np.ndarray
    intensity: np.ndarray
    stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (S,) of the batch
    cos_a: np.ndarray | None = None    # cos/sin of angle_rad (filled from per-step tables)
    sin_a: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.cos_a is None:
            self.cos_a = np.cos(self.angle_rad)
            self.sin_a = np.sin(self.angle_rad)

    def __len__(self) -> int:
        return len(self.t_ns)

    def xyz_laser(self) -> np.ndarray:
        """x_s = d·(cos a, sin a, 0) [m], (N, 3)."""
        out = np.zeros((len(self), 3))
        out[:, 0] = self.range_m * self.cos_a
        out[:, 1] = self.range_m * self.sin_a
        return out

    def subset(self, mask: np.ndarray) -> "Returns":
        return Returns(self.scan[mask], self.step[mask], self.t_ns[mask], self.range_m[mask],
                       self.angle_rad[mask], self.intensity[mask], self.stamp_ns, self.cos_a[mask],
                       self.sin_a[mask])


def returns_from_batch(batch: ScanBatch, keep: np.ndarray | None = None) -> Returns:
    """Flatten the returns of ``batch`` where ``keep`` (S, K) is True (default: finite ranges > 0).

    t = stamp + round(i · time_increment · 1e9) ns, a = angle_min + i · angle_increment."""
    r = batch.ranges
    k_steps = batch.n_steps
    if keep is None:
        with np.errstate(invalid="ignore"):
            keep = np.isfinite(r) & (r > 0)
    flat = np.flatnonzero(keep)
    s_idx, i_idx = np.divmod(flat, k_steps)
    d = r.ravel()[flat].astype(np.float64)
    steps = np.arange(k_steps)
    same_angles = bool(np.all(batch.angle_min == batch.angle_min[0])
                       and np.all(batch.angle_increment == batch.angle_increment[0]))
    if same_angles:
        ang_tab = batch.angle_min[0] + steps * batch.angle_increment[0]
        ang = ang_tab[i_idx]
        ca, sa = np.cos(ang_tab)[i_idx], np.sin(ang_tab)[i_idx]
    else:
        ang = batch.angle_min[s_idx] + i_idx * batch.angle_increment[s_idx]
        ca, sa = np.cos(ang), np.sin(ang)
    if np.all(batch.time_increment == batch.time_increment[0]):
        off = np.round(steps * (batch.time_increment[0] * 1e9)).astype(np.int64)
        t = batch.stamp_ns[s_idx] + off[i_idx]
    else:
        t = batch.stamp_ns[s_idx] + np.round(i_idx * (batch.time_increment[s_idx] * 1e9)).astype(np.int64)
    inten = (batch.intensities.ravel()[flat] if batch.intensities is not None
             else np.full(len(d), np.nan, np.float32))
    return Returns(s_idx.astype(np.int32), i_idx.astype(np.int32), t, d, ang, inten, batch.stamp_ns, ca, sa)


# --------------------------------------------------------------------------------------------
# Poses
# --------------------------------------------------------------------------------------------
class PoseTable:
    """Poses of base_link in ``map`` for fast per-return interpolation.

    t_ns (M,) int64 strictly increasing; pos_map (M, 3) [m]; quat_bmap (M, 4) xyzw of R_b^map;
    cov_pos (M, 3, 3) [m²] in map axes; cov_att (M, 3, 3) [rad²] of δθ in map axes with
    R_true = Exp(δθ)·R_est (either may be None). Interpolation: position linear, attitude by exact
    slerp (q0 sin((1−u)Ω)/sin Ω + q1 sin(uΩ)/sin Ω per interval), covariances linear.
    """

    def __init__(self, t_ns, pos_map, quat_bmap, cov_pos=None, cov_att=None, label: str = "") -> None:
        self.t_ns = np.asarray(t_ns, np.int64)
        self.pos = np.ascontiguousarray(pos_map, dtype=float)
        q = np.array(quat_bmap, dtype=float)
        m = len(self.t_ns)
        if m == 0:
            raise GeorefError("pose table is empty")
        if self.pos.shape != (m, 3) or q.shape != (m, 4):
            raise GeorefError(f"pose table: arrays disagree in length ({m} stamps)")
        if m > 1 and np.any(np.diff(self.t_ns) <= 0):
            raise GeorefError("pose table: stamps are not strictly increasing")
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        # same hemisphere as the previous sample, so slerp takes the short way
        if m > 1:
            # c_i = prod_{j<=i} sign(q_j·q_j-1) makes every consecutive dot product non-negative
            sgn = np.where(np.einsum("ij,ij->i", q[1:], q[:-1]) < 0, -1.0, 1.0)
            q[1:] *= np.cumprod(sgn)[:, None]
        self.quat = q
        # structure-of-arrays copies for the per-point kernel (start and end of each interval)
        self._q0 = [np.ascontiguousarray(q[:-1, j]) if m > 1 else q[:, j].copy() for j in range(4)]
        self._q1 = [np.ascontiguousarray(q[1:, j]) if m > 1 else q[:, j].copy() for j in range(4)]
        self._p0 = [np.ascontiguousarray(self.pos[:-1, j]) if m > 1 else self.pos[:, j].copy() for j in range(3)]
        self._dp = [np.ascontiguousarray(np.diff(self.pos[:, j])) if m > 1 else np.zeros(1) for j in range(3)]
        self.cov_pos = None if cov_pos is None else np.asarray(cov_pos, float)
        self.cov_att = None if cov_att is None else np.asarray(cov_att, float)
        self.label = label
        if m > 1:
            # Ω = angle between consecutive unit quaternions, precise also for tiny rotations
            self._omega = 2.0 * np.arctan2(np.linalg.norm(q[1:] - q[:-1], axis=1),
                                           np.linalg.norm(q[1:] + q[:-1], axis=1))
            small = self._omega < 1e-9
            self._inv_sin = np.where(small, 0.0, 1.0 / np.where(small, 1.0, np.sin(self._omega)))
            self._small = small
            self._dt = np.diff(self.t_ns).astype(float)
            steps = np.diff(self.t_ns)
            self._uniform = bool(np.all(steps == steps[0]))
        else:
            self._uniform = False

    def __len__(self) -> int:
        return len(self.t_ns)

    @classmethod
    def from_trajectory(cls, traj: Trajectory) -> "PoseTable":
        """Poses from a :class:`mls.trajectory.Trajectory` (R_b^map and covariances into map axes)."""
        r_mn = traj.r_n_to_map()
        q = traj.att_bmap().as_quat()
        cov_att = None
        if traj.cov_att is not None:
            cov_att = r_mn @ traj.cov_att @ np.swapaxes(r_mn, 1, 2)
        return cls(traj.t_ns, traj.pos_map, q, traj.cov_pos, cov_att, traj.label)

    @property
    def start_ns(self) -> int:
        return int(self.t_ns[0])

    @property
    def end_ns(self) -> int:
        return int(self.t_ns[-1])

    def covers(self, t_ns) -> np.ndarray:
        t = np.asarray(t_ns, np.int64)
        return (t >= self.t_ns[0]) & (t <= self.t_ns[-1])

    def locate(self, t_ns) -> tuple[np.ndarray, np.ndarray]:
        """Interval index k (t_k <= t <= t_k+1) and fraction u in [0, 1] of each stamp (covered)."""
        t = np.asarray(t_ns, np.int64)
        m = len(self.t_ns)
        if m == 1:
            return np.zeros(t.shape, np.intp), np.zeros(t.shape)
        if self._uniform:
            k = (t - self.t_ns[0]) // (self.t_ns[1] - self.t_ns[0])
        else:
            k = np.searchsorted(self.t_ns, t, side="right") - 1
        k = np.clip(k, 0, m - 2)
        u = (t - self.t_ns[k]).astype(float) / self._dt[k]
        return k, u

    def check_covered(self, t_ns) -> None:
        t = np.asarray(t_ns, np.int64)
        if t.size and (t.min() < self.t_ns[0] or t.max() > self.t_ns[-1]):
            raise GeorefError(f"returns at {t.min() / 1e9:.6f}..{t.max() / 1e9:.6f} s are outside the poses "
                              f"{self.t_ns[0] / 1e9:.6f}..{self.t_ns[-1] / 1e9:.6f} s")

    def _weights(self, k, u):
        if len(self.t_ns) == 1:
            return np.ones_like(u), np.zeros_like(u)
        om = self._omega[k]
        inv = self._inv_sin[k]
        w0 = np.sin((1.0 - u) * om) * inv
        w1 = np.sin(u * om) * inv
        small = self._small[k]
        if small.any():
            w0 = np.where(small, 1.0 - u, w0)
            w1 = np.where(small, u, w1)
        return w0, w1

    def quaternions(self, k, u) -> np.ndarray:
        """(N, 4) xyzw of R_b^map at (k, u)."""
        if len(self.t_ns) == 1:
            return np.repeat(self.quat[:1], len(k), 0)
        w0, w1 = self._weights(k, u)
        return w0[:, None] * self.quat[k] + w1[:, None] * self.quat[k + 1]

    def positions(self, k, u) -> np.ndarray:
        if len(self.t_ns) == 1:
            return np.repeat(self.pos[:1], len(k), 0)
        p0 = self.pos[k]
        return p0 + u[:, None] * (self.pos[k + 1] - p0)

    def _lin(self, a, k, u):
        if len(self.t_ns) == 1:
            return np.repeat(a[:1], len(k), 0)
        a0 = a[k]
        return a0 + u[:, None, None] * (a[k + 1] - a0)

    def covariances(self, k, u) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(cov_pos, cov_att) at (k, u), linearly interpolated, map axes."""
        cp = None if self.cov_pos is None else self._lin(self.cov_pos, k, u)
        ca = None if self.cov_att is None else self._lin(self.cov_att, k, u)
        return cp, ca

    def interpolate(self, t_ns) -> tuple[np.ndarray, Rotation]:
        """(pos_map (N, 3), R_b^map) at stamps (covered), like :meth:`Trajectory.interpolate`."""
        self.check_covered(t_ns)
        k, u = self.locate(t_ns)
        return self.positions(k, u), Rotation.from_quat(self.quaternions(k, u))


def as_pose_table(poses: PoseTable | Trajectory) -> PoseTable:
    if isinstance(poses, PoseTable):
        return poses
    if isinstance(poses, Trajectory):
        cached = getattr(poses, "_mls_pose_table", None)
        if cached is None:
            cached = PoseTable.from_trajectory(poses)
            try:
                object.__setattr__(poses, "_mls_pose_table", cached)
            except Exception:  # pragma: no cover
                pass
        return cached
    raise GeorefError(f"poses must be a PoseTable or a Trajectory, got {type(poses).__name__}")


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (N, 3) by unit quaternions q (N, 4) xyzw: R(q)·v."""
    qv = q[:, :3]
    w = q[:, 3:4]
    t = 2.0 * np.cross(qv, v)
    return v + w * t + np.cross(qv, t)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw -> (N, 3, 3)."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((len(q), 3, 3))
    out[:, 0, 0] = 1 - 2 * (y * y + z * z)
    out[:, 0, 1] = 2 * (x * y - z * w)
    out[:, 0, 2] = 2 * (x * z + y * w)
    out[:, 1, 0] = 2 * (x * y + z * w)
    out[:, 1, 1] = 1 - 2 * (x * x + z * z)
    out[:, 1, 2] = 2 * (y * z - x * w)
    out[:, 2, 0] = 2 * (x * z - y * w)
    out[:, 2, 1] = 2 * (y * z + x * w)
    out[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return out


# --------------------------------------------------------------------------------------------
# The equation
# --------------------------------------------------------------------------------------------
def laser_to_body(range_m: np.ndarray, angle_rad: np.ndarray, calibration: Calibration) -> np.ndarray:
    """l = Δ + R_s^b·x_s [m] in base_link, (N, 3), with x_s = d·(cos a, sin a, 0)."""
    R = calibration.R_sb
    c = range_m * np.cos(angle_rad)
    s = range_m * np.sin(angle_rad)
    return calibration.lever_arm_m + c[:, None] * R[:, 0] + s[:, None] * R[:, 1]


def georeference_body(t_ns: np.ndarray, l_body: np.ndarray, poses: PoseTable | Trajectory,
                      return_lever: bool = False):
    """x_map = p_map(t) + R_b^map(t)·l for body-frame vectors l (N, 3) at stamps t_ns (N,).

    With ``return_lever`` also returns R_b^map(t)·l (N, 3) (for the uncertainty)."""
    pt = as_pose_table(poses)
    t_ns = np.asarray(t_ns, np.int64)
    pt.check_covered(t_ns)
    n = len(t_ns)
    out = np.empty((n, 3))
    lev = np.empty((n, 3)) if return_lever else None
    for a in range(0, n, CHUNK):
        b = min(a + CHUNK, n)
        lb = np.asarray(l_body[a:b], float)
        _kernel(pt, t_ns[a:b], lb[:, 0], lb[:, 1], lb[:, 2], out[a:b], None if lev is None else lev[a:b])
    return (out, lev) if return_lever else out


def _kernel(pt: PoseTable, t_ns: np.ndarray, lx: np.ndarray, ly: np.ndarray, lz: np.ndarray,
            out: np.ndarray, lev: np.ndarray | None) -> None:
    """out = p(t) + R(t)·l for one chunk, structure-of-arrays (the hot loop)."""
    k, u = pt.locate(t_ns)
    if len(pt) > 1:
        w0, w1 = pt._weights(k, u)
        qx = w0 * pt._q0[0][k] + w1 * pt._q1[0][k]
        qy = w0 * pt._q0[1][k] + w1 * pt._q1[1][k]
        qz = w0 * pt._q0[2][k] + w1 * pt._q1[2][k]
        qw = w0 * pt._q0[3][k] + w1 * pt._q1[3][k]
        px = pt._p0[0][k] + u * pt._dp[0][k]
        py = pt._p0[1][k] + u * pt._dp[1][k]
        pz = pt._p0[2][k] + u * pt._dp[2][k]
    else:
        qx, qy, qz, qw = (float(pt.quat[0, j]) for j in range(4))
        px, py, pz = (float(pt.pos[0, j]) for j in range(3))
    # v' = v + w·t + q×t with t = 2 q×v
    tx = 2.0 * (qy * lz - qz * ly)
    ty = 2.0 * (qz * lx - qx * lz)
    tz = 2.0 * (qx * ly - qy * lx)
    yx = lx + qw * tx + (qy * tz - qz * ty)
    yy = ly + qw * ty + (qz * tx - qx * tz)
    yz = lz + qw * tz + (qx * ty - qy * tx)
    out[:, 0] = px + yx
    out[:, 1] = py + yy
    out[:, 2] = pz + yz
    if lev is not None:
        lev[:, 0], lev[:, 1], lev[:, 2] = yx, yy, yz


def georeference_returns(returns: Returns, poses: PoseTable | Trajectory, calibration: Calibration,
                         return_lever: bool = False):
    """Points in ``map`` [m] (N, 3) float64 of the returns (each at its own time and pose).

    With ``return_lever`` also R_b^map(t)·(Δ + R_s^b·x_s) (N, 3) (for the uncertainty)."""
    pt = as_pose_table(poses)
    n = len(returns)
    out = np.empty((n, 3))
    lev = np.empty((n, 3)) if return_lever else None
    pt.check_covered(returns.t_ns)
    R = calibration.R_sb
    dx, dy, dz = (float(v) for v in calibration.lever_arm_m)
    for a in range(0, n, CHUNK):
        b = min(a + CHUNK, n)
        d = returns.range_m[a:b]
        dc = d * returns.cos_a[a:b]
        ds = d * returns.sin_a[a:b]
        lx = dx + R[0, 0] * dc + R[0, 1] * ds
        ly = dy + R[1, 0] * dc + R[1, 1] * ds
        lz = dz + R[2, 0] * dc + R[2, 1] * ds
        _kernel(pt, returns.t_ns[a:b], lx, ly, lz, out[a:b], None if lev is None else lev[a:b])
    return (out, lev) if return_lever else out


def georeference_batch(batch: ScanBatch, poses: PoseTable | Trajectory, calibration: Calibration,
                       keep: np.ndarray | None = None) -> tuple[np.ndarray, Returns]:
    """Points in ``map`` (N, 3) and their :class:`Returns` for a scan batch (finite ranges by default)."""
    ret = returns_from_batch(batch, keep)
    return georeference_returns(ret, poses, calibration), ret


def laser_points(returns: Returns) -> np.ndarray:
    """The returns in the ``laser`` frame [m] (N, 3)."""
    return returns.xyz_laser()


# --------------------------------------------------------------------------------------------
# Output frames
# --------------------------------------------------------------------------------------------
def map_to_ecef(xyz_map: np.ndarray, origin: MapOrigin) -> np.ndarray:
    """map ENU [m] -> ECEF [m], float64."""
    return origin.map_to_ecef(xyz_map)


def utm_epsg(origin: MapOrigin) -> int:
    """EPSG code of the WGS84 UTM zone of the map origin (326zz north, 327zz south)."""
    zone = int(np.floor((origin.lon_deg + 180.0) / 6.0)) % 60 + 1
    # Norway / Svalbard exceptions
    lat, lon = origin.lat_deg, origin.lon_deg
    if 56.0 <= lat < 64.0 and 3.0 <= lon < 12.0:
        zone = 32
    if 72.0 <= lat < 84.0 and lon >= 0.0:
        zone = 31 if lon < 9 else 33 if lon < 21 else 35 if lon < 33 else 37 if lon < 42 else zone
    return (32600 if lat >= 0 else 32700) + zone


def map_to_utm(xyz_map: np.ndarray, origin: MapOrigin, epsg: int | None = None) -> tuple[np.ndarray, int]:
    """map ENU [m] -> UTM easting, northing [m] and ellipsoidal height [m] (pyproj), and the EPSG code."""
    import pyproj

    epsg = utm_epsg(origin) if epsg is None else int(epsg)
    lat, lon, h = origin.map_to_geodetic(xyz_map)
    tr = pyproj.Transformer.from_crs("EPSG:4979", pyproj.CRS.from_epsg(epsg).to_3d(), always_xy=True)
    e, n, hh = tr.transform(lon, lat, h)
    return np.stack([e, n, hh], axis=-1), epsg


# --------------------------------------------------------------------------------------------
# Clouds
# --------------------------------------------------------------------------------------------
@dataclass
class Cloud:
    """A georeferenced point cloud in ``map``.

    xyz (N, 3) float64 [m] in map; t_ns (N,) int64 time of each return; intensity (N,) float32;
    scan_angle_deg (N,) laser angle a [deg]; range_m (N,) [m]; step (N,) step index; scan_stamp_ns
    (N,) stamp of the return's scan; sigma (N,) float32 3-D RMS radius [m] (NaN when unknown).
    """

    xyz: np.ndarray
    t_ns: np.ndarray
    intensity: np.ndarray
    scan_angle_deg: np.ndarray
    range_m: np.ndarray
    step: np.ndarray
    scan_stamp_ns: np.ndarray
    sigma: np.ndarray
    origin: MapOrigin
    datum: str = "WGS84"
    trajectory: Trajectory | None = None
    counts: dict = field(default_factory=dict)
    damage: str | None = None
    extra: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t_ns)

    @classmethod
    def empty(cls, origin: MapOrigin, datum: str = "WGS84") -> "Cloud":
        return cls(np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32),
                   np.zeros(0, np.float32), np.zeros(0, np.int32), np.zeros(0, np.int64),
                   np.zeros(0, np.float32), origin, datum)

    @classmethod
    def from_returns(cls, xyz: np.ndarray, ret: Returns, sigma: np.ndarray | None, origin: MapOrigin,
                     datum: str = "WGS84") -> "Cloud":
        sig = np.full(len(ret), np.nan, np.float32) if sigma is None else np.asarray(sigma, np.float32)
        return cls(np.asarray(xyz, float), ret.t_ns, ret.intensity.astype(np.float32),
                   np.degrees(ret.angle_rad).astype(np.float32), ret.range_m.astype(np.float32),
                   ret.step.astype(np.int32), ret.stamp_ns[ret.scan], sig, origin, datum)

    @classmethod
    def concatenate(cls, parts: Iterable["Cloud"], origin: MapOrigin, datum: str = "WGS84") -> "Cloud":
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty(origin, datum)
        cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
        return cls(cat("xyz"), cat("t_ns"), cat("intensity"), cat("scan_angle_deg"), cat("range_m"), cat("step"),
                   cat("scan_stamp_ns"), cat("sigma"), origin, datum)

    def subset(self, mask: np.ndarray) -> "Cloud":
        """The points where ``mask`` (bool or index array) selects; per-point extras follow."""
        n = len(self)
        extra = {k: (v[mask] if isinstance(v, np.ndarray) and len(v) == n else v) for k, v in self.extra.items()}
        return Cloud(self.xyz[mask], self.t_ns[mask], self.intensity[mask], self.scan_angle_deg[mask],
                     self.range_m[mask], self.step[mask], self.scan_stamp_ns[mask], self.sigma[mask],
                     self.origin, self.datum, self.trajectory, dict(self.counts), self.damage, extra)

    def ecef(self) -> np.ndarray:
        return map_to_ecef(self.xyz, self.origin)

    def utm(self, epsg: int | None = None) -> tuple[np.ndarray, int]:
        return map_to_utm(self.xyz, self.origin, epsg)
