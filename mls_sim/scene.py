"""The simulated scene: simple solids in ``map`` coordinates (ENU, metres).

Solids and their surfaces (one surface id per planar face or pole; ``Scene.surfaces[id].kind``):

- ``ground``: a horizontal rectangle at ``z_m`` (normal up);
- ``buildings``: boxes on an axis-aligned footprint. With ``ridge_height_m`` above ``eaves_height_m``
  the two walls across the ridge are pentagons (kind ``gable``), the others rectangles (``facade``),
  and the roof two sloped rectangles (``roof``); else the roof is flat. Normals point out of the solid;
- ``walls``: free-standing vertical walls from ``from_m`` to ``to_m`` (a rectangle, or a pentagon /
  triangle with ``ridge_height_m``), kind ``gable`` by default, normal to the left of from -> to;
- ``poles``: vertical cylinders (kind ``pole``; side and both caps are one surface);
- ``targets``: planar 0.6 m x 0.9 m calibration targets given by centre, unit normal (the face the
  scanner sees) and an in-plane rotation (kind ``target``). Width is along the in-plane horizontal
  axis u0 = normalize(z x n) (x when n is vertical) rotated by ``rotation_deg`` about n
  counter-clockwise, height along n x u.

API: :meth:`Scene.from_dict`, :meth:`Scene.to_dict`, :func:`load_scene`, :meth:`Scene.raycast`,
:meth:`Scene.to_mesh`, :meth:`Scene.distance`. Ray casting is vectorized numpy over a batch of rays,
culling primitives that no ray origin of the batch can reach within ``max_range``.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mls.errors import MlsError
from mls.schema import Field, ListOf, SchemaError, load_yaml, parse_yaml, validate


class SceneError(MlsError):
    """A scene description is malformed; the message names the file and key."""


_EZ = np.array([0.0, 0.0, 1.0])

SCENE_SCHEMA: dict = {
    "ground": {
        "z_m": Field("float", default=0.0),
        "x_min_m": Field("float", default=-50.0),
        "x_max_m": Field("float", default=100.0),
        "y_min_m": Field("float", default=-50.0),
        "y_max_m": Field("float", default=50.0),
        "reflectivity": Field("float", default=0.25, min=0.0, max=1.0),
        "enabled": Field("bool", default=True),
    },
    "buildings": ListOf({
        "name": Field("str", default=""),
        "x_min_m": Field("float"), "x_max_m": Field("float"),
        "y_min_m": Field("float"), "y_max_m": Field("float"),
        "base_m": Field("float", default=0.0),
        "eaves_height_m": Field("float", min=0.1),
        "ridge_height_m": Field("float", default=0.0, min=0.0, doc="0: flat roof"),
        "ridge_axis": Field("str", default="x", choices=("x", "y")),
        "reflectivity": Field("float", default=0.5, min=0.0, max=1.0),
    }),
    "walls": ListOf({
        "name": Field("str", default=""),
        "from_m": Field("floats"), "to_m": Field("floats"),
        "base_m": Field("float", default=0.0),
        "height_m": Field("float", min=0.05),
        "ridge_height_m": Field("float", default=0.0, min=0.0, doc="0: rectangle"),
        "kind": Field("str", default="gable"),
        "reflectivity": Field("float", default=0.5, min=0.0, max=1.0),
    }),
    "poles": ListOf({
        "name": Field("str", default=""),
        "x_m": Field("float"), "y_m": Field("float"),
        "radius_m": Field("float", min=0.005),
        "base_m": Field("float", default=0.0),
        "height_m": Field("float", min=0.05),
        "reflectivity": Field("float", default=0.4, min=0.0, max=1.0),
    }),
    "targets": ListOf({
        "name": Field("str", default=""),
        "centre_m": Field("vec3"),
        "normal": Field("vec3", doc="unit vector (normalized on load), the face the scanner sees"),
        "rotation_deg": Field("float", default=0.0),
        "width_m": Field("float", default=0.6, min=0.01),
        "height_m": Field("float", default=0.9, min=0.01),
        "reflectivity": Field("float", default=0.9, min=0.0, max=1.0),
    }),
}


@dataclass(frozen=True)
class Surface:
    """One true surface: its id (index in Scene.surfaces), kind label, name and reflectivity."""

    id: int
    kind: str
    name: str
    reflectivity: float


@dataclass
class _Polygon:
    """A planar convex polygon: vertices (K, 3) counter-clockwise about the unit normal n."""

    sid: int
    vertices: np.ndarray

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, float)
        self.vertices = v
        self.c = v.mean(axis=0)
        n = np.cross(v[1] - v[0], v[2] - v[0])
        self.n = n / np.linalg.norm(n)
        u = v[1] - v[0]
        self.u = u / np.linalg.norm(u)
        self.v = np.cross(self.n, self.u)
        self.d0 = float(self.n @ self.c)
        self.uv = np.stack([(v - self.c) @ self.u, (v - self.c) @ self.v], axis=-1)
        self.edges = np.roll(self.uv, -1, axis=0) - self.uv
        self.radius = float(np.max(np.linalg.norm(v - self.c, axis=1)))

    def inside(self, hu: np.ndarray, hv: np.ndarray, eps: float = 1e-12) -> np.ndarray:
        ok = np.ones(hu.shape, bool)
        for (pu, pv), (eu, ev) in zip(self.uv, self.edges):
            ok &= eu * (hv - pv) - ev * (hu - pu) >= -eps
        return ok

    def raycast(self, O, D, best, max_range):
        """O, D: (ox, oy, oz), (dx, dy, dz) component arrays. Returns (ray indices, ranges, normal)."""
        n = self.n
        denom = _dot(D, n)
        num = self.d0 - _dot(O, n)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / denom
        cand = np.flatnonzero((t > 0) & (t < best) & (t <= max_range))
        if cand.size == 0:
            return cand, t[cand], None
        tc = t[cand]
        h = [O[k][cand] + tc * D[k][cand] - self.c[k] for k in range(3)]
        hu = h[0] * self.u[0] + h[1] * self.u[1] + h[2] * self.u[2]
        hv = h[0] * self.v[0] + h[1] * self.v[1] + h[2] * self.v[2]
        ok = self.inside(hu, hv)
        return cand[ok], tc[ok], self.n

    def distance(self, p: np.ndarray) -> np.ndarray:
        w = p - self.c
        dn = w @ self.n
        pu, pv = w @ self.u, w @ self.v
        inside = self.inside(pu, pv)
        d2 = np.full(len(p), np.inf)
        for (au, av), (eu, ev) in zip(self.uv, self.edges):
            s = np.clip(((pu - au) * eu + (pv - av) * ev) / (eu * eu + ev * ev), 0.0, 1.0)
            d2 = np.minimum(d2, (pu - au - s * eu) ** 2 + (pv - av - s * ev) ** 2)
        d2 = np.where(inside, 0.0, d2)
        mag = np.sqrt(dn * dn + d2)
        return np.where(dn < 0, -mag, mag)

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        k = len(self.vertices)
        faces = np.array([[0, i, i + 1] for i in range(1, k - 1)], np.int64)
        return self.vertices.copy(), faces


def _dot(A, n) -> np.ndarray:
    """Dot of component arrays A = (ax, ay, az) with a constant vector n, skipping zero terms."""
    out = None
    for k in range(3):
        if n[k] != 0.0:
            term = A[k] * n[k] if n[k] != 1.0 else A[k]
            out = term if out is None else out + term
    return out if out is not None else np.zeros_like(A[0])


@dataclass
class _Cylinder:
    """A vertical solid cylinder (side and caps), axis at (cx, cy), z from z0 to z1."""

    sid: int
    cx: float
    cy: float
    r: float
    z0: float
    z1: float

    def __post_init__(self) -> None:
        self.c = np.array([self.cx, self.cy, 0.5 * (self.z0 + self.z1)])
        self.radius = math.hypot(self.r, 0.5 * (self.z1 - self.z0))

    def raycast(self, O, D, best, max_range):
        ox, oy = O[0] - self.cx, O[1] - self.cy
        dx, dy, dz, oz = D[0], D[1], D[2], O[2]
        a = dx * dx + dy * dy
        b = ox * dx + oy * dy
        c = ox * ox + oy * oy - self.r * self.r
        disc = b * b - a * c
        # rays whose line passes the axis within r (side), or that can reach a cap
        cand = np.flatnonzero(disc > 0)
        n = len(best)
        tt = np.full(cand.size, np.inf)
        nrm = np.zeros((cand.size, 3))
        if cand.size == 0:
            return cand, tt, nrm
        a, b, c, disc = a[cand], b[cand], c[cand], disc[cand]
        oxc, oyc, dxc, dyc, ozc, dzc = ox[cand], oy[cand], dx[cand], dy[cand], oz[cand], dz[cand]
        with np.errstate(divide="ignore", invalid="ignore"):
            sq = np.sqrt(disc)
            t1 = (-b - sq) / a
            t1 = np.where(t1 > 0, t1, (-b + sq) / a)     # origin inside the cylinder: exit point
            z = ozc + t1 * dzc
            side = (t1 > 0) & (z >= self.z0) & (z <= self.z1) & (a > 1e-18)
        tt[side] = t1[side]
        hx, hy = oxc[side] + t1[side] * dxc[side], oyc[side] + t1[side] * dyc[side]
        nrm[side, 0], nrm[side, 1] = hx / self.r, hy / self.r
        for zc, nz in ((self.z1, 1.0), (self.z0, -1.0)):
            with np.errstate(divide="ignore", invalid="ignore"):
                tc = (zc - ozc) / dzc
                hx, hy = oxc + tc * dxc, oyc + tc * dyc
                cap = (tc > 0) & (hx * hx + hy * hy <= self.r * self.r) & (tc < tt)
            tt[cap] = tc[cap]
            nrm[cap] = (0.0, 0.0, nz)
        keep = (tt < best[cand]) & (tt <= max_range)
        return cand[keep], tt[keep], nrm[keep]

    def distance(self, p: np.ndarray) -> np.ndarray:
        dr = np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy) - self.r
        dz = np.maximum(self.z0 - p[:, 2], p[:, 2] - self.z1)
        outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
        inside = np.minimum(np.maximum(dr, dz), 0.0)
        return outside + inside

    def segments(self, sagitta_m: float = 1e-3) -> int:
        return max(16, int(math.ceil(math.pi / math.acos(max(-1.0, 1.0 - sagitta_m / self.r)))))

    def mesh(self, sagitta_m: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
        k = self.segments(sagitta_m)
        th = 2 * np.pi * np.arange(k) / k
        ring = np.stack([self.cx + self.r * np.cos(th), self.cy + self.r * np.sin(th)], axis=-1)
        bot = np.column_stack([ring, np.full(k, self.z0)])
        top = np.column_stack([ring, np.full(k, self.z1)])
        verts = np.vstack([bot, top, [[self.cx, self.cy, self.z0], [self.cx, self.cy, self.z1]]])
        j = np.arange(k)
        j1 = (j + 1) % k
        side = np.vstack([np.stack([j, j1, k + j1], -1), np.stack([j, k + j1, k + j], -1)])
        topf = np.stack([np.full(k, 2 * k + 1), k + j, k + j1], -1)
        botf = np.stack([np.full(k, 2 * k), j1, j], -1)
        return verts, np.vstack([side, topf, botf]).astype(np.int64)


def _wall(a2, b2, z0: float, h: float, ridge: float, outward: np.ndarray | None) -> np.ndarray:
    """Vertices of a vertical wall from a2 to b2 (ground points), CCW about its normal.
    Normal = outward if given (horizontal), else z x (b - a) (left of a -> b)."""
    a = np.array([a2[0], a2[1], z0], float)
    b = np.array([b2[0], b2[1], z0], float)
    t = b - a
    left = np.cross(_EZ, t)
    if outward is not None and left @ outward < 0:
        a, b = b, a
    # CCW about n = z x (b - a) seen from the front: a(bottom) -> ... ordering below satisfies
    # (v1 - v0) x (v2 - v0) = n for v0 = b_bottom, v1 = a_bottom? Build and check explicitly.
    top_a, top_b = a + _EZ * h, b + _EZ * h
    if ridge > h:
        mid = 0.5 * (a + b) + _EZ * ridge
        pts = [a, b, top_b, mid, top_a]
    else:
        pts = [a, b, top_b, top_a]
    pts = np.array(pts)
    n_want = np.cross(_EZ, b - a)
    n_got = np.cross(pts[1] - pts[0], pts[2] - pts[0])
    if n_got @ n_want < 0:
        pts = pts[::-1]
    return pts


def _target_vertices(c, n, rot_deg, w, h) -> np.ndarray:
    n = np.asarray(n, float) / np.linalg.norm(n)
    u0 = np.cross(_EZ, n)
    if np.linalg.norm(u0) < 1e-9:
        u0 = np.array([1.0, 0.0, 0.0]) - n * n[0]
    u0 /= np.linalg.norm(u0)
    v0 = np.cross(n, u0)
    r = math.radians(rot_deg)
    u = math.cos(r) * u0 + math.sin(r) * v0
    v = np.cross(n, u)
    c = np.asarray(c, float)
    hw, hh = 0.5 * w, 0.5 * h
    return np.array([c - hw * u - hh * v, c + hw * u - hh * v, c + hw * u + hh * v, c - hw * u + hh * v])


class Scene:
    """Simple solids in map ENU metres; see the module docstring."""

    def __init__(self, spec: dict) -> None:
        self.spec = spec
        self.surfaces: list[Surface] = []
        self.primitives: list[Any] = []
        self._build()
        self._centres = np.array([p.c for p in self.primitives]) if self.primitives else np.zeros((0, 3))
        self._radii = np.array([p.radius for p in self.primitives])

    # --- construction -------------------------------------------------------------------------
    def _add(self, kind: str, name: str, refl: float, make) -> None:
        sid = len(self.surfaces)
        self.surfaces.append(Surface(sid, kind, name, float(refl)))
        self.primitives.append(make(sid))

    def _build(self) -> None:
        s = self.spec
        g = s["ground"]
        if g["enabled"]:
            z = g["z_m"]
            v = np.array([[g["x_min_m"], g["y_min_m"], z], [g["x_max_m"], g["y_min_m"], z],
                          [g["x_max_m"], g["y_max_m"], z], [g["x_min_m"], g["y_max_m"], z]])
            self._add("ground", "ground", g["reflectivity"], lambda sid: _Polygon(sid, v))
        for i, b in enumerate(s["buildings"]):
            self._building(i, b)
        for i, w in enumerate(s["walls"]):
            name = w["name"] or f"wall{i}"
            pts = _wall(w["from_m"], w["to_m"], w["base_m"], w["height_m"],
                        w["ridge_height_m"] if w["ridge_height_m"] > 0 else 0.0, None)
            self._add(w["kind"], name, w["reflectivity"], lambda sid, pts=pts: _Polygon(sid, pts))
        for i, p in enumerate(s["poles"]):
            name = p["name"] or f"pole{i}"
            self._add("pole", name, p["reflectivity"], lambda sid, p=p: _Cylinder(
                sid, p["x_m"], p["y_m"], p["radius_m"], p["base_m"], p["base_m"] + p["height_m"]))
        for i, t in enumerate(s["targets"]):
            name = t["name"] or f"target{i}"
            pts = _target_vertices(t["centre_m"], t["normal"], t["rotation_deg"], t["width_m"], t["height_m"])
            self._add("target", name, t["reflectivity"], lambda sid, pts=pts: _Polygon(sid, pts))

    def _building(self, i: int, b: dict) -> None:
        name = b["name"] or f"building{i}"
        x0, x1, y0, y1 = b["x_min_m"], b["x_max_m"], b["y_min_m"], b["y_max_m"]
        if not (x1 > x0 and y1 > y0):
            raise SceneError(f"scene: 'buildings[{i}]': x_max_m/y_max_m must exceed x_min_m/y_min_m")
        z0, he = b["base_m"], b["eaves_height_m"]
        ridge = b["base_m"] + b["ridge_height_m"] if b["ridge_height_m"] > he else 0.0
        hr = b["ridge_height_m"] if b["ridge_height_m"] > he else 0.0
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        sides = {  # (from, to, outward normal, across the ridge?)
            "south": ((x0, y0), (x1, y0), np.array([0.0, -1.0, 0.0]), b["ridge_axis"] == "y"),
            "north": ((x0, y1), (x1, y1), np.array([0.0, 1.0, 0.0]), b["ridge_axis"] == "y"),
            "west": ((x0, y0), (x0, y1), np.array([-1.0, 0.0, 0.0]), b["ridge_axis"] == "x"),
            "east": ((x1, y0), (x1, y1), np.array([1.0, 0.0, 0.0]), b["ridge_axis"] == "x"),
        }
        for side, (a2, b2, out, across) in sides.items():
            gable = across and hr > 0
            pts = _wall(a2, b2, z0, he, hr if gable else 0.0, out)
            kind = "gable" if gable else "facade"
            self._add(kind, f"{name}.{side}", b["reflectivity"], lambda sid, pts=pts: _Polygon(sid, pts))
        zt = z0 + he
        if hr <= 0:
            v = np.array([[x0, y0, zt], [x1, y0, zt], [x1, y1, zt], [x0, y1, zt]])
            self._add("roof", f"{name}.roof", b["reflectivity"], lambda sid: _Polygon(sid, v))
            return
        zr = z0 + hr
        if b["ridge_axis"] == "x":
            halves = [np.array([[x0, y0, zt], [x1, y0, zt], [x1, cy, zr], [x0, cy, zr]]),
                      np.array([[x0, cy, zr], [x1, cy, zr], [x1, y1, zt], [x0, y1, zt]])]
        else:
            halves = [np.array([[x0, y0, zt], [cx, y0, zr], [cx, y1, zr], [x0, y1, zt]]),
                      np.array([[cx, y0, zr], [x1, y0, zt], [x1, y1, zt], [cx, y1, zr]])]
        for k, v in enumerate(halves):
            nrm = np.cross(v[1] - v[0], v[2] - v[0])
            if nrm[2] < 0:
                v = v[::-1].copy()
            self._add("roof", f"{name}.roof{k}", b["reflectivity"], lambda sid, v=v: _Polygon(sid, v))

    # --- (de)serialization --------------------------------------------------------------------
    @classmethod
    def from_dict(cls, d: dict | None, source: str = "scene") -> "Scene":
        """Validate a scene mapping (SCENE_SCHEMA) and build it; SceneError names the key."""
        try:
            spec = validate(copy.deepcopy(d) if d is not None else {}, SCENE_SCHEMA, source)
        except SchemaError as exc:
            raise SceneError(str(exc)) from None
        for i, w in enumerate(spec["walls"]):
            for key in ("from_m", "to_m"):
                if len(w[key]) != 2:
                    raise SceneError(f"{source}: 'walls[{i}].{key}': expected [x, y]")
            if math.dist(w["from_m"], w["to_m"]) < 1e-6:
                raise SceneError(f"{source}: 'walls[{i}]': from_m and to_m coincide")
        for i, t in enumerate(spec["targets"]):
            n = np.asarray(t["normal"], float)
            if np.linalg.norm(n) < 1e-9:
                raise SceneError(f"{source}: 'targets[{i}].normal': must not be zero")
            t["normal"] = (n / np.linalg.norm(n)).tolist()
        return cls(spec)

    def to_dict(self) -> dict:
        return copy.deepcopy(self.spec)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def kinds(self) -> np.ndarray:
        """Kind label per surface id (an array of str)."""
        return np.array([s.kind for s in self.surfaces])

    # --- geometry -----------------------------------------------------------------------------
    def _cull(self, origins: np.ndarray, max_range: float) -> list[int]:
        lo = np.array([origins[:, k].min() for k in range(3)])   # column-wise: much faster than axis=0
        hi = np.array([origins[:, k].max() for k in range(3)])
        gap = np.maximum(0.0, np.maximum(lo - self._centres, self._centres - hi))
        dist = np.linalg.norm(gap, axis=1) - self._radii
        idx = np.flatnonzero(dist <= max_range)
        return list(idx[np.argsort(dist[idx], kind="stable")])   # nearest first: fewer candidates later

    def _pack(self) -> None:
        polys = [p for p in self.primitives if isinstance(p, _Polygon)]
        cyls = [p for p in self.primitives if isinstance(p, _Cylinder)]
        kmax = max([len(p.uv) for p in polys] + [3])
        P = len(polys)
        self._kind_index = {id(p): i for i, p in enumerate(polys)} | {id(p): i for i, p in enumerate(cyls)}
        puv = np.zeros((P, kmax, 2))
        pedge = np.zeros((P, kmax, 2))
        for i, p in enumerate(polys):
            puv[i, :len(p.uv)] = p.uv
            pedge[i, :len(p.uv)] = p.edges
        f = lambda a, shape: np.ascontiguousarray(np.array(a, float).reshape(shape))
        self._packed = (
            f([p.n for p in polys], (P, 3)), f([p.d0 for p in polys], (P,)), f([p.c for p in polys], (P, 3)),
            f([p.u for p in polys], (P, 3)), f([p.v for p in polys], (P, 3)), puv, pedge,
            np.array([len(p.uv) for p in polys], np.int64), np.array([p.sid for p in polys], np.int64),
        ), (
            f([[c.cx, c.cy] for c in cyls], (len(cyls), 2)), f([c.r for c in cyls], (len(cyls),)),
            f([[c.z0, c.z1] for c in cyls], (len(cyls), 2)), np.array([c.sid for c in cyls], np.int64),
        )

    def raycast(self, origins, dirs, max_range: float = np.inf, engine: str = "numba"):
        """Nearest hit of each ray: (range (N,) [m], inf for none; surface_id (N,) int64, -1 none;
        normal (N, 3) unit, facing the ray origin (zeros for none)). dirs must be unit vectors.
        engine 'numba' (compiled loop) or 'numpy' (the vectorized reference; same results)."""
        o = np.ascontiguousarray(origins, float).reshape(-1, 3)
        d = np.ascontiguousarray(dirs, float).reshape(-1, 3)
        n = len(o)
        best = np.full(n, np.inf)
        sid = np.full(n, -1, np.int64)
        nrm = np.zeros((n, 3))
        if n == 0:
            return best, sid, nrm
        mr = float(max_range)
        if engine == "numba":
            from mls_sim._raycast_kernel import raycast_kernel

            if not hasattr(self, "_packed"):
                self._pack()
            sel = self._cull(o, mr if math.isfinite(mr) else 1e300)
            prims = [self.primitives[i] for i in sel]
            pi = np.array([self._kind_index[id(p)] for p in prims if isinstance(p, _Polygon)], np.int64)
            ci = np.array([self._kind_index[id(p)] for p in prims if isinstance(p, _Cylinder)], np.int64)
            pk, ck = self._packed
            raycast_kernel(o, d, mr if math.isfinite(mr) else np.inf, pi, *pk, ci, *ck, best, sid, nrm)
            return best, sid, nrm
        O = tuple(np.ascontiguousarray(o[:, k]) for k in range(3))
        D = tuple(np.ascontiguousarray(d[:, k]) for k in range(3))
        for i in self._cull(o, mr if math.isfinite(mr) else 1e300):
            p = self.primitives[i]
            cand, t, nn = p.raycast(O, D, best, mr)
            if cand.size:
                best[cand] = t
                sid[cand] = p.sid
                nrm[cand] = nn
        flip = np.einsum("ij,ij->i", nrm, d) > 0
        nrm[flip] *= -1.0
        return best, sid, nrm

    def distance(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance [m] of each point to the nearest true surface (positive on the side its
        normal points to: outside solids, above ground) and that surface's id."""
        p = np.asarray(points, float).reshape(-1, 3)
        best = np.full(len(p), np.inf)
        sid = np.full(len(p), -1, np.int64)
        for prim in self.primitives:
            dd = prim.distance(p)
            better = np.abs(dd) < np.abs(best)
            best[better] = dd[better]
            sid[better] = prim.sid
        return best, sid

    def to_mesh(self, sagitta_m: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Triangle mesh: vertices (V, 3) float64, faces (F, 3) int64 counter-clockwise (normals out
        of solids, up for ground), face_surface_id (F,) int64. Cylinders: chord sagitta <= sagitta_m."""
        vs, fs, ids = [], [], []
        off = 0
        for p in self.primitives:
            v, f = p.mesh(sagitta_m) if isinstance(p, _Cylinder) else p.mesh()
            vs.append(v)
            fs.append(f + off)
            ids.append(np.full(len(f), p.sid, np.int64))
            off += len(v)
        if not vs:
            return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
        return np.vstack(vs), np.vstack(fs), np.concatenate(ids)


def load_scene(path: str | Path) -> Scene:
    """Load a scene YAML: either the scene mapping itself or a document with a ``scene`` key
    (a scenario file)."""
    try:
        doc = load_yaml(path)
    except SchemaError as exc:
        raise SceneError(str(exc)) from None
    if isinstance(doc, dict) and "scene" in doc and isinstance(doc["scene"], dict):
        doc = doc["scene"]
    return Scene.from_dict(doc, str(path))


def scene_from_yaml(text: str, source: str = "scene") -> Scene:
    try:
        doc = parse_yaml(text, source)
    except SchemaError as exc:
        raise SceneError(str(exc)) from None
    return Scene.from_dict(doc, source)
