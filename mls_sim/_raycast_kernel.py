"""The compiled inner loop of Scene.raycast (numba, single-threaded, cached on disk).

Same semantics as the numpy path of :meth:`mls_sim.scene.Scene.raycast` (a test compares them):
nearest hit with 0 < t <= max_range over convex planar polygons and vertical solid cylinders.
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True, fastmath=False, nogil=True)
def raycast_kernel(o, d, max_range, poly_idx, pn, pd0, pc, pu, pv, puv, pedge, pk, psid,
                   cyl_idx, cxy, cr, cz, csid, t_out, sid_out, n_out):
    n = o.shape[0]
    for i in range(n):
        ox, oy, oz = o[i, 0], o[i, 1], o[i, 2]
        dx, dy, dz = d[i, 0], d[i, 1], d[i, 2]
        best = math.inf
        bs = -1
        bnx = 0.0
        bny = 0.0
        bnz = 0.0
        for jj in range(poly_idx.shape[0]):
            j = poly_idx[jj]
            den = dx * pn[j, 0] + dy * pn[j, 1] + dz * pn[j, 2]
            if den == 0.0:
                continue
            t = (pd0[j] - (ox * pn[j, 0] + oy * pn[j, 1] + oz * pn[j, 2])) / den
            if not (t > 0.0 and t < best and t <= max_range):
                continue
            hx = ox + t * dx - pc[j, 0]
            hy = oy + t * dy - pc[j, 1]
            hz = oz + t * dz - pc[j, 2]
            hu = hx * pu[j, 0] + hy * pu[j, 1] + hz * pu[j, 2]
            hv = hx * pv[j, 0] + hy * pv[j, 1] + hz * pv[j, 2]
            inside = True
            for k in range(pk[j]):
                if pedge[j, k, 0] * (hv - puv[j, k, 1]) - pedge[j, k, 1] * (hu - puv[j, k, 0]) < -1e-12:
                    inside = False
                    break
            if inside:
                best = t
                bs = psid[j]
                bnx, bny, bnz = pn[j, 0], pn[j, 1], pn[j, 2]
        for jj in range(cyl_idx.shape[0]):
            j = cyl_idx[jj]
            r = cr[j]
            px = ox - cxy[j, 0]
            py = oy - cxy[j, 1]
            a = dx * dx + dy * dy
            b = px * dx + py * dy
            c = px * px + py * py - r * r
            disc = b * b - a * c
            if disc <= 0.0:
                continue
            tt = math.inf
            tnx = 0.0
            tny = 0.0
            tnz = 0.0
            if a > 1e-18:
                sq = math.sqrt(disc)
                t1 = (-b - sq) / a
                if not t1 > 0.0:
                    t1 = (-b + sq) / a
                z = oz + t1 * dz
                if t1 > 0.0 and z >= cz[j, 0] and z <= cz[j, 1]:
                    tt = t1
                    tnx = (px + t1 * dx) / r
                    tny = (py + t1 * dy) / r
            for cap in range(2):
                zc = cz[j, 1] if cap == 0 else cz[j, 0]
                if dz == 0.0:
                    continue
                tc = (zc - oz) / dz
                hx = px + tc * dx
                hy = py + tc * dy
                if tc > 0.0 and hx * hx + hy * hy <= r * r and tc < tt:
                    tt = tc
                    tnx = 0.0
                    tny = 0.0
                    tnz = 1.0 if cap == 0 else -1.0
            if tt < best and tt <= max_range:
                best = tt
                bs = csid[j]
                bnx, bny, bnz = tnx, tny, tnz
        if bnx * dx + bny * dy + bnz * dz > 0.0:
            bnx, bny, bnz = -bnx, -bny, -bnz
        t_out[i] = best
        sid_out[i] = bs
        n_out[i, 0] = bnx
        n_out[i, 1] = bny
        n_out[i, 2] = bnz
