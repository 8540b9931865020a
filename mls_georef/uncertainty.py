"""Per-point propagated covariance of georeferenced points (first order through the equation).

    x_map = p(t) + R(t)·l,   l = Δ + R_s^b·x_s,   x_s = d·(cos a, sin a, 0),   R = R_b^map

Error sources and their Jacobians (map axes):
- position δp, covariance cov_pos(t) [m²]: I.
- attitude δθ with R_true = Exp(δθ)·R (map axes), cov_att(t) [rad²]: −[R·l]×.
- lever arm δΔ [m]: R. Boresight δα, δβ, δγ [rad] with R_s^b = Rz(γ)Ry(β)Rx(α):
  R·[a_α×v, a_β×v, a_γ×v], v = R_s^b·x_s, a_α = Rz(γ)Ry(β)e_x, a_β = Rz(γ)e_y, a_γ = e_z;
  jointly with the calibration's 6x6 covariance (x, y, z, α, β, γ).
- range noise σ_d(d) along w = R_s^b·(cos a, sin a, 0); angle noise σ_a across it,
  d·σ_a along w⊥ = R_s^b·(−sin a, cos a, 0).
The trajectory covariances are interpolated linearly to each return's time. The errors are
treated as independent between groups. ``sigma`` = √trace(C), the 3-D RMS radius [m].
"""
from __future__ import annotations

import numpy as np

from mls_georef.calibration import Calibration
from mls_georef.georef import CHUNK, PoseTable, Returns, as_pose_table, quat_to_matrix
from mls_georef.params import NoiseModel


def _boresight_axes(cal: Calibration) -> np.ndarray:
    """(3, 3) rows a_α, a_β, a_γ in base_link (the axes of the three boresight rotations)."""
    from mls.frames import ry, rz

    _, beta, gamma = np.radians(cal.boresight_deg)
    a_alpha = rz(gamma) @ ry(beta) @ np.array([1.0, 0.0, 0.0])
    a_beta = rz(gamma) @ np.array([0.0, 1.0, 0.0])
    return np.stack([a_alpha, a_beta, np.array([0.0, 0.0, 1.0])])


def _body_parts(d, a, cal: Calibration, noise: NoiseModel):
    """Body-frame quantities of a chunk: l (n,3), v = R_s^b x_s, w, w⊥, σ_d."""
    R = cal.R_sb
    ca, sa = np.cos(a), np.sin(a)
    w = ca[:, None] * R[:, 0] + sa[:, None] * R[:, 1]
    wp = -sa[:, None] * R[:, 0] + ca[:, None] * R[:, 1]
    v = d[:, None] * w
    return cal.lever_arm_m + v, v, w, wp, noise.range_sigma(d)


def body_covariance(d: np.ndarray, a: np.ndarray, cal: Calibration, noise: NoiseModel) -> np.ndarray:
    """(n, 3, 3) covariance of l = Δ + R_s^b·x_s in base_link [m²] from calibration and scanner noise."""
    _, v, w, wp, sd = _body_parts(d, a, cal, noise)
    C = (sd**2)[:, None, None] * w[:, :, None] * w[:, None, :]
    sa = noise.angle_sigma_rad
    if sa > 0:
        C += ((d * sa) ** 2)[:, None, None] * wp[:, :, None] * wp[:, None, :]
    if noise.include_calibration:
        B = np.empty((len(d), 3, 6))
        B[:, :, :3] = np.eye(3)
        B[:, :, 3:] = np.cross(_boresight_axes(cal)[None, :, :], v[:, None, :]).transpose(0, 2, 1)
        C += np.einsum("nij,jk,nlk->nil", B, cal.covariance, B)
    return C


def _skew(y: np.ndarray) -> np.ndarray:
    z = np.zeros(len(y))
    return np.stack([np.stack([z, -y[:, 2], y[:, 1]], -1), np.stack([y[:, 2], z, -y[:, 0]], -1),
                     np.stack([-y[:, 1], y[:, 0], z], -1)], axis=-2)


