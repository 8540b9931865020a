"""Benchmark of the plane-based calibration on the paper-like field (config/fields/paper.yaml).

Prints:
  1. averaged case (one observation per station and step, as the paper): adjustment time, and
     adjustment + VCE time (goal: <= 10 s);
  2. raw case: every return of 10 stations x N scans (default 12,000 ≈ 5 min at 40 Hz, ~1e7
     returns on the planes) in one adjustment streamed in blocks of 262,144 conditions (goal:
     <= 5 min on one core); raw per-return σ: 10 mm range, 0.01° angle (Hokuyo-like);
  3. Monte Carlo of the averaged case (default 400 runs) against the network simulator's
     predicted σ, with the bound 3/√(2N).

Run:  .venv/bin/python bench/bench_calibrate.py [--scans 12000] [--mc 400] [--skip-raw]
(Set OMP_NUM_THREADS=1 / OPENBLAS_NUM_THREADS=1 for a strict one-core figure.)
"""
from __future__ import annotations

import argparse
import resource
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mls_georef.calibrate.field import PARAM_LABELS, PARAM_SCALE, load_field, monte_carlo, predict, simulate_problem
from mls_georef.calibrate.ghm import adjust
from mls_georef.calibrate.vce import estimate_variance_components

FIELD = Path(__file__).resolve().parents[1] / "config" / "fields" / "paper.yaml"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scans", type=int, default=12000)
    ap.add_argument("--mc", type=int, default=400)
    ap.add_argument("--skip-raw", action="store_true")
    args = ap.parse_args()
    fs = load_field(FIELD)
    pred = predict(fs)
    print(f"field {fs.name}: {len(fs.planes)} planes, {len(fs.station_names)} stations, "
          f"{int(pred.points.sum())} averaged laser observations")
    print("predicted σ: " + ", ".join(f"{l} {s * c:.4g}" for l, s, c in zip(PARAM_LABELS, pred.sigma, PARAM_SCALE)))

    # 1. averaged
    sim = simulate_problem(fs, np.random.default_rng(1))
    t0 = time.perf_counter()
    res = adjust(sim.problem)
    t1 = time.perf_counter()
    v = estimate_variance_components(sim.problem, {"laser_d": 4.0, "laser_a": 0.25, "pose_xyz": 3.0})
    t2 = time.perf_counter()
    print(f"[averaged] adjustment {t1 - t0:.2f} s ({res.iterations} iterations), adjustment+VCE "
          f"{t2 - t1:.2f} s ({v.iterations} VCE iterations)  goal <= 10 s: "
          f"{'OK' if t2 - t1 <= 10 else 'MISSED'}")
    z = (res.calib - fs.calib) / res.sigma_calib()
    print("[averaged] (est − truth)/σ: " + " ".join(f"{x:+.2f}" for x in z)
          + "; σ/predicted: " + " ".join(f"{x:.3f}" for x in res.sigma_calib() / pred.sigma))
    print("[averaged] VCE σ̂_j/σ_j (truth 1): " + ", ".join(
        f"{g} {v.sigma_factor(g):.3f}{'' if v.estimable[g] else ' (fixed)'}" for g in sorted(v.factors)))

    # 2. raw
    if not args.skip_raw:
        n = fs.sampling["scans_per_station"]
        raw_d, raw_a = 0.010, np.radians(0.01)
        s_avg = dict(fs.sigma, laser_d=raw_d / np.sqrt(n), laser_a=raw_a / np.sqrt(n))
        fr = replace(fs, sigma=s_avg, truth_sigma=dict(s_avg))
        t0 = time.perf_counter()
        sim = simulate_problem(fr, np.random.default_rng(2), raw_scans=args.scans)
        t1 = time.perf_counter()
        nret = sim.problem.laser.n
        print(f"[raw] {nret:,} returns ({args.scans} scans per station) simulated in {t1 - t0:.1f} s")
        t1 = time.perf_counter()
        res_raw = adjust(sim.problem)
        t2 = time.perf_counter()
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"[raw] adjustment of {nret:,} returns streamed in blocks: {t2 - t1:.1f} s "
              f"({res_raw.iterations} iterations, redundancy {res_raw.redundancy:,}, "
              f"σ̂0² {res_raw.sigma0_sq:.4f}), peak RSS {rss:.0f} MB  goal <= 300 s: "
              f"{'OK' if t2 - t1 <= 300 else 'MISSED'}")
        print(f"[raw] sum of partial redundancies {res_raw.sum_partial_redundancies:,.3f} (f = {res_raw.redundancy:,})")
        zr = (res_raw.calib - fs.calib) / res_raw.sigma_calib()
        print("[raw] (est − truth)/σ: " + " ".join(f"{x:+.2f}" for x in zr) + "; σ: "
              + ", ".join(f"{l} {s * c:.4g}" for l, s, c in zip(PARAM_LABELS, res_raw.sigma_calib(), PARAM_SCALE)))

    # 3. Monte Carlo
    if args.mc > 0:
        t0 = time.perf_counter()
        mc = monte_carlo(fs, args.mc, seed=3, predicted=pred.sigma)
        t1 = time.perf_counter()
        print(f"[monte carlo] {mc.n} runs in {t1 - t0:.1f} s; bound |ratio − 1| < 3/√(2N) = {mc.bound:.3f}")
        for i in range(6):
            print(f"   {PARAM_LABELS[i]:<8} predicted {mc.predicted[i] * PARAM_SCALE[i]:8.4g}  empirical "
                  f"{mc.empirical[i] * PARAM_SCALE[i]:8.4g}  ratio {mc.ratio[i]:.3f}  "
                  f"{'ok' if abs(mc.ratio[i] - 1) < mc.bound else 'OUTSIDE'}   mean bias {mc.bias_z[i]:+.2f} σ_mean")


if __name__ == "__main__":
    main()
