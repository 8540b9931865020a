"""The simulator pipeline: scenario -> truth motion -> sensor streams -> one rosbag2 bag.

:func:`simulate` reads like the table of contents of a simulated recording; :func:`truth_trajectory`
gives the truth as :class:`mls.trajectory.Trajectory` at any stamps; :func:`sensor_streams` gives the
per-sensor event streams (numpy arrays) without writing a bag.
"""
from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
import yaml

from mls import contract
from mls import messages as M
from mls.bags import BagWriter
from mls.config import system_from_dict
from mls.errors import MlsError
from mls.progress import Progress
from mls.trajectory import Trajectory

from mls.cdr import CdrTemplate
from mls_sim.scenario import Scenario, load_scenario, scenario_from_dict
from mls_sim.scene import Scene
from mls_sim.sensors import (CompassStream, GnssStream, ImuStream, MagStream, TimingStream, dipole_field,
                             gnss_streams, imu_stream, mag_stream, scan_chunks, timing_stream)
from mls_sim.trajectory import TruthMotion

NS = 1_000_000_000
RAW_TOPICS = (contract.SCAN, contract.IMU_RAW, contract.IMU_MAG, contract.GNSS_FIX, contract.GNSS_BASELINE,
              contract.GNSS_HEADING, contract.TIME_PPS, contract.TIME_SCS)


@dataclass
class SimResult:
    """What :func:`simulate` wrote: the bag, the simulated span and per-topic counts and rates."""

    out: Path
    duration_s: float
    counts: dict[str, int]
    rates_hz: dict[str, float]
    size_bytes: int
    mean_range_m: float
    return_fraction: float
    elapsed_s: float
    seed: int
    scenario: Scenario = field(repr=False)

    def summary(self) -> str:
        lines = [f"wrote {self.out} ({self.size_bytes / 1e6:.1f} MB) in {self.elapsed_s:.1f} s",
                 f"  simulated {self.duration_s:.1f} s of data, seed {self.seed}, scenario {self.scenario.source}"]
        for name, n in self.counts.items():
            lines.append(f"  {name:<18} {n:>7} messages  {self.rates_hz.get(name, 0.0):7.2f} Hz")
        lines.append(f"  scans: mean range {self.mean_range_m:.2f} m, {100 * self.return_fraction:.1f} % of steps return")
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
def resolve_scenario(scenario: Scenario | dict | str | Path | None, duration_s: float | None = None,
                     seed: int | None = None) -> Scenario:
    """A Scenario from a Scenario, a dict, a path (None: the default scenario), with overrides."""
    if isinstance(scenario, Scenario):
        sc = scenario
    elif isinstance(scenario, dict):
        sc = scenario_from_dict(scenario)
    else:
        sc = load_scenario(scenario)
    return sc.with_overrides(duration_s, seed)


def truth_motion(scenario: Scenario) -> TruthMotion:
    """The analytic truth of a scenario (spline of base_link position and R_b^map)."""
    return TruthMotion.from_walk(scenario["walk"], scenario.origin, scenario.start_ns)


def sim_duration(scenario: Scenario, motion: TruthMotion) -> float:
    d = scenario["duration_s"]
    return motion.duration_s if d is None else min(float(d), motion.duration_s)


def truth_trajectory(scenario: Scenario | dict | str | Path | None = None, t_ns=None,
                     rate_hz: float = 200.0) -> Trajectory:
    """The truth as mls.trajectory.Trajectory at stamps t_ns (default: a rate_hz grid of the time
    base over the simulated span). Exact at the given stamps (the spline, not an interpolation)."""
    sc = resolve_scenario(scenario)
    motion = truth_motion(sc)
    if t_ns is None:
        t_ns = truth_stamps(sc, motion, rate_hz)
    return motion.trajectory(t_ns)


