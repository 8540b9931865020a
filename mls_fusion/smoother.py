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

    Returns (x smoothed (M, 22), P smoothed (M, 9, 9): the position, velocity and attitude block).
    Queries after the last node keep the forward estimate (and P_q[:, :9, :9], when given)."""
    t_r = np.asarray(t_r, np.int64)
    N = len(t_r)
    t_q = np.asarray(t_q, np.int64)
    M = len(t_q)
    if N == 0:
        P = np.zeros((M, 9, 9)) if P_q is None else np.asarray(P_q)[:, :9, :9].copy()
        return np.asarray(x_q, float).copy(), P
    dxs = np.zeros((N, K.NE))
    Ps = np.zeros((N, K.NE, K.NE))
    K.rts_backward(np.ascontiguousarray(Pf_r), np.ascontiguousarray(Pp_r), np.ascontiguousarray(phi_r),
                   np.ascontiguousarray(dxu_r), dxs, Ps)
    b = np.searchsorted(t_r, t_q, side="left")
    dx = np.zeros((M, K.NE))
    P = np.zeros((M, 9, 9))
    Ps9 = Ps[:, :9, :9]
    exact = (b < N) & (t_r[np.minimum(b, N - 1)] == t_q)
    inner = (~exact) & (b > 0) & (b < N)
    after = b >= N
    before = (b == 0) & ~exact
    e = np.flatnonzero(exact)
    dx[e] = dxs[b[e]]
    P[e] = Ps9[b[e]]
    inner_idx = np.flatnonzero(inner)
    for c0 in range(0, len(inner_idx), 16384):          # in chunks: bounded temporaries
        i = inner_idx[c0:c0 + 16384]
        bb = b[i]
        aa = bb - 1
        al = ((t_q[i] - t_r[aa]) / (t_r[bb] - t_r[aa]).astype(float))[:, None]
        dx[i] = (1 - al) * dxs[aa] + al * (dxs[bb] + dxu_r[bb])
        P[i] = (1 - al[:, :, None]) * Ps9[aa] + al[:, :, None] * Ps9[bb]
    j = np.flatnonzero(before)
    dx[j] = dxs[0]
    P[j] = Ps9[0]
    j = np.flatnonzero(after)
    if len(j):
        P[j] = Ps9[-1] if P_q is None else np.asarray(P_q)[j][:, :9, :9]
    xs = apply_correction(np.asarray(x_q, float), dx)
    return xs, P


def smooth(filt, release: bool = True):
    """RTS over a finished FusionFilter(keep_history=True): (t_ns, x (N, 22), P (N, 9, 9)) on its
    grid. ``release`` frees the filter's stored history as it is consumed (memory)."""
    if not filt.rts_t or not filt.final_grid_t:
        raise ValueError("no history to smooth (keep_history=False or no data)")

    def take(name, dtype=float):
        lst = getattr(filt, name)
        a = np.array(lst, dtype)
        if release:
            lst.clear()
        return a

    t_r = take("rts_t", np.int64)
    t_q = take("final_grid_t", np.int64)
    xs, Ps = rts_over(t_r, take("rts_x"), take("rts_Pf"), take("rts_Pp"), take("rts_phi"), take("rts_dxu"),
                      t_q, take("final_grid_x"), take("final_grid_P"))
    return t_q, xs, Ps
