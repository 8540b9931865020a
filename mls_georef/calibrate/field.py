"""The calibration-field network simulator (the paper's Section 3.3) and FIELD.yaml.

A field is a set of finite planar rectangles (size, centre, normal) in a local ENU frame [m], the
static stations of the backpack (base_link position [m] and roll/pitch/yaw [deg]), the laser
mounting (lever arm [m], boresight [deg]), a georeferenced TLS station that measures the planes,
and the a-priori 1-σ of every observation group. The simulator casts the Hokuyo's rays (1081 steps
over 270°, a = (i − 540)·2π/1440) from every station onto the rectangles (nearest hit, points within
``margin_m`` of an edge dropped), forms the calibration adjustment (ghm.py) without noise and reports
the predicted σ and correlations of the six calibration parameters, the partial redundancies and
the sensitivity of each plane to each parameter; a Monte Carlo draws noisy realisations.

Observations are one per station and step, the mean over ``scans_per_station`` static scans (as
in the paper); the ``sigma`` of the file is the σ of these averaged observations (the paper's
Table 1 reports exactly those). Raw per-return observations (``average: false``, or the bench's raw
mode) get σ·√scans_per_station for the range and the angle.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mls.errors import MlsError
from mls.frames import boresight_matrix, rotation_from_rpy
from mls.schema import Field, ListOf, load_yaml, validate
from mls_georef.calibrate.ghm import AdjustmentResult, adjust
from mls_georef.calibrate.observations import (CalibrationProblem, LaserObs, StationPoses,
                                               TlsPolarObs, cart_to_polar)

HOKUYO_STEPS = 1081
HOKUYO_CENTRE = 540
HOKUYO_INCREMENT = 2 * np.pi / 1440


class FieldError(MlsError):
    """A FIELD.yaml is malformed or describes an impossible field."""


_SIGMA = {
    "laser_d_m": Field("float", min=1e-9, doc="range σ of an averaged observation"),
    "laser_a_deg": Field("float", min=1e-9, doc="step-angle σ"),
    "tls_se_m": Field("float", min=1e-9), "tls_ze_deg": Field("float", min=1e-9),
    "tls_re_deg": Field("float", min=1e-9),
    "pose_xyz_m": Field("float", min=1e-9), "pose_rp_deg": Field("float", min=1e-9),
    "pose_yaw_deg": Field("float", min=1e-9),
}
FIELD_SCHEMA: dict = {
    "field": {
        "name": Field("str", default="field"),
        "description": Field("str", default=""),
        "planes": ListOf({
            "name": Field("str"),
            "centre_m": Field("vec3"),
            "normal": Field("vec3", doc="front-side normal (any length)"),
            "up": Field("vec3", default=None, nullable=True, doc="direction of the height edge"),
            "width_m": Field("float", min=0.01), "height_m": Field("float", min=0.01),
        }, min_items=1),
        "stations": ListOf({
            "name": Field("str"),
            "position_m": Field("vec3", doc="base_link origin, ENU"),
            "rpy_deg": Field("vec3", doc="roll, pitch, yaw of R_b^n"),
        }, min_items=1),
        "mounting": {"lever_arm_m": Field("vec3"), "boresight_deg": Field("vec3")},
        "sigma": _SIGMA,
        "truth_sigma": Field("any", default=None, nullable=True,
                             doc="noise of the simulated observations, same keys as sigma (default: sigma)"),
        "tie_yaw": Field("bool", default=False, doc="one attitude group with σψ = 2σφθ fixed"),
        "tls": {
            "position_m": Field("vec3", default=[0.0, 0.0, 1.5]),
            "yaw_deg": Field("float", default=0.0),
            "spacing_m": Field("float", default=0.05, min=0.005),
            "margin_m": Field("float", default=0.02, min=0.0),
        },
        "sampling": {
            "scans_per_station": Field("int", default=12000, min=1),
            "average": Field("bool", default=True),
            "margin_m": Field("float", default=0.03, min=0.0),
            "min_range_m": Field("float", default=0.1, min=0.0),
            "max_range_m": Field("float", default=30.0, min=0.1),
            "max_incidence_deg": Field("float", default=80.0, min=1.0, max=90.0),
        },
    }
}


@dataclass
class Plane:
    name: str
    centre: np.ndarray
    normal: np.ndarray
    e_w: np.ndarray
    e_h: np.ndarray
    half_w: float
    half_h: float

    @property
    def d(self) -> float:
        return float(self.normal @ self.centre)


@dataclass
class FieldSpec:
    name: str
    description: str
    planes: list[Plane]
    station_names: list[str]
    station_xyz: np.ndarray       # (S, 3)
    station_rpy: np.ndarray       # (S, 3) rad
    lever_arm: np.ndarray         # (3,)
    boresight: np.ndarray         # (3,) rad
    sigma: dict                   # SI (m, rad)
    truth_sigma: dict
    tie_yaw: bool
    tls: dict
    sampling: dict
    source: str = "<field>"

    @property
    def calib(self) -> np.ndarray:
        return np.concatenate([self.lever_arm, self.boresight])

    def with_stations(self, idx) -> "FieldSpec":
        idx = list(idx)
        from dataclasses import replace
        return replace(self, station_names=[self.station_names[i] for i in idx],
                       station_xyz=self.station_xyz[idx], station_rpy=self.station_rpy[idx])


def _sigma_si(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        out[k.rsplit("_", 1)[0]] = np.radians(v) if k.endswith("_deg") else float(v)
    return out


def parse_field(doc, source: str = "<field>") -> FieldSpec:
    """Validate a FIELD document and return the :class:`FieldSpec` (SI units inside)."""
    v = validate(doc, FIELD_SCHEMA, source)["field"]
    planes = []
    for i, p in enumerate(v["planes"]):
        n = np.asarray(p["normal"], float)
        if np.linalg.norm(n) < 1e-9:
            raise FieldError(f"{source}: field.planes[{i}].normal is the zero vector")
        n = n / np.linalg.norm(n)
        up = np.asarray(p["up"] if p["up"] is not None else [0, 0, 1], float)
        if abs(up @ n) > 0.99 * np.linalg.norm(up):
            up = np.array([0.0, 1.0, 0.0])
        e_h = up - (up @ n) * n
        e_h /= np.linalg.norm(e_h)
        e_w = np.cross(e_h, n)
        planes.append(Plane(p["name"], np.asarray(p["centre_m"], float), n, e_w, e_h,
                            p["width_m"] / 2, p["height_m"] / 2))
    names = [s["name"] for s in v["stations"]]
    if len(set(names)) != len(names) or len({p.name for p in planes}) != len(planes):
        raise FieldError(f"{source}: plane and station names must be unique")
    sig = _sigma_si(v["sigma"])
    if v["truth_sigma"] is not None:
        ts = validate(v["truth_sigma"], _SIGMA, source, "field.truth_sigma")
        tsig = _sigma_si(ts)
    else:
        tsig = dict(sig)
    return FieldSpec(
        v["name"], v["description"], planes, names,
        np.array([s["position_m"] for s in v["stations"]], float),
        np.radians(np.array([s["rpy_deg"] for s in v["stations"]], float)),
        np.asarray(v["mounting"]["lever_arm_m"], float),
        np.radians(np.asarray(v["mounting"]["boresight_deg"], float)),
        sig, tsig, v["tie_yaw"], v["tls"], v["sampling"], source)


def load_field(path: str | Path) -> FieldSpec:
    return parse_field(load_yaml(path), str(path))


# --------------------------------------------------------------------------------------------
def step_angles(steps: int = HOKUYO_STEPS) -> np.ndarray:
    """Step angles a_i = (i − 540)·2π/1440 [rad] of a full Hokuyo scan."""
    return (np.arange(steps) - HOKUYO_CENTRE) * HOKUYO_INCREMENT


def cast_rays(origin: np.ndarray, dirs: np.ndarray, planes: list[Plane], margin: float,
              min_range: float, max_range: float, max_incidence: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of each ray (n, 3 unit) on the rectangles: (range [m], plane index); range NaN
    and index −1 where a ray hits nothing, hits within ``margin`` of an edge, or too obliquely."""
    n = dirs.shape[0]
    best_t = np.full(n, np.inf)
    best_j = np.full(n, -1)
    inside_margin = np.zeros(n, bool)
    for j, p in enumerate(planes):
        den = dirs @ p.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (p.d - origin @ p.normal) / den
        h = origin + t[:, None] * dirs
        lw = (h - p.centre) @ p.e_w
        lh = (h - p.centre) @ p.e_h
        hit = (np.abs(den) > 1e-12) & (t > min_range) & (t < max_range) & \
              (np.abs(lw) <= p.half_w) & (np.abs(lh) <= p.half_h)
        closer = hit & (t < best_t)
        best_t[closer] = t[closer]
        best_j[closer] = j
        inc = np.arccos(np.clip(np.abs(den), 0, 1))
        ok = (np.abs(lw) <= p.half_w - margin) & (np.abs(lh) <= p.half_h - margin) & (inc <= max_incidence)
        inside_margin[closer] = ok[closer]
    rng = np.where((best_j >= 0) & inside_margin, best_t, np.nan)
    idx = np.where(np.isfinite(rng), best_j, -1)
    return rng, idx


