"""Throughput of the georeferencing core on one core (plain script, prints figures and ratios).

    .venv/bin/python bench/bench_georef.py [--seconds 60] [--block-scans 30]

Synthetic input: a 100 Hz trajectory of a walk (gait bobbing and sway) and full Hokuyo scans
(1081 steps, 40 Hz, 30 % no return). Measured stages, per kept point:
- equation: per-return time, pose interpolation (linear + slerp) and x_map = p + R(Δ + R_s^b x_s);
- scan->points: the same from the raw (S, 1081) ranges (flattening, per-step time and angle);
- +filters: range/intensity/edge filters on top;
- +sigma: the per-point propagated sigma on top.
The scanner makes 43,240 points per second; the ratio says how many times faster than real time.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.spatial.transform import Rotation

os.environ.setdefault("OMP_NUM_THREADS", "1")

from mls.earth import MapOrigin  # noqa: E402
from mls.trajectory import Trajectory  # noqa: E402
from mls_georef.calibration import load_calibration, default_calibration_path  # noqa: E402
from mls_georef.filters import batch_keep_mask  # noqa: E402
from mls_georef.georef import PoseTable, ScanBatch, georeference_returns, returns_from_batch  # noqa: E402
from mls_georef.params import georef_params  # noqa: E402
from mls_georef.uncertainty import point_sigma  # noqa: E402

SCANNER_PPS = 43_240


def synthetic(seconds: float, seed: int = 1):
    rng = np.random.default_rng(seed)
    m = int(seconds * 100) + 3
    t0 = 1_700_000_000 * 10**9
    t_ns = t0 + np.arange(m, dtype=np.int64) * 10_000_000
    tt = np.arange(m) * 0.01
    pos = np.stack([1.2 * tt, 0.1 * np.sin(0.2 * tt), 1.5 + 0.03 * np.sin(2 * np.pi * 2 * tt)], -1)
    rpy = np.stack([0.05 * np.sin(2 * np.pi * tt), 0.05 * np.sin(2 * np.pi * tt + 1), 0.3 * np.sin(0.05 * tt)], -1)
    traj = Trajectory(t_ns, MapOrigin(48.1, 11.5, 500.0), pos, Rotation.from_euler("xyz", rpy),
                      np.tile(np.diag([1e-4, 1e-4, 4e-4]), (m, 1, 1)), np.tile(np.eye(3) * 3e-6, (m, 1, 1)))
    s = int(seconds * 40)
    stamps = t0 + 7_000_000 + np.arange(s, dtype=np.int64) * 25_000_000
    # smooth profiles (a street canyon: ground and facades, 2..25 m) with 5 mm noise and 30 % no return
    a = (np.arange(1081) - 540) * 2 * np.pi / 1440
    prof = np.clip(np.minimum(1.6 / np.maximum(np.abs(np.sin(a + 0.3)), 0.05), 6.0 / np.maximum(np.abs(np.cos(a)), 0.25)),
                   2.0, 25.0)
    ranges = (prof[None, :] * (1 + 0.02 * np.sin(np.arange(s) * 0.05))[:, None]
              + 0.005 * rng.standard_normal((s, 1081))).astype(np.float32)
    ranges[rng.random((s, 1081)) < 0.3] = np.nan
    inten = rng.uniform(500, 5000, (s, 1081)).astype(np.float32)
    return traj, stamps, ranges, inten


def run(stage: str, pt, cal, params, stamps, ranges, inten, block: int) -> tuple[int, float, float]:
    """(points, wall seconds, CPU seconds of this process) of one pass over the data."""
    n_tot = 0
    t_eq = c_eq = 0.0
    t0 = time.perf_counter()
    c0 = time.process_time()
    for a in range(0, len(stamps), block):
        b = ScanBatch(stamps[a:a + block], ranges[a:a + block], inten[a:a + block])
        keep = None
        if stage in ("filters", "sigma"):
            keep, _ = batch_keep_mask(b, params, cal)
        ret = returns_from_batch(b, keep)
        te, ce = time.perf_counter(), time.process_time()
        xyz, lev = georeference_returns(ret, pt, cal, return_lever=True)
        t_eq += time.perf_counter() - te
        c_eq += time.process_time() - ce
        if stage == "sigma":
            point_sigma(ret, pt, cal, params.noise, lever_map=lev)
        n_tot += len(ret)
    if stage == "equation":
        return n_tot, t_eq, c_eq
    return n_tot, time.perf_counter() - t0, time.process_time() - c0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds of synthetic data (default 60)")
    ap.add_argument("--block-scans", type=int, default=30, help="scans per block (default 30)")
    ap.add_argument("--bag", default=None,
                    help="also time georeference_bag on this simulated bag (its /truth/odometry, metadata calibration)")
    ap.add_argument("--repeat", type=int, default=5, help="runs per stage, the best is reported (default 5)")
    args = ap.parse_args()
    cal = load_calibration(default_calibration_path())
    params = georef_params()
    traj, stamps, ranges, inten = synthetic(args.seconds)
    t0 = time.perf_counter()
    pt = PoseTable.from_trajectory(traj)
    t_table = time.perf_counter() - t0
    try:
        load = os.getloadavg()
        print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores "
              "(other work on the machine slows these figures)")
    except OSError:  # pragma: no cover
        pass
    print(f"input: {args.seconds:.0f} s of data, {len(stamps)} scans, {len(traj)} poses "
          f"(pose table built in {t_table * 1e3:.1f} ms)")
    for stage, label in (("equation", "equation (time, slerp, x = p + R(Δ + R_s^b x_s))"),
                         ("points", "scan -> points (flatten + equation)"),
                         ("filters", "scan -> filtered points"),
                         ("sigma", "scan -> filtered points + sigma")):
        best = best_cpu = None
        for _ in range(args.repeat):
            n, dt, dc = run(stage, pt, cal, params, stamps, ranges, inten, args.block_scans)
            best = dt if best is None else min(best, dt)
            best_cpu = dc if best_cpu is None else min(best_cpu, dc)
        pps = n / best
        print(f"{label:52s} {pps / 1e6:6.2f} M points/s  = {pps / SCANNER_PPS:7.1f} x the scanner's "
              f"{SCANNER_PPS:,} points/s  ({n:,} points in {best:.3f} s wall, "
              f"{n / max(best_cpu, 1e-9) / 1e6:.2f} M points per CPU second)")
    bench_per_scan(traj, stamps, ranges, inten, cal, params)
    if args.bag:
        bench_bag(args.bag)
    return 0


def bench_per_scan(traj, stamps, ranges, inten, cal, params, n: int = 400) -> None:
    """The live node's work per scan: pose-buffer table + /points and /points_laser arrays."""
    from mls import messages as M
    from mls_georef.offline import scan_point_arrays
    from mls_georef.posebuffer import PoseBuffer

    buf = PoseBuffer(span_s=(traj.end_ns - traj.start_ns) / 1e9 + 1.0)
    q = traj.att_bmap().as_quat()
    cov = np.zeros((6, 6))
    cov[:3, :3] = traj.cov_pos[0]
    cov[3:, 3:] = traj.cov_att[0]
    for i in range(len(traj)):
        buf.add(int(traj.t_ns[i]), traj.pos_map[i], q[i], cov)
    msgs = [M.laser_scan(int(stamps[i]), ranges[i], inten[i]) for i in range(min(n, len(stamps)))]
    times = []
    for m in msgs:
        t0 = time.perf_counter()
        st = M.stamp_ns(m)
        tab = buf.table(st, st + int(round(1080 * float(m.time_increment) * 1e9)))
        scan_point_arrays(m, tab, cal, params)
        times.append(time.perf_counter() - t0)
    ms = np.array(times) * 1e3
    print(f"per scan (node core: pose table + /points + /points_laser arrays, {len(ms)} scans): "
          f"p50 {np.percentile(ms, 50):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, max {ms.max():.2f} ms "
          f"(a scan every 25 ms)")


def bench_bag(path: str) -> None:
    """Whole-bag georeferencing (read /scan, filter, equation, sigma) on the bag's truth trajectory."""
    import yaml

    from mls import contract
    from mls.bags import open_bag
    from mls_georef.offline import georeference_bag, resolve_calibration, truth_trajectory_from_bag

    bag = open_bag(path)
    origin = MapOrigin(**yaml.safe_load(bag.custom_data[contract.META_MAP_ORIGIN]))
    traj = truth_trajectory_from_bag(bag, origin)
    cal, _ = resolve_calibration(None, None, bag)
    t0 = time.perf_counter()
    cloud = georeference_bag(bag, traj, cal, progress=False, truth=False)
    dt = time.perf_counter() - t0
    data_s = (bag.end_ns - bag.start_ns) / 1e9
    print(f"georeference_bag {path}: {len(cloud):,} points of {data_s:.1f} s of data in {dt:.2f} s = "
          f"{len(cloud) / dt / 1e6:.2f} M points/s, {data_s / dt:.0f} x real time "
          f"(a 10-minute walk: ~{600 / (data_s / dt):.1f} s)")


if __name__ == "__main__":
    raise SystemExit(main())