def truth_stamps(scenario: Scenario, motion: TruthMotion, rate_hz: float = 200.0) -> np.ndarray:
    per = int(round(NS / rate_hz))
    start = motion.start_ns
    end = start + int(round(sim_duration(scenario, motion) * NS))
    return np.arange(-(-start // per) * per, end + 1, per, dtype=np.int64)


@dataclass
class Streams:
    """Per-sensor event streams of a scenario (see mls_sim.sensors); scans come lazily per chunk."""

    scenario: Scenario
    motion: TruthMotion
    scene: Scene
    duration_s: float
    imu: ImuStream
    mag: MagStream
    gnss: GnssStream
    compass: CompassStream
    timing: TimingStream

    noise: bool = True

    def scans(self, scans_per_chunk: int = 40, every: int = 1):
        """Scan chunks (mls_sim.sensors.ScanChunk) in time order; every: each n-th rotation only."""
        sc = self.scenario
        return scan_chunks(self.motion, self.scene, sc["hokuyo"], sc["calibration"], self.duration_s,
                           sc["seed"], self.noise, scans_per_chunk, every)


def sensor_streams(scenario: Scenario | dict | str | Path | None = None, duration_s: float | None = None,
                   seed: int | None = None, noise: bool = True) -> Streams:
    """All sensor event streams of a scenario (noise off gives the ideal measurements)."""
    sc = resolve_scenario(scenario, duration_s, seed)
    motion = truth_motion(sc)
    dur = sim_duration(sc, motion)
    s = sc["seed"]
    imu = imu_stream(motion, sc["imu"], sc["timing"], dur, s, noise)
    mag = mag_stream(motion, sc["magnetometer"], sc["timing"], dur, s, noise)
    fix, comp = gnss_streams(motion, sc["gnss"], dur, s, noise)
    tim = timing_stream(motion, sc["hokuyo"], sc["timing"], sc["leap_seconds"], dur, s, noise)
    return Streams(sc, motion, sc.scene, dur, imu, mag, fix, comp, tim, noise)


# --------------------------------------------------------------------------------------------- metadata
def system_yaml(sc: Scenario) -> str:
    """The system YAML (valid for mls.config) of the simulated unit."""
    g, m, i, h = sc["gnss"], sc["magnetometer"], sc["imu"], sc["hokuyo"]
    mean_dist = dipole_field(np.asarray(m["dipole_am2"], float), m["position_m"])
    doc = {
        "map": {"origin": sc.origin.as_dict()},
        "gnss": {"antenna_lever_arm_m": list(g["antenna_lever_arm_m"]), "baseline_body_m": list(g["baseline_body_m"]),
                 "phase_centre_offset_m": [0.0, 0.0, 0.0], "datum": "WGS84", "leap_seconds": sc["leap_seconds"]},
        "magnetometer": {"declination_deg": m["declination_deg"],
                         # what a hard-iron calibration finds: the offset plus the IMU dipole's mean field
                         "hard_iron_t": [float(v) for v in np.asarray(m["hard_iron_ut"]) * 1e-6 + mean_dist],
                         "mounting_rpy_deg": [0.0, 0.0, 0.0]},
        "hokuyo": {"scs_phase_s": h["scs_phase_s"]},
        "imu": {k: i[k] for k in ("gyro_arw_deg_rth", "accel_vrw_m_s_rth", "gyro_bias_instability_deg_h",
                                  "accel_bias_instability_mg", "gyro_bias_turn_on_deg_h", "accel_bias_turn_on_mg",
                                  "bias_correlation_time_s")} | {"latency_s": 0.0, "mounting_rpy_deg": [0.0, 0.0, 0.0]},
        "calibration": None,
    }
    system_from_dict(doc, "simulated system")   # the simulator only writes what mls.config accepts
    return yaml.safe_dump(doc, sort_keys=False)


def calibration_yaml(lever, bore, sigma: dict) -> str:
    doc = {"mls_calibration": {
        "version": 1,
        "lever_arm_m": {"x": float(lever[0]), "y": float(lever[1]), "z": float(lever[2])},
        "boresight_deg": {"alpha": float(bore[0]), "beta": float(bore[1]), "gamma": float(bore[2])},
        "sigma": {k: float(v) for k, v in sigma.items()},
        "correlation": None}}
    return yaml.safe_dump(doc, sort_keys=False)


def custom_data(sc: Scenario) -> dict[str, str]:
    c = sc["calibration"]
    lever_b = c["believed_lever_arm_m"] or c["lever_arm_m"]
    bore_b = c["believed_boresight_deg"] or c["boresight_deg"]
    return {
        contract.META_SYSTEM: system_yaml(sc),
        contract.META_CALIBRATION: calibration_yaml(lever_b, bore_b, c["sigma"]),
        contract.META_TRUTH_CALIBRATION: calibration_yaml(c["lever_arm_m"], c["boresight_deg"], c["sigma"]),
        contract.META_MAP_ORIGIN: yaml.safe_dump(sc.origin.as_dict(), sort_keys=False),
        contract.META_SCENE: sc.scene.to_yaml(),
        contract.META_SCENARIO: sc.to_yaml(),
    }


# --------------------------------------------------------------------------------------------- messages
def _chunked(n: int, size: int = 4000):
    for c0 in range(0, n, size):
        yield slice(c0, min(n, c0 + size))


def _imu_msgs(s: ImuStream, p: dict) -> Iterator[tuple[int, str, Any]]:
    dt = s.interval_s
    gv = (p["gyro_arw_deg_rth"] * math.pi / 180 / 60) ** 2 / dt
    av = (p["accel_vrw_m_s_rth"] / 60) ** 2 / dt
    tpl = CdrTemplate(lambda t, v: M.imu(t, (v["gx"], v["gy"], v["gz"]), (v["ax"], v["ay"], v["az"]),
                                         gyro_cov=(gv, gv, gv), accel_cov=(av, av, av)),
                      contract.IMU_RAW.msgtype, ["gx", "gy", "gz", "ax", "ay", "az"])
    for sl in _chunked(len(s.t_ns)):
        g, a = s.gyro[sl], s.accel[sl]
        raw = tpl.encode(s.t_ns[sl], {"gx": g[:, 0], "gy": g[:, 1], "gz": g[:, 2],
                                      "ax": a[:, 0], "ay": a[:, 1], "az": a[:, 2]})
        for r, b in zip(s.recv_ns[sl].tolist(), raw):
            yield r, contract.IMU_RAW.name, b


def _mag_msgs(s: MagStream, p: dict) -> Iterator[tuple[int, str, Any]]:
    v = (p["noise_ut"] * 1e-6) ** 2
    tpl = CdrTemplate(lambda t, x: M.magnetic_field(t, (x["x"], x["y"], x["z"]), (v, v, v)),
                      contract.IMU_MAG.msgtype, ["x", "y", "z"])
    for sl in _chunked(len(s.t_ns)):
        f = s.field_t[sl]
        raw = tpl.encode(s.t_ns[sl], {"x": f[:, 0], "y": f[:, 1], "z": f[:, 2]})
        for r, b in zip(s.recv_ns[sl].tolist(), raw):
            yield r, contract.IMU_MAG.name, b


def _gnss_msgs(s: GnssStream) -> Iterator[tuple[int, str, Any]]:
    for k in np.argsort(s.recv_ns, kind="stable"):
        yield int(s.recv_ns[k]), contract.GNSS_FIX.name, M.nav_sat_fix(
            int(s.t_ns[k]), s.lat_deg[k], s.lon_deg[k], s.h_m[k], s.sigma_enu_m[k] ** 2,
            status=M.NAVSAT_STATUS_GBAS, cov_type=M.COV_DIAGONAL_KNOWN)


def _compass_msgs(s: CompassStream) -> Iterator[tuple[int, str, Any]]:
    from scipy.spatial.transform import Rotation

    v = s.sigma_m**2
    quat = Rotation.from_euler("xyz", s.rpy).as_quat() if len(s.t_ns) else np.zeros((0, 4))
    for k in np.argsort(s.recv_ns, kind="stable"):
        t, r = int(s.t_ns[k]), int(s.recv_ns[k])
        yield r, contract.GNSS_BASELINE.name, M.baseline(t, s.vec_enu_m[k], (v, v, v))
        yield r, contract.GNSS_HEADING.name, M.imu(t, None, None, orientation_xyzw=quat[k],
                                                   orientation_cov=s.rpy_var[k])


def _timing_msgs(s: TimingStream) -> Iterator[tuple[int, str, Any]]:
    for k in range(len(s.pps_ns)):
        yield int(s.pps_recv_ns[k]), contract.TIME_PPS.name, M.time_reference(
            int(s.pps_stamp_ns[k]), int(s.pps_ns[k]), f"pps:{int(s.pps_index[k])}")


def _scs_msgs(s: TimingStream) -> Iterator[tuple[int, str, Any]]:
    for k in range(len(s.scs_ns)):
        yield int(s.scs_recv_ns[k]), contract.TIME_SCS.name, M.time_reference(
            int(s.scs_stamp_ns[k]), int(s.scs_ns[k]), f"scs:{int(s.scs_counter[k])}")


_ODOM_SLOTS = ["px", "py", "pz", "qx", "qy", "qz", "qw", "vx", "vy", "vz", "wx", "wy", "wz"]


def _odom_template() -> CdrTemplate:
    return CdrTemplate(lambda t, v: M.odometry(t, (v["px"], v["py"], v["pz"]), (v["qx"], v["qy"], v["qz"], v["qw"]),
                                               frame_id=contract.Frame.MAP, linear_velocity=(v["vx"], v["vy"], v["vz"]),
                                               angular_velocity=(v["wx"], v["wy"], v["wz"])),
                       contract.TRUTH_ODOMETRY.msgtype, _ODOM_SLOTS)


def _truth_msgs(motion: TruthMotion, stamps: np.ndarray, chunk: int = 4000) -> Iterator[tuple[int, str, Any]]:
    """/truth/odometry: base_link in map (orientation R_b^map), twist in base_link (linear: R_map^b v,
    angular: ω_eb^b, the rate w.r.t. the earth-fixed map)."""
    from scipy.spatial.transform import Rotation

    tpl = _odom_template()
    for sl in _chunked(len(stamps), chunk):
        t = stamps[sl]
        k = motion.kinematics(motion.t_s(t))
        q = Rotation.from_matrix(k.r_bmap).as_quat()
        v_b = np.einsum("nji,nj->ni", k.r_bmap, k.vel)
        cols = dict(zip(_ODOM_SLOTS, [*k.pos.T, *q.T, *v_b.T, *k.omega_eb_b.T]))
        for tn, b in zip(t.tolist(), tpl.encode(t, cols)):
            yield tn, contract.TRUTH_ODOMETRY.name, b


class _ScanFeed:
    """Scan and truth-point messages in receive order, with the range statistics."""

    def __init__(self, streams: Streams, truth_points: bool) -> None:
        self.streams, self.truth_points = streams, truth_points
        self.n_steps = self.n_ret = 0
        self.sum_range = 0.0
        self.done_s = 0.0

    def __iter__(self) -> Iterator[tuple[int, str, Any]]:
        p = self.streams.scenario["hokuyo"]
        for ch in self.streams.scans():
            ok = np.isfinite(ch.ranges)
            self.n_steps += ch.ranges.size
            self.n_ret += int(ok.sum())
            self.sum_range += float(ch.ranges[ok].sum(dtype=np.float64))
            self.done_s = float(ch.step_time_s[-1, -1])
            inc = ch.period_s / 1440.0
            for k in range(len(ch.stamp_ns)):
                st, rv = int(ch.stamp_ns[k]), int(ch.recv_ns[k])
                yield rv, contract.SCAN.name, M.laser_scan(st, ch.ranges[k], ch.intensities[k], time_increment=inc,
                                                           scan_time=ch.period_s, range_min=p["min_range_m"],
                                                           range_max=p["max_range_m"])
                if self.truth_points:
                    yield rv, contract.TRUTH_POINTS.name, M.point_cloud2(st, ch.truth_points(k), contract.Frame.MAP)


# --------------------------------------------------------------------------------------------- pipeline
class SimulateError(MlsError):
    """The simulation cannot write its output (names the bag)."""


def simulate(scenario: Scenario | dict | str | Path | None = None, out: str | Path = "sim_bag",
             duration_s: float | None = None, seed: int | None = None, truth_points: bool | None = None,
             overwrite: bool = False, progress: bool = True) -> SimResult:
    """Simulate a scenario into the rosbag2 bag directory ``out``; returns what was written.

    scenario: a Scenario, a dict, a YAML path, or None for config/scenarios/default.yaml;
    duration_s / seed override the scenario's; truth_points None = the scenario's output.truth_points."""
    t_start = time.monotonic()
    sc = resolve_scenario(scenario, duration_s, seed)
    if truth_points is None:
        truth_points = sc["output"]["truth_points"]
    streams = sensor_streams(sc)                              # truth motion and every sensor's events
    scans = _ScanFeed(streams, truth_points)                  # scans are ray cast while writing
    feeds = message_feeds(streams, scans)                     # each feed in receive order
    topics = list(RAW_TOPICS) + [contract.TRUTH_ODOMETRY] + ([contract.TRUTH_POINTS] if truth_points else [])
    try:
        counts = write_bag(out, custom_data(sc), topics, feeds, overwrite,
                           Progress("simulating", total=streams.duration_s, unit="s of data", enabled=progress),
                           lambda: scans.done_s)
    except OSError as exc:
        raise SimulateError(f"{out}: cannot write the bag ({exc.strerror or exc})") from None
    return _result(out, streams, counts, scans, time.monotonic() - t_start)


def message_feeds(streams: Streams, scans: Iterable) -> list[Iterator[tuple[int, str, Any]]]:
    """(receive time ns, topic, message or CDR bytes) iterators, one per topic group."""
    sc, motion = streams.scenario, streams.motion
    truth_t = truth_stamps(sc, motion, sc["output"]["truth_rate_hz"])
    return [_imu_msgs(streams.imu, sc["imu"]), _mag_msgs(streams.mag, sc["magnetometer"]),
            _gnss_msgs(streams.gnss), _compass_msgs(streams.compass), _timing_msgs(streams.timing),
            _scs_msgs(streams.timing), _truth_msgs(motion, truth_t), iter(scans)]


def write_bag(out, custom: dict[str, str], topics, feeds, overwrite: bool, prog: Progress,
              done_s=lambda: 0.0) -> dict[str, int]:
    """Write the feeds merged by receive time into one bag; returns the count per topic."""
    counts = {t.name: 0 for t in topics}
    with BagWriter(out, custom_data=custom, overwrite=overwrite) as bag, prog:
        for t in topics:
            bag.add_topic(t)
        for n, (t_ns, topic, msg) in enumerate(heapq.merge(*feeds, key=lambda e: e[0])):
            bag.write(topic, t_ns, msg)
            counts[topic] += 1
            if n % 2000 == 0:
                prog.update(done_s())
        prog.update(prog.total or 0.0)
    return counts


def _result(out, streams: Streams, counts: dict[str, int], scans: "_ScanFeed", elapsed: float) -> SimResult:
    dur = streams.duration_s
    rates = {name: n / dur if dur > 0 else 0.0 for name, n in counts.items()}
    size = sum(f.stat().st_size for f in Path(out).iterdir() if f.is_file())
    return SimResult(Path(out), dur, counts, rates, size,
                     scans.sum_range / scans.n_ret if scans.n_ret else float("nan"),
                     scans.n_ret / scans.n_steps if scans.n_steps else 0.0,
                     elapsed, streams.scenario["seed"], streams.scenario)


# --------------------------------------------------------------------------------------------- from a bag
def scenario_from_bag(bag_path: str | Path) -> Scenario:
    """The resolved scenario a simulated bag was made from (its custom_data mls.scenario)."""
    from mls.bags import BagError, open_bag
    from mls_sim.scenario import parse_scenario

    with open_bag(bag_path) as bag:
        text = bag.custom_data.get(contract.META_SCENARIO)
    if text is None:
        raise BagError(f"{bag_path}: not a simulated bag (no {contract.META_SCENARIO} in its metadata)")
    return parse_scenario(text, f"{bag_path}: {contract.META_SCENARIO}")


def motion_from_bag(bag_path: str | Path) -> TruthMotion:
    """The exact truth motion of a simulated bag (evaluate at any stamp, with derivatives)."""
    return truth_motion(scenario_from_bag(bag_path))


def truth_from_bag(bag_path: str | Path, t_ns=None) -> Trajectory:
    """The truth of a simulated bag as mls.trajectory.Trajectory (default: its 200 Hz grid)."""
    sc = scenario_from_bag(bag_path)
    motion = truth_motion(sc)
    return motion.trajectory(truth_stamps(sc, motion, sc["output"]["truth_rate_hz"]) if t_ns is None else t_ns)
