"""What the fusion node reports on /diagnostics: filter state, biases, innovation statistics,
rejected counts and the data time since each input (plain strings, ready for
mls.messages.diagnostic_array)."""
from __future__ import annotations

import math

import numpy as np

from mls_fusion.filter import FusionFilter

LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2


def diagnostic_status(f: FusionFilter, now_ns: int, stale_s: float = 1.0) -> tuple[int, str, dict[str, str]]:
    """(level, message, key/values) of the filter at data time now_ns [ns]. WARN when an input is
    older than stale_s or measurements are being gated; ERROR before initialization."""
    vals: dict[str, str] = {}
    if not f.initialized:
        level, msg = LEVEL_ERROR, "waiting for alignment (IMU, RTK fix and baseline or magnetometer)"
    else:
        level, msg = LEVEL_OK, "tracking"
        b = f.biases
        vals["gyro_bias_deg_h"] = " ".join(f"{math.degrees(v) * 3600:.2f}" for v in b["gyro_bias"])
        vals["accel_bias_mg"] = " ".join(f"{v / 9.80665 * 1e3:.3f}" for v in b["accel_bias"])
        vals["gyro_scale_ppm"] = " ".join(f"{v * 1e6:.0f}" for v in b["gyro_scale"])
        vals["accel_scale_ppm"] = " ".join(f"{v * 1e6:.0f}" for v in b["accel_scale"])
        sp = np.sqrt(np.clip(np.diag(f.P)[0:3], 0, None))
        sa = np.degrees(np.sqrt(np.clip(np.diag(f.P)[6:9], 0, None)))
        vals["sigma_pos_enu_m"] = " ".join(f"{v:.4f}" for v in sp)
        vals["sigma_att_enu_deg"] = " ".join(f"{v:.4f}" for v in sa)
        vals["filter_time_s"] = f"{f.time_ns * 1e-9:.3f}"
    for kind in ("imu", "gnss", "baseline", "mag"):
        t = f.last_input_ns.get(kind)
        age = None if t is None else (int(now_ns) - t) * 1e-9
        vals[f"{kind}_age_s"] = "never" if age is None else f"{age:.3f}"
        if f.initialized and kind in ("imu", "gnss") and (age is None or age > stale_s):
            level, msg = max(level, LEVEL_WARN), f"no {kind} for {'ever' if age is None else f'{age:.1f} s'}"
    for k, v in f.statistics().items():
        vals[k] = f"{v:.3f}" if isinstance(v, float) else str(v)
    return level, msg, vals