def station_returns(fs: FieldSpec, k: int, calib: np.ndarray | None = None):
    """Noise-free (range [m], step angle [rad], plane index) of station k's rays on the field."""
    calib = fs.calib if calib is None else calib
    a = step_angles()
    rb = rotation_from_rpy(*fs.station_rpy[k]).as_matrix()
    rs = boresight_matrix(*np.degrees(calib[3:6]))
    xs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1)
    dirs = xs @ (rb @ rs).T
    origin = fs.station_xyz[k] + rb @ calib[:3]
    smp = fs.sampling
    rng, idx = cast_rays(origin, dirs, fs.planes, smp["margin_m"], smp["min_range_m"],
                         smp["max_range_m"], np.radians(smp["max_incidence_deg"]))
    ok = idx >= 0
    return rng[ok], a[ok], idx[ok]


def tls_points(fs: FieldSpec):
    """Noise-free TLS polar observations (se, ze, re [m, rad]) of a grid on every plane."""
    t = fs.tls
    pos = np.asarray(t["position_m"], float)
    rot = rotation_from_rpy(0.0, 0.0, np.radians(t["yaw_deg"])).as_matrix()
    se, ze, re, pl = [], [], [], []
    for j, p in enumerate(fs.planes):
        hw, hh = p.half_w - t["margin_m"], p.half_h - t["margin_m"]
        uw = np.arange(-hw, hw + 1e-9, t["spacing_m"])
        uh = np.arange(-hh, hh + 1e-9, t["spacing_m"])
        gw, gh = np.meshgrid(uw, uh)
        pts = p.centre + gw.reshape(-1, 1) * p.e_w + gh.reshape(-1, 1) * p.e_h
        s, z, r = cart_to_polar((pts - pos) @ rot)
        se.append(s), ze.append(z), re.append(r), pl.append(np.full(s.size, j))
    return (np.concatenate(se), np.concatenate(ze), np.concatenate(re), np.concatenate(pl), pos, rot)


