"""A trajectory of base_link: the type that fusion produces, georef consumes and the simulator's
truth fills.

Conventions (docs/interfaces.md):
- ``t_ns``: stamps of the time base, int64 nanoseconds (UTC Unix time derived from GPS time).
- ``pos_map``: base_link origin in ``map`` (local ENU at ``origin``), metres, float64.
- ``att_bn``: attitude R_b^n (local level ENU at the current position), a scipy Rotation.
  R_b^map = R_map←n(B, L) · R_b^n (:meth:`att_bmap`).
- ``cov_pos``: (N, 3, 3) position covariance in ENU axes [m²] (or None).
- ``cov_att``: (N, 3, 3) covariance [rad²] of the attitude error δθ defined by
  R_b^n,true = Exp(δθ) · R_b^n,est (a rotation vector in the n-frame), or None.
- ``vel_map``: (N, 3) velocity in map axes [m/s] (or None).
Interpolation: position linear, attitude by slerp of R_b^map (the contract's rule).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from mls.earth import MapOrigin
from mls.errors import MlsError

CSV_COLUMNS = ("t_utc_s", "lat_deg", "lon_deg", "h_m", "x_m", "y_m", "z_m", "roll_deg", "pitch_deg",
               "yaw_deg", "sigma_x_m", "sigma_y_m", "sigma_z_m", "sigma_roll_deg", "sigma_pitch_deg",
               "sigma_yaw_deg")


class TrajectoryError(MlsError):
    """A trajectory is empty, unsorted, or does not cover a requested time."""


@dataclass
class Trajectory:
    t_ns: np.ndarray
    origin: MapOrigin
    pos_map: np.ndarray
    att_bn: Rotation
    cov_pos: np.ndarray | None = None
    cov_att: np.ndarray | None = None
    vel_map: np.ndarray | None = None
    label: str = ""
    _slerp: Slerp | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.t_ns = np.asarray(self.t_ns, dtype=np.int64)
        self.pos_map = np.asarray(self.pos_map, dtype=float)
        n = len(self.t_ns)
        if n == 0:
            raise TrajectoryError("trajectory is empty")
        if self.pos_map.shape != (n, 3) or len(self.att_bn) != n:
            raise TrajectoryError(f"trajectory arrays disagree in length ({n} stamps)")
        if n > 1 and np.any(np.diff(self.t_ns) <= 0):
            raise TrajectoryError("trajectory stamps are not strictly increasing")

    def __len__(self) -> int:
        return len(self.t_ns)

    @property
    def start_ns(self) -> int:
        return int(self.t_ns[0])

    @property
    def end_ns(self) -> int:
        return int(self.t_ns[-1])

    def geodetic(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.origin.map_to_geodetic(self.pos_map)

    def r_n_to_map(self) -> np.ndarray:
        lat, lon, _ = self.geodetic()
        return self.origin.r_n_to_map(lat, lon)

    def att_bmap(self) -> Rotation:
        """R_b^map = R_map←n(B, L) · R_b^n."""
        return Rotation.from_matrix(self.r_n_to_map()) * self.att_bn

    def rpy_deg(self) -> np.ndarray:
        """(roll, pitch, yaw) [deg] of R_b^n = Rz(yaw) Ry(pitch) Rx(roll)."""
        return np.degrees(self.att_bn.as_euler("xyz"))

    def covers(self, t_ns) -> np.ndarray:
        t = np.asarray(t_ns, dtype=np.int64)
        return (t >= self.t_ns[0]) & (t <= self.t_ns[-1])

    def interpolate(self, t_ns) -> tuple[np.ndarray, Rotation]:
        """Pose at arbitrary stamps: (pos_map (M, 3), R_b^map (M)). Stamps must be covered."""
        t = np.asarray(t_ns, dtype=np.int64)
        if t.size and (t.min() < self.t_ns[0] or t.max() > self.t_ns[-1]):
            raise TrajectoryError(
                f"stamps {t.min() / 1e9:.3f}..{t.max() / 1e9:.3f} s are outside the trajectory "
                f"{self.t_ns[0] / 1e9:.3f}..{self.t_ns[-1] / 1e9:.3f} s")
        t0 = self.t_ns[0]
        ts = (self.t_ns - t0).astype(float) * 1e-9
        tq = (t - t0).astype(float) * 1e-9
        pos = np.stack([np.interp(tq, ts, self.pos_map[:, k]) for k in range(3)], axis=-1)
        if self._slerp is None:
            self._slerp = Slerp(ts, self.att_bmap()) if len(ts) > 1 else None
        att = self._slerp(tq) if self._slerp is not None else Rotation.from_quat(
            np.repeat(self.att_bmap().as_quat()[None], len(tq), 0))
        return pos, att

    def sigmas(self) -> tuple[np.ndarray, np.ndarray]:
        """1-σ of position (E, N, U) [m] and attitude (about E, N, U) [rad], NaN when unknown."""
        n = len(self)
        sp = np.sqrt(np.einsum("nii->ni", self.cov_pos)) if self.cov_pos is not None else np.full((n, 3), np.nan)
        sa = np.sqrt(np.einsum("nii->ni", self.cov_att)) if self.cov_att is not None else np.full((n, 3), np.nan)
        return sp, sa

    def rpy_sigmas_deg(self) -> np.ndarray:
        """1-σ of roll, pitch, yaw [deg] from cov_att (first order through the Euler angles)."""
        n = len(self)
        if self.cov_att is None:
            return np.full((n, 3), np.nan)
        rpy = self.att_bn.as_euler("xyz")
        p = rpy[:, 1]
        cp = np.where(np.abs(np.cos(p)) < 1e-6, 1e-6, np.cos(p))
        # d(rpy) = J · δθ_n for R_true = Exp(δθ) R (δθ in n): rows map n-frame rotation to Euler rates.
        y = rpy[:, 2]
        cy, sy = np.cos(y), np.sin(y)
        J = np.zeros((n, 3, 3))
        J[:, 0, 0], J[:, 0, 1] = cy / cp, sy / cp
        J[:, 1, 0], J[:, 1, 1] = -sy, cy
        J[:, 2, 0], J[:, 2, 1], J[:, 2, 2] = cy * np.tan(p), sy * np.tan(p), 1.0
        C = J @ self.cov_att @ np.swapaxes(J, 1, 2)
        return np.degrees(np.sqrt(np.einsum("nii->ni", C)))

    def write_csv(self, path: str | Path) -> None:
        """The contract's trajectory.csv (header row, then one row per stamp)."""
        lat, lon, h = self.geodetic()
        rpy = self.rpy_deg()
        sp, _ = self.sigmas()
        sa = self.rpy_sigmas_deg()
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(CSV_COLUMNS)
            for i in range(len(self)):
                w.writerow([f"{self.t_ns[i] / 1e9:.9f}", f"{lat[i]:.11f}", f"{lon[i]:.11f}", f"{h[i]:.5f}",
                            f"{self.pos_map[i, 0]:.5f}", f"{self.pos_map[i, 1]:.5f}", f"{self.pos_map[i, 2]:.5f}",
                            f"{rpy[i, 0]:.7f}", f"{rpy[i, 1]:.7f}", f"{rpy[i, 2]:.7f}",
                            f"{sp[i, 0]:.6f}", f"{sp[i, 1]:.6f}", f"{sp[i, 2]:.6f}",
                            f"{sa[i, 0]:.7f}", f"{sa[i, 1]:.7f}", f"{sa[i, 2]:.7f}"])

    @classmethod
    def read_csv(cls, path: str | Path, origin: MapOrigin, label: str = "") -> "Trajectory":
        """Read a trajectory.csv; position from x, y, z (map), attitude from roll/pitch/yaw (R_b^n).
        Covariances become diagonal from the sigma columns (NaN -> None)."""
        try:
            data = np.genfromtxt(path, delimiter=",", names=True, dtype=float)
        except (OSError, ValueError) as exc:
            raise TrajectoryError(f"{path}: cannot read trajectory ({exc})") from None
        missing = [c for c in CSV_COLUMNS if c not in (data.dtype.names or ())]
        if missing:
            raise TrajectoryError(f"{path}: missing columns {', '.join(missing)}")
        data = np.atleast_1d(data)
        t_ns = np.round(data["t_utc_s"] * 1e9).astype(np.int64)
        pos = np.stack([data["x_m"], data["y_m"], data["z_m"]], axis=-1)
        att = Rotation.from_euler("xyz", np.stack([data["roll_deg"], data["pitch_deg"], data["yaw_deg"]], -1),
                                  degrees=True)
        sp = np.stack([data["sigma_x_m"], data["sigma_y_m"], data["sigma_z_m"]], -1)
        cov_pos = None if np.isnan(sp).all() else np.einsum("ni,ij->nij", sp**2, np.eye(3))
        sa = np.radians(np.stack([data["sigma_roll_deg"], data["sigma_pitch_deg"], data["sigma_yaw_deg"]], -1))
        cov_att = None if np.isnan(sa).all() else np.einsum("ni,ij->nij", sa**2, np.eye(3))
        return cls(t_ns, origin, pos, att, cov_pos, cov_att, None, label)

    def slice(self, start_ns: int | None = None, end_ns: int | None = None) -> "Trajectory":
        m = np.ones(len(self), bool)
        if start_ns is not None:
            m &= self.t_ns >= start_ns
        if end_ns is not None:
            m &= self.t_ns <= end_ns
        idx = np.flatnonzero(m)
        return Trajectory(self.t_ns[idx], self.origin, self.pos_map[idx], self.att_bn[idx],
                          None if self.cov_pos is None else self.cov_pos[idx],
                          None if self.cov_att is None else self.cov_att[idx],
                          None if self.vel_map is None else self.vel_map[idx], self.label)


def from_odometry_messages(t_ns, pos_map, quat_bmap_xyzw, origin: MapOrigin, label: str = "truth",
                           pose_cov=None) -> Trajectory:
    """Build a Trajectory from /odometry-like samples (orientation R_b^map, position in map)."""
    pos = np.asarray(pos_map, float)
    att_bmap = Rotation.from_quat(np.asarray(quat_bmap_xyzw, float))
    lat, lon, _ = origin.map_to_geodetic(pos)
    r_map_n = Rotation.from_matrix(origin.r_n_to_map(lat, lon))
    att_bn = r_map_n.inv() * att_bmap
    cov_pos = cov_att = None
    if pose_cov is not None:
        c = np.asarray(pose_cov, float).reshape(-1, 6, 6)
        cov_pos = c[:, :3, :3].copy()
        R = r_map_n.inv().as_matrix()  # rotation covariance from map axes into n axes
        cov_att = R @ c[:, 3:, 3:] @ np.swapaxes(R, 1, 2)
    return Trajectory(np.asarray(t_ns, np.int64), origin, pos, att_bn, cov_pos, cov_att, None, label)
