"""Side by side with KF-GINS on its own data formats: /work/shared/data/gins-mems-15min.

Runs the mls fusion filter (forward, then RTS) through the KF-GINS adapter (FRD increments -> FLU,
NED -> ENU) from the README's initial state, with full GNSS and with the 60 s outage, and prints
the README's figures next to KF-GINS's, with the ratio mls / KF-GINS (<= 1.1 required, < 1 beats).

    .venv/bin/python bench/bench_kfgins.py [--data DIR] [--end-sow SOW]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mls_fusion import kfgins  # noqa: E402
from mls_fusion.evaluation import error_series, errors_against_truth  # noqa: E402

KFGINS = {  # README: KF-GINS on this data
    "full": {"horizontal_rms_m": 0.0132, "horizontal_max_m": 0.0417, "vertical_rms_m": 0.0154,
             "roll_rms_deg": 0.0066, "pitch_rms_deg": 0.0066, "yaw_rms_deg": 0.153, "yaw_max_deg": 0.521},
    "outage": {"roll_rms_deg": 0.0081, "pitch_rms_deg": 0.0091, "yaw_rms_deg": 0.153,
               "gap_end_horizontal_m": 6.59, "gap_end_height_m": 3.24},
}
GAP = (456900.0, 456960.0)


def gap_figures(traj, truth) -> dict:
    s = error_series(traj, truth, kfgins.sow_ns(GAP[0]), kfgins.sow_ns(GAP[1]) - 1)
    hz = np.hypot(s["dpos"][:, 0], s["dpos"][:, 1])
    vt = np.abs(s["dpos"][:, 2])
    return {"gap_end_horizontal_m": float(hz[-1]), "gap_end_height_m": float(vt[-1]),
            "gap_max_horizontal_m": float(hz.max()), "gap_max_height_m": float(vt.max()),
            "gap_end_sow": float(s["t_ns"][-1] * 1e-9)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="/work/shared/data/gins-mems-15min")
    ap.add_argument("--end-sow", type=float, default=None)
    args = ap.parse_args()
    d = Path(args.data)
    rows = []
    for run, gfile in (("full", "GNSS-RTK.txt"), ("outage", "GNSS-RTK-outage.txt")):
        data = kfgins.load(d / "IMU.txt.xz", d / gfile, d / "truth-10hz.nav.xz")
        t0 = time.perf_counter()
        fwd, sm, f = kfgins.run(data, end_sow=args.end_sow, smooth=True)
        el = time.perf_counter() - t0
        truth = kfgins.truth_trajectory(data.truth, fwd.origin)
        ef = errors_against_truth(fwd, truth, start_ns=fwd.start_ns)
        es = errors_against_truth(sm, truth, start_ns=fwd.start_ns)
        if run == "outage":
            ef.update(gap_figures(fwd, truth))
            es.update(gap_figures(sm, truth))
        n = f.counters.get("imu_used", 0)
        print(f"\n== {run} GNSS ({gfile}): {ef['epochs']} truth epochs compared, {n} IMU epochs, "
              f"forward+RTS {el:.1f} s ({el / max(n, 1) * 1e6:.1f} us/epoch)")
        print(f"{'figure':28s} {'KF-GINS':>10s} {'mls fwd':>10s} {'ratio':>7s} {'mls RTS':>10s} {'RTS/fwd':>8s}")
        keys = list(KFGINS[run]) + [k for k in ("horizontal_rms_m", "vertical_rms_m", "roll_max_deg",
                                                 "pitch_max_deg", "yaw_max_deg", "gap_max_horizontal_m",
                                                 "gap_max_height_m", "nees_pos_mean", "nees_att_mean")
                                    if k in ef and k not in KFGINS[run]]
        for k in keys:
            ref = KFGINS[run].get(k)
            ratio = f"{ef[k] / ref:7.2f}" if ref else "      -"
            refs = f"{ref:10.4f}" if ref else "         -"
            print(f"{k:28s} {refs} {ef[k]:10.4f} {ratio} {es[k]:10.4f} {es[k] / ef[k] if ef[k] else 0:8.2f}")
            rows.append((run, k, ref, ef[k], es[k]))
        if run == "outage":
            print(f"(gap end evaluated at the last truth epoch before the first fix: sow {ef['gap_end_sow']:.3f}; "
                  f"worst drift cut by the smoother {ef['gap_max_horizontal_m'] / es['gap_max_horizontal_m']:.1f}x "
                  f"horizontal, {ef['gap_max_height_m'] / es['gap_max_height_m']:.1f}x height)")
        print("counters:", {k: v for k, v in f.statistics().items()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
