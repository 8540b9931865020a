"""Independent reference for the tests: Ericson's closest point on a triangle (Real-Time Collision
Detection, 5.1.5), written scalar and plain, and a brute-force loop over all triangles."""
from __future__ import annotations

import numpy as np


def closest_point_triangle(p, a, b, c):
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return a
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return a + d1 / (d1 - d3) * ab
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return a + d2 / (d2 - d6) * ac
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)
    den = 1.0 / (va + vb + vc)
    return a + ab * (vb * den) + ac * (vc * den)


def brute_unsigned(points, V, F):
    """Unsigned distance of each point to the mesh by looping over every triangle."""
    out = np.empty(len(points))
    tris = [(V[f[0]], V[f[1]], V[f[2]]) for f in F]
    for i, p in enumerate(points):
        out[i] = min(np.linalg.norm(p - closest_point_triangle(p, a, b, c)) for a, b, c in tris)
    return out