@dataclass
class SimulatedSurvey:
    problem: CalibrationProblem
    truth_calib: np.ndarray
    truth_planes: np.ndarray      # (P, 4) n, d


def simulate_problem(fs: FieldSpec, rng: np.random.Generator | None = None,
                     sigma: dict | None = None, noise_groups: set[str] | None = None,
                     raw_scans: int | None = None) -> SimulatedSurvey:
    """Build the calibration problem of the field. ``rng`` None: noise-free (design). Noise is
    drawn with ``fs.truth_sigma`` for the groups in ``noise_groups`` (default all); the a-priori
    σ of the problem is ``sigma`` (default ``fs.sigma``). ``raw_scans`` > 0: that many raw scans
    per station instead of the averaged observation (σ·√scans_per_station per return)."""
    sig = fs.sigma if sigma is None else sigma
    ts = fs.truth_sigma
    groups = noise_groups

    def noisy(g: str) -> bool:
        return rng is not None and (groups is None or g in groups)

    d_l, a_l, st_l, pl_l = [], [], [], []
    for k in range(len(fs.station_names)):
        d, a, j = station_returns(fs, k)
        d_l.append(d), a_l.append(a), pl_l.append(j), st_l.append(np.full(d.size, k))
    d, a, st, pl = map(np.concatenate, (d_l, a_l, st_l, pl_l))
    scale = 1.0
    if raw_scans:
        rep = int(raw_scans)
        d, a, st, pl = (np.repeat(v, rep) for v in (d, a, st, pl))
        scale = np.sqrt(fs.sampling["scans_per_station"])
    if noisy("laser_d"):
        d = d + rng.normal(0, ts["laser_d"] * scale, d.size)
    if noisy("laser_a"):
        a = a + rng.normal(0, ts["laser_a"] * scale, a.size)
    laser = LaserObs(d, a, st, pl, sig["laser_d"] * scale, sig["laser_a"] * scale)
    se, ze, re, tpl, tpos, trot = tls_points(fs)
    if noisy("tls_se"):
        se = se + rng.normal(0, ts["tls_se"], se.size)
    if noisy("tls_ze"):
        ze = ze + rng.normal(0, ts["tls_ze"], ze.size)
    if noisy("tls_re"):
        re = re + rng.normal(0, ts["tls_re"], re.size)
    tls = TlsPolarObs(se, ze, re, tpl, 0, tpos[None], trot[None], sig["tls_se"], sig["tls_ze"], sig["tls_re"])
    xyz = fs.station_xyz.copy()
    rpy = fs.station_rpy.copy()
    s_n = xyz.shape[0]
    if noisy("pose_xyz"):
        xyz = xyz + rng.normal(0, ts["pose_xyz"], xyz.shape)
    if noisy("pose_rp"):
        rpy[:, :2] += rng.normal(0, ts["pose_rp"], (s_n, 2))
    if noisy("pose_yaw"):
        rpy[:, 2] += rng.normal(0, ts["pose_yaw"], s_n)
    poses = StationPoses(xyz, rpy, sig["pose_xyz"],
                         np.array([sig["pose_rp"], sig["pose_rp"], sig["pose_yaw"]]), list(fs.station_names))
    n0 = np.array([p.normal for p in fs.planes])
    d0 = np.array([p.d for p in fs.planes])
    prob = CalibrationProblem(laser, poses, n0, d0, fs.calib, tls_polar=tls,
                              plane_names=[p.name for p in fs.planes], tie_yaw=fs.tie_yaw)
    return SimulatedSurvey(prob, fs.calib.copy(), np.concatenate([n0, d0[:, None]], 1))


