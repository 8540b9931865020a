"""Process a bag offline: trajectory (EKF + RTS smoother), georeferenced cloud, views and a report.

Reads the raw topics of a bag (recorded or simulated), runs the same fusion and georeferencing cores
as the live nodes, and writes into DIR:
  trajectory.csv    base_link on the 100 Hz grid: geodetic and map x, y, z [m], roll/pitch/yaw of
                    R_b^n [deg] and their 1-sigma (smoothed unless --forward-only)
  cloud.las         LAS 1.4 in map (topocentric WKT; --crs utm for UTM with an EPSG code), Adjusted
                    Standard GPS time, intensity, scan angle, per-point sigma [m] (extra dimension)
  cloud_topview.png the cloud from above coloured by height, with the trajectory
  report.json       map origin, datum, where each input came from, counts, rates, which trajectory
                    was used and, when the bag holds truth, the errors against it
Inputs are looked up in the contract's order: --config / --calibration, then the system YAML's
calibration path, then the bag's metadata. A truncated or partly corrupt bag is processed up to the
damage, with a warning.

Example:  mls process walk_bag -o walk_products
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from mls.bags import open_bag
from mls.errors import MlsError
from mls.inputs import resolve_calibration, resolve_system


class ProcessError(MlsError):
    """The offline pipeline cannot run (output not writable, nothing to process)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="bag directory or .mcap file with the raw topics")
    p.add_argument("-o", "--output", required=True, type=Path, help="output directory (created)")
    p.add_argument("--config", type=Path, default=None, help="system YAML (default: the bag's metadata)")
    p.add_argument("--calibration", type=Path, default=None,
                   help="calibration YAML (default: the system YAML's, else the bag's metadata)")
    p.add_argument("--forward-only", action="store_true",
                   help="no smoother: the causal filter in arrival order, exactly what the live node publishes")
    p.add_argument("--crs", choices=("map", "utm"), default="map", help="coordinates of cloud.las (default map)")
    p.add_argument("--ply", action="store_true", help="also write cloud.ply")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def process(bag_path: str | Path, out_dir: str | Path, config: str | Path | None = None,
            calibration: str | Path | None = None, forward_only: bool = False, crs: str = "map",
            ply: bool = False, progress: bool = True) -> dict[str, Any]:
    """The pipeline; returns the report (also written to DIR/report.json)."""
    from mls_fusion.offline import run_bag
    from mls_georef.offline import georeference_bag, scene_distance_summary, scene_from_bag, truth_summary, write_products
    from mls_georef.params import params_from_system

    t0 = time.monotonic()
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ProcessError(f"{out}: cannot create the output directory ({exc.strerror})") from None
    with open_bag(bag_path) as bag:
        system, system_source = resolve_system(config, bag)
        cal, cal_source = resolve_calibration(calibration, system, bag)
        fusion = run_bag(bag, system, forward_only=forward_only, progress=progress)
        traj = fusion.trajectory
        traj.write_csv(out / "trajectory.csv")
        t_fusion = time.monotonic() - t0
        cloud = georeference_bag(bag, traj, cal, params_from_system(system), progress=progress,
                                 origin=fusion.origin, datum=system["gnss"]["datum"])
        products = write_products(cloud, out, crs=crs, ply=ply, leap_seconds=system["gnss"]["leap_seconds"])
        report: dict[str, Any] = {
            "bag": str(bag.path),
            "map_origin": fusion.origin.as_dict(),
            "map_origin_source": fusion.origin_source,
            "datum": system["gnss"]["datum"],
            "inputs": {"system": system_source, "calibration": cal_source},
            "trajectory": "forward" if forward_only else "smoothed",
            "bag_damage": bag.damage,
            "topics": {name: {"count": info.count,
                              "rate_hz": info.count / max((bag.end_ns - bag.start_ns) / 1e9, 1e-9)}
                       for name, info in sorted(bag.topics.items())},
            "fusion": fusion.report(),
            "cloud": products,
        }
        truth = truth_summary(cloud)
        if truth is not None:
            report["cloud_vs_truth_points"] = truth
        scene = scene_from_bag(bag)
        if scene is not None and len(cloud):
            report["cloud_vs_scene"] = scene_distance_summary(cloud, scene)
    report["timing_s"] = {"fusion": round(t_fusion, 2), "total": round(time.monotonic() - t0, 2)}
    (out / "report.json").write_text(json.dumps(report, indent=2, default=_json_default))
    return report


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)


def summary_lines(report: dict) -> list[str]:
    lines = [f"trajectory: {report['trajectory']} ({report['fusion']['epochs']} epochs at 100 Hz), "
             f"map origin {report['map_origin']['lat_deg']:.7f}, {report['map_origin']['lon_deg']:.7f}, "
             f"{report['map_origin']['h_m']:.3f} m ({report['map_origin_source']})"]
    errs = report["fusion"].get("errors_against_truth") or {}
    e = errs.get("smoothed") or errs.get("forward")
    if e:
        lines.append("trajectory vs truth: " + ", ".join(
            f"{k} {v:.4g}" for k, v in e.items() if isinstance(v, (int, float)) and "rms" in k))
    c = report["cloud"]
    lines.append(f"cloud: {c['points']} points -> {c['files'].get('las')}")
    sc = report.get("cloud_vs_scene")
    if sc and "rms_m" in sc:
        lines.append(f"cloud vs true scene: RMS {sc['rms_m'] * 100:.2f} cm, mean {sc['mean_m'] * 100:.2f} cm, "
                     f"median {sc['median_m'] * 100:.2f} cm over {sc.get('points', '?')} points")
    lines.append(f"took {report['timing_s']['total']:.1f} s")
    return lines


def run(args: argparse.Namespace) -> int:
    report = process(args.bag, args.output, args.config, args.calibration, args.forward_only, args.crs,
                     args.ply, progress=not args.quiet)
    for line in summary_lines(report):
        print(line)
    print(f"wrote {args.output / 'trajectory.csv'}, {args.output / 'report.json'}")
    return 0

