"""Offline fusion of a bag: the live filter replayed in arrival order, then the RTS smoother.

:func:`run_bag` is what ``mls process`` calls for the trajectory; :func:`run_events` is the same
on an in-memory event sequence (the simulator's streams, tests). Inputs are the contract's topics
(/imu/data_raw, /imu/mag, /gnss/fix, /gnss/baseline; stamps of the time base) in receive order;
the forward trajectory is exactly what the live node publishes for the same arrival order.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from mls import contract
from mls.bags import Bag, BagError, deserialize, open_bag
from mls.cdr import read_header
from mls.config import SystemConfig, parse_system
from mls.earth import MapOrigin
from mls.errors import MlsError
from mls.messages import stamp_ns
from mls.progress import Progress
from mls.trajectory import Trajectory
from mls_fusion import smoother
from mls_fusion.evaluation import errors_against_truth
from mls_fusion.filter import FusionFilter
from mls_fusion.output import records_to_trajectory
from mls_fusion.params import FusionParams, params_from_system


from mls.inputs import resolve_origin, truth_trajectory  # noqa: E402


class FusionRunError(MlsError):
    """An offline fusion run cannot start or produced nothing (names the bag and what is missing)."""


@dataclass
class FusionResult:
    """trajectory: smoothed (or forward with forward_only) on the 100 Hz grid; forward: the causal
    live-equivalent output; statistics: the filter's counters and innovation statistics."""

    trajectory: Trajectory
    forward: Trajectory
    smoothed: bool
    statistics: dict
    origin: MapOrigin
    origin_source: str
    truth: Trajectory | None = None
    errors: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)

    def report(self) -> dict:
        """A JSON-able summary for report.json."""
        return {
            "trajectory": "smoothed" if self.smoothed else "forward",
            "map_origin": self.origin.as_dict(), "map_origin_source": self.origin_source,
            "epochs": len(self.trajectory), "start_ns": self.trajectory.start_ns, "end_ns": self.trajectory.end_ns,
            "input_counts": self.counts, "fusion": self.statistics, "errors_against_truth": self.errors,
        }


# ---------------------------------------------------------------------------------------- events
IMU, MAG, FIX, BASELINE = "imu", "mag", "gnss", "baseline"


def feed_event(f: FusionFilter, ev: tuple) -> bool:
    """Hand one event (kind, t_ns, *values) to the filter; returns whether it was used."""
    kind = ev[0]
    if kind == IMU:
        return f.add_imu(ev[1], ev[2], ev[3])
    if kind == FIX:
        return f.add_gnss(ev[1], ev[2], ev[3], ev[4], ev[5])
    if kind == BASELINE:
        return f.add_baseline(ev[1], ev[2], ev[3])
    if kind == MAG:
        return f.add_mag(ev[1], ev[2])
    raise ValueError(f"unknown event kind {kind!r}")


