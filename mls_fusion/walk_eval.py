"""Figures of the fusion filter on the project's simulated walk (mls_sim): accuracy per seed against
the targets and the Monte-Carlo consistency of the covariance.

    .venv/bin/python -m mls_fusion.walk_eval [--seeds 10] [--duration 108] [--scenario YAML]

Targets (forward filter, default walk): roll and pitch RMS <= 0.02 deg, yaw RMS <= 0.1 deg,
horizontal RMS <= 1.0 cm, vertical <= 1.5 cm. Consistency: the NEES of position and attitude
averaged over the N runs at each 10 Hz epoch inside the two-sided 95 % interval of chi2(3N)/N at
>= 90 % of the epochs.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from scipy.stats import chi2

TARGETS = {"horizontal_rms_m": 0.010, "vertical_rms_m": 0.015, "roll_rms_deg": 0.02, "pitch_rms_deg": 0.02,
           "yaw_rms_deg": 0.1}


def run_seed(scenario, seed, duration_s):
    from mls.config import parse_system
    from mls_fusion.evaluation import error_series
    from mls_fusion.offline import run_events, streams_events
    from mls_fusion.params import params_from_system
    from mls_sim.simulate import sensor_streams, system_yaml, truth_trajectory

    st = sensor_streams(scenario, seed=seed, duration_s=duration_s)
    system = parse_system(system_yaml(st.scenario))
    truth = truth_trajectory(st.scenario, rate_hz=10.0)
    res = run_events(streams_events(st), params_from_system(system), system.map_origin, truth=truth)
    return res, error_series(res.forward, truth)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=None, help="seconds of the walk (default: all)")
    ap.add_argument("--scenario", default=None)
    a = ap.parse_args(argv)
    cols = list(TARGETS)
    print(f"{'seed':>4s} {'run':>9s} " + " ".join(f"{c:>17s}" for c in cols) + f" {'NEES pos':>9s} {'NEES att':>9s}")
    print(f"{'':4s} {'target':>9s} " + " ".join(f"{TARGETS[c]:17.4f}" for c in cols))
    pos, att, fails = [], [], {c: 0 for c in cols}
    t0 = time.perf_counter()
    for seed in range(1, a.seeds + 1):
        res, s = run_seed(a.scenario, seed, a.duration)
        for run in ("forward", "smoothed"):
            e = res.errors[run]
            if run == "forward":
                for c in cols:
                    fails[c] += e[c] > TARGETS[c]
            print(f"{seed:4d} {run:>9s} " + " ".join(f"{e[c]:17.4f}" for c in cols)
                  + f" {e['nees_pos_mean']:9.2f} {e['nees_att_mean']:9.2f}")
        pos.append(s["nees_pos"])
        att.append(s["nees_att"])
        sys.stdout.flush()
    n = min(map(len, pos))
    N = len(pos)
    P = np.mean([v[:n] for v in pos], 0)
    A = np.mean([v[:n] for v in att], 0)
    lo, hi = chi2.ppf(0.025, 3 * N) / N, chi2.ppf(0.975, 3 * N) / N
    print("\nforward runs over a target: " + ", ".join(f"{c} {fails[c]}/{N}" for c in cols))
    print(f"consistency over N = {N} runs, {n} epochs, interval [{lo:.3f}, {hi:.3f}]: "
          f"position {100 * np.mean((P >= lo) & (P <= hi)):.1f} % inside (mean {P.mean():.2f}), "
          f"attitude {100 * np.mean((A >= lo) & (A <= hi)):.1f} % inside (mean {A.mean():.2f}); required >= 90 %")
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
