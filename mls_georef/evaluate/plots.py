"""Figures (matplotlib, Agg): the distance histogram as in the paper's figures, and a plan view."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def histogram_png(d: np.ndarray, path: Path, clip_m: float | None, title: str = "") -> None:
    """Histogram of the signed distances in mm (within the clip if given), with mean, median and
    ±RMS marked."""
    d = d[np.isfinite(d)]
    if clip_m is not None:
        d = d[np.abs(d) <= clip_m]
    fig, ax = plt.subplots(figsize=(7, 4), dpi=120)
    if len(d):
        mm = d * 1e3
        lim = clip_m * 1e3 if clip_m is not None else max(np.percentile(np.abs(mm), 99.5), 1e-3)
        ax.hist(mm, bins=min(201, max(20, int(np.sqrt(len(mm))))), range=(-lim, lim), color="0.6", edgecolor="0.4", lw=0.3)
        mean, med, rms = mm.mean(), np.median(mm), np.sqrt(np.mean(mm ** 2))
        ax.axvline(mean, color="tab:red", lw=1.5, label=f"mean {mean:.2f} mm")
        ax.axvline(med, color="tab:blue", lw=1.5, ls="--", label=f"median {med:.2f} mm")
        for s in (-1, 1):
            ax.axvline(s * rms, color="tab:green", lw=1.2, ls=":", label=f"±RMS {rms:.2f} mm" if s > 0 else None)
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("signed distance to the reference [mm]")
    ax.set_ylabel("points")
    ax.set_title(title or f"{len(d):,} points" + (f" (|d| <= {clip_m * 1e3:g} mm)" if clip_m is not None else ""))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def planview_png(xyz: np.ndarray, d: np.ndarray, path: Path, clip_m: float | None, max_points: int = 400_000) -> None:
    """Plan view (x east, y north) coloured by the signed distance (mm, scale +-3 std, saturating);
    points beyond the clip and without reference in grey."""
    n = len(xyz)
    sel = np.arange(n) if n <= max_points else np.random.default_rng(0).choice(n, max_points, replace=False)
    x, y, dd = xyz[sel, 0], xyz[sel, 1], d[sel]
    fin = np.isfinite(dd)
    inside = fin & (np.abs(dd) <= clip_m) if clip_m is not None else fin
    # colour scale: +-3 std of the (clipped) distances, saturating; grey beyond the clip
    lim = 3.0 * float(np.std(dd[inside])) if inside.any() else 1e-3
    if clip_m is not None:
        lim = min(lim, clip_m)
    lim = lim if np.isfinite(lim) and lim > 0 else 1e-3
    col = inside
    fig, ax = plt.subplots(figsize=(7, 6), dpi=120)
    ax.scatter(x[~col], y[~col], s=0.3, c="0.75", lw=0, rasterized=True, label="beyond clip / no reference")
    order = np.argsort(np.abs(dd[col]))
    sc = ax.scatter(x[col][order], y[col][order], c=dd[col][order] * 1e3, s=0.5, lw=0, cmap="RdBu_r",
                    vmin=-lim * 1e3, vmax=lim * 1e3, rasterized=True)
    fig.colorbar(sc, ax=ax, label="signed distance [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("plan view, coloured by signed distance" + (f" (grey: |d| > {clip_m:g} m or no reference)"
                                                            if clip_m is not None else ""), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
