"""Observation containers of the plane-based calibration (the paper's Section 3).

Frames: every world coordinate is in a local ENU frame of the calibration field (metres). Inside a
field of a few tens of metres the curvature term R_n^e(B, L) of the georeferencing equation changes
by < 0.001° (about 0.009° per km), so the field's ENU frame is used as the n-frame throughout and
R_n^e is left out (the paper: "approximate values of B, L are sufficient").

Angles are radians inside the core; YAML/CSV files carry ``_deg``.

Observation groups (one variance factor each in the variance component estimation):

=========== ======================================================== =====
group       observations                                             unit
=========== ======================================================== =====
laser_d     2D-scanner range d (averaged per station and step)       m
laser_a     2D-scanner step angle a                                  rad
tls_se      TLS slope distance s_e                                   m
tls_ze      TLS vertical (zenith) angle z_e                          rad
tls_re      TLS horizontal angle r_e                                 rad
tls_xyz     TLS Cartesian points with a 3x3 covariance               m
pose_xyz    station position X_b (base_link origin, ENU)             m
pose_rp     station roll φ and pitch θ                               rad
pose_yaw    station yaw ψ                                            rad
pose_att    φ, θ, ψ as one group (``tie_yaw``: σψ = 2·σφθ fixed ratio)  rad
=========== ======================================================== =====
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mls.errors import MlsError

GROUPS = ("laser_d", "laser_a", "tls_se", "tls_ze", "tls_re", "tls_xyz",
          "pose_xyz", "pose_rp", "pose_yaw", "pose_att")

CALIB_NAMES = ("dx", "dy", "dz", "alpha", "beta", "gamma")


class CalibrationInputError(MlsError):
    """The observations handed to the calibration are inconsistent (shapes, indices, values)."""


def _vec(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise CalibrationInputError(f"{name}: expected {n} values, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CalibrationInputError(f"{name}: non-finite values")
    return a


@dataclass
class LaserObs:
    """2D-scanner returns on reference planes: range d [m] at step angle a [rad] (laser frame,
    x_s = (d cos a, d sin a, 0)), the station and plane they belong to, their 1-σ."""

    d: np.ndarray
    a: np.ndarray
    station: np.ndarray
    plane: np.ndarray
    sigma_d: np.ndarray | float
    sigma_a: np.ndarray | float

    def __post_init__(self) -> None:
        self.d = np.asarray(self.d, float).ravel()
        n = self.d.size
        self.a = _vec(self.a, n, "laser.a")
        self.station = np.asarray(self.station, np.int64).ravel()
        self.plane = np.asarray(self.plane, np.int64).ravel()
        if self.station.size != n or self.plane.size != n:
            raise CalibrationInputError("laser: station/plane index arrays must match the ranges")
        self.sigma_d = _vec(self.sigma_d, n, "laser.sigma_d")
        self.sigma_a = _vec(self.sigma_a, n, "laser.sigma_a")
        if np.any(~np.isfinite(self.d)) or np.any(self.d <= 0):
            raise CalibrationInputError("laser.d: ranges must be finite and positive")

    @property
    def n(self) -> int:
        return self.d.size


@dataclass
class TlsPolarObs:
    """TLS polar observations of the planes: slope distance se [m], zenith angle ze [rad],
    horizontal angle re [rad] in the frame of a georeferenced (fixed) TLS station:
    p = X_t + R_t · se·(sin ze cos re, sin ze sin re, cos ze)."""

    se: np.ndarray
    ze: np.ndarray
    re: np.ndarray
    plane: np.ndarray
    tls_station: np.ndarray
    tls_position: np.ndarray       # (T, 3) ENU
    tls_rotation: np.ndarray       # (T, 3, 3) TLS axes -> ENU
    sigma_se: np.ndarray | float
    sigma_ze: np.ndarray | float
    sigma_re: np.ndarray | float

    def __post_init__(self) -> None:
        self.se = np.asarray(self.se, float).ravel()
        n = self.se.size
        self.ze = _vec(self.ze, n, "tls.ze")
        self.re = _vec(self.re, n, "tls.re")
        self.plane = np.asarray(self.plane, np.int64).ravel()
        self.tls_station = np.broadcast_to(np.asarray(self.tls_station, np.int64), (n,)).copy()
        self.tls_position = np.asarray(self.tls_position, float).reshape(-1, 3)
        self.tls_rotation = np.asarray(self.tls_rotation, float).reshape(-1, 3, 3)
        self.sigma_se = _vec(self.sigma_se, n, "tls.sigma_se")
        self.sigma_ze = _vec(self.sigma_ze, n, "tls.sigma_ze")
        self.sigma_re = _vec(self.sigma_re, n, "tls.sigma_re")

    @property
    def n(self) -> int:
        return self.se.size

    def xyz(self) -> np.ndarray:
        """(n, 3) ENU coordinates of the points."""
        u = polar_unit(self.ze, self.re) * self.se[:, None]
        R = self.tls_rotation[self.tls_station]
        return self.tls_position[self.tls_station] + np.einsum("nij,nj->ni", R, u)


@dataclass
class TlsCartesianObs:
    """Reference-plane points as ENU coordinates [m] with a (3, 3) covariance each [m²]."""

    xyz: np.ndarray
    cov: np.ndarray
    plane: np.ndarray

    def __post_init__(self) -> None:
        self.xyz = np.asarray(self.xyz, float).reshape(-1, 3)
        n = self.xyz.shape[0]
        cov = np.asarray(self.cov, float)
        if cov.ndim == 0:
            cov = np.broadcast_to(np.eye(3) * float(cov) ** 2, (n, 3, 3))
        self.cov = np.broadcast_to(cov, (n, 3, 3)).copy()
        self.plane = np.asarray(self.plane, np.int64).ravel()
        if not np.all(np.isfinite(self.xyz)) or not np.all(np.isfinite(self.cov)):
            raise CalibrationInputError("tls cartesian: non-finite values")

    @property
    def n(self) -> int:
        return self.xyz.shape[0]


@dataclass
class StationPoses:
    """One averaged static pose per station: base_link origin [m, ENU] and roll, pitch, yaw [rad]
    (R_b^n = Rz(ψ)Ry(θ)Rx(φ)) with their 1-σ. Each station's pose error is one replicate shared
    by all its scans."""

    xyz: np.ndarray
    rpy: np.ndarray
    sigma_xyz: np.ndarray | float
    sigma_rpy: np.ndarray | float
    names: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.xyz = np.asarray(self.xyz, float).reshape(-1, 3)
        s = self.xyz.shape[0]
        self.rpy = np.asarray(self.rpy, float).reshape(s, 3)
        self.sigma_xyz = np.broadcast_to(np.asarray(self.sigma_xyz, float), (s, 3)).copy()
        self.sigma_rpy = np.broadcast_to(np.asarray(self.sigma_rpy, float), (s, 3)).copy()
        if not self.names:
            self.names = [f"ST{i + 1}" for i in range(s)]
        if np.any(self.sigma_xyz <= 0) or np.any(self.sigma_rpy <= 0):
            raise CalibrationInputError("station poses: every sigma must be > 0")

    @property
    def n(self) -> int:
        return self.xyz.shape[0]


@dataclass
class CalibrationProblem:
    """Everything the adjustment needs. ``planes_n0``/``planes_d0``: approximate planes n·x = d
    (ENU); ``calib0``: approximate (Δx, Δy, Δz [m], α, β, γ [rad])."""

    laser: LaserObs
    poses: StationPoses
    planes_n0: np.ndarray
    planes_d0: np.ndarray
    calib0: np.ndarray
    tls_polar: TlsPolarObs | None = None
    tls_cart: TlsCartesianObs | None = None
    plane_names: list[str] = field(default_factory=list)
    tie_yaw: bool = False

    def __post_init__(self) -> None:
        self.planes_n0 = np.asarray(self.planes_n0, float).reshape(-1, 3)
        p = self.planes_n0.shape[0]
        self.planes_d0 = np.asarray(self.planes_d0, float).reshape(p)
        self.calib0 = np.asarray(self.calib0, float).reshape(6)
        if not self.plane_names:
            self.plane_names = [f"P{i + 1}" for i in range(p)]
        for name, obs in (("laser", self.laser), ("tls_polar", self.tls_polar), ("tls_cart", self.tls_cart)):
            if obs is not None and obs.n and (obs.plane.min() < 0 or obs.plane.max() >= p):
                raise CalibrationInputError(f"{name}: plane index outside 0..{p - 1}")
        if self.laser.n and (self.laser.station.min() < 0 or self.laser.station.max() >= self.poses.n):
            raise CalibrationInputError(f"laser: station index outside 0..{self.poses.n - 1}")

    @property
    def n_planes(self) -> int:
        return self.planes_n0.shape[0]

    @property
    def n_stations(self) -> int:
        return self.poses.n


def polar_unit(ze, re) -> np.ndarray:
    """Unit vector (n, 3) of zenith angle ze and horizontal angle re [rad] (TLS frame)."""
    sz = np.sin(ze)
    return np.stack([sz * np.cos(re), sz * np.sin(re), np.cos(ze)], axis=-1)


def cart_to_polar(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(se, ze, re) of TLS-frame vectors (n, 3)."""
    se = np.linalg.norm(v, axis=1)
    ze = np.arccos(np.clip(v[:, 2] / se, -1, 1))
    re = np.arctan2(v[:, 1], v[:, 0])
    return se, ze, re