def point_covariance(returns: Returns, poses: PoseTable, calibration: Calibration,
                     noise: NoiseModel) -> np.ndarray:
    """(N, 3, 3) covariance [m²] of each georeferenced return in map axes."""
    pt = as_pose_table(poses)
    n = len(returns)
    out = np.empty((n, 3, 3))
    for a0 in range(0, n, CHUNK):
        b0 = min(a0 + CHUNK, n)
        d, ang = returns.range_m[a0:b0], returns.angle_rad[a0:b0]
        k, u = pt.locate(returns.t_ns[a0:b0])
        R = quat_to_matrix(pt.quaternions(k, u))
        Cb = body_covariance(d, ang, calibration, noise)
        C = R @ Cb @ np.swapaxes(R, 1, 2)
        if noise.include_trajectory:
            cp, ca = pt.covariances(k, u)
            if cp is not None:
                C += cp
            if ca is not None:
                l, *_ = _body_parts(d, ang, calibration, noise)
                S = _skew(np.einsum("nij,nj->ni", R, l))
                C += S @ ca @ np.swapaxes(S, 1, 2)
        out[a0:b0] = C
    return out


def _calibration_trace_constants(cal: Calibration) -> tuple[float, float, float, float, float, float]:
    """Constants of trace(B Σ Bᵀ) = T + 2d(ca·s0 + sa·s1) + d²(ca²·k00 + 2·ca·sa·k01 + sa²·k11).

    With v = d(ca·c0 + sa·c1) (c0, c1 the first two columns of R_s^b) the boresight Jacobian is
    J = d(ca·A0 + sa·A1), A0 = [a_α×c0, a_β×c0, a_γ×c0] (columns), A1 likewise with c1."""
    cache = getattr(cal, "_cache", None)
    if cache is not None and "trace_constants" in cache:
        return cache["trace_constants"]
    R = cal.R_sb
    axes = _boresight_axes(cal)
    A0 = np.cross(axes, R[:, 0]).T
    A1 = np.cross(axes, R[:, 1]).T
    S = cal.covariance
    Sla, Saa = S[:3, 3:], S[3:, 3:]
    out = (float(np.trace(S[:3, :3])), float(np.sum(Sla * A0)), float(np.sum(Sla * A1)),
           float(np.trace(A0 @ Saa @ A0.T)), float(np.trace(A0 @ Saa @ A1.T)), float(np.trace(A1 @ Saa @ A1.T)))
    if cache is not None:
        cache["trace_constants"] = out
    return out


def _cov_soa(pt: PoseTable):
    """Per-interval structure-of-arrays of the covariances: trace of cov_pos and the six unique
    components and trace of cov_att, each as (start value, increment) over the intervals."""
    cached = getattr(pt, "_cov_soa_cache", None)
    if cached is not None:
        return cached

    def start_inc(a):
        if len(a) == 1:
            return np.ascontiguousarray(a), np.zeros(1)
        return np.ascontiguousarray(a[:-1]), np.ascontiguousarray(np.diff(a))

    tp = None if pt.cov_pos is None else start_inc(np.einsum("nii->n", pt.cov_pos))
    ta = None
    if pt.cov_att is not None:
        c = pt.cov_att
        comps = [c[:, 0, 0], c[:, 1, 1], c[:, 2, 2], c[:, 0, 1] + c[:, 1, 0], c[:, 0, 2] + c[:, 2, 0],
                 c[:, 1, 2] + c[:, 2, 1]]
        ta = [start_inc(np.ascontiguousarray(x)) for x in comps]
    pt._cov_soa_cache = (tp, ta)
    return pt._cov_soa_cache


