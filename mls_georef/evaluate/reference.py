"""References a cloud is compared with: a triangle mesh, a reference point cloud, a simulator scene.

Every reference answers ``signed_distance(points) -> ReferenceDistances`` in metres, in the frame the
reference and the points share (``map`` for mls products), positive on the reference's outer side.

- :class:`MeshReference`: exact closest point on the triangles (``c2m``), sign from the
  counter-clockwise normal (angle-weighted pseudo-normal at edges and vertices).
- :class:`CloudReference`, a reference *point cloud*, two ways:

  * ``method="plane"`` (a dense reference such as TLS): for each evaluated point p, the ``k``
    nearest reference points within ``radius_m`` are fitted with a plane (least squares through
    their centroid m, normal n = eigenvector of the smallest eigenvalue of their covariance) and
    d = (p - m) · n. The fit averages the reference noise down (by about 1/k in variance).
  * ``method="nearest"`` (two-pass precision): a plane is fitted through the ``k`` nearest
    reference points of p (normal n), and q is the one of them nearest to p *within that plane*;
    d = (p - q) · n. No averaging: one reference point's own noise enters d, so for two passes of
    equal quality var(d) = 2 σ² and σ = RMS / √2 holds. (Taking q as the nearest in 3-D would
    select, on clouds as dense as the noise, the reference points displaced towards p and shrink
    the RMS; a plane through few points of one scan line is ill-determined, hence the larger
    default k of 48 for this method, and pairs whose neighbours lie along a line (RMS spread
    across it below ``min_aspect`` = 0.3 of the spread along it, or below ``min_spread_m`` = 1 cm)
    get no reference: there the normal rotates about the scan lines and (p - q)·δn, not the
    noise, dominates d; on the simulated walk such pairs carried 1-2 cm of it.)

  Points with fewer than ``min_neighbours`` reference points within ``radius_m`` get NaN (no
  reference: non-overlap). Normal orientation of a cloud is not given by the data: with
  ``viewpoint`` the normals face it; else they face away from the reference's centroid, lifted
  by half its horizontal extent (so ground and roofs face up, the walls of a scanned object
  outward). The precision and RMS do not depend on this choice; the sign of the mean does.
- :func:`load_reference`: by file kind (mesh PLY/OBJ/STL, cloud PLY/LAS/LAZ/bag, scene YAML).
  A scene YAML goes through ``mls_sim.scene.load_scene(path).to_mesh() -> (V, F[, surface_id])``
  and ``scene.kinds()`` (a kind label per surface id), used to break the statistics down by kind.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .c2m import TriangleMesh
from .io import Cloud, EvalInputError, is_bag, read_cloud, read_mesh, read_ply


@dataclass
class ReferenceDistances:
    """distance_m (N,) signed, NaN where no reference; label (N,) str per point or None (e.g. the
    scene surface kind); closest_point (N, 3) or None; reference_index (N,) or None; normal (N, 3)
    the unit normal the distance was measured along (cloud "nearest"; NaN where none) or None;
    fit_rms (N,) the RMS residual of that plane fit [m] (large at edges and on curved surfaces)."""

    distance_m: np.ndarray
    label: np.ndarray | None = None
    closest_point: np.ndarray | None = None
    reference_index: np.ndarray | None = None     # cloud "nearest": index of the matched reference point, -1 none
    normal: np.ndarray | None = None              # cloud "nearest": the fitted normal at that point
    fit_rms: np.ndarray | None = None             # cloud "nearest": RMS residual of that plane fit [m]


class MeshReference:
    """A triangle mesh reference. face_label: optional label per face (e.g. the scene's kind)."""

    kind = "mesh"

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, face_label: np.ndarray | None = None,
                 sign: str = "pseudo", source: str = "", max_distance_m: float | None = None) -> None:
        self.mesh = TriangleMesh(vertices, faces)
        self.face_label = None if face_label is None else np.asarray(face_label)
        self.sign = sign
        self.source = source
        self.max_distance_m = max_distance_m

    def describe(self) -> dict:
        return {"kind": self.kind, "source": self.source, "triangles": int(len(self.mesh.faces)),
                "vertices": int(len(self.mesh.vertices)), "local_offset_m": self.mesh.offset.tolist(),
                "sign": ("angle-weighted pseudo-normal of the closest feature (face/edge/vertex)"
                         if self.sign == "pseudo" else "normal of the closest triangle (CloudCompare)"),
                "max_distance_m": self.max_distance_m}

    def signed_distance(self, points: np.ndarray, progress=None) -> ReferenceDistances:
        r = self.mesh.distance(points, sign=self.sign, progress=progress, max_distance_m=self.max_distance_m)
        lab = None if self.face_label is None else self.face_label[r.triangle]
        d = r.distance_m
        if self.max_distance_m is not None:
            d = np.where(r.exact & (np.abs(d) <= self.max_distance_m), d, np.nan)   # farther: no reference
        return ReferenceDistances(d, lab, r.closest_point)