def run_events(events: Iterable[tuple], params: FusionParams, origin: MapOrigin, forward_only: bool = False,
               truth: Trajectory | None = None, progress: Progress | None = None) -> FusionResult:
    """Events in arrival order: (kind, t_ns, *values) with kind imu (gyro, accel), mag (field),
    gnss (lat, lon, h, cov3x3 or None), baseline (vec, cov3x3 or None). Consecutive IMU events are
    handed over as one batch (equivalent to one by one)."""
    f = FusionFilter(params, origin, keep_history=not forward_only, keep_outputs=True)
    bt: list = []
    bg: list = []
    ba: list = []
    counts: dict[str, int] = {}

    def flush():
        if bt:
            f.add_imu_batch(np.array(bt, np.int64), np.array(bg), np.array(ba))
            bt.clear(), bg.clear(), ba.clear()

    for n, ev in enumerate(events):
        kind = ev[0]
        counts[kind] = counts.get(kind, 0) + 1
        if kind == IMU:
            bt.append(ev[1]), bg.append(ev[2]), ba.append(ev[3])
            if len(bt) >= 4000:
                flush()
            continue
        if kind == MAG and f.mag_would_skip(ev[1]):
            f.add_mag(ev[1], ev[2])            # rate-limited: independent of the pending IMU batch
            continue
        flush()
        feed_event(f, ev)
        f.discard_outputs()
        if progress is not None and n % 2000 == 0:
            progress.update(ev[1] * 1e-9)
    flush()
    f.discard_outputs()
    f.finish()
    t, x, P = f.forward_records()
    if len(t) < 2:
        raise FusionRunError("the filter produced no trajectory (no initialization: it needs IMU data, an RTK "
                             "fix and a baseline or magnetometer; counters: "
                             f"{f.statistics()})")
    fwd = records_to_trajectory(t, x, P, origin, "forward")
    traj = fwd
    if not forward_only:
        ts, xs, Ps = smoother.smooth(f)
        traj = records_to_trajectory(ts, xs, Ps, origin, "smoothed")
    res = FusionResult(traj, fwd, not forward_only, f.statistics(), origin, "", truth, {}, counts)
    if truth is not None:
        try:
            res.errors = {"forward": errors_against_truth(fwd, truth)}
            if not forward_only:
                res.errors["smoothed"] = errors_against_truth(traj, truth)
        except ValueError:
            res.errors = {}
    return res


# ---------------------------------------------------------------------------------------- bags
_IMU_TAIL = struct.Struct("<4d9d3d9d3d9d")


