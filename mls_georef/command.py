"""Georeference a bag's scans on a given trajectory: cloud.las with per-point sigma, views, figures.

For a trajectory computed elsewhere (a trajectory.csv of `mls process`, of another post-processing
run converted to the same columns) or, for a simulated bag, its true trajectory (--truth). Every
return gets its own time (stamp + i·time_increment) and pose (position linear, attitude slerp) and
goes through x_map = p(t) + R_b^map(t)·(Δ + R_s^b·x_s). Writes into DIR:
  cloud.las            LAS 1.4 in map (local ENU at the map origin, topocentric WKT), or with
                       --crs utm UTM easting/northing [m] + ellipsoidal height [m] with an EPSG code;
                       Adjusted Standard GPS time, intensity, scan angle [deg], extra dimension
                       sigma [m] (3-D RMS radius of the point's propagated covariance)
  cloud.ply            with --ply: x, y, z [m, map], intensity, sigma [m], gps_time
  cloud_topview.png    the cloud from above coloured by height, with the trajectory
  cloud_truth_errors.png, and in georef.json the errors, when the bag holds /truth/points
  georef.json          counts (kept and dropped per reason), inputs used, sigma and truth figures
Inputs: --config (else the bag's metadata), --calibration (else the system YAML's, else the bag's),
the map origin from the system YAML, else the bag's metadata. Filters and noise model: the
`georef:` section of the system YAML.

Example:  mls georef walk_bag --trajectory walk_products/trajectory.csv -o walk_cloud --crs utm
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from mls.errors import MlsError


class GeorefCommandError(MlsError):
    """The georef command cannot run (no trajectory given, no truth in the bag)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="bag directory or .mcap file with /scan")
    p.add_argument("-o", "--output", required=True, type=Path, help="output directory (created)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--trajectory", type=Path, help="trajectory.csv (the contract's columns; x, y, z in map [m], "
                                                     "roll/pitch/yaw of R_b^n [deg], 1-sigma columns)")
    src.add_argument("--truth", action="store_true", help="use the bag's /truth/odometry (simulated bags)")
    p.add_argument("--config", type=Path, default=None, help="system YAML (default: the bag's metadata)")
    p.add_argument("--calibration", type=Path, default=None,
                   help="calibration YAML (default: the system YAML's, else the bag's metadata)")
    p.add_argument("--crs", choices=("map", "utm"), default="map", help="coordinates of cloud.las (default map)")
    p.add_argument("--ply", action="store_true", help="also write cloud.ply")
    p.add_argument("--no-png", action="store_true", help="no figures")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def georef_command(args: argparse.Namespace) -> dict:
    from mls.bags import open_bag
    from mls.inputs import resolve_calibration, resolve_origin, resolve_system
    from mls.trajectory import Trajectory
    from mls_georef.offline import georeference_bag, truth_trajectory_from_bag, write_products
    from mls_georef.params import params_from_system

    with open_bag(args.bag) as bag:
        system, system_src = resolve_system(args.config, bag)
        origin, origin_src = resolve_origin(system, bag)
        cal, cal_src = resolve_calibration(args.calibration, system, bag)
        params = params_from_system(system)
        if args.truth:
            traj = truth_trajectory_from_bag(bag, origin)
            if traj is None:
                raise GeorefCommandError(f"{bag.path}: --truth needs /truth/odometry, which the bag does not hold")
            traj_src = f"{bag.path} /truth/odometry"
        else:
            traj = Trajectory.read_csv(args.trajectory, origin, label=str(args.trajectory))
            traj_src = str(args.trajectory)
        cloud = georeference_bag(bag, traj, cal, params, progress=not args.quiet, origin=origin,
                                 datum=system["gnss"]["datum"])
        summary = write_products(cloud, args.output, crs=args.crs, ply=args.ply, png=not args.no_png,
                                 leap_seconds=system["gnss"]["leap_seconds"])
    summary["inputs"] = {"system": system_src, "calibration": cal_src, "map_origin": origin_src,
                         "trajectory": traj_src}
    (Path(args.output) / "georef.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    return summary


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def run(args: argparse.Namespace) -> int:
    s = georef_command(args)
    c = s["counts"]
    print(f"{s['points']:,} points from {c.get('scans', 0)} scans -> {s['files']['las']} ({s['crs']}"
          + (f", EPSG:{s['epsg']}" if s.get("epsg") else "") + ")")
    dropped = {k: c[k] for k in ("no_return", "range", "intensity", "edge", "self_hit", "no_pose") if c.get(k)}
    if dropped:
        print("dropped: " + ", ".join(f"{k} {v:,}" for k, v in dropped.items()))
    if "sigma_m" in s:
        print(f"sigma: mean {s['sigma_m']['mean'] * 100:.2f} cm, p95 {s['sigma_m']['p95'] * 100:.2f} cm")
    t = s.get("truth_points")
    if t and t.get("matched"):
        chk = t[t["sigma_check"]]
        print(f"vs /truth/points: 3-D RMS {t['error_3d_m']['rms'] * 100:.2f} cm, RMS error / RMS sigma "
              f"{chk['ratio']:.2f} ({t['sigma_check']})")
    if s.get("damage"):
        print(f"warning: {s['damage']}")
    print(f"wrote {Path(args.output) / 'georef.json'}")
    return 0
