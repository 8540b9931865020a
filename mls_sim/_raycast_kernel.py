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


@njit(cache=True, nogil=True)
def rays_kernel(c, lever, dir_b, o_out, d_out):
    """Rays of the scanner steps: c (N, 6) = x, y, z, roll, pitch, yaw of base_link in map at each
    step's time; step k uses dir_b[k % len(dir_b)] (base_link). origin = p + R lever, dir = R dir_b,
    R = Rz(yaw) Ry(pitch) Rx(roll)."""
    m = dir_b.shape[0]
    for i in range(c.shape[0]):
        cr, sr = math.cos(c[i, 3]), math.sin(c[i, 3])
        cp, sp = math.cos(c[i, 4]), math.sin(c[i, 4])
        cy, sy = math.cos(c[i, 5]), math.sin(c[i, 5])
        r00, r01, r02 = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
        r10, r11, r12 = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
        r20, r21, r22 = -sp, cp * sr, cp * cr
        lx, ly, lz = lever[0], lever[1], lever[2]
        o_out[i, 0] = c[i, 0] + r00 * lx + r01 * ly + r02 * lz
        o_out[i, 1] = c[i, 1] + r10 * lx + r11 * ly + r12 * lz
        o_out[i, 2] = c[i, 2] + r20 * lx + r21 * ly + r22 * lz
        k = i % m
        bx, by, bz = dir_b[k, 0], dir_b[k, 1], dir_b[k, 2]
        d_out[i, 0] = r00 * bx + r01 * by + r02 * bz
        d_out[i, 1] = r10 * bx + r11 * by + r12 * bz
        d_out[i, 2] = r20 * bx + r21 * by + r22 * bz