# --------------------------------------------------------------------------------------------
PARAM_LABELS = ("Δx [mm]", "Δy [mm]", "Δz [mm]", "α [°]", "β [°]", "γ [°]")
PARAM_SCALE = np.array([1e3, 1e3, 1e3, np.degrees(1), np.degrees(1), np.degrees(1)])


@dataclass
class Prediction:
    """Design quantities of a field (a-priori σ0 = 1): σ [m, rad] and correlations of the six
    calibration parameters, mean partial redundancy per group, per-station attitude redundancies
    (S, 3: roll, pitch, yaw), plane sensitivities (P, 6: share of each plane in the calibration's
    normal-matrix diagonal), points per plane and station."""

    field: FieldSpec
    result: AdjustmentResult
    sigma: np.ndarray
    corr: np.ndarray
    r_mean: dict
    r_att: np.ndarray
    r_pos: np.ndarray
    sensitivity: np.ndarray
    points: np.ndarray


def predict(fs: FieldSpec, sigma: dict | None = None) -> Prediction:
    """Noise-free adjustment of the field: the predicted precision and reliability."""
    sim = simulate_problem(fs, None, sigma)
    res = adjust(sim.problem)
    pose = res.obs["pose"].r.reshape(-1, 6)
    r_mean = {g: s.redundancy / s.n_obs for g, s in res.groups.items()}
    return Prediction(fs, res, res.sigma_calib(aposteriori=False), res.correlation(), r_mean,
                      pose[:, 3:6], pose[:, 0:3], res.sensitivity, res.points_per_plane_station)


