"""`mls process` of a 10-minute walk: wall time against the issue's 60 s (plain script, prints figures).

    .venv/bin/python bench/bench_process.py [--bag DIR] [--keep] [--scenario YAML]

Simulates config/scenarios/long_walk.yaml (600 s: the default street walked out and back 13
times, no truth points, like a recorded bag) unless --bag gives an existing bag, then times
`mls process BAG -o DIR` in this process (mls.process.process: EKF + RTS smoother, georeferencing
with per-point sigma, cloud.las, top-view PNG, report.json with the distances to the scene). The
simulation is not timed. Prints the seconds per stage (from report.json and around the call), the
points, and the ratio to the 60 s budget (< 1 = within it) and to real time.
The equation's throughput (points per second on one core) is bench/bench_georef.py's figure.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

BUDGET_S = 60.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bag", type=Path, help="an existing bag to process (default: simulate the long walk)")
    ap.add_argument("--scenario", type=Path, default=ROOT / "config" / "scenarios" / "long_walk.yaml")
    ap.add_argument("--keep", action="store_true", help="keep the simulated bag and the products (prints where)")
    args = ap.parse_args()

    from mls.bags import open_bag
    from mls.process import process

    work = Path(tempfile.mkdtemp(prefix="bench_process_"))
    try:
        bag = args.bag
        if bag is None:
            from mls_sim.simulate import simulate

            t0 = time.perf_counter()
            res = simulate(args.scenario, work / "bag", progress=False)
            print(f"simulated {args.scenario.name}: {getattr(res, 'duration_s', '?')} s of data in "
                  f"{time.perf_counter() - t0:.1f} s (not timed)")
            bag = work / "bag"
        with open_bag(bag) as b:
            data_s = (b.end_ns - b.start_ns) / 1e9
            scans = b.topics["/scan"].count if "/scan" in b.topics else 0
        t0 = time.perf_counter()
        rep = process(bag, work / "out", progress=False)
        wall = time.perf_counter() - t0
        pts = rep["cloud"]["points"]
        print(f"bag: {data_s:.1f} s of data, {scans} scans")
        print(f"mls process: {wall:.1f} s wall (fusion + smoother {rep['timing_s']['fusion']:.1f} s, "
              f"georef + products + scene check {wall - rep['timing_s']['fusion']:.1f} s), {pts:,} points, "
              f"{pts / max(wall, 1e-9) / 1e6:.2f} M points/s end to end")
        print(f"ratio to the 60 s budget for a 10-minute walk: {wall / BUDGET_S * 600.0 / max(data_s, 1e-9):.2f} "
              f"(scaled to 600 s of data; < 1 = within), {data_s / wall:.1f}x real time")
        if "cloud_vs_scene" in rep:
            sc = rep["cloud_vs_scene"]
            print(f"cloud vs scene: RMS {sc['rms_m'] * 1e3:.2f} mm over {sc['points']:,} points")
        if args.keep:
            print(f"kept {work}")
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