def fit_planes(ref_local: np.ndarray, idx: np.ndarray, valid: np.ndarray, spread: bool = False):
    """Least-squares planes through ref points ``idx`` (n, k) where ``valid``: centroid (n, 3),
    unit normal (n, 3), rms of the residuals (n,) m; with ``spread`` also the RMS spread of the
    points along the plane's narrower and wider in-plane axes (n,) m (square roots of the middle
    and largest eigenvalues: a narrow/wide ratio near zero means the points lie along one or two
    scan lines and the normal is ill-determined about them)."""
    w = valid.astype(np.float64)
    cnt = np.maximum(w.sum(axis=1), 1.0)
    nb = ref_local[idx]                                              # (n, k, 3)
    m = np.einsum("nk,nkj->nj", w, nb) / cnt[:, None]
    q = (nb - m[:, None, :]) * w[..., None]
    cov = np.einsum("nki,nkj->nij", q, q) / cnt[:, None, None]
    evals, evecs = np.linalg.eigh(cov)
    if spread:
        return (m, evecs[:, :, 0], np.sqrt(np.maximum(evals[:, 0], 0.0)), np.sqrt(np.maximum(evals[:, 1], 0.0)),
                np.sqrt(np.maximum(evals[:, 2], 0.0)))
    return m, evecs[:, :, 0], np.sqrt(np.maximum(evals[:, 0], 0.0))