def point_sigma(returns: Returns, poses: PoseTable, calibration: Calibration, noise: NoiseModel,
                lever_map: np.ndarray | None = None) -> np.ndarray:
    """(N,) σ = √trace(C) [m] without forming C (the trace is invariant under the rotation R, and
    each group's trace is a closed form in d, cos a, sin a), structure-of-arrays.

    ``lever_map``: R(t)·l (N, 3) from :func:`mls_georef.georef.georeference_returns` with
    ``return_lever=True``; computed here when needed and not given."""
    from mls_georef.georef import georeference_returns

    pt = as_pose_table(poses)
    n = len(returns)
    out = np.empty(n)
    T, s0, s1, k00, k01, k11 = _calibration_trace_constants(calibration)
    sa2 = noise.angle_sigma_rad ** 2
    use_traj = noise.include_trajectory and (pt.cov_pos is not None or pt.cov_att is not None)
    tp, ta = _cov_soa(pt) if use_traj else (None, None)
    if use_traj and ta is not None and lever_map is None:
        _, lever_map = georeference_returns(returns, pt, calibration, return_lever=True)
    knee, slope, s_d = noise.range_knee_m, noise.range_slope_ppm * 1e-6, noise.range_sigma_m
    for a0 in range(0, n, CHUNK):
        b0 = min(a0 + CHUNK, n)
        d = returns.range_m[a0:b0]
        sd = s_d + slope * np.maximum(d - knee, 0.0)
        tr = sd * sd + (d * d) * sa2
        if noise.include_calibration:
            ca, sa = returns.cos_a[a0:b0], returns.sin_a[a0:b0]
            tr += T + 2.0 * d * (ca * s0 + sa * s1) + (d * d) * (ca * ca * k00 + 2.0 * ca * sa * k01 + sa * sa * k11)
        if use_traj:
            k, u = pt.locate(returns.t_ns[a0:b0])
            if tp is not None:
                tr += tp[0][k] + u * tp[1][k]
            if ta is not None:
                y = lever_map[a0:b0]
                yx, yy, yz = y[:, 0], y[:, 1], y[:, 2]
                c = [st[k] + u * inc[k] for st, inc in ta]     # xx, yy, zz, 2xy, 2xz, 2yz
                # trace([y]x C [y]xᵀ) = |y|² tr C − yᵀ C y
                tr += ((yy * yy + yz * yz) * c[0] + (yx * yx + yz * yz) * c[1] + (yx * yx + yy * yy) * c[2]
                       - yx * yy * c[3] - yx * yz * c[4] - yy * yz * c[5])
        out[a0:b0] = np.sqrt(np.maximum(tr, 0.0))
    return out


def consistency(errors: np.ndarray, sigma: np.ndarray, range_m: np.ndarray,
                bins_m=(0.0, 2.0, 5.0, 10.0, 20.0, 30.0), min_points: int = 50) -> dict:
    """RMS of the true 3-D errors over RMS of sigma, overall and per range bin.

    errors (N, 3) [m] (estimate − truth), sigma (N,) [m], range_m (N,) [m]. A consistent
    stochastic model gives ratios near 1 (the issue asks for [0.8, 1.25])."""
    e2 = np.einsum("ni,ni->n", errors, errors)
    s2 = np.asarray(sigma, float) ** 2
    out = {"ratio": float(np.sqrt(e2.mean() / s2.mean())), "rms_error_m": float(np.sqrt(e2.mean())),
           "rms_sigma_m": float(np.sqrt(s2.mean())), "points": int(len(e2)), "bins": []}
    idx = np.digitize(range_m, bins_m) - 1
    for i in range(len(bins_m) - 1):
        m = idx == i
        if m.sum() >= min_points:
            out["bins"].append({"range_m": [float(bins_m[i]), float(bins_m[i + 1])], "points": int(m.sum()),
                                "rms_error_m": float(np.sqrt(e2[m].mean())),
                                "rms_sigma_m": float(np.sqrt(s2[m].mean())),
                                "ratio": float(np.sqrt(e2[m].mean() / s2[m].mean()))})
    return out
