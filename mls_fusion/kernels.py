"""Numba kernels of the fusion filter: strapdown mechanization in local-level ENU and the
error-state covariance propagation (the hot loop; everything else is plain numpy).

Frames and units: n = local level East-North-Up at the current position, b = base_link (FLU).
Nominal state ``x`` (NX = 22, float64):
  0 lat [rad], 1 lon [rad], 2 h [m] (ellipsoidal), 3:6 v^n [m/s] (E, N, U),
  6:10 q_b^n (w, x, y, z; R_b^n), 10:13 gyro bias [rad/s], 13:16 accel bias [m/s^2],
  16:19 gyro scale factor [-], 19:22 accel scale factor [-].
IMU model: measured = (1 + s) * true + b + noise (per axis), increments over the sample interval.
Error state (NE = 21), true = estimate (+) error:
  0:3 dr^n [m] (E, N, U), 3:6 dv^n [m/s], 6:9 phi [rad] with R_true = Exp(phi) R_est (n-frame),
  9:12 dbg, 12:15 dba, 15:18 dsg, 18:21 dsa.
Work array ``w`` (NW = 38): 0:3 previous compensated dtheta, 3:6 previous dv, 6 T of the block [s],
  7:16 sum C dt, 16:25 sum C diag(dtheta), 25:34 sum C diag(dv), 34:37 sum C dv, 37 has-previous flag.
The covariance is propagated at nodes (every grid point and every measurement epoch) with
Phi = I + A + A^2/2, A = integral of F over the block (the time-varying parts summed per sample).
Earth model: the same formulas as mls.earth (WGS84 radii, Somigliana normal gravity, earth rate);
a test checks them against mls.earth.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from mls.earth import A as _A, B_AXIS as _B, E2 as _E2, F as _F, GM as _GM, OMEGA_IE as _OM

NX, NE, NW = 22, 21, 38
A_WGS, E2_WGS, F_WGS, GM_WGS, OM_WGS, B_WGS = _A, _E2, _F, _GM, _OM, _B
#: parameter vector layout (prm)
P_QG, P_QA, P_TAUG, P_TAUA, P_QBG, P_QBA, P_TAUSG, P_TAUSA, P_QSG, P_QSA, P_USESCALE, P_NEEDPHI = range(12)
NPRM = 12


@njit(cache=True)
def gravity(lat, h):
    """Normal gravity magnitude [m/s^2] (same formula as mls.earth.normal_gravity)."""
    s2 = math.sin(lat) ** 2
    ge, k = 9.7803253359, 0.00193185265241
    g0 = ge * (1.0 + k * s2) / math.sqrt(1.0 - E2_WGS * s2)
    m = OM_WGS * OM_WGS * A_WGS * A_WGS * B_WGS / GM_WGS
    return g0 * (1.0 - 2.0 / A_WGS * (1.0 + F_WGS + m - 2.0 * F_WGS * s2) * h + 3.0 / (A_WGS * A_WGS) * h * h)


@njit(cache=True)
def radii(lat):
    s2 = math.sin(lat) ** 2
    wq = math.sqrt(1.0 - E2_WGS * s2)
    return A_WGS * (1.0 - E2_WGS) / (wq * wq * wq), A_WGS / wq


@njit(cache=True)
def quat_to_dcm(q, C):
    w, x, y, z = q[0], q[1], q[2], q[3]
    C[0, 0] = 1 - 2 * (y * y + z * z); C[0, 1] = 2 * (x * y - w * z); C[0, 2] = 2 * (x * z + w * y)
    C[1, 0] = 2 * (x * y + w * z); C[1, 1] = 1 - 2 * (x * x + z * z); C[1, 2] = 2 * (y * z - w * x)
    C[2, 0] = 2 * (x * z - w * y); C[2, 1] = 2 * (y * z + w * x); C[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True)
def rotvec_quat(r0, r1, r2, out):
    a = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if a < 1e-8:
        s = 0.5 - a * a / 48.0
        out[0] = 1.0 - a * a / 8.0
    else:
        s = math.sin(0.5 * a) / a
        out[0] = math.cos(0.5 * a)
    out[1] = r0 * s; out[2] = r1 * s; out[3] = r2 * s


@njit(cache=True)
def quat_mul(p, q, out):
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw


@njit(cache=True)
def earth_terms(lat, h, vE, vN):
    """(w_ie^n, w_en^n, RM, RN) at a position/velocity."""
    RM, RN = radii(lat)
    wie = np.array([0.0, OM_WGS * math.cos(lat), OM_WGS * math.sin(lat)])
    wen = np.array([-vN / (RM + h), vE / (RN + h), vE * math.tan(lat) / (RN + h)])
    return wie, wen, RM, RN


@njit(cache=True)
def mech_step(x, w, dth_m, dv_m, hdt):
    """One strapdown step over hdt [s] with raw increments dth_m [rad], dv_m [m/s] (FLU).

    Compensates bias and scale, applies rotation/sculling and coning corrections with the previous
    increments, updates velocity (Coriolis, transport rate, normal gravity), position (trapezoid)
    and attitude (body rotation vector, then the n-frame rotation). Accumulates the block sums
    used by the covariance propagation."""
    dth = np.empty(3)
    dv = np.empty(3)
    for i in range(3):
        dth[i] = (dth_m[i] - x[10 + i] * hdt) / (1.0 + x[16 + i])
        dv[i] = (dv_m[i] - x[13 + i] * hdt) / (1.0 + x[19 + i])
    if w[37] > 0.5 and w[6] >= 0.0:
        pth0, pth1, pth2 = w[0], w[1], w[2]
        pv0, pv1, pv2 = w[3], w[4], w[5]
    else:
        pth0 = pth1 = pth2 = pv0 = pv1 = pv2 = 0.0
    lat, h = x[0], x[2]
    vE, vN, vU = x[3], x[4], x[5]
    wie, wen, RM, RN = earth_terms(lat, h, vE, vN)
    C = np.empty((3, 3))
    quat_to_dcm(x[6:10], C)
    # velocity: rotation and sculling corrections in b, then n-frame rotation over the step
    a0 = dth[1] * dv[2] - dth[2] * dv[1]
    a1 = dth[2] * dv[0] - dth[0] * dv[2]
    a2 = dth[0] * dv[1] - dth[1] * dv[0]
    s0 = (pth1 * dv[2] - pth2 * dv[1]) + (pv1 * dth[2] - pv2 * dth[1])
    s1 = (pth2 * dv[0] - pth0 * dv[2]) + (pv2 * dth[0] - pv0 * dth[2])
    s2 = (pth0 * dv[1] - pth1 * dv[0]) + (pv0 * dth[1] - pv1 * dth[0])
    vb0 = dv[0] + 0.5 * a0 + s0 / 12.0
    vb1 = dv[1] + 0.5 * a1 + s1 / 12.0
    vb2 = dv[2] + 0.5 * a2 + s2 / 12.0
    vn0 = C[0, 0] * vb0 + C[0, 1] * vb1 + C[0, 2] * vb2
    vn1 = C[1, 0] * vb0 + C[1, 1] * vb1 + C[1, 2] * vb2
    vn2 = C[2, 0] * vb0 + C[2, 1] * vb1 + C[2, 2] * vb2
    z0 = (wie[0] + wen[0]) * hdt
    z1 = (wie[1] + wen[1]) * hdt
    z2 = (wie[2] + wen[2]) * hdt
    # (I - 0.5 [zeta x]) vn
    f0 = vn0 - 0.5 * (z1 * vn2 - z2 * vn1)
    f1 = vn1 - 0.5 * (z2 * vn0 - z0 * vn2)
    f2 = vn2 - 0.5 * (z0 * vn1 - z1 * vn0)
    g = gravity(lat, h)
    c0 = 2 * wie[0] + wen[0]
    c1 = 2 * wie[1] + wen[1]
    c2 = 2 * wie[2] + wen[2]
    cor0 = c1 * vU - c2 * vN
    cor1 = c2 * vE - c0 * vU
    cor2 = c0 * vN - c1 * vE
    nvE = vE + f0 - cor0 * hdt
    nvN = vN + f1 - cor1 * hdt
    nvU = vU + f2 + (-g - cor2) * hdt
    # position (trapezoid in velocity)
    mE, mN, mU = 0.5 * (vE + nvE), 0.5 * (vN + nvN), 0.5 * (vU + nvU)
    x[2] = h + mU * hdt
    hm = 0.5 * (h + x[2])
    x[0] = lat + mN * hdt / (RM + hm)
    latm = 0.5 * (lat + x[0])
    x[1] = x[1] + mE * hdt / ((RN + hm) * math.cos(latm))
    x[3], x[4], x[5] = nvE, nvN, nvU
    # attitude: body rotation vector with coning, n-frame rotation at the mid point
    r0 = dth[0] + (pth1 * dth[2] - pth2 * dth[1]) / 12.0
    r1 = dth[1] + (pth2 * dth[0] - pth0 * dth[2]) / 12.0
    r2 = dth[2] + (pth0 * dth[1] - pth1 * dth[0]) / 12.0
    wie2, wen2, _, _ = earth_terms(latm, hm, mE, mN)
    qb = np.empty(4)
    qn = np.empty(4)
    tmp = np.empty(4)
    rotvec_quat(r0, r1, r2, qb)
    rotvec_quat(-(wie2[0] + wen2[0]) * hdt, -(wie2[1] + wen2[1]) * hdt, -(wie2[2] + wen2[2]) * hdt, qn)
    quat_mul(x[6:10], qb, tmp)
    quat_mul(qn, tmp, qb)
    nq = math.sqrt(qb[0] ** 2 + qb[1] ** 2 + qb[2] ** 2 + qb[3] ** 2)
    if qb[0] < 0:
        nq = -nq
    for i in range(4):
        x[6 + i] = qb[i] / nq
    # block sums for the covariance (C at the start of the step)
    w[6] += hdt
    for i in range(3):
        w[34 + i] += C[i, 0] * dv[0] + C[i, 1] * dv[1] + C[i, 2] * dv[2]
        for j in range(3):
            w[7 + 3 * i + j] += C[i, j] * hdt
            w[16 + 3 * i + j] += C[i, j] * dth[j]
            w[25 + 3 * i + j] += C[i, j] * dv[j]
    for i in range(3):
        w[i] = dth[i]
        w[3 + i] = dv[i]
    w[37] = 1.0


@njit(cache=True)
def transition(x, w, prm, Phi, Qd):
    """Phi (NE x NE) and the discrete noise diagonal Qd of the block summed in w (ends at x)."""
    T = w[6]
    lat, h, vE, vN, vU = x[0], x[2], x[3], x[4], x[5]
    wie, wen, RM, RN = earth_terms(lat, h, vE, vN)
    A = np.zeros((NE, NE))
    for i in range(3):
        A[i, 3 + i] = T
    dgdh = gravity(lat, h + 0.5) - gravity(lat, h - 0.5)
    A[5, 2] = -dgdh * T
    c = 2 * wie + wen
    # -[c x] + [v x] Mv,  Mv maps dv to d w_en
    Mv = np.zeros((3, 3))
    Mv[0, 1] = -1.0 / (RM + h)
    Mv[1, 0] = 1.0 / (RN + h)
    Mv[2, 0] = math.tan(lat) / (RN + h)
    vx = np.array([[0.0, -vU, vN], [vU, 0.0, -vE], [-vN, vE, 0.0]])
    vM = vx @ Mv
    cx = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    win = wie + wen
    wx = np.array([[0.0, -win[2], win[1]], [win[2], 0.0, -win[0]], [-win[1], win[0], 0.0]])
    fn0, fn1, fn2 = w[34], w[35], w[36]
    fx = np.array([[0.0, -fn2, fn1], [fn2, 0.0, -fn0], [-fn1, fn0, 0.0]])
    for i in range(3):
        for j in range(3):
            A[3 + i, 3 + j] = (-cx[i, j] + vM[i, j]) * T
            A[3 + i, 6 + j] = -fx[i, j]
            A[3 + i, 12 + j] = -w[7 + 3 * i + j]
            A[6 + i, 3 + j] = -Mv[i, j] * T
            A[6 + i, 6 + j] = -wx[i, j] * T
            A[6 + i, 9 + j] = -w[7 + 3 * i + j]
            if prm[P_USESCALE] > 0.5:
                A[3 + i, 18 + j] = -w[25 + 3 * i + j]
                A[6 + i, 15 + j] = -w[16 + 3 * i + j]
    for i in range(3):
        A[9 + i, 9 + i] = -T / prm[P_TAUG]
        A[12 + i, 12 + i] = -T / prm[P_TAUA]
        A[15 + i, 15 + i] = -T / prm[P_TAUSG]
        A[18 + i, 18 + i] = -T / prm[P_TAUSA]
    A2 = A @ A
    for i in range(NE):
        for j in range(NE):
            Phi[i, j] = A[i, j] + 0.5 * A2[i, j]
        Phi[i, i] += 1.0
    for i in range(NE):
        Qd[i] = 0.0
    for i in range(3):
        Qd[3 + i] = prm[P_QA] * T
        Qd[6 + i] = prm[P_QG] * T
        Qd[9 + i] = prm[P_QBG] * T
        Qd[12 + i] = prm[P_QBA] * T
        if prm[P_USESCALE] > 0.5:
            Qd[15 + i] = prm[P_QSG] * T
            Qd[18 + i] = prm[P_QSA] * T


@njit(cache=True)
def cov_node(x, w, P, Phi_acc, prm):
    """Propagate P over the block summed in w, accumulate Phi_acc, reset the block sums."""
    Phi = np.empty((NE, NE))
    Qd = np.empty(NE)
    transition(x, w, prm, Phi, Qd)
    for i in range(NE):
        P[i, i] += 0.5 * Qd[i]
    Pn = Phi @ P @ Phi.T
    for i in range(NE):
        for j in range(i, NE):
            v = 0.5 * (Pn[i, j] + Pn[j, i])
            P[i, j] = v
            P[j, i] = v
        P[i, i] += 0.5 * Qd[i]
    if prm[P_NEEDPHI] > 0.5:   # the smoother's transition between its nodes (not needed live)
        Phi_acc[:, :] = Phi @ Phi_acc
    for i in range(6, 37):
        w[i] = 0.0


@njit(cache=True)
def advance(x, P, w, Phi_acc, tk, imu_t, imu_dt, imu_dth, imu_dv, n_imu, t_stop, stop_node,
            grid_ns, rts_ns, prm, out_t, out_x, out_P, out_w, out_phi, out_k, out_rts, n_out0, max_out):
    """Integrate IMU samples from the current time tk[0] (inside sample tk[1]) up to t_stop [ns] or
    the end of the data, making a node at every multiple of grid_ns and (if stop_node) at t_stop.

    Sample k spans (imu_t[k] - imu_dt[k], imu_t[k]]; a part of it is integrated with the same mean
    rate. Each node writes a checkpoint (time, x, P, w, Phi_acc before any reset, next sample, whether
    it is a smoother node) at out_*[n]. Returns the number of nodes written (from n_out0)."""
    n = n_out0
    tcur = tk[0]
    k = tk[1]
    dth = np.empty(3)
    dv = np.empty(3)
    while k < n_imu and n < max_out:
        t_end_k = imu_t[k]
        if t_end_k <= tcur:
            k += 1
            continue
        t_beg_k = t_end_k - imu_dt[k]
        if tcur < t_beg_k:
            tcur = t_beg_k  # should not happen (samples are contiguous)
        tg = (tcur // grid_ns + 1) * grid_ns
        te = t_end_k
        if tg < te:
            te = tg
        if t_stop < te:
            te = t_stop
        if te <= tcur:
            break  # t_stop reached (the caller makes a node there if needed)
        frac = (te - tcur) / imu_dt[k]
        for i in range(3):
            dth[i] = imu_dth[k, i] * frac
            dv[i] = imu_dv[k, i] * frac
        mech_step(x, w, dth, dv, (te - tcur) * 1e-9)
        tcur = te
        if te == t_end_k:
            k += 1
        is_grid = (te % grid_ns) == 0
        is_stop = te == t_stop
        if is_grid or (is_stop and stop_node):
            rts = is_stop and stop_node
            if rts_ns > 0 and (te % rts_ns) == 0:
                rts = True
            if w[6] > 0.0:
                cov_node(x, w, P, Phi_acc, prm)
            out_t[n] = te
            out_x[n, :] = x
            out_P[n, :, :] = P
            out_w[n, :] = w
            out_phi[n, :, :] = Phi_acc
            out_k[n] = k
            out_rts[n] = rts
            n += 1
            if rts:
                Phi_acc[:, :] = 0.0
                for i in range(NE):
                    Phi_acc[i, i] = 1.0
        if is_stop:
            break
    tk[0] = tcur
    tk[1] = k
    return n


@njit(cache=True)
def rts_backward(Pf, Pp, Phi, dxu, dxs, Ps):
    """Rauch-Tung-Striebel backward pass over smoother nodes 0..N-1 of the error-state filter.

    Pf[k]: filtered covariance at node k (after its updates); Pp[k]: predicted covariance at node k
    (before its updates); Phi[k]: transition from node k-1 to node k; dxu[k]: the total error-state
    correction applied by the updates at node k. Output: dxs[k], the smoothed error relative to the
    filtered nominal at node k, and Ps[k] its covariance."""
    N = Pf.shape[0]
    dxs[N - 1, :] = 0.0
    Ps[N - 1] = Pf[N - 1]
    for k in range(N - 2, -1, -1):
        e = dxs[k + 1] + dxu[k + 1]                   # smoothed error relative to predicted nominal
        B = Phi[k + 1] @ Pf[k]                         # = (Pf Phi^T)^T
        S = Pp[k + 1].copy()
        for i in range(NE):
            if S[i, i] <= 0.0:
                S[i, i] = 1e-30
        Gt = np.linalg.solve(S, B)                    # G^T = Pp^-1 Phi Pf
        G = Gt.T
        dxs[k] = G @ e
        D = Ps[k + 1] - Pp[k + 1]
        Pn = Pf[k] + G @ D @ Gt
        Ps[k] = 0.5 * (Pn + Pn.T)


@njit(cache=True)
def apply_dx(x, dx):
    """In place: x (+) dx for one nominal state (see mls_fusion.state.apply_correction)."""
    lat, h = x[0], x[2]
    RM, RN = radii(lat)
    x[0] = lat + dx[1] / (RM + h)
    x[1] = x[1] + dx[0] / ((RN + h) * math.cos(lat))
    x[2] = h + dx[2]
    for i in range(3):
        x[3 + i] += dx[3 + i]
    dq = np.empty(4)
    qn = np.empty(4)
    rotvec_quat(dx[6], dx[7], dx[8], dq)
    quat_mul(dq, x[6:10], qn)
    nq = math.sqrt(qn[0] ** 2 + qn[1] ** 2 + qn[2] ** 2 + qn[3] ** 2)
    if qn[0] < 0:
        nq = -nq
    for i in range(4):
        x[6 + i] = qn[i] / nq
    for i in range(12):
        x[10 + i] += dx[9 + i]


@njit(cache=True)
def kf_update(x, P, r, H, R, gate, dx_out):
    """Gated EKF update in place (Joseph form), then the error-state reset x (+) dx.

    Returns the normalized innovation squared d2 (>= 0), or -1 when S is not positive definite,
    or -(d2 + 2) when the gate rejects it (x and P unchanged in both cases)."""
    m = r.shape[0]
    PHt = P @ H.T
    S = H @ PHt + R
    for i in range(m):
        for j in range(m):
            if not np.isfinite(S[i, j]):
                return -1.0
    # Cholesky by hand (m <= 3) so that an indefinite S is a return code, not an exception
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = S[i, j]
            for q in range(j):
                s -= L[i, q] * L[j, q]
            if i == j:
                if s <= 0.0:
                    return -1.0
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    Si = np.linalg.inv(S)
    d2 = 0.0
    for i in range(m):
        for j in range(m):
            d2 += r[i] * Si[i, j] * r[j]
    if not np.isfinite(d2):
        return -1.0
    if d2 > gate:
        return -(d2 + 2.0)
    Kg = PHt @ Si
    dx = Kg @ r
    IKH = -Kg @ H
    for i in range(NE):
        IKH[i, i] += 1.0
    Pn = IKH @ P @ IKH.T + Kg @ R @ Kg.T
    for i in range(NE):
        for j in range(NE):
            P[i, j] = 0.5 * (Pn[i, j] + Pn[j, i])
    dx_out[:] = dx
    apply_dx(x, dx)
    return d2


# ------------------------------------------------------------------------------------------ outputs
#: layout of one output row (:func:`output_row`): the numbers of a published pose, float64
O_LAT, O_LON, O_H = 0, 1, 2            # geodetic [deg, deg, m] of base_link
O_VEL = slice(3, 6)                     # v^n [m/s] ENU
O_QBN = slice(6, 10)                    # R_b^n as (x, y, z, w)
O_POS = slice(10, 13)                   # map ENU position [m]
O_QBMAP = slice(13, 17)                 # R_b^map as (x, y, z, w), w >= 0
O_VBODY = slice(17, 20)                 # velocity in base_link [m/s]
O_WBODY = slice(20, 23)                 # angular rate of base_link w.r.t. the local level frame, in base_link [rad/s]
O_COVPOS = slice(23, 32)                # 3x3 ENU position covariance [m^2]
O_COVATT = slice(32, 41)                # 3x3 n-frame attitude-error covariance [rad^2]
O_COV6 = slice(41, 77)                  # 6x6 pose covariance: position (ENU), attitude error in map axes
O_BG = slice(77, 80)                    # gyro bias [rad/s]
O_BA = slice(80, 83)                    # accel bias [m/s^2]
NOUT = 83


@njit(cache=True)
def geodetic_ecef(lat, lon, h, out):
    """Geodetic [rad, rad, m] -> ECEF [m] (WGS84; the closed form of pymap3d.geodetic2ecef)."""
    s, c = math.sin(lat), math.cos(lat)
    n = A_WGS / math.sqrt(1.0 - E2_WGS * s * s)
    out[0] = (n + h) * c * math.cos(lon)
    out[1] = (n + h) * c * math.sin(lon)
    out[2] = (n * (1.0 - E2_WGS) + h) * s


@njit(cache=True)
def enu_to_ecef(lat, lon, R):
    """R_n^e at (lat, lon) [rad]: columns East, North, Up in ECEF (as mls.earth.rot_enu_to_ecef)."""
    sb, cb, sl, cl = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    R[0, 0] = -sl; R[0, 1] = -sb * cl; R[0, 2] = cb * cl
    R[1, 0] = cl; R[1, 1] = -sb * sl; R[1, 2] = cb * sl
    R[2, 0] = 0.0; R[2, 1] = cb; R[2, 2] = sb


@njit(cache=True)
def origin_frame(lat, lon, h):
    """(ECEF [m], R_map^e) of a map origin at geodetic [rad, rad, m]."""
    e0 = np.empty(3)
    r0 = np.empty((3, 3))
    geodetic_ecef(lat, lon, h, e0)
    enu_to_ecef(lat, lon, r0)
    return e0, r0


@njit(cache=True)
def map_point(lat, lon, h, e0, r0, out):
    """Map ENU [m] of a geodetic point [rad, rad, m]: R_map^e^T (ECEF - ECEF of the origin)."""
    e = np.empty(3)
    geodetic_ecef(lat, lon, h, e)
    d0, d1, d2 = e[0] - e0[0], e[1] - e0[1], e[2] - e0[2]
    for j in range(3):
        out[j] = r0[0, j] * d0 + r0[1, j] * d1 + r0[2, j] * d2


@njit(cache=True)
def map_points(x, e0, r0, out):
    """map_point for every nominal state row x[i] (lat, lon, h in x[i, 0:3])."""
    for i in range(x.shape[0]):
        map_point(x[i, 0], x[i, 1], x[i, 2], e0, r0, out[i])


@njit(cache=True)
def _dcm_quat_xyzw(R, q):
    """Rotation matrix -> unit quaternion (x, y, z, w) with w >= 0."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        x, y, z, w = (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        x, y, z, w = 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        x, y, z, w = (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        x, y, z, w = (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s
    nq = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0:
        nq = -nq
    q[0] = x / nq; q[1] = y / nq; q[2] = z / nq; q[3] = w / nq


