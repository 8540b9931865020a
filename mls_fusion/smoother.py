"""Rauch-Tung-Striebel smoothing of the error-state filter (offline, and the fixed-lag output).

The forward filter stores, at every smoother node k (every ``smoother_node_s`` on the grid and
every measurement epoch): the filtered nominal state, the predicted covariance Pp_k (before the
node's updates), the filtered covariance Pf_k, the error-state transition Phi_k from node k-1 to k,
and the correction dxu_k its updates applied. Because the filter resets its error state after each
update, the smoothed error of node k+1 relative to the *predicted* nominal is dxs_{k+1} + dxu_{k+1};
the RTS gain maps it back to node k (mls_fusion.kernels.rts_backward). Between nodes (the nominal
path is a pure INS propagation there) the smoothed correction and covariance are interpolated
linearly in time and applied to the forward nominal at each grid time.
"""
from __future__ import annotations

import numpy as np

from mls_fusion import kernels as K
from mls_fusion.state import apply_correction


def rts_over(t_r, x_r, Pf_r, Pp_r, phi_r, dxu_r, t_q, x_q, P_q=None):
    """Smooth over nodes (t_r sorted) and evaluate at query times t_q with forward nominals x_q.

    Returns (x smoothed (M, 22), P smoothed (M, 21, 21)). Queries after the last node keep the
    forward estimate (and P_q, when given)."""
    t_r = np.asarray(t_r, np.int64)
    N = len(t_r)
    t_q = np.asarray(t_q, np.int64)
    M = len(t_q)
    if N == 0:
        P = np.zeros((M, K.NE, K.NE)) if P_q is None else np.asarray(P_q)
        return np.asarray(x_q, float).copy(), P
    dxs = np.zeros((N, K.NE))
    Ps = np.zeros((N, K.NE, K.NE))
    K.rts_backward(np.ascontiguousarray(Pf_r), np.ascontiguousarray(Pp_r), np.ascontiguousarray(phi_r),
                   np.ascontiguousarray(dxu_r), dxs, Ps)
    b = np.searchsorted(t_r, t_q, side="left")
    dx = np.zeros((M, K.NE))
    P = np.zeros((M, K.NE, K.NE))
    exact = (b < N) & (t_r[np.minimum(b, N - 1)] == t_q)
    inner = (~exact) & (b > 0) & (b < N)
    after = b >= N
    before = (b == 0) & ~exact
    e = np.flatnonzero(exact)
    dx[e] = dxs[b[e]]
    P[e] = Ps[b[e]]
    i = np.flatnonzero(inner)
    if len(i):
        bb = b[i]
        aa = bb - 1
        al = ((t_q[i] - t_r[aa]) / (t_r[bb] - t_r[aa]).astype(float))[:, None]
        dx[i] = (1 - al) * dxs[aa] + al * (dxs[bb] + dxu_r[bb])
        P[i] = (1 - al[:, :, None]) * Ps[aa] + al[:, :, None] * Ps[bb]
    j = np.flatnonzero(before)
    dx[j] = dxs[0]
    P[j] = Ps[0]
    j = np.flatnonzero(after)
    if len(j):
        P[j] = Ps[-1] if P_q is None else np.asarray(P_q)[j]
    xs = apply_correction(np.asarray(x_q, float), dx)
    return xs, P


def smooth(filt):
    """RTS over a finished FusionFilter(keep_history=True): (t_ns, x (N, 22), P (N, 21, 21)) on its grid."""
    if not filt.rts_t or not filt.final_grid_t:
        raise ValueError("no history to smooth (keep_history=False or no data)")
    t_r = np.array(filt.rts_t, np.int64)
    t_q = np.array(filt.final_grid_t, np.int64)
    xs, Ps = rts_over(t_r, np.array(filt.rts_x), np.array(filt.rts_Pf), np.array(filt.rts_Pp),
                      np.array(filt.rts_phi), np.array(filt.rts_dxu), t_q, np.array(filt.final_grid_x),
                      np.array(filt.final_grid_P))
    return t_q, xs, Ps
