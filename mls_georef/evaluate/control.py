"""Control points: the residual of the cloud at surveyed check points (or target centres).

CSV with a header row; columns (case-insensitive): ``name`` (optional), ``x, y, z`` (m, the cloud's
frame; ``e, n, u`` / ``east, north, up`` accepted), and the point's standard deviation: ``sigma``
(3-D, m) or ``sigma_xy``/``sigma_z`` (m). Missing sigma = 0 (treated as error-free).

For each control point c, the cloud points within ``radius_m`` of c are fitted with a plane (centroid
m, unit normal n oriented up, or for a vertical surface toward +x/+y, whichever is dominant):

- ``normal_residual_m`` = (m - c) · n: how far the cloud's surface lies from the control point along
  the normal (cloud minus control, the offset a surveyor reads for a point on a surface); its
  standard error ``fit_sigma_m`` = plane rms / √count;
- ``normalised`` = residual / √(σ_control,n² + fit_sigma²), ``ok`` when |normalised| <= 3, with
  σ_control,n = sigma_z·|n_z| ⊕ sigma_xy·|n_xy| (or sigma);
- ``nearest_point_m``: 3-D distance from c to the nearest cloud point, and ``centroid_offset_m``
  (m - c): the lateral part depends on how the points fall around c, so it is only indicative. A
  true 3-D residual of a target centre needs the target's shape fitted (not done here).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .io import EvalInputError
from .reference import fit_planes

_ALIASES = {"x": ("x", "e", "east", "x_m", "e_m"), "y": ("y", "n", "north", "y_m", "n_m"),
            "z": ("z", "u", "up", "h", "z_m", "h_m"), "name": ("name", "id", "point", "label"),
            "sigma": ("sigma", "sigma_m", "s"), "sigma_xy": ("sigma_xy", "sigma_xy_m"),
            "sigma_z": ("sigma_z", "sigma_z_m")}


@dataclass
class ControlPoints:
    name: list[str]
    xyz: np.ndarray
    sigma_xy: np.ndarray
    sigma_z: np.ndarray
    source: str = ""


def read_control(path: str | Path) -> ControlPoints:
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(line for line in fh if line.strip() and not line.lstrip().startswith("#")))
    except OSError as exc:
        raise EvalInputError(f"{path}: cannot read ({exc.strerror})") from None
    if len(rows) < 2:
        raise EvalInputError(f"{path}: control CSV needs a header row and at least one point")
    head = [h.strip().lower() for h in rows[0]]
    col = {}
    for key, names in _ALIASES.items():
        for nm in names:
            if nm in head:
                col[key] = head.index(nm)
                break
    missing = [k for k in "xyz" if k not in col]
    if missing:
        raise EvalInputError(f"{path}: control CSV header lacks column(s) {', '.join(missing)} (has {', '.join(head)})")
    names, xyz, sxy, sz = [], [], [], []
    for i, r in enumerate(rows[1:], 2):
        try:
            p = [float(r[col[k]]) for k in "xyz"]
            s = float(r[col["sigma"]]) if "sigma" in col else 0.0
            a = float(r[col["sigma_xy"]]) if "sigma_xy" in col else s
            b = float(r[col["sigma_z"]]) if "sigma_z" in col else s
        except (ValueError, IndexError):
            raise EvalInputError(f"{path}: line {i}: x, y, z and sigma must be numbers") from None
        if not all(np.isfinite(p + [a, b])) or a < 0 or b < 0:
            raise EvalInputError(f"{path}: line {i}: non-finite coordinate or negative sigma")
        names.append(r[col["name"]].strip() if "name" in col else f"P{i - 1}")
        xyz.append(p)
        sxy.append(a)
        sz.append(b)
    return ControlPoints(names, np.array(xyz), np.array(sxy), np.array(sz), str(path))


def control_residuals(cloud_xyz: np.ndarray, cps: ControlPoints, radius_m: float = 0.2,
                      min_points: int = 5, tree: cKDTree | None = None, offset: np.ndarray | None = None) -> dict:
    """Residuals at each control point (see module docstring); the survey-report section."""
    off = np.round(cps.xyz.mean(axis=0)) if offset is None else offset
    loc = np.asarray(cloud_xyz, np.float64) - off
    tree = tree or cKDTree(loc)
    rows = []
    for name, c, sxy, sz in zip(cps.name, cps.xyz - off, cps.sigma_xy, cps.sigma_z):
        idx = tree.query_ball_point(c, radius_m)
        dn, inear = tree.query(c, k=1)
        row = {"name": name, "x_m": float(c[0] + off[0]), "y_m": float(c[1] + off[1]), "z_m": float(c[2] + off[2]),
               "points": len(idx), "nearest_point_m": float(dn)}
        if len(idx) < min_points:
            row.update(status="no data", normal_residual_m=None, ok=None)
            rows.append(row)
            continue
        idx = np.asarray(idx)[None, :]
        m, n, rms = fit_planes(loc, idx, np.ones(idx.shape, bool))
        m, n, rms = m[0], n[0], float(rms[0])
        if abs(n[2]) > 0.1:
            n = n if n[2] > 0 else -n
        else:
            j = int(np.argmax(np.abs(n[:2])))
            n = n if n[j] > 0 else -n
        r = float((m - c) @ n)
        fit_sig = rms / np.sqrt(idx.shape[1])
        sig_c = float(np.hypot(sz * abs(n[2]), sxy * np.hypot(n[0], n[1])))
        tot = float(np.hypot(sig_c, fit_sig))
        norm = r / tot if tot > 0 else None
        row.update(status="ok", normal_m=[float(x) for x in n], normal_residual_m=r, fit_sigma_m=float(fit_sig),
                   plane_rms_m=rms, control_sigma_normal_m=sig_c, normalised=norm,
                   ok=(abs(norm) <= 3.0) if norm is not None else None,
                   centroid_offset_m=[float(x) for x in (m - c)])
        rows.append(row)
    used = np.array([r["normal_residual_m"] for r in rows if r["normal_residual_m"] is not None])
    summ = {"count": len(rows), "used": int(len(used)), "radius_m": radius_m,
            "how": "plane fit of the cloud points within radius_m of each control point; residual = cloud minus control along the normal",
            "mean_m": float(used.mean()) if len(used) else None,
            "rms_m": float(np.sqrt(np.mean(used ** 2))) if len(used) else None,
            "max_abs_m": float(np.abs(used).max()) if len(used) else None,
            "beyond_3sigma": int(sum(1 for r in rows if r.get("ok") is False)),
            "source": cps.source}
    return {"summary": summ, "points": rows}
