"""File-based input of ``mls calibrate run``: a calibration survey on disk.

SURVEY.yaml (paths relative to the file)::

    mls_calibration_survey:
      version: 1
      calibration: initial_calibration.yaml   # contract calibration YAML: approximate values
      sigma:                                  # a-priori 1-σ; laser values are per RAW return
        laser_d_m: 0.03
        laser_a_deg: 0.01
        tls_se_m: 0.0011
        tls_ze_deg: 0.0032
        tls_re_deg: 0.0051
        pose_xyz_m: 0.0105                    # of the averaged static pose of a station
        pose_rp_deg: 0.16
        pose_yaw_deg: 0.32
      tie_yaw: true                           # one attitude group, σψ/σφθ kept
      tls_stations:
        - {name: TLS1, position_m: [0, 0, 1.6], rpy_deg: [0, 0, 0]}   # georeferenced, ENU
      planes:
        - {name: P1, tls_station: TLS1, tls_polar: planes/P1.csv}     # se_m, ze_deg, re_deg
        - {name: P2, tls_xyz: planes/P2.csv}  # x_m,y_m,z_m[,cxx_m2,cxy_m2,cxz_m2,cyy_m2,cyz_m2,czz_m2]
      stations:
        - name: ST1
          position_m: [0.7, 0.0, 1.3]         # averaged base_link pose of the static window, ENU
          rpy_deg: [2.1, -3.4, 90.5]          # R_b^n = Rz(yaw) Ry(pitch) Rx(roll)
          returns: stations/ST1.csv           # scan, step, range_m[, angle_deg] (raw returns;
                                              # NaN/empty = none; angle_deg: the measured step
                                              # angle if the scanner reports one, else from step)
          crop_steps: [[100, 980]]            # optional manual crop: keep only these step ranges
      assignment: {distance_m: 0.10, margin_m: 0.03, robust_k: 3.0, min_scans: 1}

CSV files have one header row with exactly those column names. Frames: ENU of the field (the
curvature term R_n^e is negligible inside a calibration field, see observations.py).

Returns are assigned to planes automatically: every return is georeferenced with the initial
calibration and its station pose; it belongs to a plane when its distance to the plane (fitted to
the TLS points) is below ``distance_m`` and its foot point lies inside the TLS points' extent shrunk
by ``margin_m``; per station and plane a robust fit (median/MAD of the distances) then drops
returns further than ``robust_k``·1.4826·MAD from the median. The kept returns are averaged per
station and step (σ/√n), as the paper did.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mls.errors import MlsError
from mls.frames import boresight_matrix, rotation_from_rpy
from mls.schema import Field, ListOf, load_yaml, validate
from mls_georef.calibrate.field import HOKUYO_CENTRE, HOKUYO_INCREMENT
from mls_georef.calibrate.observations import (CalibrationProblem, LaserObs, StationPoses,
                                               TlsCartesianObs, TlsPolarObs)


class SurveyError(MlsError):
    """A calibration survey (YAML or one of its CSV files) is missing or malformed."""


SURVEY_SCHEMA = {
    "mls_calibration_survey": {
        "version": Field("int", min=1, max=1),
        "calibration": Field("str", doc="initial calibration YAML (contract schema)"),
        "sigma": {
            "laser_d_m": Field("float", min=1e-9), "laser_a_deg": Field("float", min=1e-9),
            "tls_se_m": Field("float", min=1e-9), "tls_ze_deg": Field("float", min=1e-9),
            "tls_re_deg": Field("float", min=1e-9), "pose_xyz_m": Field("float", min=1e-9),
            "pose_rp_deg": Field("float", min=1e-9), "pose_yaw_deg": Field("float", min=1e-9),
        },
        "tie_yaw": Field("bool", default=False),
        "tls_stations": ListOf({"name": Field("str"), "position_m": Field("vec3"),
                                "rpy_deg": Field("vec3", default=[0.0, 0.0, 0.0])}),
        "planes": ListOf({"name": Field("str"), "tls_station": Field("str", default=""),
                          "tls_polar": Field("str", default=""), "tls_xyz": Field("str", default="")},
                         min_items=1),
        "stations": ListOf({"name": Field("str"), "position_m": Field("vec3"), "rpy_deg": Field("vec3"),
                            "returns": Field("str"), "crop_steps": Field("list", default=None, nullable=True)},
                           min_items=1),
        "assignment": {
            "distance_m": Field("float", default=0.10, min=0.0),
            "margin_m": Field("float", default=0.03, min=0.0),
            "robust_k": Field("float", default=3.0, min=1.0),
            "min_scans": Field("int", default=1, min=1),
        },
    }
}


def read_csv(path: Path, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Numeric CSV with a header row; empty cells are NaN. Raises SurveyError naming the file."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise SurveyError(f"{path}: cannot read ({exc.strerror})") from None
    if not rows:
        raise SurveyError(f"{path}: empty file (expected a header row {','.join(required)})")
    head = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in head]
    if missing:
        raise SurveyError(f"{path}: missing column(s) {', '.join(missing)} (header: {','.join(head)})")
    unknown = [c for c in head if c not in required + optional]
    if unknown:
        raise SurveyError(f"{path}: unknown column(s) {', '.join(unknown)}")
    try:
        body = [",".join(r) for r in rows[1:] if r]
        data = np.loadtxt(body, delimiter=",", ndmin=2) if body else np.zeros((0, len(head)))
    except ValueError:
        try:   # empty cells (= NaN) or ragged rows: the slow, exact path
            data = np.array([[float(v) if v.strip() else np.nan for v in r] for r in rows[1:] if r], float)
        except ValueError as exc:
            raise SurveyError(f"{path}: non-numeric value ({exc})") from None
    if data.size == 0:
        data = np.zeros((0, len(head)))
    if data.shape[1] != len(head):
        raise SurveyError(f"{path}: rows do not have {len(head)} columns")
    return {h: data[:, i] for i, h in enumerate(head)}


def write_csv(path: Path, cols: dict[str, np.ndarray], fmt: str = "%.9g") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(cols)
    arr = np.stack([np.asarray(cols[n], float) for n in names], 1)
    import io
    buf = io.StringIO()
    np.savetxt(buf, arr, fmt=fmt, delimiter=",")
    text = buf.getvalue().replace("nan", "").replace("inf", "")
    path.write_text(",".join(names) + "\n" + text, encoding="utf-8")


@dataclass
class StationReturns:
    name: str
    scan: np.ndarray
    step: np.ndarray
    range_m: np.ndarray
    xyz: np.ndarray
    rpy: np.ndarray
    crop: list | None
    angle: np.ndarray | None = None   # [rad] per return; None: from the step
    sigma_xyz: np.ndarray | None = None   # (3,) [m] of this station's pose; None: survey.sigma
    sigma_rpy: np.ndarray | None = None   # (3,) [rad] roll, pitch, yaw; None: survey.sigma


@dataclass
class Survey:
    source: Path
    calib0: np.ndarray              # (Δ [m], α β γ [rad])
    sigma: dict                     # SI
    tie_yaw: bool
    plane_names: list[str]
    tls_polar: TlsPolarObs | None
    tls_cart: TlsCartesianObs | None
    stations: list[StationReturns]
    assignment: dict


def read_reference_planes(tls_stations: list[dict], planes: list[dict], base: Path, sig: dict, path: str):
    """The reference planes of a survey (the ``tls_stations`` and ``planes`` lists of SURVEY.yaml or
    PLANES.yaml, CSV paths relative to ``base``; ``sig``: SI σ with keys tls_se, tls_ze, tls_re).
    Returns (plane names, TlsPolarObs | None, TlsCartesianObs | None)."""
    doc = {"tls_stations": tls_stations, "planes": planes}
    tls_names = [t["name"] for t in doc["tls_stations"]]
    tpos = np.array([t["position_m"] for t in doc["tls_stations"]], float).reshape(-1, 3)
    trot = np.array([rotation_from_rpy(*np.radians(t["rpy_deg"])).as_matrix() for t in doc["tls_stations"]]).reshape(-1, 3, 3)
    pol = {k: [] for k in ("se", "ze", "re", "plane", "st")}
    cart = {k: [] for k in ("xyz", "cov", "plane")}
    names = []
    for j, p in enumerate(doc["planes"]):
        names.append(p["name"])
        where = f"{path}: planes[{j}] ({p['name']})"
        if bool(p["tls_polar"]) == bool(p["tls_xyz"]):
            raise SurveyError(f"{where}: give exactly one of tls_polar or tls_xyz")
        if p["tls_polar"]:
            if p["tls_station"] not in tls_names:
                raise SurveyError(f"{where}: tls_station '{p['tls_station']}' is not in tls_stations")
            c = read_csv(base / p["tls_polar"], ("se_m", "ze_deg", "re_deg"))
            pol["se"].append(c["se_m"]), pol["ze"].append(np.radians(c["ze_deg"]))
            pol["re"].append(np.radians(c["re_deg"])), pol["plane"].append(np.full(c["se_m"].size, j))
            pol["st"].append(np.full(c["se_m"].size, tls_names.index(p["tls_station"])))
        else:
            cn = ("cxx_m2", "cxy_m2", "cxz_m2", "cyy_m2", "cyz_m2", "czz_m2")
            c = read_csv(base / p["tls_xyz"], ("x_m", "y_m", "z_m"), cn)
            xyz = np.stack([c["x_m"], c["y_m"], c["z_m"]], 1)
            if all(k in c for k in cn):
                cov = np.empty((xyz.shape[0], 3, 3))
                for (a, b), k in zip([(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)], cn):
                    cov[:, a, b] = cov[:, b, a] = c[k]
            else:
                cov = np.broadcast_to(np.eye(3) * sig["tls_se"] ** 2, (xyz.shape[0], 3, 3))
            cart["xyz"].append(xyz), cart["cov"].append(cov), cart["plane"].append(np.full(xyz.shape[0], j))
    tls_polar = None
    if pol["se"]:
        tls_polar = TlsPolarObs(np.concatenate(pol["se"]), np.concatenate(pol["ze"]), np.concatenate(pol["re"]),
                                np.concatenate(pol["plane"]), np.concatenate(pol["st"]), tpos, trot,
                                sig["tls_se"], sig["tls_ze"], sig["tls_re"])
    tls_cart = None
    if cart["xyz"]:
        tls_cart = TlsCartesianObs(np.concatenate(cart["xyz"]), np.concatenate(cart["cov"]), np.concatenate(cart["plane"]))
    return names, tls_polar, tls_cart


def load_survey(path: str | Path) -> Survey:
    """Read SURVEY.yaml and the files it names."""
    from mls_georef.calibration import load_calibration
    path = Path(path)
    doc = validate(load_yaml(path), SURVEY_SCHEMA, str(path))["mls_calibration_survey"]
    base = path.parent
    cal = load_calibration(base / doc["calibration"])
    calib0 = np.concatenate([cal.lever_arm_m, np.radians(cal.boresight_deg)])
    sig = {k.rsplit("_", 1)[0]: (np.radians(v) if k.endswith("_deg") else v) for k, v in doc["sigma"].items()}
    names, tls_polar, tls_cart = read_reference_planes(doc["tls_stations"], doc["planes"], base, sig, str(path))
    stations = []
    for s in doc["stations"]:
        c = read_csv(base / s["returns"], ("scan", "step", "range_m"), ("angle_deg",))
        step = c["step"].astype(np.int64)
        ang = np.radians(c["angle_deg"]) if "angle_deg" in c else (step - HOKUYO_CENTRE) * HOKUYO_INCREMENT
        stations.append(StationReturns(s["name"], c["scan"].astype(np.int64), step,
                                       c["range_m"], np.asarray(s["position_m"], float),
                                       np.radians(np.asarray(s["rpy_deg"], float)), s["crop_steps"], ang))
    return Survey(path, calib0, sig, doc["tie_yaw"], names, tls_polar, tls_cart, stations, doc["assignment"])


def _plane_frames(survey: Survey):
    """Per plane: least-squares plane (n, d) of its TLS points and its in-plane extent."""
    pts = [[] for _ in survey.plane_names]
    if survey.tls_polar is not None:
        xyz = survey.tls_polar.xyz()
        for j in range(len(pts)):
            pts[j].append(xyz[survey.tls_polar.plane == j])
    if survey.tls_cart is not None:
        for j in range(len(pts)):
            pts[j].append(survey.tls_cart.xyz[survey.tls_cart.plane == j])
    out = []
    for j, name in enumerate(survey.plane_names):
        p = np.concatenate(pts[j]) if pts[j] else np.zeros((0, 3))
        if p.shape[0] < 3:
            raise SurveyError(f"{survey.source}: plane {name} has {p.shape[0]} TLS points (need >= 3)")
        c = p.mean(0)
        _, sv, vt = np.linalg.svd(p - c, full_matrices=False)
        if sv[1] < 1e-6 * max(sv[0], 1e-12):
            raise SurveyError(f"{survey.source}: the TLS points of plane {name} lie on a line")
        n = vt[2]
        e1, e2 = vt[0], vt[1]
        u1, u2 = (p - c) @ e1, (p - c) @ e2
        out.append((n, float(n @ c), c, e1, e2, (u1.min(), u1.max()), (u2.min(), u2.max())))
    return out


@dataclass
class Assignment:
    """Averaged observations and the bookkeeping of the assignment."""

    laser: LaserObs
    n_returns: int
    n_assigned: int
    n_robust_rejected: int
    per_plane_station: np.ndarray     # (P, S) raw returns kept


def assign_and_average(survey: Survey) -> Assignment:
    """Assign the raw returns to planes and average them per station and step.

    Per station and step: the returns' median range and mean angle give a representative point,
    georeferenced with the initial calibration and the station pose; the step belongs to the
    nearest plane within ``distance_m`` whose TLS extent (shrunk by ``margin_m``) contains the
    point. The decision is per step, not per return, so that the edge margin does not select
    returns by their noise. Robust fit: returns whose range is off the step's median by more than
    ``robust_k``·1.4826·MAD are dropped, and per station and plane steps whose distance to the
    plane is off the median by more than ``robust_k``·1.4826·MAD (at least ``distance_m``/10)."""
    frames = _plane_frames(survey)
    asg = survey.assignment
    k_rob = asg["robust_k"]
    rs = boresight_matrix(*np.degrees(survey.calib0[3:6]))
    delta = survey.calib0[:3]
    P, S = len(frames), len(survey.stations)
    d_l, a_l, st_l, pl_l, sd_l, sa_l = [], [], [], [], [], []
    n_ret = n_asg = n_rob = 0
    pps = np.zeros((P, S), int)
    for k, st in enumerate(survey.stations):
        ok = np.isfinite(st.range_m) & (st.range_m > 0)
        if st.crop:
            inside = np.zeros_like(ok)
            for lo, hi in st.crop:
                inside |= (st.step >= lo) & (st.step <= hi)
            ok &= inside
        a_all = st.angle if st.angle is not None else (st.step - HOKUYO_CENTRE) * HOKUYO_INCREMENT
        ok &= np.isfinite(a_all)
        rng_, step, a = st.range_m[ok], st.step[ok], a_all[ok]
        n_ret += int(ok.sum())
        if rng_.size == 0:
            continue
        order = np.argsort(step, kind="stable")
        rng_, step, a = rng_[order], step[order], a[order]
        uniq, start, cnt = np.unique(step, return_index=True, return_counts=True)
        med = np.array([np.median(rng_[s0:s0 + c]) for s0, c in zip(start, cnt)])
        inv = np.repeat(np.arange(uniq.size), cnt)
        dev = np.abs(rng_ - med[inv])
        mad = np.array([np.median(dev[s0:s0 + c]) for s0, c in zip(start, cnt)]) * 1.4826
        keep_ret = dev <= np.maximum(k_rob * mad[inv], 1e-4)
        cnt_k = np.bincount(inv, weights=keep_ret, minlength=uniq.size)
        mean_r = np.bincount(inv, weights=rng_ * keep_ret, minlength=uniq.size) / np.maximum(cnt_k, 1)
        mean_a = np.bincount(inv, weights=a * keep_ret, minlength=uniq.size) / np.maximum(cnt_k, 1)
        xs = np.stack([mean_r * np.cos(mean_a), mean_r * np.sin(mean_a), np.zeros_like(mean_a)], 1)
        rb = rotation_from_rpy(*st.rpy).as_matrix()
        x = st.xyz + (delta + xs @ rs.T) @ rb.T
        best = np.full(uniq.size, -1)
        bestd = np.full(uniq.size, np.inf)
        dist_all = np.zeros((P, uniq.size))
        m = asg["margin_m"]
        for j, (n, dj, c, e1, e2, r1, r2) in enumerate(frames):
            dist = x @ n - dj
            dist_all[j] = dist
            u1, u2 = (x - c) @ e1, (x - c) @ e2
            inside = (u1 >= r1[0] + m) & (u1 <= r1[1] - m) & (u2 >= r2[0] + m) & (u2 <= r2[1] - m)
            hit = inside & (np.abs(dist) < asg["distance_m"]) & (np.abs(dist) < bestd)
            best[hit], bestd[hit] = j, np.abs(dist[hit])
        good = (best >= 0) & (cnt_k >= asg["min_scans"])
        n_asg += int(cnt_k[good].sum())
        for j in range(P):
            sel = np.flatnonzero(good & (best == j))
            if sel.size == 0:
                continue
            dd = dist_all[j, sel]
            md = np.median(dd)
            mad_d = 1.4826 * np.median(np.abs(dd - md))
            keep = np.abs(dd - md) <= max(k_rob * mad_d, asg["distance_m"] / 10)
            n_rob += int(cnt_k[sel[~keep]].sum())
            sel = sel[keep]
            pps[j, k] = int(cnt_k[sel].sum())
            d_l.append(mean_r[sel]), a_l.append(mean_a[sel])
            st_l.append(np.full(sel.size, k)), pl_l.append(np.full(sel.size, j))
            sd_l.append(survey.sigma["laser_d"] / np.sqrt(cnt_k[sel]))
            sa_l.append(survey.sigma["laser_a"] / np.sqrt(cnt_k[sel]))
        n_rob += int((~keep_ret & good[inv]).sum())
    if not d_l:
        raise SurveyError(f"{survey.source}: no return was assigned to any plane (check the initial "
                          "calibration, the station poses and assignment.distance_m)")
    laser = LaserObs(*(np.concatenate(v) for v in (d_l, a_l, st_l, pl_l, sd_l, sa_l)))
    return Assignment(laser, n_ret, n_asg, n_rob, pps)


def survey_problem(survey: Survey) -> tuple[CalibrationProblem, Assignment]:
    """The calibration problem of a survey (planes' approximate values from the TLS fit)."""
    asg = assign_and_average(survey)
    frames = _plane_frames(survey)
    sig = survey.sigma
    sxyz = np.array([s.sigma_xyz if s.sigma_xyz is not None else np.full(3, sig["pose_xyz"])
                     for s in survey.stations], float)
    srpy = np.array([s.sigma_rpy if s.sigma_rpy is not None else
                     np.array([sig["pose_rp"], sig["pose_rp"], sig["pose_yaw"]]) for s in survey.stations], float)
    poses = StationPoses(np.array([s.xyz for s in survey.stations]), np.array([s.rpy for s in survey.stations]),
                         sxyz, srpy, [s.name for s in survey.stations])
    prob = CalibrationProblem(asg.laser, poses, np.array([f[0] for f in frames]), np.array([f[1] for f in frames]),
                              survey.calib0, tls_polar=survey.tls_polar, tls_cart=survey.tls_cart,
                              plane_names=list(survey.plane_names), tie_yaw=survey.tie_yaw)
    return prob, asg


def find_static_windows(t_s: np.ndarray, xyz_m: np.ndarray, rpy_rad: np.ndarray, *,
                        max_speed_mps: float = 0.02, max_rate_dps: float = 0.5,
                        min_duration_s: float = 30.0, smooth_s: float = 1.0) -> list[tuple[float, float]]:
    """Time windows [s] where a trajectory stands still (speed and attitude rate below the
    thresholds, after a moving average over ``smooth_s``), at least ``min_duration_s`` long:
    the static stations of a calibration survey."""
    t = np.asarray(t_s, float)
    if t.size < 3:
        return []
    dt = np.gradient(t)
    v = np.linalg.norm(np.gradient(np.asarray(xyz_m, float), axis=0), axis=1) / dt
    ang = np.unwrap(np.asarray(rpy_rad, float), axis=0)
    w = np.degrees(np.linalg.norm(np.gradient(ang, axis=0), axis=1) / dt)
    n = max(1, int(round(smooth_s / np.median(dt))))
    ker = np.ones(n) / n
    still = (np.convolve(v, ker, "same") < max_speed_mps) & (np.convolve(w, ker, "same") < max_rate_dps)
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]])))
    for s, e in zip(edges[::2], edges[1::2]):
        if t[e - 1] - t[s] >= min_duration_s:
            out.append((float(t[s]), float(t[e - 1])))
    return out


