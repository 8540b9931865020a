"""Statistics of signed distances (metres): the figures a surveyor reads in the paper's Section 4.

- :func:`summary`: count, mean, median, std (population, ddof 0, as CloudCompare), RMS, MAD (median
  absolute deviation from the median) and NMAD (1.4826·MAD, the robust σ), min, max, percentiles.
- :func:`clipped`: the same over |d| <= clip; the points beyond are counted separately as
  non-overlap / vegetation / objects (above = on the positive side of the reference, below = negative).
- :func:`by_regions`: per crop box (x, y, z min/max in the cloud's frame, m).
- :func:`by_range`: per range bin (needs a range per point, m).
NaN distances (no reference near the point) are excluded everywhere and counted as ``no_reference``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mls.errors import MlsError

PERCENTILES = (1, 5, 25, 75, 95, 99)


class StatsError(MlsError):
    """A bad statistics request (region or bins)."""


def summary(d: np.ndarray) -> dict:
    """Figures of the finite values of d (m); values None when there are none."""
    d = np.asarray(d, np.float64)
    d = d[np.isfinite(d)]
    n = int(len(d))
    keys = ("mean_m", "median_m", "std_m", "rms_m", "mad_m", "nmad_m", "min_m", "max_m")
    if n == 0:
        out = {"count": 0, **{k: None for k in keys}, "percentiles_m": {}}
        return out
    med = float(np.median(d))
    mad = float(np.median(np.abs(d - med)))
    pct = np.percentile(d, PERCENTILES)
    return {"count": n, "mean_m": float(d.mean()), "median_m": med, "std_m": float(d.std()),
            "rms_m": float(np.sqrt(np.mean(d * d))), "mad_m": mad, "nmad_m": 1.4826 * mad,
            "min_m": float(d.min()), "max_m": float(d.max()),
            "percentiles_m": {f"p{p}": float(v) for p, v in zip(PERCENTILES, pct)}}


def clipped(d: np.ndarray, clip_m: float) -> dict:
    """Figures over |d| <= clip_m, plus the counts beyond (non-overlap, vegetation, objects)."""
    if not (clip_m > 0 and np.isfinite(clip_m)):
        raise StatsError(f"clip threshold must be a positive number of metres, not {clip_m}")
    d = np.asarray(d, np.float64)
    fin = np.isfinite(d)
    inside = fin & (np.abs(d) <= clip_m)
    n_fin = int(fin.sum())
    above = int((fin & (d > clip_m)).sum())
    below = int((fin & (d < -clip_m)).sum())
    out = {"clip_m": float(clip_m), **summary(d[inside])}
    out["beyond"] = {"count": above + below, "fraction": (above + below) / n_fin if n_fin else None,
                     "above_count": above, "below_count": below,
                     "note": "points farther than the clip threshold: non-overlap, vegetation, objects, outliers"}
    return out


@dataclass
class Region:
    """A crop box in the cloud's frame (m); z limits default to unbounded."""

    name: str
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def parse(cls, text: str, index: int = 0) -> "Region":
        """``[NAME=]xmin,ymin,xmax,ymax`` or ``[NAME=]xmin,ymin,zmin,xmax,ymax,zmax``."""
        name, _, spec = text.rpartition("=")
        name = name or f"region{index + 1}"
        try:
            v = [float(x) for x in spec.split(",")]
        except ValueError:
            raise StatsError(f"region {text!r}: numbers expected, as NAME=xmin,ymin,xmax,ymax[ or 6 values with z]") from None
        if len(v) == 4:
            lo, hi = [v[0], v[1], -np.inf], [v[2], v[3], np.inf]
        elif len(v) == 6:
            lo, hi = v[:3], v[3:]
        else:
            raise StatsError(f"region {text!r}: 4 (x, y) or 6 (x, y, z) values expected, got {len(v)}")
        lo, hi = np.array(lo), np.array(hi)
        if np.any(lo >= hi):
            raise StatsError(f"region {text!r}: each minimum must be below its maximum")
        return cls(name, lo, hi)

    def contains(self, xyz: np.ndarray) -> np.ndarray:
        return np.all((xyz >= self.lo) & (xyz <= self.hi), axis=1)

    def describe(self) -> dict:
        f = lambda a: [None if not np.isfinite(x) else float(x) for x in a]  # noqa: E731
        return {"min_m": f(self.lo), "max_m": f(self.hi)}


def _stats(d: np.ndarray, clip_m: float | None) -> dict:
    out = {"all": summary(d)}
    if clip_m is not None:
        out["clipped"] = clipped(d, clip_m)
    return out


def by_regions(d: np.ndarray, xyz: np.ndarray, regions: list[Region], clip_m: float | None) -> dict:
    out = {}
    for r in regions:
        m = r.contains(xyz)
        out[r.name] = {**r.describe(), **_stats(d[m], clip_m)}
    return out


def parse_bins(text: str) -> np.ndarray:
    """``0,5,10,20,30`` -> increasing bin edges (m)."""
    try:
        e = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise StatsError(f"range bins {text!r}: comma-separated increasing edges in metres expected") from None
    if len(e) < 2 or np.any(np.diff(e) <= 0):
        raise StatsError(f"range bins {text!r}: at least two strictly increasing edges expected")
    return e


def by_range(d: np.ndarray, range_m: np.ndarray, edges: np.ndarray, clip_m: float | None) -> list[dict]:
    out = []
    r = np.asarray(range_m, np.float64)
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (r >= lo) & (r < hi)
        out.append({"range_from_m": float(lo), "range_to_m": float(hi), **_stats(d[m], clip_m)})
    return out


def by_label(d: np.ndarray, label: np.ndarray, clip_m: float | None) -> dict:
    return {str(k): _stats(d[label == k], clip_m) for k in np.unique(label)}
