"""Signed cloud-to-mesh (C2M) distance: the closest point on a triangle mesh and the side it is on.

Units: metres; frame: whatever frame the inputs share (``map`` for mls products, or UTM/ECEF).
All arithmetic is float64, after subtracting **one** local offset from both the points and the mesh
vertices (the midpoint of the mesh's bounding box unless given), so UTM- or ECEF-sized coordinates
give the same distances as the same geometry near the origin (float32 inputs are promoted first).

Algorithm (pure numpy + scipy, exact, with a correctness certificate):

1. Each triangle is covered by *samples*: the centroids of its regular n×n subdivision, n chosen so
   that every point of the triangle lies within ``r`` (the *cover radius*, global maximum over the
   samples) of one of its samples. Small triangles have one sample, their centroid. The default
   target r is 1.5 x the lower-quartile triangle radius (uniform meshes are not split; the big triangles
   of a scene's ground or a TLS mesh's flat parts are), raised if the split would exceed a sample
   budget of max(4 M, 100 000).
2. A ``scipy.spatial.cKDTree`` over the samples gives each point its K nearest samples; the exact
   point-triangle distance (Ericson's region test, vectorized) is computed to each of their
   triangles, giving the best distance d*.
3. Certificate: every point of a triangle T is within r of a sample of T, so
   dist(p, T) >= |p - s| - r for the nearest sample s of T. If the K-th sample distance
   d_K >= d* + r, no triangle outside the candidates can be closer: the answer is exact. Points that
   fail are retried with 4·K, 16·K, ... (up to 2048), then with a ball query of radius d* + r,
   which is complete. All working arrays are bounded in size (far points never blow up memory).

Sign (``sign="pseudo"``, default): the angle-weighted pseudo-normal of the closest *feature*
(Bærentzen & Aanæs 2005): the triangle normal when the closest point is inside a face, the sum of the
adjacent face normals when it is on an edge, the angle-weighted sum of the incident face normals at
a vertex. Counter-clockwise winding (right-hand rule) is the positive side. The result does not
depend on which of several equidistant triangles wins a tie, and it is provably correct for
closed manifold meshes; on open surfaces (facades, terrain) it equals the face normal inside faces.
``sign="triangle"`` is CloudCompare's convention: sign of (p - cp) · n of the closest triangle (ties
go to the lowest candidate rank, i.e. the nearest sample). The two differ only where the closest
point lies on an edge or a vertex, where CloudCompare's sign can be wrong at concave features.
A point exactly on the surface has distance 0 with sign +.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from mls.errors import MlsError


class MeshError(MlsError):
    """A triangle mesh that cannot serve as a reference (empty, bad indices, non-finite)."""


# Closest-feature codes (region of the closest point on its triangle a, b, c).
FACE, VERT_A, VERT_B, VERT_C, EDGE_AB, EDGE_BC, EDGE_CA = range(7)


@dataclass
class C2MResult:
    """Per-point results, in input order.

    distance_m: signed distance (m), positive on the side the normal points to.
    closest_point: the closest point on the mesh, in the input frame (float64, offset restored).
    triangle: index of the closest triangle; feature: FACE/VERT_*/EDGE_* code of the closest point;
    exact: False where the search stopped at max_distance_m (distance is an upper bound there).
    """

    distance_m: np.ndarray
    closest_point: np.ndarray
    triangle: np.ndarray
    feature: np.ndarray
    offset: np.ndarray
    exact: np.ndarray | None = None


class TriangleMesh:
    """A triangle mesh prepared for repeated C2M queries.

    vertices: (N, 3) float, any frame; faces: (M, 3) int, counter-clockwise = outward/positive side.
    offset: the local origin subtracted from everything (default: bounding-box midpoint, rounded to 1 m).
    cover_radius_m: target sample cover radius (default: the median triangle centroid radius).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, offset: np.ndarray | None = None,
                 cover_radius_m: float | None = None) -> None:
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
            raise MeshError(f"mesh vertices must be a non-empty (N, 3) array, got shape {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise MeshError(f"mesh faces must be a non-empty (M, 3) array, got shape {f.shape}")
        if not np.issubdtype(f.dtype, np.integer):
            raise MeshError("mesh faces must be integer vertex indices")
        if f.min() < 0 or f.max() >= len(v):
            raise MeshError(f"mesh face index out of range 0..{len(v) - 1} (min {f.min()}, max {f.max()})")
        if not np.all(np.isfinite(v)):
            raise MeshError("mesh vertices contain non-finite coordinates")
        if offset is None:
            offset = np.round(0.5 * (v.min(axis=0) + v.max(axis=0)))
        self.offset = np.asarray(offset, dtype=np.float64).reshape(3)
        self.vertices = v
        self.faces = f.astype(np.int64)
        vl = v - self.offset
        a, b, c = vl[self.faces[:, 0]], vl[self.faces[:, 1]], vl[self.faces[:, 2]]
        ab, ac = b - a, c - a
        cross = np.cross(ab, ac)
        area2 = np.linalg.norm(cross, axis=1)
        keep = area2 > 1e-12 * max(1.0, float(np.max(area2)))
        if not np.any(keep):
            raise MeshError("mesh has no triangle of non-zero area")
        # Degenerate triangles (zero area) are dropped from the search; they have no side.
        self.tri_index = np.nonzero(keep)[0]
        a, ab, ac, cross, area2 = a[keep], ab[keep], ac[keep], cross[keep], area2[keep]
        self._a, self._ab, self._ac = a, ab, ac
        self._abab = np.einsum("ij,ij->i", ab, ab)
        self._acac = np.einsum("ij,ij->i", ac, ac)
        self._abac = np.einsum("ij,ij->i", ab, ac)
        self.face_normal = cross / area2[:, None]
        self._build_pseudo_normals(vl)
        self._build_samples(cover_radius_m)
        self._pack()

    # ------------------------------------------------------------------ preparation
    def _build_pseudo_normals(self, vl: np.ndarray) -> None:
        """Angle-weighted vertex normals and edge normals over merged (coincident) vertices."""
        f = self.faces[self.tri_index]
        _, vid = np.unique(vl, axis=0, return_inverse=True)
        vid = vid.reshape(-1)
        fv = vid[f]                                      # merged vertex ids per corner
        nv = int(vid.max()) + 1
        n = self.face_normal
        a, b, c = vl[f[:, 0]], vl[f[:, 1]], vl[f[:, 2]]

        def angle(p, q, r):                              # interior angle at p
            u, w = q - p, r - p
            return np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w))

        vn = np.zeros((nv, 3))
        for k, ang in enumerate((angle(a, b, c), angle(b, c, a), angle(c, a, b))):
            for j in range(3):
                vn[:, j] += np.bincount(fv[:, k], weights=ang * n[:, j], minlength=nv)
        self.vertex_normal = vn                          # not normalised: only its sign of dot is used
        self._corner_vid = fv
        edges = np.concatenate([np.sort(fv[:, [0, 1]], axis=1), np.sort(fv[:, [1, 2]], axis=1),
                                np.sort(fv[:, [2, 0]], axis=1)])
        key = edges[:, 0] * np.int64(nv) + edges[:, 1]
        _, eid = np.unique(key, return_inverse=True)
        ne = int(eid.max()) + 1
        en = np.zeros((ne, 3))
        nn = np.concatenate([n, n, n])
        for j in range(3):
            en[:, j] = np.bincount(eid, weights=nn[:, j], minlength=ne)
        self.edge_normal = en
        self._edge_id = eid.reshape(3, -1).T             # columns: AB, BC, CA

    def _build_samples(self, cover_radius_m: float | None) -> None:
        a, ab, ac = self._a, self._ab, self._ac
        cen = a + (ab + ac) / 3.0
        # radius of the triangle around its centroid = max centroid-vertex distance
        rad = np.sqrt(np.max(np.stack([
            np.einsum("ij,ij->i", cen - a, cen - a),
            np.einsum("ij,ij->i", cen - a - ab, cen - a - ab),
            np.einsum("ij,ij->i", cen - a - ac, cen - a - ac)]), axis=0))
        target = _cover_target(rad) if cover_radius_m is None else max(float(cover_radius_m), 1e-9)
        nsub = np.maximum(1, np.ceil(rad / target - 1e-9)).astype(np.int64)
        pts, owner = [cen[nsub == 1]], [np.nonzero(nsub == 1)[0]]
        for n in np.unique(nsub[nsub > 1]):
            idx = np.nonzero(nsub == n)[0]
            bary = _sub_centroids(int(n))
            for c0 in range(0, len(idx), max(1, (1 << 22) // len(bary))):
                ii = idx[c0:c0 + max(1, (1 << 22) // len(bary))]
                s = a[ii, None, :] + bary[None, :, 0, None] * ab[ii, None, :] + bary[None, :, 1, None] * ac[ii, None, :]
                pts.append(s.reshape(-1, 3))
                owner.append(np.repeat(ii, len(bary)))
        self.samples = np.concatenate(pts)
        self.sample_owner = np.concatenate(owner)
        self.cover_radius = float(np.max(rad / nsub)) * (1 + 1e-9) + 1e-12
        # first-pass candidates: about 1.35 x the samples expected within the cover radius of a
        # point on the surface (a speed knob only; measured best on the benchmark mesh)
        area = 0.5 * float(np.sum(np.linalg.norm(np.cross(ab, ac), axis=1)))
        per_ball = np.pi * self.cover_radius ** 2 * len(self.samples) / max(area, 1e-300)
        self.k_auto = int(np.clip(np.ceil(1.35 * per_ball), 4, 32))
        self.tree = cKDTree(self.samples, balanced_tree=True, compact_nodes=True)

    # ------------------------------------------------------------------ exact distance
    def _pack(self) -> None:
        a, ab, ac = self._a, self._ab, self._ac
        abab, acac, abac = self._abab, self._acac, self._abac
        bcbc = abab + acac - 2 * abac
        invdet = 1.0 / (abab * acac - abac * abac)
        # one row per triangle (a, ab, ac, |ab|², |ac|², ab·ac, |bc|², 1/det): a single gather per candidate
        self._pk = np.column_stack([a, ab, ac, abab, acac, abac, bcbc, invdet])

    def _dist2(self, p: np.ndarray, tri: np.ndarray) -> np.ndarray:
        """Exact squared distance (n, k) of points p (n, 3) (local frame) to triangles tri (n, k).

        Face projection when it falls inside, else the nearest of the three clamped edges."""
        g = self._pk[tri]                                 # (n, k, 14)
        apx = p[:, 0, None] - g[..., 0]
        apy = p[:, 1, None] - g[..., 1]
        apz = p[:, 2, None] - g[..., 2]
        d1 = apx * g[..., 3] + apy * g[..., 4] + apz * g[..., 5]
        d2 = apx * g[..., 6] + apy * g[..., 7] + apz * g[..., 8]
        apap = apx * apx + apy * apy + apz * apz
        abab, acac, abac, bcbc, invdet = g[..., 9], g[..., 10], g[..., 11], g[..., 12], g[..., 13]
        s = (acac * d1 - abac * d2) * invdet
        t = (abab * d2 - abac * d1) * invdet
        inside = (s >= 0) & (t >= 0) & (s + t <= 1)
        face = apap - s * d1 - t * d2
        v = np.clip(d1 / abab, 0.0, 1.0)
        e = apap - v * (2 * d1 - v * abab)               # edge AB
        w = np.clip(d2 / acac, 0.0, 1.0)
        np.minimum(e, apap - w * (2 * d2 - w * acac), out=e)   # edge CA
        bp_bc = d2 - d1 - abac + abab                     # (p - b)·(c - b)
        u = np.clip(bp_bc / bcbc, 0.0, 1.0)
        bpbp = apap - 2 * d1 + abab
        np.minimum(e, bpbp - u * (2 * bp_bc - u * bcbc), out=e)  # edge BC
        return np.maximum(np.where(inside, face, e), 0.0)

    def _feature(self, p: np.ndarray, tri: np.ndarray):
        """For one triangle per point: barycentric (s, t) of the closest point (cp = a + s·ab + t·ac)
        and its feature code (FACE, VERT_*, EDGE_*)."""
        g = self._pk[tri]
        ap = p - g[:, 0:3]
        d1 = np.einsum("ij,ij->i", ap, g[:, 3:6])
        d2 = np.einsum("ij,ij->i", ap, g[:, 6:9])
        apap = np.einsum("ij,ij->i", ap, ap)
        abab, acac, abac, bcbc, invdet = g[:, 9], g[:, 10], g[:, 11], g[:, 12], g[:, 13]
        s = (acac * d1 - abac * d2) * invdet
        t = (abab * d2 - abac * d1) * invdet
        inside = (s >= 0) & (t >= 0) & (s + t <= 1)
        v = np.clip(d1 / abab, 0.0, 1.0)
        w = np.clip(d2 / acac, 0.0, 1.0)
        bp_bc = d2 - d1 - abac + abab
        u = np.clip(bp_bc / bcbc, 0.0, 1.0)
        e = np.stack([apap - v * (2 * d1 - v * abab),
                      apap - 2 * d1 + abab - u * (2 * bp_bc - u * bcbc),
                      apap - w * (2 * d2 - w * acac)])     # AB, BC, CA
        which = np.argmin(e, axis=0)
        par = np.choose(which, [v, u, w])
        es = np.choose(which, [v, 1.0 - u, np.zeros_like(w)])
        et = np.choose(which, [np.zeros_like(v), u, w])
        # feature by edge and parameter (0, inside, 1): AB runs a->b, BC b->c, CA is parametrised a->c
        ends = np.array([[VERT_A, EDGE_AB, VERT_B], [VERT_B, EDGE_BC, VERT_C], [VERT_A, EDGE_CA, VERT_C]])
        pos = np.where(par <= 0.0, 0, np.where(par >= 1.0, 2, 1))
        code = ends[which, pos]
        s_out = np.where(inside, s, es)
        t_out = np.where(inside, t, et)
        return s_out, t_out, np.where(inside, FACE, code).astype(np.int8)

    # ------------------------------------------------------------------ query
    def _best(self, p: np.ndarray, tri: np.ndarray, valid: np.ndarray | None = None):
        d2 = self._dist2(p, tri)
        if valid is not None:
            d2 = np.where(valid, d2, np.inf)
        j = np.argmin(d2, axis=1)
        r = np.arange(len(p))
        return tri[r, j], np.sqrt(d2[r, j])

    def distance(self, points: np.ndarray, sign: str = "pseudo", k: int | None = None, chunk: int = 16384,
                 workers: int | None = None, progress=None, max_distance_m: float | None = None) -> C2MResult:
        """Signed distances of points (N, 3) (same frame as the vertices, m) to the mesh.

        sign: "pseudo" (angle-weighted pseudo-normal, default) or "triangle" (CloudCompare's);
        k: first-pass candidates per point (default: from the mesh's sample density; a speed knob
        only: the result is exact for any k);
        workers: threads (default: up to 2); progress: an object with update(points_done);
        max_distance_m: points farther than this from the mesh stop the search early (their
        distance is then an upper bound, >= max_distance_m, and ``exact`` is False); None = exact
        everywhere (far points can be slow against very dense meshes)."""
        if sign not in ("pseudo", "triangle"):
            raise MeshError(f"sign must be 'pseudo' or 'triangle', not {sign!r}")
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise MeshError(f"points must be an (N, 3) array, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise MeshError("points contain non-finite coordinates")
        n = len(pts)
        local = pts - self.offset
        # visit the points in spatial order (cache-friendly tree walks), write back in input order
        order = _spatial_order(local, 4.0 * self.cover_radius)
        lp = local[order]
        workers = workers or min(2, os.cpu_count() or 1)
        k = int(max(1, min(k or self.k_auto, len(self.samples))))
        best_tri = np.empty(n, np.int64)
        best_exact = np.empty(n, bool)
        max_d = np.inf if max_distance_m is None else float(max_distance_m)

        def work(i0: int) -> None:
            best_tri[i0:i0 + chunk], best_exact[i0:i0 + chunk] = self._query_chunk(lp[i0:i0 + chunk], k, max_d)

        done = 0
        with ThreadPoolExecutor(max_workers=workers) as ex:
            for _ in ex.map(work, range(0, n, chunk)):
                done += 1
                if progress is not None:
                    progress.update(min(n, done * chunk))
        tri = np.empty(n, np.int64)
        tri[order] = best_tri
        exact = np.empty(n, bool)
        exact[order] = best_exact
        s, t, reg = self._feature(local, tri)
        cp = self._a[tri] + s[:, None] * self._ab[tri] + t[:, None] * self._ac[tri]
        diff = local - cp
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        nrm = self.face_normal[tri]
        if sign == "pseudo":
            nrm = nrm.copy()
            cv, ce = self._corner_vid[tri], self._edge_id[tri]
            for code, col in ((VERT_A, 0), (VERT_B, 1), (VERT_C, 2)):
                m = reg == code
                nrm[m] = self.vertex_normal[cv[m, col]]
            for code, col in ((EDGE_AB, 0), (EDGE_BC, 1), (EDGE_CA, 2)):
                m = reg == code
                nrm[m] = self.edge_normal[ce[m, col]]
        side = np.einsum("ij,ij->i", diff, nrm)
        signed = np.where(side < 0, -dist, dist)
        return C2MResult(signed, cp + self.offset, self.tri_index[tri], reg, self.offset.copy(), exact)

    def _query_chunk(self, p: np.ndarray, k: int, max_d: float) -> tuple[np.ndarray, np.ndarray]:
        """Closest kept triangle of each point p (local frame) and whether it is certified exact
        (False only for points farther than max_d from the mesh)."""
        r = self.cover_radius
        ns = len(self.samples)
        bt = np.zeros(len(p), np.int64)
        bd = np.full(len(p), np.inf)
        exact = np.ones(len(p), bool)
        todo = np.arange(len(p))
        kk = k
        while len(todo):
            kq = min(kk + 1, ns)
            ncand = min(kk, kq)
            step = max(1, (1 << 20) // kq)                 # bound the (points x candidates) arrays
            keep = []
            # first pass: neighbours beyond 2 r are not needed by the typical (near-surface) point,
            # and the bound prunes the tree walk; missing ones come back as inf (index ns)
            ub = 2.0 * r if kk == k else np.inf
            for j0 in range(0, len(todo), step):
                sub = todo[j0:j0 + step]
                dk, ik = self.tree.query(p[sub], k=kq, workers=1, distance_upper_bound=ub)
                dk, ik = dk.reshape(len(sub), -1), ik.reshape(len(sub), -1)
                cand = ik[:, :ncand]
                valid = cand < ns
                t, d = self._best(p[sub], self.sample_owner[np.where(valid, cand, 0)],
                                  None if valid.all() else valid)
                better = d < bd[sub]
                bt[sub[better]], bd[sub[better]] = t[better], d[better]
                if kq == ncand:                            # every sample was a candidate
                    continue
                dkk = np.minimum(dk[:, ncand], ub)         # inf = "beyond ub": at least ub
                certified = dkk >= bd[sub] + r
                far = (dkk >= max_d + r) & (bd[sub] > max_d)
                exact[sub[far & ~certified]] = False
                keep.append(sub[~certified & ~far])
            todo = np.concatenate(keep) if keep else np.zeros(0, np.int64)
            kk *= 4
            if kk > 2048 or kk + 1 > ns:
                break
        for b0 in range(0, len(todo), 256):               # bounded Python lists per ball query
            self._ball_fallback(p, todo[b0:b0 + 256], bt, bd, exact, max_d)
        return bt, exact

    def _ball_fallback(self, p, todo, bt, bd, exact, max_d) -> None:
        """Complete search: every sample within min(d*, max_d) + r, in batches of bounded size."""
        r = self.cover_radius
        rad = np.minimum(bd[todo], max_d) + r
        lists = self.tree.query_ball_point(p[todo], rad, workers=1)
        lens = np.array([len(x) for x in lists])
        order = np.argsort(lens, kind="stable")
        lim = 1 << 21
        i = 0
        while i < len(order):
            j = i + 1                                      # ascending lengths: the last one is the widest
            while j < len(order) and (j + 1 - i) * int(lens[order[j]]) <= lim:
                j += 1
            sel = order[i:j]
            width = max(1, int(lens[sel].max()))
            idx = np.zeros((len(sel), width), np.int64)
            valid = np.arange(width)[None, :] < lens[sel][:, None]
            if lens[sel].sum():
                idx[valid] = np.concatenate([np.asarray(lists[q], np.int64) for q in sel])
            pts = todo[sel]
            if len(sel) == 1 and width > (1 << 21):        # one point, a huge ball: stream it
                tt, dd = self._stream_one(p[pts[0]], idx[0])
                t3, d3 = np.array([tt]), np.array([dd])
            else:
                t3, d3 = self._best(p[pts], self.sample_owner[idx], valid)
            better = d3 < bd[pts]
            bt[pts[better]], bd[pts[better]] = t3[better], d3[better]
            exact[pts[bd[pts] > max_d]] = False
            i = j

    def _stream_one(self, q: np.ndarray, idx: np.ndarray) -> tuple[int, float]:
        best_t, best_d = 0, np.inf
        for c0 in range(0, len(idx), 1 << 20):
            tri = self.sample_owner[idx[c0:c0 + (1 << 20)]][None, :]
            t, d = self._best(q[None, :], tri)
            if d[0] < best_d:
                best_t, best_d = int(t[0]), float(d[0])
        return best_t, best_d


#: Samples allowed beyond one per triangle when large triangles are split (memory ~ 60 B each).
SAMPLE_BUDGET = 100_000


def _cover_target(rad: np.ndarray) -> float:
    """Default cover radius: 1.5 x the lower-quartile triangle radius (uniform meshes are not split), or
    larger where splitting the big triangles that finely would exceed the sample budget."""
    target = 1.5 * float(np.percentile(rad, 25))
    budget = max(4 * len(rad), SAMPLE_BUDGET)
    count = lambda r: float(np.sum(np.maximum(1.0, np.ceil(rad / r - 1e-9)) ** 2))  # noqa: E731
    if count(target) <= budget:
        return max(target, 1e-9)
    lo, hi = target, float(rad.max())                  # count(hi) = M <= budget
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if count(mid) <= budget else (mid, hi)
    return hi


def _sub_centroids(n: int) -> np.ndarray:
    """Barycentric (s, t) of the centroids of the n*n sub-triangles of a regular subdivision
    (upright and inverted); each sub-triangle is the triangle scaled by 1/n."""
    i, j = np.indices((n, n))
    up = i + j <= n - 1
    down = i + j <= n - 2
    return np.concatenate([np.column_stack([(i[up] + 1 / 3) / n, (j[up] + 1 / 3) / n]),
                           np.column_stack([(i[down] + 2 / 3) / n, (j[down] + 2 / 3) / n])])


def _spatial_order(p: np.ndarray, cell: float) -> np.ndarray:
    """A permutation visiting points cell by cell (cells of the given size, m), for locality."""
    q = np.floor((p - p.min(axis=0)) / max(cell, 1e-6)).astype(np.int64)
    q = np.minimum(q, 2**20 - 1)
    key = (q[:, 0] << 42) | (q[:, 1] << 21) | q[:, 2]
    return np.argsort(key, kind="stable")


def c2m(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, sign: str = "pseudo",
        offset: np.ndarray | None = None, **kw) -> C2MResult:
    """One-shot signed point-to-mesh distances (m); see :class:`TriangleMesh`."""
    return TriangleMesh(vertices, faces, offset=offset).distance(points, sign=sign, **kw)