def imu_from_cdr(raw: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """sensor_msgs/Imu CDR (little endian) -> (stamp ns, gyro, accel) without a full decode."""
    t, off = read_header(raw)
    if len(raw) < off + _IMU_TAIL.size:
        raise ValueError("truncated sensor_msgs/Imu")
    # orientation (4) and its covariance (9), then the rate, its covariance (9), the specific force
    return t, np.array(_VEC3.unpack_from(raw, off + 13 * 8)), np.array(_VEC3.unpack_from(raw, off + 25 * 8))


_VEC3 = struct.Struct("<3d")


def mag_from_cdr(raw: bytes) -> tuple[int, np.ndarray]:
    """sensor_msgs/MagneticField CDR (little endian) -> (stamp ns, field [T]) without a full decode."""
    t, off = read_header(raw)
    return t, np.array(_VEC3.unpack_from(raw, off))


def _cov3(c) -> np.ndarray | None:
    a = np.asarray(c, float).reshape(3, 3)
    return None if np.all(a == 0) else a


def event_from_cdr(topic: str, raw: bytes, counts_bad: dict) -> tuple | None:
    """One raw (CDR) message of a fusion input topic -> an event (kind, t_ns, *values), or None when
    it is counted and dropped (undecodable, or a fix without a solution). The live node and the
    offline runs share it, so they see the same numbers."""
    try:
        if topic == contract.IMU_RAW.name:
            try:
                t, g, a = imu_from_cdr(raw)
            except (ValueError, struct.error):
                m = deserialize(raw, contract.IMU_RAW.msgtype)
                t = stamp_ns(m)
                g = np.array([m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z])
                a = np.array([m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z])
            return (IMU, t, g, a)
        if topic == contract.IMU_MAG.name:
            try:
                t, field_t = mag_from_cdr(raw)
            except (ValueError, struct.error):
                m = deserialize(raw, contract.IMU_MAG.msgtype)
                f = m.magnetic_field
                t, field_t = stamp_ns(m), np.array([f.x, f.y, f.z])
            return (MAG, t, field_t)
        if topic == contract.GNSS_FIX.name:
            m = deserialize(raw, contract.GNSS_FIX.msgtype)
            if m.status.status < 0:
                counts_bad["gnss_no_fix"] = counts_bad.get("gnss_no_fix", 0) + 1
                return None
            cov = None if m.position_covariance_type == 0 else _cov3(m.position_covariance)
            return (FIX, stamp_ns(m), m.latitude, m.longitude, m.altitude, cov)
        if topic == contract.GNSS_BASELINE.name:
            m = deserialize(raw, contract.GNSS_BASELINE.msgtype)
            p = m.pose.pose.position
            c = np.asarray(m.pose.covariance, float).reshape(6, 6)[:3, :3]
            return (BASELINE, stamp_ns(m), np.array([p.x, p.y, p.z]), None if np.all(c == 0) else c)
    except Exception:  # noqa: BLE001 - an undecodable message is counted and dropped
        counts_bad[f"{topic}_undecodable"] = counts_bad.get(f"{topic}_undecodable", 0) + 1
    return None


def bag_events(bag: Bag, counts_bad: dict) -> Iterator[tuple]:
    topics = [contract.IMU_RAW.name, contract.IMU_MAG.name, contract.GNSS_FIX.name, contract.GNSS_BASELINE.name]
    for topic, _recv, msg in bag.messages(topics=topics, raw=True):
        ev = event_from_cdr(topic, msg, counts_bad)
        if ev is not None:
            yield ev


def run_bag(bag_path: str | Path | Bag, system: SystemConfig | None = None, forward_only: bool = False,
            progress: bool = True) -> FusionResult:
    """Forward filter (+ RTS unless forward_only) over a bag's raw topics, in receive order.

    system: the SystemConfig to use (else the bag's ``mls.system`` metadata). Errors against
    /truth/odometry are in ``result.errors`` when the bag has it."""
    bag = bag_path if isinstance(bag_path, Bag) else open_bag(bag_path)
    try:
        if system is None:
            txt = bag.custom_data.get(contract.META_SYSTEM)
            if not txt:
                raise FusionRunError(f"{bag.path}: no system configuration (give --config, or a bag with "
                                     f"'{contract.META_SYSTEM}' metadata)")
            system = parse_system(txt, f"{bag.path} metadata {contract.META_SYSTEM}")
        params = params_from_system(system)
        origin, src = resolve_origin(system, bag)
        truth = truth_trajectory(bag, origin)
        bad: dict = {}
        dur = max((bag.end_ns - bag.start_ns) * 1e-9, 1e-9)
        with Progress("fusion", total=dur, unit="s", enabled=progress) as pr:
            class _P:
                """Progress in data time from the first event's stamp (a recorded bag's receive
                times are host times, its stamps GPS-derived: they need not share an epoch)."""

                t0: float | None = None

                def update(self, t_s):
                    self.t0 = t_s if self.t0 is None else self.t0
                    pr.update(max(0.0, t_s - self.t0))

            res = run_events(bag_events(bag, bad), params, origin, forward_only, truth, _P())
        res.origin_source = src
        res.counts.update(bad)
        if bag.damage:
            res.statistics["bag_damage"] = bag.damage
        return res
    except BagError:
        raise
    finally:
        if not isinstance(bag_path, Bag):
            bag.close()


def streams_events(streams) -> list[tuple]:
    """Events of mls_sim sensor streams (mls_sim.simulate.sensor_streams) in receive order."""
    ev = []
    im = streams.imu
    for i in range(len(im.t_ns)):
        ev.append((int(im.recv_ns[i]), 1, i, (IMU, int(im.t_ns[i]), im.gyro[i], im.accel[i])))
    mg = streams.mag
    for i in range(len(mg.t_ns)):
        ev.append((int(mg.recv_ns[i]), 2, i, (MAG, int(mg.t_ns[i]), mg.field_t[i])))
    g = streams.gnss
    for i in range(len(g.t_ns)):
        cov = np.diag(g.sigma_enu_m[i] ** 2)
        ev.append((int(g.recv_ns[i]), 3, i, (FIX, int(g.t_ns[i]), float(g.lat_deg[i]), float(g.lon_deg[i]),
                                             float(g.h_m[i]), cov)))
    c = streams.compass
    for i in range(len(c.t_ns)):
        ev.append((int(c.recv_ns[i]), 4, i, (BASELINE, int(c.t_ns[i]), c.vec_enu_m[i], np.eye(3) * c.sigma_m**2)))
    ev.sort(key=lambda e: e[:3])
    return [e[3] for e in ev]
