"""Evaluate a cloud against a reference: signed cloud-to-mesh distances, statistics, two-pass precision.

How far is each point of CLOUD from the reference surface, and on which side? The distance is the
exact closest point on the reference mesh, signed by the triangle normal (counter-clockwise winding
= positive: outside solids, above ground, in front of facades), computed in float64 after shifting
both inputs by one local offset (UTM/ECEF coordinates are safe). Units: metres in the frame the
cloud and the reference share (mls clouds: the map frame).

Inputs
  CLOUD        LAS/LAZ (extra dimensions kept; a 'range' dimension enables --range-bins),
               PLY (vertices), or a processed bag (its /points topic)
  --reference  a triangle mesh (PLY/OBJ/STL, e.g. a TLS mesh), a simulator scene YAML (its true
               surfaces; or a simulated bag with --reference-kind scene), or a reference point
               cloud (PLY without faces, LAS/LAZ, bag): a cloud is fitted locally (plane through
               the k nearest reference points within --fit-radius, distance along its normal)
  --two-pass   the reference is a second pass over the same place: reports the precision
               RMS/sqrt(2) under the stated equal-quality assumption (the point of the other
               pass nearest within its locally fitted plane, along that normal, so its noise
               is not averaged away)
  --control    CSV of check points: name,x,y,z,sigma (m) -> residual of the cloud at each

Outputs (in DIR)
  report.json        count, mean_m, median_m, std_m, rms_m of all points (unclipped) at the top;
                     sections: all (MAD, NMAD, percentiles), clipped, regions, range_bins,
                     surface_kinds (scene references), two_pass, control
  histogram.png      distances in mm with mean, median and RMS marked (clipped if --clip)
  planview.png       x/y plan coloured by distance
  cloud_c2m.las|ply  the cloud with the distance as a scalar field CloudCompare shows
                     (LAS extra dimension / PLY property scalar_C2M_signed_distances)

Examples
  mls evaluate out/cloud.las --reference tls_mesh.ply -o eval/ --clip 0.05
  mls evaluate out/cloud.las --reference sim_bag --reference-kind scene -o eval/ --clip 0.05
  mls evaluate out/cloud.las --reference scenario.yaml -o eval/ --clip 0.1 \\
      --region facade_n=10,40,60,45 --range-bins 0,5,10,20,30
  mls evaluate passA/cloud.las --reference passB/cloud.las --two-pass -o eval_ab/ --clip 0.05
  mls evaluate out/cloud.las --reference tls_mesh.ply --control checkpoints.csv -o eval/
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from mls.progress import Progress

from .control import read_control
from .evaluate import evaluate_cloud, write_outputs
from .io import EvalInputError, read_cloud
from .reference import load_reference
from .stats import Region, StatsError, parse_bins


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("cloud", metavar="CLOUD", help="cloud to evaluate: LAS/LAZ, PLY or a processed bag (/points)")
    p.add_argument("--reference", "-r", required=True, metavar="REF",
                   help="mesh PLY/OBJ/STL, scene YAML, or reference cloud PLY/LAS/LAZ/bag")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--clip", type=float, metavar="M",
                   help="also report figures over |d| <= M metres; farther points are counted as "
                        "non-overlap/vegetation (e.g. 0.05)")
    p.add_argument("--region", action="append", default=[], metavar="[NAME=]X0,Y0,X1,Y1[...]",
                   help="crop box for per-region figures: x0,y0,x1,y1 or x0,y0,z0,x1,y1,z1 (m); repeatable")
    p.add_argument("--range-bins", metavar="E0,E1,...", help="range bin edges in m, e.g. 0,5,10,20,30 "
                   "(needs a per-point range: a 'range' field / LAS extra dimension)")
    p.add_argument("--range-field", default="range", metavar="NAME", help="name of the range field (default: range)")
    p.add_argument("--control", metavar="CSV", help="check points: header name,x,y,z,sigma (or sigma_xy,sigma_z), m")
    p.add_argument("--control-radius", type=float, default=0.2, metavar="M",
                   help="cloud points within this radius of a check point are fitted (default 0.2 m)")
    p.add_argument("--two-pass", action="store_true", help="REF is another pass: report precision RMS/sqrt(2)")
    p.add_argument("--reference-kind", choices=("auto", "mesh", "cloud", "scene"), default="auto",
                   help="how to read REF (default: from its extension/content)")
    p.add_argument("--sign", choices=("pseudo", "triangle"), default="pseudo",
                   help="sign at edges/vertices: angle-weighted pseudo-normal (default) or the closest "
                        "triangle's normal (CloudCompare)")
    p.add_argument("--max-dist", type=float, metavar="M",
                   help="mesh/scene: points farther than M from the reference count as 'no reference' "
                        "(faster for far outliers; default: exact for every point)")
    p.add_argument("--fit-k", type=int, default=None, metavar="K",
                   help="reference cloud: neighbours per fit (default 12; 48 with --two-pass)")
    p.add_argument("--fit-radius", type=float, default=0.5, metavar="M",
                   help="reference cloud: neighbours farther than this are ignored; fewer than 5 = no reference (default 0.5 m)")
    p.add_argument("--viewpoint", metavar="X,Y,Z", help="reference cloud: orient fitted normals toward this point (m)")
    p.add_argument("--topic", default="/points", help="bag topic of the cloud (default /points)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def _triple(text: str, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        v = np.zeros(0)
    if len(v) != 3:
        raise EvalInputError(f"{what} {text!r}: three comma-separated numbers (m) expected")
    return v


def run(args: argparse.Namespace) -> int:
    if args.clip is not None and not args.clip > 0:
        raise StatsError(f"--clip {args.clip}: a positive distance in metres expected")
    regions = [Region.parse(t, i) for i, t in enumerate(args.region)]
    bins = parse_bins(args.range_bins) if args.range_bins else None
    cloud = read_cloud(args.cloud, topic=args.topic)
    rng = None
    for k, v in cloud.fields.items():
        if k.lower() == args.range_field.lower() or k.lower() == "scalar_" + args.range_field.lower():
            rng = np.asarray(v, np.float64)
    if args.max_dist is not None and not args.max_dist > 0:
        raise StatsError(f"--max-dist {args.max_dist}: a positive distance in metres expected")
    ref = load_reference(args.reference, kind=args.reference_kind, two_pass=args.two_pass,
                         sign=args.sign, max_distance_m=args.max_dist, k=args.fit_k, radius_m=args.fit_radius,
                         viewpoint=_triple(args.viewpoint, "--viewpoint") if args.viewpoint else None)
    control = read_control(args.control) if args.control else None
    with Progress("distances", total=float(len(cloud.xyz)), unit="points") as prog:
        res = evaluate_cloud(cloud.xyz, ref, clip=args.clip, regions=regions, range_m=rng, range_bins=bins,
                             control=control, control_radius_m=args.control_radius, two_pass=args.two_pass,
                             cloud=cloud, progress=prog)
    res.report["cloud"] = str(args.cloud)
    paths = write_outputs(res, args.output, figures=not args.no_figures)
    r = res.report
    mm = lambda x: "n/a" if x is None else f"{x * 1e3:.2f} mm"  # noqa: E731
    print(f"{r['count']:,} points: mean {mm(r['mean_m'])}, median {mm(r['median_m'])}, "
          f"std {mm(r['std_m'])}, RMS {mm(r['rms_m'])}" +
          (f"; {r['no_reference_count']:,} without reference" if r["no_reference_count"] else ""))
    if "clipped" in r:
        c = r["clipped"]
        print(f"|d| <= {c['clip_m']:g} m: {c['count']:,} points, mean {mm(c['mean_m'])}, RMS {mm(c['rms_m'])}; "
              f"{c['beyond']['count']:,} beyond (non-overlap/vegetation)")
    if "two_pass" in r:
        print(f"two-pass precision RMS/sqrt(2) = {mm(r['two_pass']['precision_m'])} (equal-quality assumption, see report)")
    if "control" in r:
        s = r["control"]["summary"]
        print(f"control: {s['used']}/{s['count']} used, RMS {mm(s['rms_m'])}, {s['beyond_3sigma']} beyond 3 sigma")
    print(f"wrote {', '.join(str(p) for p in paths.values())}", file=sys.stderr)
    return 0
