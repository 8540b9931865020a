"""The earth model every part of mls shares: WGS84 ellipsoid, earth rate, normal gravity, and the
local ENU tangent frame at a map origin.

Units: metres, radians unless a name ends in ``_deg``. Geodetic <-> ECEF conversion is pymap3d's
(a well-kept, vectorized implementation); the rotations are written out because they are one line
each and the conventions must be exactly the contract's (docs/interfaces.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pymap3d

#: WGS84 semi-major axis [m], flattening, first eccentricity squared, GM [m^3/s^2], earth rate [rad/s].
A = 6378137.0
F = 1.0 / 298.257223563
E2 = F * (2.0 - F)
B_AXIS = A * (1.0 - F)
GM = 3.986004418e14
OMEGA_IE = 7.292115e-5

_ELL = pymap3d.Ellipsoid.from_name("wgs84")


def geodetic_to_ecef(lat_deg, lon_deg, h_m) -> np.ndarray:
    """Geodetic latitude/longitude [deg] and ellipsoidal height [m] -> ECEF [m], shape (..., 3)."""
    x, y, z = pymap3d.geodetic2ecef(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                    np.asarray(h_m, float), ell=_ELL, deg=True)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(xyz) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF [m] (..., 3) -> (lat_deg, lon_deg, h_m)."""
    xyz = np.asarray(xyz, float)
    lat, lon, h = pymap3d.ecef2geodetic(xyz[..., 0], xyz[..., 1], xyz[..., 2], ell=_ELL, deg=True)
    return np.asarray(lat, float), np.asarray(lon, float), np.asarray(h, float)


def rot_enu_to_ecef(lat_rad, lon_rad) -> np.ndarray:
    """R_n^e(B, L): columns are East, North, Up of the local level frame in ECEF. Shape (..., 3, 3)."""
    sb, cb = np.sin(lat_rad), np.cos(lat_rad)
    sl, cl = np.sin(lon_rad), np.cos(lon_rad)
    zero = np.zeros_like(sb * sl)
    r = np.stack([
        np.stack([-sl + zero, -sb * cl, cb * cl], axis=-1),
        np.stack([cl + zero, -sb * sl, cb * sl], axis=-1),
        np.stack([zero, cb + zero, sb + zero], axis=-1),
    ], axis=-2)
    return r


def radii(lat_rad) -> tuple[np.ndarray, np.ndarray]:
    """Meridian radius R_M and prime-vertical radius R_N [m] at geodetic latitude."""
    s2 = np.sin(lat_rad) ** 2
    w = np.sqrt(1.0 - E2 * s2)
    return A * (1.0 - E2) / w**3, A / w


def normal_gravity(lat_rad, h_m) -> np.ndarray:
    """Magnitude of WGS84 normal gravity [m/s^2] (Somigliana, second-order height term).

    The vector points along -Up of the local level frame (no deflection of the vertical).
    """
    s2 = np.sin(lat_rad) ** 2
    ge, k = 9.7803253359, 0.00193185265241
    g0 = ge * (1.0 + k * s2) / np.sqrt(1.0 - E2 * s2)
    m = OMEGA_IE**2 * A**2 * B_AXIS / GM
    return g0 * (1.0 - 2.0 / A * (1.0 + F + m - 2.0 * F * s2) * h_m + 3.0 / A**2 * h_m**2)


def earth_rate_enu(lat_rad) -> np.ndarray:
    """Earth rotation rate expressed in the local ENU frame [rad/s], shape (..., 3)."""
    lat_rad = np.asarray(lat_rad, float)
    return np.stack([np.zeros_like(lat_rad), OMEGA_IE * np.cos(lat_rad), OMEGA_IE * np.sin(lat_rad)], axis=-1)


@dataclass(frozen=True)
class MapOrigin:
    """Origin of the ``map`` frame: a local ENU tangent plane at (lat, lon, h) on the ellipsoid."""

    lat_deg: float
    lon_deg: float
    h_m: float

    @cached_property
    def ecef(self) -> np.ndarray:
        return geodetic_to_ecef(self.lat_deg, self.lon_deg, self.h_m)

    @cached_property
    def r_enu_to_ecef(self) -> np.ndarray:
        """R_map^e (the ENU axes of the origin in ECEF)."""
        return rot_enu_to_ecef(np.radians(self.lat_deg), np.radians(self.lon_deg))

    def ecef_to_map(self, xyz) -> np.ndarray:
        """ECEF [m] (..., 3) -> map ENU [m]."""
        return (np.asarray(xyz, float) - self.ecef) @ self.r_enu_to_ecef

    def map_to_ecef(self, enu) -> np.ndarray:
        """map ENU [m] (..., 3) -> ECEF [m]."""
        return np.asarray(enu, float) @ self.r_enu_to_ecef.T + self.ecef

    def map_to_geodetic(self, enu):
        return ecef_to_geodetic(self.map_to_ecef(enu))

    def geodetic_to_map(self, lat_deg, lon_deg, h_m) -> np.ndarray:
        return self.ecef_to_map(geodetic_to_ecef(lat_deg, lon_deg, h_m))

    def r_n_to_map(self, lat_deg, lon_deg) -> np.ndarray:
        """R_map←n(B, L): rotates local-level ENU axes at (B, L) into map axes. Shape (..., 3, 3)."""
        r_ne = rot_enu_to_ecef(np.radians(lat_deg), np.radians(lon_deg))
        return np.swapaxes(self.r_enu_to_ecef, -1, -2) @ r_ne

    def as_dict(self) -> dict:
        return {"lat_deg": float(self.lat_deg), "lon_deg": float(self.lon_deg), "h_m": float(self.h_m)}