@njit(cache=True)
def output_row(x, P9, gyro, e0, r0, has_origin, out):
    """Everything a published pose needs from a nominal state x (NX) and the 9x9 position/velocity/
    attitude covariance P9, into out (NOUT, layout O_*). gyro: the last measured rate [rad/s]
    (base_link), compensated here for bias, scale factor and the earth rate. Without an origin
    (has_origin false) the map parts are zero."""
    lat, lon, h = x[0], x[1], x[2]
    out[O_LAT] = lat * (180.0 / math.pi)
    out[O_LON] = lon * (180.0 / math.pi)
    out[O_H] = h
    for j in range(3):
        out[3 + j] = x[3 + j]
        out[77 + j] = x[10 + j]
        out[80 + j] = x[13 + j]
    Cbn = np.empty((3, 3))
    quat_to_dcm(x[6:10], Cbn)
    out[6] = x[7]; out[7] = x[8]; out[8] = x[9]; out[9] = x[6]
    for i in range(3):
        for j in range(3):
            out[23 + 3 * i + j] = P9[i, j]
            out[32 + 3 * i + j] = P9[6 + i, 6 + j]
    # body velocity and rate: v^b = C^T v^n; w_nb^b = (gyro - b) / (1 + s) - C^T w_ie^n
    wie1, wie2 = OM_WGS * math.cos(lat), OM_WGS * math.sin(lat)
    for j in range(3):
        out[17 + j] = Cbn[0, j] * x[3] + Cbn[1, j] * x[4] + Cbn[2, j] * x[5]
        out[20 + j] = (gyro[j] - x[10 + j]) / (1.0 + x[16 + j]) - (Cbn[1, j] * wie1 + Cbn[2, j] * wie2)
    for k in range(36):
        out[41 + k] = 0.0
    if not has_origin:
        for k in range(10, 17):
            out[k] = 0.0
        return
    map_point(lat, lon, h, e0, r0, out[10:13])
    Rne = np.empty((3, 3))
    enu_to_ecef(lat, lon, Rne)
    Rmn = r0.T @ Rne                    # R_map<-n
    Cbm = Rmn @ Cbn
    _dcm_quat_xyzw(Cbm, out[13:17])
    Patt = Rmn @ np.ascontiguousarray(P9[6:9, 6:9]) @ Rmn.T
    for i in range(3):
        for j in range(3):
            out[41 + 6 * i + j] = P9[i, j]
            out[41 + 6 * (3 + i) + 3 + j] = Patt[i, j]
