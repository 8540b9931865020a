"""What the per-point uncertainty of two passes predicts for their two-pass precision (pure numpy).

Two-pass mode (:func:`mls_georef.evaluate.evaluate_cloud` with ``two_pass=True``) measures, for each
point p of pass A, d = (p − q)·n with q the nearest point of pass B and n the unit normal fitted
around q. With the true points of p and q on the same locally planar surface, the errors e_A of p
and e_B of q give d ≈ n·(e_A − e_B), so for independent errors

    var(d_i) = n_iᵀ (C_A,i + C_B,q(i)) n_i                  (C: 3x3 propagated covariances [m²])

and the prediction to compare with the measured RMS of d is

    predicted RMS(d) = sqrt(mean_i(n_iᵀ C_A,i n_i + n_iᵀ C_B,q(i) n_i)),

like with like, over the same pairs (the clipped set if a clip is used). The equal-quality
precision of one pass, RMS(d)/√2 as the evaluation reports it, is compared with
sqrt(mean_i(var(d_i))/2) in the same way (the ratio is identical).

Only ``sigma`` = sqrt(trace C) is stored in a LAS file. Without the full C, n_iᵀ C n_i ≈ σ²/3 is
the isotropic approximation; it is poor for a laser scanner (the range noise lies along the beam,
which is near the normal at small incidence) and is reported only next to the full one.

What the prediction leaves out (measured on the simulated walk, see docs/evaluation.md):
- Common errors cancel: a calibration error (lever arm, boresight) is one draw shared by both
  passes; its part of C is not realised between them as an independent error. On simulated bags
  with the true calibration it is not realised at all, so the prediction there uses the
  covariances without the calibration term (``NoiseModel(include_calibration=False)``).
- Correlated trajectory errors: neighbouring points of one pass share the trajectory error of the
  same second, so the measured RMS averages far fewer independent draws than points; the
  standard error is estimated from time blocks (``block_s``), not from the point count.
- The fitted normal's own noise and the in-plane offset of q from p add a little variance
  ((p − q)·δn); curvature (poles) and edges add more: clip, or evaluate planar surfaces.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mls.errors import MlsError


class PredictError(MlsError):
    """Inputs of a two-pass prediction that do not fit together (shapes, no overlap, no turn)."""


# --------------------------------------------------------------------------------------------
# The passes of a walk
# --------------------------------------------------------------------------------------------
@dataclass
class PassSplit:
    """Masks of the points of the outbound (a) and return (b) pass, and how they were found.

    t_turn_ns: time of the trajectory point farthest (horizontally) from its start [ns];
    min_speed_mps: points taken while the walker moved slower are left out (standing still at the
    start and at the turn scans one profile hundreds of times with one trajectory error)."""

    a: np.ndarray
    b: np.ndarray
    t_turn_ns: int
    min_speed_mps: float

    def describe(self) -> dict:
        return {"pass_a_points": int(self.a.sum()), "pass_b_points": int(self.b.sum()),
                "t_turn_s": self.t_turn_ns / 1e9, "min_speed_mps": self.min_speed_mps,
                "how": "pass A before the trajectory's farthest point from its start, pass B after; "
                       "points taken slower than min_speed_mps (standing, turning on the spot) left out"}


def split_passes(point_t_ns: np.ndarray, traj_t_ns: np.ndarray, traj_xy: np.ndarray,
                 min_speed_mps: float = 0.3, smooth_s: float = 1.0) -> PassSplit:
    """Split the points of an out-and-back walk into the two passes, by time.

    point_t_ns (N,) time of each point; traj_t_ns (M,) and traj_xy (M, 2) the trajectory's times [ns]
    and horizontal positions [m] (map). The turn is the middle of the time the trajectory spends
    within 5 cm of its farthest point from the start;
    the speed is the horizontal speed averaged over ``smooth_s`` (the gait's sway is faster)."""
    t = np.asarray(traj_t_ns, np.int64)
    xy = np.asarray(traj_xy, float)[:, :2]
    if len(t) < 3 or len(t) != len(xy):
        raise PredictError(f"split_passes: a trajectory of at least 3 poses expected, got {len(t)} times "
                           f"and {len(xy)} positions")
    dist = np.linalg.norm(xy - xy[0], axis=1)
    far = np.flatnonzero(dist >= dist.max() - 0.05)        # the turning spot (standing, turning on it)
    k_turn = int(far[len(far) // 2])
    if k_turn in (0, len(t) - 1) or dist[-1] > dist.max() - 0.05:
        raise PredictError("split_passes: the trajectory does not come back (its farthest point is an end)")
    ts = (t - t[0]) / 1e9
    dt = float(np.median(np.diff(ts)))
    w = max(1, int(round(smooth_s / dt / 2)))
    i0, i1 = np.clip(np.arange(len(t)) - w, 0, len(t) - 1), np.clip(np.arange(len(t)) + w, 0, len(t) - 1)
    speed = np.linalg.norm(xy[i1] - xy[i0], axis=1) / np.maximum(ts[i1] - ts[i0], 1e-9)
    pt = np.asarray(point_t_ns, np.int64)
    sp = np.interp((pt - t[0]) / 1e9, ts, speed)
    moving = sp >= min_speed_mps
    return PassSplit(moving & (pt < t[k_turn]), moving & (pt > t[k_turn]), int(t[k_turn]), float(min_speed_mps))


# --------------------------------------------------------------------------------------------
# Variances along the normal
# --------------------------------------------------------------------------------------------
def normal_variance(cov: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """nᵀ C n (N,) [m²] of covariances (N, 3, 3) along unit normals (N, 3)."""
    cov, normal = np.asarray(cov, float), np.asarray(normal, float)
    if cov.shape[-2:] != (3, 3) or normal.shape[-1] != 3 or len(cov) != len(normal):
        raise PredictError(f"normal_variance: (N, 3, 3) and (N, 3) expected, got {cov.shape} and {normal.shape}")
    return np.einsum("ni,nij,nj->n", normal, cov, normal)


def cloud_covariance(cloud, poses, calibration, noise, index: np.ndarray | None = None) -> np.ndarray:
    """(n, 3, 3) propagated covariances [m², map axes] of points of a georeferenced
    :class:`mls_georef.georef.Cloud` (all, or ``index``), recomputed from what the cloud keeps
    (time, range, laser angle of each return) on the trajectory ``poses`` it was georeferenced with,
    by :func:`mls_georef.uncertainty.point_covariance`."""
    from mls_georef.georef import Returns
    from mls_georef.uncertainty import point_covariance

    idx = np.arange(len(cloud)) if index is None else np.asarray(index)
    stamps, scan = np.unique(np.asarray(cloud.scan_stamp_ns)[idx], return_inverse=True)
    ret = Returns(scan.astype(np.int64), np.asarray(cloud.step)[idx].astype(np.int64), np.asarray(cloud.t_ns)[idx],
                  np.asarray(cloud.range_m, float)[idx], np.radians(np.asarray(cloud.scan_angle_deg, float)[idx]),
                  np.asarray(cloud.intensity, float)[idx], stamps)
    return point_covariance(ret, poses, calibration, noise)


# --------------------------------------------------------------------------------------------
# The prediction
# --------------------------------------------------------------------------------------------
def _block_ratio_se(d2: np.ndarray, v: np.ndarray, t_ns: np.ndarray | None, block_s: float) -> tuple[float | None, int]:
    """Standard error of sqrt(sum d²/sum v) from time blocks (delete-one-block jackknife)."""
    if t_ns is None:
        return None, 0
    b = ((np.asarray(t_ns, np.int64) - np.min(t_ns)) // int(block_s * 1e9)).astype(np.int64)
    ub, inv = np.unique(b, return_inverse=True)
    nb = len(ub)
    if nb < 3:
        return None, nb
    sd = np.bincount(inv, d2, nb)
    sv = np.bincount(inv, v, nb)
    loo = np.sqrt((sd.sum() - sd) / (sv.sum() - sv))
    se = math.sqrt((nb - 1) / nb * np.sum((loo - loo.mean()) ** 2))
    return float(se), int(nb)


def predict_two_pass(distance_m: np.ndarray, var_a: np.ndarray, var_b: np.ndarray, clip_m: float | None = None,
                     sigma_a: np.ndarray | None = None, sigma_b: np.ndarray | None = None,
                     t_ns: np.ndarray | None = None, block_s: float = 2.0) -> dict:
    """Measured against predicted two-pass figures over the same pairs.

    distance_m (N,) two-pass distances of the points of A (NaN: no partner); var_a (N,) nᵀC_A n of
    each point of A and var_b (N,) nᵀC_B n of its partner in B [m²]; clip_m: only |d| <= clip_m
    (the evaluation's clipped set). sigma_a/sigma_b (N,) [m]: the stored sqrt(trace C), for the
    isotropic approximation σ²/3 alongside. t_ns (N,): the times of the points of A, for a
    standard error of the ratio from ``block_s`` time blocks (trajectory errors are correlated
    within a block, so the point count overstates the independent draws).

    Returns pairs, measured rms_d_m, predicted_rms_d_m, ratio (measured/predicted), the
    equal-quality precisions RMS/√2 (measured and predicted, same ratio), the mean of d, the
    standard error of the ratio and, with sigmas, the isotropic prediction and its ratio."""
    d = np.asarray(distance_m, float)
    va, vb = np.asarray(var_a, float), np.asarray(var_b, float)
    if not (d.shape == va.shape == vb.shape) or d.ndim != 1:
        raise PredictError(f"predict_two_pass: distance, var_a and var_b must be (N,) alike, got "
                           f"{d.shape}, {va.shape}, {vb.shape}")
    use = np.isfinite(d) & np.isfinite(va) & np.isfinite(vb)
    if clip_m is not None:
        use &= np.abs(d) <= clip_m
    n = int(use.sum())
    if n == 0:
        raise PredictError("predict_two_pass: no pair with a partner (and within the clip)")
    du, v = d[use], va[use] + vb[use]
    rms = float(np.sqrt(np.mean(du**2)))
    pred = float(np.sqrt(np.mean(v)))
    se, nb = _block_ratio_se(du**2, v, None if t_ns is None else np.asarray(t_ns)[use], block_s)
    out = {"pairs": n, "clip_m": clip_m, "rms_d_m": rms, "mean_d_m": float(du.mean()),
           "predicted_rms_d_m": pred, "ratio": rms / pred,
           "precision_m": rms / math.sqrt(2.0), "predicted_precision_m": pred / math.sqrt(2.0),
           "predicted_rms_d_a_part_m": float(np.sqrt(np.mean(va[use]))),
           "predicted_rms_d_b_part_m": float(np.sqrt(np.mean(vb[use]))),
           "ratio_se": se, "blocks": nb, "block_s": block_s if t_ns is not None else None,
           "prediction": "sqrt(mean(n^T (C_A + C_B) n)) over the same pairs; precision = RMS/sqrt(2)"}
    if sigma_a is not None and sigma_b is not None:
        s2 = (np.asarray(sigma_a, float)[use] ** 2 + np.asarray(sigma_b, float)[use] ** 2) / 3.0
        iso = float(np.sqrt(np.mean(s2)))
        out["isotropic_predicted_rms_d_m"] = iso
        out["isotropic_ratio"] = rms / iso
    return out


def two_pass_prediction(result, cov_a: np.ndarray, cov_b_of, clip_m: float | None = None,
                        t_ns: np.ndarray | None = None, sigma_a=None, sigma_b=None, block_s: float = 2.0) -> dict:
    """:func:`predict_two_pass` from a two-pass :class:`EvaluationResult` (its
    ``extra['reference_index']`` and ``extra['reference_normal']``): cov_a (N, 3, 3) of the
    evaluated points of A; cov_b_of(index array) -> (k, 3, 3) covariances of those points of B
    (computed only for the partners); sigma_b (M,) all of B's sigmas (optional)."""
    ri = result.extra.get("reference_index")
    nrm = result.extra.get("reference_normal")
    if ri is None or nrm is None:
        raise PredictError("two_pass_prediction: the evaluation was not a two-pass one (no reference index/normal)")
    d = np.asarray(result.distance_m, float)
    if len(cov_a) != len(d):
        raise PredictError(f"two_pass_prediction: {len(cov_a)} covariances of A for {len(d)} distances")
    have = (ri >= 0) & np.isfinite(d) & np.all(np.isfinite(nrm), axis=1)
    if clip_m is not None:
        have &= np.abs(d) <= clip_m
    va = np.full(len(d), np.nan)
    vb = np.full(len(d), np.nan)
    va[have] = normal_variance(np.asarray(cov_a)[have], nrm[have])
    vb[have] = normal_variance(cov_b_of(ri[have]), nrm[have])
    sb = None
    if sigma_a is not None and sigma_b is not None:
        sb = np.full(len(d), np.nan)
        sb[have] = np.asarray(sigma_b, float)[ri[have]]
    return predict_two_pass(np.where(have, d, np.nan), va, vb, clip_m, sigma_a, sb, t_ns, block_s)
