"""Look at a processed survey without RViz: PNG views of `mls process` products.

Reads DIR/cloud.las and DIR/trajectory.csv (what `mls process BAG -o DIR` wrote) and writes into
DIR/views/: the cloud from above coloured by height and by per-point sigma, a side view along the
main direction of the walk, and the trajectory (path, height, roll/pitch/yaw and their 1-sigma over
time). Prints the paths; the file tool of any desktop opens them. For live data, the MCAP bags open
in Foxglove Studio (docs/viewing.md describes a layout).

Example:  mls view walk_products
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mls.errors import MlsError


class ViewError(MlsError):
    """The product folder lacks what a view needs (names the file)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("products", type=Path, help="folder written by `mls process` (cloud.las, trajectory.csv)")
    p.add_argument("--max-points", type=int, default=600_000, help="points drawn per view (random subset)")


def _load_cloud(path: Path, max_points: int) -> dict:
    import laspy

    if not path.is_file():
        raise ViewError(f"{path}: no cloud (run `mls process BAG -o {path.parent}` first)")
    las = laspy.read(str(path))
    n = len(las.points)
    idx = np.random.default_rng(0).choice(n, size=min(n, max_points), replace=False) if n > max_points else slice(None)
    out = {"x": np.asarray(las.x)[idx], "y": np.asarray(las.y)[idx], "z": np.asarray(las.z)[idx], "n": n}
    names = set(las.point_format.extra_dimension_names)
    out["sigma"] = np.asarray(las["sigma"])[idx] if "sigma" in names else None
    return out


def _load_trajectory(path: Path) -> np.ndarray | None:
    if not path.is_file():
        return None
    return np.genfromtxt(path, delimiter=",", names=True)


def render(products: Path, max_points: int = 600_000) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cloud = _load_cloud(products / "cloud.las", max_points)
    traj = _load_trajectory(products / "trajectory.csv")
    out = products / "views"
    out.mkdir(exist_ok=True)
    files = []

    def top(values, label, name, cmap):
        fig, ax = plt.subplots(figsize=(10, 8), dpi=110)
        lo, hi = np.nanpercentile(values, [2, 98])
        sc = ax.scatter(cloud["x"], cloud["y"], c=values, s=0.2, cmap=cmap, vmin=lo, vmax=hi, linewidths=0)
        if traj is not None:
            ax.plot(traj["x_m"], traj["y_m"], "k-", lw=0.8, label="trajectory")
            ax.legend(loc="upper right")
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_title(f"{products.name}: {cloud['n']:,} points, top view by {label}")
        fig.colorbar(sc, ax=ax, label=label)
        fig.tight_layout()
        fig.savefig(out / name)
        plt.close(fig)
        files.append(out / name)

    top(cloud["z"], "height [m]", "top_height.png", "viridis")
    if cloud["sigma"] is not None:
        top(cloud["sigma"] * 1000, "sigma [mm]", "top_sigma.png", "magma")
    xy = np.c_[cloud["x"], cloud["y"]]
    xy0 = xy - xy.mean(0)
    _, _, vt = np.linalg.svd(xy0[:: max(1, len(xy0) // 20000)], full_matrices=False)
    along = xy0 @ vt[0]
    fig, ax = plt.subplots(figsize=(12, 4), dpi=110)
    ax.scatter(along, cloud["z"], c=xy0 @ vt[1], s=0.2, cmap="coolwarm", linewidths=0)
    ax.set_aspect("equal")
    ax.set_xlabel("along the walk [m]")
    ax.set_ylabel("height [m]")
    ax.set_title("side view (colour: across the walk)")
    fig.tight_layout()
    fig.savefig(out / "side.png")
    plt.close(fig)
    files.append(out / "side.png")
    if traj is not None:
        t = traj["t_utc_s"] - traj["t_utc_s"][0]
        fig, axes = plt.subplots(3, 1, figsize=(10, 8), dpi=110, sharex=True)
        for key, lab in (("roll_deg", "roll"), ("pitch_deg", "pitch")):
            axes[0].plot(t, traj[key], label=lab)
        axes[0].set_ylabel("attitude [deg]")
        axes[0].legend()
        axes[1].plot(t, traj["yaw_deg"], label="yaw (ENU, from East)")
        axes[1].set_ylabel("yaw [deg]")
        for key in ("sigma_x_m", "sigma_y_m", "sigma_z_m"):
            axes[2].plot(t, traj[key] * 1000, label=key.split("_")[1])
        axes[2].set_ylabel("position 1-sigma [mm]")
        axes[2].set_xlabel("time [s]")
        axes[2].legend()
        fig.tight_layout()
        fig.savefig(out / "trajectory.png")
        plt.close(fig)
        files.append(out / "trajectory.png")
    return files


def run(args: argparse.Namespace) -> int:
    for f in render(args.products, args.max_points):
        print(f"wrote {f}")
    return 0
