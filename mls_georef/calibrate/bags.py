"""Bag input of ``mls calibrate run``: static stations of recorded (or simulated) calibration surveys.

``mls calibrate run BAG [BAG ...] --planes PLANES.yaml -o OUT`` turns bags into the same
:class:`~mls_georef.calibrate.survey.Survey` the SURVEY.yaml path builds, then runs the same
assignment, adjustment, VCE and report:

1. **Trajectory** per bag: ``mls_fusion.offline.run_bag`` (the smoothed fusion trajectory, with its
   covariance), or with ``truth_poses`` the bag's ``/truth/odometry`` (simulations, for debugging).
2. **Station windows**: found automatically where the trajectory stands still
   (:func:`~mls_georef.calibrate.survey.find_static_windows`: speed < ``max_speed_mps``, attitude
   rate < ``max_rate_dps``, at least ``min_still_s`` long), each trimmed by ``trim_s`` at both ends;
   or given in WINDOWS.yaml (below).
3. **Station pose**: one averaged static pose per window: base_link position = mean of the
   trajectory positions [m, map ENU]; attitude = the chordal mean of R_b^map, as roll/pitch/yaw
   [rad]. Its σ: the trajectory's covariance at the window's middle (the pose error of a station is
   ONE replicate shared by all its scans, so it is not divided by the number of epochs); the
   attitude covariance δθ (n-frame rotation vector) is carried to roll/pitch/yaw through the
   Jacobian of the Euler angles; only the diagonal is used. Floors ``pose_sigma_floor`` keep a
   near-perfect (simulated) trajectory from dominating the weights. With truth poses the σ are the
   ``truth_pose_sigma`` values, or with ``pose_noise`` = (σxyz, σφθ, σψ) a station pose error is
   drawn per station and group (the survey simulator's pose errors, e.g. the paper's Table 1) and
   those σ are the a-priori σ.
4. **Returns**: every ``/scan`` whose stamp lies in the window: (scan index, step, range [m],
   step angle a = angle_min + step·angle_increment [rad]); NaN / out-of-limits ranges are dropped.

The map frame (ENU at the map origin) is the field frame: a calibration field is a few tens of
metres across, where R_n^map differs from the identity by < 0.001° (observations.py).

PLANES.yaml (the reference planes; paths relative to the file; written by ``mls calibrate
simulate-tls``)::

    mls_reference_planes:
      version: 1
      sigma: {tls_se_m: 0.0011, tls_ze_deg: 0.0032, tls_re_deg: 0.0051}   # a-priori TLS 1-σ
      tls_stations:
        - {name: TLS1, position_m: [0, 0, 1.6], rpy_deg: [0, 0, 0]}   # georeferenced, map ENU
      planes:
        - {name: P1, tls_station: TLS1, tls_polar: planes/P1.csv}     # se_m, ze_deg, re_deg
        - {name: P2, tls_xyz: planes/P2.csv}  # x_m,y_m,z_m[,cxx_m2,cxy_m2,cxz_m2,cyy_m2,cyz_m2,czz_m2]

WINDOWS.yaml (optional; times in seconds since the first message of the bag)::

    mls_calibration_stations:
      version: 1
      stations:
        - {name: ST1, start_s: 2.0, end_s: 10.0}              # the first (or only) bag
        - {name: ST2, bag: survey2, start_s: 4.0, end_s: 12.0}   # bag: the bag's directory name
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mls import contract
from mls.errors import MlsError
from mls.schema import Field, ListOf, load_yaml, validate
from mls_georef.calibrate.survey import (StationReturns, Survey, find_static_windows,
                                         read_reference_planes)


class BagSurveyError(MlsError):
    """A calibration bag, its PLANES.yaml or WINDOWS.yaml cannot be used (names the file)."""


PLANES_SCHEMA = {
    "mls_reference_planes": {
        "version": Field("int", min=1, max=1),
        "sigma": {"tls_se_m": Field("float", min=1e-9), "tls_ze_deg": Field("float", min=1e-9),
                  "tls_re_deg": Field("float", min=1e-9)},
        "tls_stations": ListOf({"name": Field("str"), "position_m": Field("vec3"),
                                "rpy_deg": Field("vec3", default=[0.0, 0.0, 0.0])}),
        "planes": ListOf({"name": Field("str"), "tls_station": Field("str", default=""),
                          "tls_polar": Field("str", default=""), "tls_xyz": Field("str", default="")},
                         min_items=1),
    }
}

WINDOWS_SCHEMA = {
    "mls_calibration_stations": {
        "version": Field("int", min=1, max=1),
        "stations": ListOf({"name": Field("str"), "bag": Field("str", default=""),
                            "start_s": Field("float", min=0.0), "end_s": Field("float", min=0.0)}, min_items=1),
    }
}


@dataclass
class BagOptions:
    """How stations are taken from bags. σ are SI (m, rad); laser σ are per RAW return."""

    truth_poses: bool = False
    min_still_s: float = 4.0
    max_speed_mps: float = 0.01
    max_rate_dps: float = 0.3
    trim_s: float = 0.5
    laser_d: float = 0.01
    laser_a: float = np.radians(0.01)
    pose_sigma_floor: tuple = (0.001, np.radians(0.005), np.radians(0.005))    # xyz, roll/pitch, yaw
    truth_pose_sigma: tuple = (0.001, np.radians(0.005), np.radians(0.01))
    pose_noise: tuple | None = None     # (σxyz [m], σφθ [rad], σψ [rad]): drawn per station onto truth poses
    seed: int = 1
    tie_yaw: bool = False
    assignment: dict = field(default_factory=lambda: {"distance_m": 0.10, "margin_m": 0.03,
                                                      "robust_k": 3.0, "min_scans": 1})


@dataclass
class StationInfo:
    """Where a station came from (for the report)."""

    name: str
    bag: str
    start_s: float          # since the bag's first message
    end_s: float
    n_scans: int
    n_epochs: int


def load_planes(path: str | Path):
    """PLANES.yaml -> (plane names, TlsPolarObs | None, TlsCartesianObs | None, TLS σ dict (SI))."""
    path = Path(path)
    if not path.is_file():
        raise BagSurveyError(f"{path}: no such PLANES.yaml")
    doc = validate(load_yaml(path), PLANES_SCHEMA, str(path))["mls_reference_planes"]
    sig = {k.rsplit("_", 1)[0]: (np.radians(v) if k.endswith("_deg") else v) for k, v in doc["sigma"].items()}
    names, pol, cart = read_reference_planes(doc["tls_stations"], doc["planes"], path.parent, sig, str(path))
    return names, pol, cart, sig


def load_windows(path: str | Path, bags: list[Path]) -> dict[int, list[tuple[str, float, float]]]:
    """WINDOWS.yaml -> {bag index: [(name, start_s, end_s)]} (seconds since the bag's start)."""
    path = Path(path)
    doc = validate(load_yaml(path), WINDOWS_SCHEMA, str(path))["mls_calibration_stations"]
    names = [Path(b).name for b in bags]
    out: dict[int, list] = {}
    for i, s in enumerate(doc["stations"]):
        where = f"{path}: stations[{i}] ({s['name']})"
        if s["end_s"] <= s["start_s"]:
            raise BagSurveyError(f"{where}: end_s must be after start_s")
        if s["bag"]:
            if s["bag"] not in names:
                raise BagSurveyError(f"{where}: bag '{s['bag']}' is none of the bags given ({', '.join(names)})")
            k = names.index(s["bag"])
        elif len(bags) > 1:
            raise BagSurveyError(f"{where}: name its bag (bag: NAME) when several bags are given")
        else:
            k = 0
        out.setdefault(k, []).append((s["name"], s["start_s"], s["end_s"]))
    return out


# ---------------------------------------------------------------------------------------------
def _trajectory(bag_path: Path, truth_poses: bool):
    """(t_ns, pos_map (N,3), R_b^map (N,3,3), cov_pos | None, cov_att | None) of a bag."""
    from mls.bags import open_bag
    from mls.messages import stamp_ns
    if truth_poses:
        with open_bag(bag_path) as bag:
            if contract.TRUTH_ODOMETRY.name not in bag.topics:
                raise BagSurveyError(f"{bag_path}: --truth-poses needs {contract.TRUTH_ODOMETRY.name} "
                                     "(a simulated bag)")
            t, p, q = [], [], []
            for _, _, m in bag.messages(topics=[contract.TRUTH_ODOMETRY.name]):
                t.append(stamp_ns(m))
                pp, qq = m.pose.pose.position, m.pose.pose.orientation
                p.append((pp.x, pp.y, pp.z)), q.append((qq.x, qq.y, qq.z, qq.w))
        if not t:
            raise BagSurveyError(f"{bag_path}: {contract.TRUTH_ODOMETRY.name} is empty")
        return (np.asarray(t, np.int64), np.asarray(p, float), Rotation.from_quat(q).as_matrix(), None, None)
    from mls_fusion.offline import run_bag
    res = run_bag(bag_path, progress=False)
    tr = res.trajectory
    return tr.t_ns, tr.pos_map, tr.att_bmap().as_matrix(), tr.cov_pos, tr.cov_att


def _rpy(r: np.ndarray) -> np.ndarray:
    """roll, pitch, yaw [rad] of R = Rz(yaw)Ry(pitch)Rx(roll) (N, 3, 3) -> (N, 3)."""
    return Rotation.from_matrix(r).as_euler("ZYX")[..., ::-1]


def _att_sigma_rpy(r_mean: np.ndarray, cov_att: np.ndarray) -> np.ndarray:
    """σ of roll, pitch, yaw [rad] of R_true = Exp(δθ)·R with Cov(δθ) = cov_att (n-frame)."""
    eps = 1e-6
    base = _rpy(r_mean[None])[0]
    jac = np.empty((3, 3))
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        diff = _rpy((Rotation.from_rotvec(d).as_matrix() @ r_mean)[None])[0] - base
        jac[:, i] = (diff + np.pi) % (2 * np.pi) - np.pi
    jac /= eps
    return np.sqrt(np.clip(np.diag(jac @ cov_att @ jac.T), 0, None))


def station_pose(t_ns, pos, r_bmap, cov_pos, cov_att, t0_ns: int, t1_ns: int, opt: BagOptions):
    """Averaged pose of a window: (xyz [m], rpy [rad], σxyz (3,) [m], σrpy (3,) [rad], epochs)."""
    m = (t_ns >= t0_ns) & (t_ns <= t1_ns)
    n = int(m.sum())
    if n == 0:
        return None
    xyz = pos[m].mean(0)
    r_mean = Rotation.from_matrix(r_bmap[m]).mean().as_matrix()
    rpy = _rpy(r_mean[None])[0]
    if cov_pos is None or cov_att is None:
        s = opt.truth_pose_sigma
        return xyz, rpy, np.full(3, s[0]), np.array([s[1], s[1], s[2]]), n
    mid = np.flatnonzero(m)[n // 2]
    sxyz = np.sqrt(np.clip(np.diag(cov_pos[mid]), 0, None))
    srpy = _att_sigma_rpy(r_mean, cov_att[mid])
    f = opt.pose_sigma_floor
    return xyz, rpy, np.maximum(sxyz, f[0]), np.maximum(srpy, [f[1], f[1], f[2]]), n


def read_scans(bag_path: Path, windows_ns: list[tuple[int, int]]):
    """Returns of the scans stamped inside each window: per window (scan index, step, range [m],
    angle [rad]) arrays; ranges outside [range_min, range_max] or not finite are dropped."""
    from mls.bags import open_bag
    from mls.messages import stamp_ns
    out = [([], [], [], []) for _ in windows_ns]
    counts = [0] * len(windows_ns)
    if not windows_ns:
        return [], counts
    lo, hi = min(w[0] for w in windows_ns), max(w[1] for w in windows_ns)
    starts = np.array([w[0] for w in windows_ns])
    ends = np.array([w[1] for w in windows_ns])
    with open_bag(bag_path) as bag:
        if contract.SCAN.name not in bag.topics:
            raise BagSurveyError(f"{bag_path}: no {contract.SCAN.name} topic in the bag")
        for _, _, msg in bag.messages(topics=[contract.SCAN.name]):
            t = stamp_ns(msg)
            if t < lo or t > hi:
                continue
            k = np.flatnonzero((starts <= t) & (ends >= t))
            if k.size == 0:
                continue
            k = int(k[0])
            r = np.asarray(msg.ranges, float)
            step = np.arange(r.size)
            ok = np.isfinite(r) & (r >= msg.range_min) & (r <= msg.range_max)
            a = msg.angle_min + step * msg.angle_increment
            o = out[k]
            o[0].append(np.full(int(ok.sum()), counts[k])), o[1].append(step[ok])
            o[2].append(r[ok]), o[3].append(a[ok])
            counts[k] += 1
    res = []
    for o in out:
        if o[0]:
            res.append((np.concatenate(o[0]).astype(np.int64), np.concatenate(o[1]).astype(np.int64),
                        np.concatenate(o[2]), np.concatenate(o[3])))
        else:
            res.append((np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0)))
    return res, counts


def initial_calibration(bags: list[Path], path: Path | None) -> np.ndarray:
    """(Δ [m], α β γ [rad]) from INITIAL.yaml, else the first bag's mls.calibration metadata."""
    from mls.bags import open_bag
    from mls_georef.calibration import load_calibration, parse_calibration
    if path is not None:
        cal = load_calibration(path)
    else:
        with open_bag(bags[0]) as bag:
            txt = bag.custom_data.get(contract.META_CALIBRATION)
        if not txt:
            raise BagSurveyError(f"{bags[0]}: no {contract.META_CALIBRATION} metadata: give the initial "
                                 "calibration with --calibration INITIAL.yaml")
        cal = parse_calibration(txt, f"{bags[0]}: {contract.META_CALIBRATION}")
    return np.concatenate([cal.lever_arm_m, np.radians(cal.boresight_deg)])


def bag_survey(bags: list[str | Path], planes_path: str | Path, *, windows_path: str | Path | None = None,
               calibration_path: str | Path | None = None,
               opt: BagOptions | None = None) -> tuple[Survey, list[StationInfo]]:
    """A :class:`Survey` from bags: stations (automatic or WINDOWS.yaml), averaged poses, their
    returns, the reference planes of PLANES.yaml. Raises BagSurveyError naming the bag/file."""
    from mls.bags import open_bag
    opt = opt or BagOptions()
    bags = [Path(b) for b in bags]
    for b in bags:
        if not b.exists():
            raise BagSurveyError(f"{b}: no such bag")
    names, pol, cart, tls_sig = load_planes(planes_path)
    calib0 = initial_calibration(bags, Path(calibration_path) if calibration_path else None)
    given = load_windows(windows_path, bags) if windows_path else None
    stations: list[StationReturns] = []
    infos: list[StationInfo] = []
    rng = np.random.default_rng(opt.seed)
    for ib, bp in enumerate(bags):
        with open_bag(bp) as bag:
            t_start = bag.start_ns
        t_ns, pos, rb, cp, ca = _trajectory(bp, opt.truth_poses)
        if given is not None:
            wins = [(n, t_start + int(a * 1e9), t_start + int(e * 1e9)) for n, a, e in given.get(ib, [])]
        else:
            t_s = (t_ns - t_ns[0]) * 1e-9
            found = find_static_windows(t_s, pos, _rpy(rb), max_speed_mps=opt.max_speed_mps,
                                        max_rate_dps=opt.max_rate_dps, min_duration_s=opt.min_still_s + 2 * opt.trim_s)
            pre = f"{bp.name}:" if len(bags) > 1 else ""
            wins = [(f"{pre}ST{k + 1}", int(t_ns[0] + (a + opt.trim_s) * 1e9), int(t_ns[0] + (e - opt.trim_s) * 1e9))
                    for k, (a, e) in enumerate(found)]
        scans, counts = read_scans(bp, [(w[1], w[2]) for w in wins])
        for (name, a, e), sc, nsc in zip(wins, scans, counts):
            pose = station_pose(t_ns, pos, rb, cp, ca, a, e, opt)
            if pose is None:
                raise BagSurveyError(f"{bp}: station {name} ({(a - t_start) * 1e-9:.1f}-{(e - t_start) * 1e-9:.1f} s): "
                                     "the trajectory does not cover it")
            if nsc == 0:
                raise BagSurveyError(f"{bp}: station {name} ({(a - t_start) * 1e-9:.1f}-{(e - t_start) * 1e-9:.1f} s): "
                                     f"no {contract.SCAN.name} in the window")
            xyz, rpy, sx, sr, nep = pose
            if opt.truth_poses and opt.pose_noise is not None:
                sxyz, srp, syaw = opt.pose_noise
                sx, sr = np.full(3, sxyz), np.array([srp, srp, syaw])
                xyz = xyz + rng.normal(0, 1, 3) * sx
                rpy = rpy + rng.normal(0, 1, 3) * sr
            stations.append(StationReturns(name, sc[0], sc[1], sc[2], xyz, rpy, None, sc[3], sx, sr))
            infos.append(StationInfo(name, bp.name, (a - t_start) * 1e-9, (e - t_start) * 1e-9, nsc, nep))
    if not stations:
        raise BagSurveyError(f"{', '.join(map(str, bags))}: no static station found (the trajectory never "
                             f"stands still for {opt.min_still_s:.1f} s; lower --min-still-s or give --stations "
                             "WINDOWS.yaml)")
    sigma = {"laser_d": opt.laser_d, "laser_a": opt.laser_a, **tls_sig,
             "pose_xyz": opt.pose_sigma_floor[0], "pose_rp": opt.pose_sigma_floor[1],
             "pose_yaw": opt.pose_sigma_floor[2]}
    survey = Survey(Path(planes_path), calib0, sigma, opt.tie_yaw, names, pol, cart, stations, dict(opt.assignment))
    return survey, infos