def write_survey(fs, out_dir: str | Path, *, scans: int = 20, seed: int = 1,
                 calib_offset=(0.02, -0.015, 0.01, 0.4, -0.3, 0.5), background: float = 0.6) -> Path:
    """Write a simulated calibration survey of a field (``field.FieldSpec``) in the SURVEY.yaml
    format: ``scans`` raw scans per station whose range noise is σd·√scans (so that the per-step
    mean has the field's σd), background returns (8–25 m) on ``background`` of the other steps,
    noisy TLS polar observations and station poses (the field's truth_sigma), and an initial
    calibration off the truth by ``calib_offset`` (m, m, m, deg, deg, deg). The measured angle of
    every return (``angle_deg``) carries noise σa·√scans. Returns the path of SURVEY.yaml."""
    import yaml

    from mls_georef.calibrate.field import station_returns, tls_points, step_angles
    from mls_georef.calibration import Calibration, dump_calibration
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    ts = fs.truth_sigma
    off = np.asarray(calib_offset, float)
    cal0 = Calibration(fs.lever_arm + off[:3], np.degrees(fs.boresight) + off[3:])
    dump_calibration(cal0, out / "initial_calibration.yaml", comment="initial (approximate) calibration")
    se, ze, re, pl, pos, rot = tls_points(fs)
    se = se + rng.normal(0, ts["tls_se"], se.size)
    ze = ze + rng.normal(0, ts["tls_ze"], ze.size)
    re = re + rng.normal(0, ts["tls_re"], re.size)
    planes = []
    for j, p in enumerate(fs.planes):
        m = pl == j
        write_csv(out / "planes" / f"{p.name}.csv", {"se_m": se[m], "ze_deg": np.degrees(ze[m]),
                                                     "re_deg": np.degrees(re[m])}, "%.10g")
        planes.append({"name": p.name, "tls_station": "TLS1", "tls_polar": f"planes/{p.name}.csv"})
    stations = []
    nsteps = step_angles().size
    for k, name in enumerate(fs.station_names):
        d, a, _ = station_returns(fs, k)
        steps = np.rint(a / (2 * np.pi / 1440)).astype(int) + 540
        other = np.setdiff1d(np.arange(nsteps), steps)
        bg = other[rng.random(other.size) < background]
        bg_r = rng.uniform(8, 25, bg.size)
        sc_l, st_l, r_l, a_l = [], [], [], []
        a_bg = (bg - 540) * (2 * np.pi / 1440)
        for s in range(scans):
            sc_l.append(np.full(steps.size + bg.size, s))
            st_l.append(np.concatenate([steps, bg]))
            a_l.append(np.degrees(np.concatenate([a + rng.normal(0, ts["laser_a"] * np.sqrt(scans), a.size), a_bg])))
            r_l.append(np.concatenate([d + rng.normal(0, ts["laser_d"] * np.sqrt(scans), d.size),
                                       bg_r + rng.normal(0, 0.02, bg.size)]))
        write_csv(out / "stations" / f"{name}.csv", {"scan": np.concatenate(sc_l), "step": np.concatenate(st_l),
                                                     "range_m": np.concatenate(r_l),
                                                     "angle_deg": np.concatenate(a_l)}, "%.7f")
        xyz = fs.station_xyz[k] + rng.normal(0, ts["pose_xyz"], 3)
        rpy = fs.station_rpy[k] + rng.normal(0, 1, 3) * [ts["pose_rp"], ts["pose_rp"], ts["pose_yaw"]]
        stations.append({"name": name, "position_m": [float(v) for v in xyz],
                         "rpy_deg": [float(v) for v in np.degrees(rpy)], "returns": f"stations/{name}.csv"})
    sg = fs.sigma
    doc = {"mls_calibration_survey": {
        "version": 1, "calibration": "initial_calibration.yaml",
        "sigma": {"laser_d_m": float(sg["laser_d"] * np.sqrt(scans)),
                  "laser_a_deg": float(np.degrees(sg["laser_a"]) * np.sqrt(scans)),
                  "tls_se_m": float(sg["tls_se"]), "tls_ze_deg": float(np.degrees(sg["tls_ze"])),
                  "tls_re_deg": float(np.degrees(sg["tls_re"])), "pose_xyz_m": float(sg["pose_xyz"]),
                  "pose_rp_deg": float(np.degrees(sg["pose_rp"])), "pose_yaw_deg": float(np.degrees(sg["pose_yaw"]))},
        "tie_yaw": bool(fs.tie_yaw),
        "tls_stations": [{"name": "TLS1", "position_m": [float(v) for v in pos],
                          "rpy_deg": [0.0, 0.0, float(fs.tls["yaw_deg"])]}],
        "planes": planes, "stations": stations,
        "assignment": {"distance_m": 0.15, "margin_m": 0.03, "robust_k": 3.0, "min_scans": 1},
    }}
    path = out / "survey.yaml"
    path.write_text("# simulated calibration survey of field '%s' (mls calibrate simulate --write-survey)\n"
                    % fs.name + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), encoding="utf-8")
    return path
