"""Filters users expect before georeferencing, on whole scan batches (S scans × K steps).

- :func:`range_mask`: finite ranges within [range_min_m, range_max_m] (NaN = no return and +inf
  (REP-117) are dropped here).
- :func:`intensity_mask`: intensity >= intensity_min (all kept when the scans carry none).
- :func:`edge_mask`: mixed pixels: a return whose range jumps against its neighbour in the same
  scan by more than max(jump_rel · r_i, jump_min_m). Mode 'both' flags a return with such jumps to
  both neighbours (the footprint split between a foreground and a background surface lands between
  them); 'either' also flags the last return on each side of an edge. A neighbour without a return
  is no jump.
- :func:`self_hit_mask`: returns whose point l = Δ + R_s^b·x_s in base_link lies inside a box or a
  vertical cylinder (the operator, the frame).
:func:`keep_mask` combines them and counts what each dropped.
"""
from __future__ import annotations

import numpy as np

from mls_georef.calibration import Calibration
from mls_georef.params import GeorefParams


def range_mask(ranges: np.ndarray, range_min_m: float, range_max_m: float) -> np.ndarray:
    """True where the range is finite and within the limits [m]."""
    r = np.asarray(ranges)
    with np.errstate(invalid="ignore"):
        return np.isfinite(r) & (r >= range_min_m) & (r <= range_max_m)


def intensity_mask(intensities: np.ndarray | None, intensity_min: float, shape: tuple) -> np.ndarray:
    """True where intensity >= intensity_min (everything when there are no intensities)."""
    if intensities is None or intensity_min <= -np.inf:
        return np.ones(shape, bool)
    with np.errstate(invalid="ignore"):
        return np.asarray(intensities) >= intensity_min


def edge_mask(ranges: np.ndarray, jump_rel: float = 0.05, jump_min_m: float = 0.05,
              mode: str = "both") -> np.ndarray:
    """True for mixed pixels (see the module docstring). ranges (S, K) [m], NaN/inf = no return."""
    r = np.atleast_2d(np.asarray(ranges, dtype=np.float64))
    thr = np.maximum(jump_rel * r, jump_min_m)
    prev = np.full_like(r, np.nan)
    nxt = np.full_like(r, np.nan)
    prev[:, 1:] = r[:, :-1]
    nxt[:, :-1] = r[:, 1:]
    with np.errstate(invalid="ignore"):
        jp = np.abs(r - prev) > thr     # NaN compares False: no neighbour, no jump
        jn = np.abs(r - nxt) > thr
    out = (jp & jn) if mode == "both" else (jp | jn)
    return out & np.isfinite(r)


def self_hit_mask(l_body: np.ndarray, params: GeorefParams) -> np.ndarray:
    """True where the body-frame point l (N, 3) [m] lies in the self-hit volume of ``params``."""
    sh = params["self_hit"]
    l = np.asarray(l_body, float)
    if sh["shape"] == "box":
        lo, hi = np.asarray(sh["box_min_m"]), np.asarray(sh["box_max_m"])
        return np.all((l >= lo) & (l <= hi), axis=1)
    if sh["shape"] == "cylinder":
        cx, cy = sh["centre_xy_m"]
        rr = (l[:, 0] - cx) ** 2 + (l[:, 1] - cy) ** 2
        return (rr <= sh["radius_m"] ** 2) & (l[:, 2] >= sh["z_min_m"]) & (l[:, 2] <= sh["z_max_m"])
    return np.zeros(len(l), bool)


def keep_mask(ranges: np.ndarray, intensities: np.ndarray | None, angle_min: np.ndarray,
              angle_increment: np.ndarray, params: GeorefParams,
              calibration: Calibration | None = None) -> tuple[np.ndarray, dict]:
    """(S, K) mask of the returns to keep and counts of what was dropped, by reason.

    Reasons (each return counted once, in this order): no_return (NaN/inf), range, intensity,
    edge, self_hit. ``calibration`` is needed for the self-hit mask (skipped without it)."""
    r = np.atleast_2d(np.asarray(ranges))
    finite = np.isfinite(r)
    keep = finite.copy()
    counts = {"steps": int(r.size), "no_return": int(r.size - finite.sum())}
    m = range_mask(r, params.range_min_m, params.range_max_m)
    counts["range"] = int((keep & ~m).sum())
    keep &= m
    m = intensity_mask(intensities, params.intensity_min, r.shape)
    counts["intensity"] = int((keep & ~m).sum())
    keep &= m
    ef = params["edge_filter"]
    if ef["enabled"]:
        rr = np.where(range_mask(r, params.range_min_m, params.range_max_m), r, np.nan)
        m = ~edge_mask(rr, ef["jump_rel"], ef["jump_min_m"], ef["mode"])
        counts["edge"] = int((keep & ~m).sum())
        keep &= m
    else:
        counts["edge"] = 0
    counts["self_hit"] = 0
    if params["self_hit"]["shape"] != "none" and calibration is not None:
        s_idx, i_idx = np.nonzero(keep)
        a = np.asarray(angle_min, float)[s_idx] + i_idx * np.asarray(angle_increment, float)[s_idx]
        d = r[s_idx, i_idx].astype(float)
        R = calibration.R_sb
        l = calibration.lever_arm_m + (d * np.cos(a))[:, None] * R[:, 0] + (d * np.sin(a))[:, None] * R[:, 1]
        hit = self_hit_mask(l, params)
        keep[s_idx[hit], i_idx[hit]] = False
        counts["self_hit"] = int(hit.sum())
    counts["kept"] = int(keep.sum())
    return keep, counts


def batch_keep_mask(batch, params: GeorefParams, calibration: Calibration | None = None):
    """:func:`keep_mask` for a :class:`mls_georef.georef.ScanBatch`."""
    return keep_mask(batch.ranges, batch.intensities, batch.angle_min, batch.angle_increment, params, calibration)