class CloudReference:
    """A reference point cloud (see the module docstring for the two methods and the orientation)."""

    kind = "cloud"

    def __init__(self, xyz: np.ndarray, method: str = "plane", k: int | None = None, radius_m: float = 0.5,
                 min_neighbours: int = 5, viewpoint: np.ndarray | None = None, source: str = "",
                 min_spread_m: float | None = None, min_aspect: float | None = None) -> None:
        if method not in ("plane", "nearest"):
            raise EvalInputError(f"reference cloud method must be 'plane' or 'nearest', not {method!r}")
        xyz = np.asarray(xyz, np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) < max(3, min_neighbours):
            raise EvalInputError(f"{source or 'reference cloud'}: needs at least {max(3, min_neighbours)} points")
        self.offset = np.round(0.5 * (xyz.min(axis=0) + xyz.max(axis=0)))
        self.ref = xyz - self.offset
        self.tree = cKDTree(self.ref)
        if k is None:
            k = 48 if method == "nearest" else 12
        if min_spread_m is None:
            min_spread_m = 0.01 if method == "nearest" else 0.0
        if min_aspect is None:
            min_aspect = 0.3 if method == "nearest" else 0.0
        self.min_spread, self.min_aspect = float(min_spread_m), float(min_aspect)
        self.method, self.k, self.radius, self.min_nb = method, int(min(k, len(xyz))), float(radius_m), int(min_neighbours)
        self.source = source
        c = self.ref.mean(axis=0)
        ext = np.ptp(self.ref[:, :2], axis=0).max()
        self.view = (np.asarray(viewpoint, float) - self.offset) if viewpoint is not None else None
        self._centre = c - np.array([0.0, 0.0, 0.5 * ext])              # "away from" this point

    def describe(self) -> dict:
        how = ("local plane fit at each point: k nearest reference points within radius, distance along the fitted normal"
               if self.method == "plane" else
               "nearest reference point, distance along the plane normal fitted around it (no averaging)")
        return {"kind": "cloud", "source": self.source, "points": int(len(self.ref)), "method": self.method,
                "how": how, "k": self.k, "radius_m": self.radius, "min_neighbours": self.min_nb,
                "min_spread_m": self.min_spread if self.method == "nearest" else None,
                "min_aspect": self.min_aspect if self.method == "nearest" else None,
                "normal_orientation": ("towards the viewpoint" if self.view is not None else
                                       "away from the reference centroid lowered by half its horizontal extent"),
                "local_offset_m": self.offset.tolist()}

    def _orient(self, m: np.ndarray, n: np.ndarray) -> np.ndarray:
        toward = (self.view - m) if self.view is not None else (m - self._centre)
        flip = np.einsum("ij,ij->i", n, toward) < 0
        n[flip] *= -1.0
        return n

    def signed_distance(self, points: np.ndarray, progress=None, chunk: int = 65536) -> ReferenceDistances:
        p = np.asarray(points, np.float64) - self.offset
        out = np.full(len(p), np.nan)
        ref_idx = np.full(len(p), -1, np.int64) if self.method == "nearest" else None
        ref_n = np.full((len(p), 3), np.nan) if self.method == "nearest" else None
        ref_rms = np.full(len(p), np.nan) if self.method == "nearest" else None
        if self.method == "nearest":
            chunk = max(1, chunk // 4)          # (chunk, k=48, 3) temporaries: ~20 MB each
        for i0 in range(0, len(p), chunk):
            pc = p[i0:i0 + chunk]
            if self.method == "plane":
                dist, idx = self.tree.query(pc, k=self.k, distance_upper_bound=self.radius, workers=-1)
                dist, idx = dist.reshape(len(pc), -1), idx.reshape(len(pc), -1)
                valid = np.isfinite(dist)
                idx = np.where(valid, idx, 0)
                ok = valid.sum(axis=1) >= self.min_nb
                m, n, _ = fit_planes(self.ref, idx[ok], valid[ok])
                n = self._orient(m, n)
                d = np.full(len(pc), np.nan)
                d[ok] = np.einsum("ij,ij->i", pc[ok] - m, n)
            else:
                # the k nearest of p in B, a plane fitted through them, and the partner q the one
                # nearest to p *in that plane*: choosing q by 3-D distance would prefer the B points
                # whose noise moved them towards p (on dense clouds, whose spacing is of the order of
                # the noise, that halves the variance of d); q's own noise enters d in full
                dist, idx = self.tree.query(pc, k=self.k, distance_upper_bound=self.radius, workers=-1)
                dist, idx = dist.reshape(len(pc), -1), idx.reshape(len(pc), -1)
                valid = np.isfinite(dist)
                idx = np.where(valid, idx, 0)
                m, n, frms, narrow, wide = fit_planes(self.ref, idx, valid, spread=True)
                good = ((valid.sum(axis=1) >= self.min_nb) & (narrow >= self.min_spread)
                        & (narrow >= self.min_aspect * wide))
                n = self._orient(m, n)
                v = pc[:, None, :] - self.ref[idx]                                   # (n, k, 3)
                dn = np.einsum("nkj,nj->nk", v, n)
                inplane = np.where(valid, np.einsum("nkj,nkj->nk", v, v) - dn * dn, np.inf)
                j = np.argmin(inplane, axis=1)
                rows = np.arange(len(pc))
                d = np.where(good, dn[rows, j], np.nan)
                ri = np.where(good, idx[rows, j], -1)
                ref_idx[i0:i0 + len(pc)] = ri
                ref_n[i0:i0 + len(pc)] = np.where(good[:, None], n, np.nan)
                ref_rms[i0:i0 + len(pc)] = np.where(good, frms, np.nan)
            out[i0:i0 + chunk] = d
            if progress is not None:
                progress.update(min(len(p), i0 + chunk))
        return ReferenceDistances(out, reference_index=ref_idx, normal=ref_n, fit_rms=ref_rms)


def scene_mesh(path: str | Path):
    """(vertices, faces, face kind labels or None) of a simulator scene YAML, or of the scene a
    simulated bag stores in its metadata (custom_data ``mls.scene``)."""
    try:
        from mls_sim.scene import load_scene, scene_from_yaml
    except Exception as exc:  # noqa: BLE001 - any failure to import the simulator is the same user story
        raise EvalInputError(f"{path}: a scene reference needs mls_sim.scene, which does not import "
                             f"({type(exc).__name__}: {exc})") from None
    p = Path(path)
    if is_bag(p):                                       # a simulated bag carries its scene
        from mls.bags import open_bag
        with open_bag(p) as bag:
            text = bag.custom_data.get("mls.scene")
        if not text:
            raise EvalInputError(f"{p}: the bag's metadata has no mls.scene (not a simulated bag?)")
        scene = scene_from_yaml(text, f"{p}:mls.scene")
    else:
        scene = load_scene(p)
    mesh = scene.to_mesh()
    V, F = mesh[0], mesh[1]
    label = None
    if len(mesh) > 2 and hasattr(scene, "kinds"):
        label = np.asarray(scene.kinds())[np.asarray(mesh[2])]
    if len(F) == 0:
        raise EvalInputError(f"{path}: the scene has no surfaces")
    return np.asarray(V, np.float64), np.asarray(F, np.int64), label


def load_reference(path: str | Path, kind: str = "auto", two_pass: bool = False, **kw):
    """A reference from a file: ``kind`` auto | mesh | cloud | scene. PLY with faces is a mesh,
    PLY without faces a cloud; .obj/.stl meshes; .las/.laz/bags clouds; .yaml/.yml scenes.
    ``two_pass`` makes a cloud reference use the ``nearest`` method (see CloudReference).
    Keyword options go to the reference built: sign, max_distance_m (meshes); k, radius_m,
    min_neighbours, viewpoint, method (clouds); the others' options are ignored."""
    cloud_kw = dict(kw)
    path = Path(path)
    if not path.exists():
        raise EvalInputError(f"{path}: no such reference file")
    ext = path.suffix.lower()
    if kind == "auto":
        if ext in (".yaml", ".yml"):
            kind = "scene"
        elif ext in (".obj", ".stl"):
            kind = "mesh"
        elif ext == ".ply":
            _, faces = read_ply(path)
            kind = "mesh" if faces is not None and len(faces) else "cloud"
        elif ext in (".las", ".laz") or is_bag(path):
            kind = "cloud"
        else:
            raise EvalInputError(f"{path}: unknown reference kind {ext!r} (mesh PLY/OBJ/STL, cloud PLY/LAS/LAZ/bag, scene YAML)")
    if two_pass and kind != "cloud":
        raise EvalInputError(f"{path}: two-pass mode needs the other pass as a point cloud, not a {kind}")
    mesh_kw = {k: cloud_kw.pop(k) for k in ("max_distance_m", "sign") if k in cloud_kw}
    if kind == "scene":
        V, F, lab = scene_mesh(path)
        return MeshReference(V, F, lab, source=str(path), **mesh_kw)
    if kind == "mesh":
        V, F = read_mesh(path)
        return MeshReference(V, F, source=str(path), **mesh_kw)
    cloud_kw = {k: v for k, v in cloud_kw.items() if k in ("k", "radius_m", "min_neighbours", "viewpoint", "method")}
    if kind == "cloud":
        c: Cloud = read_cloud(path)
        return CloudReference(c.xyz, method="nearest" if two_pass else cloud_kw.pop("method", "plane"),
                              source=str(path), **cloud_kw)
    raise EvalInputError(f"{path}: unknown reference kind {kind!r}")