@dataclass
class MonteCarlo:
    n: int
    estimates: np.ndarray     # (N, 6)
    truth: np.ndarray
    predicted: np.ndarray     # (6,)

    @property
    def empirical(self) -> np.ndarray:
        return np.std(self.estimates - self.truth, axis=0, ddof=1)

    @property
    def ratio(self) -> np.ndarray:
        return self.empirical / self.predicted

    @property
    def bound(self) -> float:
        """3/√(2N): the 3-σ relative sampling error of an empirical standard deviation."""
        return 3.0 / np.sqrt(2 * self.n)

    @property
    def bias_z(self) -> np.ndarray:
        return (self.estimates.mean(0) - self.truth) / (self.predicted / np.sqrt(self.n))


def monte_carlo(fs: FieldSpec, n: int, seed: int = 1, predicted: np.ndarray | None = None,
                noise_groups: set[str] | None = None, progress=None) -> MonteCarlo:
    """N noisy realisations of the field, each adjusted with the a-priori σ."""
    rng = np.random.default_rng(seed)
    if predicted is None:
        predicted = predict(fs).sigma
    est = np.empty((n, 6))
    x_start = None
    for i in range(n):
        sim = simulate_problem(fs, rng, noise_groups=noise_groups)
        res = adjust(sim.problem, check=(i == 0), statistics=False, x_start=x_start)
        est[i] = res.calib
        if progress is not None:
            progress.update(i + 1)
    return MonteCarlo(n, est, fs.calib.copy(), predicted)


def field_report_lines(pred: Prediction) -> list[str]:
    """Plain-text summary of a prediction (used by the command and the bench)."""
    fs = pred.field
    L = [f"field '{fs.name}': {len(fs.planes)} planes, {len(fs.station_names)} stations, "
         f"{int(pred.points.sum())} laser observations, {int(pred.result.tls_points_per_plane.sum())} TLS points, "
         f"redundancy {pred.result.redundancy}"]
    L.append("  predicted σ: " + ", ".join(f"{lab} {s * sc:.4g}" for lab, s, sc in
                                          zip(PARAM_LABELS, pred.sigma, PARAM_SCALE)))
    names = ("dx", "dy", "dz", "α", "β", "γ")
    L.append("  correlations (%):      " + " ".join(f"{n:>6}" for n in names))
    for i, n in enumerate(names):
        L.append(f"    {n:>6}               " + " ".join(f"{100 * c:6.0f}" for c in pred.corr[i]))
    L.append("  mean partial redundancy per group: " + ", ".join(
        f"{g} {r:.3f}" for g, r in sorted(pred.r_mean.items())))
    L.append("  attitude redundancies per station (roll pitch yaw): " + "; ".join(
        f"{s} {r[0]:.2f} {r[1]:.2f} {r[2]:.2f}" for s, r in zip(fs.station_names, pred.r_att)))
    L.append("  plane sensitivity (% of the normal-matrix diagonal per parameter):")
    L.append("    plane   " + " ".join(f"{n:>6}" for n in names) + "  points")
    for j, p in enumerate(fs.planes):
        L.append(f"    {p.name:<7} " + " ".join(f"{100 * v:6.1f}" for v in pred.sensitivity[j])
                 + f"  {int(pred.points[j].sum()):6d}")
    return L
