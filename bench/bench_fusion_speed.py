"""Speed of the offline fusion filter: microseconds per IMU epoch on one core.

Runs the forward filter (and separately forward + RTS) on the KF-GINS MEMS run (200 Hz, 1 Hz
RTK, 180,000 epochs), on the simulated walk (200 Hz IMU, 10 Hz RTK + baseline 30-80 ms late,
50 Hz magnetometer) and on a 2460 Hz static IMU; prints wall and CPU time per epoch and the
ratios to the requirement (>= 20,000 epochs/s = 50 us/epoch) and to KF-GINS (C++, ~30 us/epoch
idle, ~45 us/epoch measured with its output on this machine kind). The first run of a case
compiles nothing (numba's cache) but is still discarded as a warm-up.

    .venv/bin/python bench/bench_fusion_speed.py [--quick]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from scipy.spatial.transform import Rotation  # noqa: E402

from mls_fusion import kfgins  # noqa: E402
from mls_fusion.filter import FusionFilter  # noqa: E402
from mls_fusion.params import FusionParams  # noqa: E402

REQ_US = 50.0
KFGINS_US = 30.0


def timed(fn, repeat=2):
    best = None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        n = fn()
        w, c = time.perf_counter() - w0, time.process_time() - c0
        if best is None or c < best[1]:
            best = (w, c, n)
    return best


def case_kfgins(end_sow, smooth):
    d = kfgins.load("/work/shared/data/gins-mems-15min/IMU.txt.xz", "/work/shared/data/gins-mems-15min/GNSS-RTK.txt")

    def fn():
        _, _, f = kfgins.run(d, end_sow=end_sow, smooth=smooth)
        return f.counters["imu_used"]
    return fn


def case_walk(smooth):
    from mls.config import parse_system
    from mls_fusion.offline import run_events, streams_events
    from mls_fusion.params import params_from_system
    from mls_sim.simulate import sensor_streams, system_yaml

    st = sensor_streams(None)
    system = parse_system(system_yaml(st.scenario))
    ev = streams_events(st)
    p = params_from_system(system)

    def fn():
        r = run_events(ev, p, system.map_origin, forward_only=not smooth)
        return r.statistics["imu_used"]
    return fn


def case_static_2460():
    n = 2460 * 60
    dt = 1.0 / 2460
    t = 1_700_000_000_000_000_000 + np.round(np.arange(1, n + 1) * dt * 1e9).astype(np.int64)
    rng = np.random.default_rng(0)
    g = rng.normal(0, math.radians(0.3) / 60 / math.sqrt(dt), (n, 3))
    a = rng.normal(0, 0.03 / 60 / math.sqrt(dt), (n, 3)) + [0, 0, 9.806]
    p = FusionParams(zupt_enabled=False, baseline_enabled=False, mag_enabled=False)

    def fn():
        f = FusionFilter(p)
        f.add_imu(t[0] - int(dt * 1e9), g[0], a[0])
        f.initialize(int(t[0] - int(dt * 1e9)), 47.0, 8.0, 400.0, np.zeros(3), Rotation.identity())
        for i in range(0, n, 4096):
            f.add_imu_batch(t[i:i + 4096], g[i:i + 4096], a[i:i + 4096])
            f.discard_outputs()
        return f.counters["imu_used"]
    return fn


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="KF-GINS: first 300 s only")
    args = ap.parse_args()
    end = 456600.0 if args.quick else None
    cases = [("KF-GINS MEMS 200 Hz, forward", case_kfgins(end, False)),
             ("KF-GINS MEMS 200 Hz, forward + RTS", case_kfgins(end, True)),
             ("static 2460 Hz, forward (no updates)", case_static_2460())]
    try:
        cases += [("simulated walk 200 Hz, forward", case_walk(False)),
                  ("simulated walk 200 Hz, forward + RTS", case_walk(True))]
    except ImportError as exc:
        print(f"(simulated walk skipped: {exc})")
    print(f"{'case':40s} {'epochs':>8s} {'wall us/ep':>10s} {'cpu us/ep':>10s} {'epochs/s':>9s} "
          f"{'req/cpu':>8s} {'KF-GINS/cpu':>11s}")
    for name, fn in cases:
        fn()  # warm-up (loads the compiled kernels)
        w, c, n = timed(fn)
        uw, uc = w / n * 1e6, c / n * 1e6
        print(f"{name:40s} {n:8d} {uw:10.1f} {uc:10.1f} {n / c:9.0f} {REQ_US / uc:8.2f} {KFGINS_US / uc:11.2f}")
    print(f"(req/cpu > 1: faster than the required {1e6 / REQ_US:.0f} epochs/s; KF-GINS/cpu > 1: faster "
          f"than KF-GINS's ~{KFGINS_US:.0f} us/epoch; CPU time of this process, the machines are shared)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
