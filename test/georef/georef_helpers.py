"""Shared synthetic truth for the georef tests: an analytic trajectory (constant velocity and a
constant rotation rate about the map's up axis, for which linear position and slerp attitude are
exact), planes as a scene, and an exact ray caster independent of mls_georef."""
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mls.earth import MapOrigin  # noqa: E402
from mls.trajectory import from_odometry_messages  # noqa: E402

T0_NS = 1_700_000_000 * 10**9
ORIGIN = MapOrigin(48.137, 11.575, 520.0)


class AnalyticMotion:
    """p(t) = p0 + v t, R_b^map(t) = Rz(w t)·R0 (t in s after T0_NS)."""

    def __init__(self, p0=(0.0, 0.0, 1.6), v=(1.2, 0.1, 0.0), w=0.3, rpy0=(0.04, -0.03, 0.2)):
        self.p0, self.v, self.w = np.asarray(p0, float), np.asarray(v, float), float(w)
        self.R0 = Rotation.from_euler("xyz", rpy0)

    def pose(self, t_ns):
        t = (np.asarray(t_ns, np.int64) - T0_NS) / 1e9
        p = self.p0 + t[:, None] * self.v
        R = Rotation.from_rotvec(np.outer(t * self.w, [0, 0, 1.0])) * self.R0
        return p, R

    def trajectory(self, duration_s=3.0, rate_hz=100.0, cov_pos=None, cov_att=None):
        n = int(duration_s * rate_hz) + 1
        t = T0_NS + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
        p, R = self.pose(t)
        cov = None
        if cov_pos is not None or cov_att is not None:
            cov = np.zeros((n, 6, 6))
            cov[:, :3, :3] = np.zeros((3, 3)) if cov_pos is None else cov_pos
            cov[:, 3:, 3:] = np.zeros((3, 3)) if cov_att is None else cov_att
        return from_odometry_messages(t, p, R.as_quat(), ORIGIN, "analytic", cov)


# planes n·x = c in map (unit normals)
PLANES = [
    (np.array([0.0, 0.0, 1.0]), 0.0),      # ground
    (np.array([0.0, 1.0, 0.0]), 6.0),      # facade along the path, 6 m to the north
    (np.array([0.0, -1.0, 0.0]), 5.0),     # facade 5 m to the south (y = -5)
    (np.array([1.0, 0.0, 0.0]), 14.0),     # gable across the path (x = 14)
    (np.array([0.0, 0.0, -1.0]), -8.0),    # a ceiling at 8 m (so most rays hit)
    (np.array([-1.0, 0.0, 0.0]), 8.0),     # x = -8
]


def raycast(origins, dirs):
    """Exact distance along unit dirs to the nearest plane (inf if none), plane index, cos(incidence)."""
    best = np.full(len(origins), np.inf)
    idx = np.full(len(origins), -1)
    for j, (n, c) in enumerate(PLANES):
        den = dirs @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (c - origins @ n) / den
        ok = (t > 1e-6) & (t < best)
        best[ok] = t[ok]
        idx[ok] = j
    normals = np.array([p[0] for p in PLANES])
    cosi = np.abs(np.einsum("ij,ij->i", dirs, normals[np.maximum(idx, 0)]))
    return best, idx, cosi


def plane_distance(points, idx):
    normals = np.array([p[0] for p in PLANES])
    cs = np.array([p[1] for p in PLANES])
    return np.einsum("ij,ij->i", points, normals[idx]) - cs[idx]


def simulate_scans(motion, cal_true, n_scans=40, t_first_ns=T0_NS + 3_000_000, sigma_d=0.0, seed=0,
                   period_s=0.025):
    """Hokuyo-like full scans of the planes: step i at stamp + i·period/1440 from the true pose at
    that time through the true calibration. Returns stamps, ranges (float32), hit points, plane idx, cos i."""
    rng = np.random.default_rng(seed)
    a = (np.arange(1081) - 540) * 2 * np.pi / 1440
    ti = period_s / 1440
    stamps = t_first_ns + np.arange(n_scans, dtype=np.int64) * int(round(period_s * 1e9))
    tt = (stamps[:, None] + np.round(np.arange(1081) * ti * 1e9).astype(np.int64)[None]).ravel()
    p, R = motion.pose(tt)
    Rsb = Rotation.from_euler("xyz", cal_true.boresight_deg, degrees=True)
    d_b = Rsb.apply(np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], -1))
    orig = p + R.apply(np.tile(cal_true.lever_arm_m, (len(tt), 1)))
    dirs = R.apply(np.tile(d_b, (n_scans, 1)))
    rng_t, idx, cosi = raycast(orig, dirs)
    hit = orig + dirs * rng_t[:, None]
    meas = rng_t + sigma_d * rng.standard_normal(len(rng_t))
    ranges = np.where(np.isfinite(rng_t) & (rng_t < 30), meas, np.nan).astype(np.float32).reshape(n_scans, 1081)
    return stamps, ranges, hit.reshape(n_scans, 1081, 3), idx.reshape(n_scans, 1081), cosi.reshape(n_scans, 1081), ti


@pytest.fixture
def calibration():
    from mls_georef.calibration import load_calibration, default_calibration_path

    return load_calibration(default_calibration_path())
