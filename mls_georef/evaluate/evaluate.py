"""Evaluate a cloud against a reference: distances, statistics, two-pass precision, control points.

API (for scripts and tests)::

    ref = MeshReference(V, F)              # or CloudReference(xyz, method=...), load_reference(path)
    res = evaluate_cloud(points_xyz, ref, clip=0.05, regions=[Region.parse("wall=0,0,10,5")],
                         range_m=r, range_bins=[0, 10, 20, 30], control=read_control("cp.csv"))
    res.report["rms_m"]; res.distance_m
    write_outputs(res, "out/")             # report.json, histogram.png, planview.png, cloud_c2m.{las,ply}

``reference`` may also be a (vertices, faces) tuple or a path. Units: metres, the frame the cloud and
the reference share. The report's top level holds count, mean_m, median_m, std_m, rms_m of *all*
points with a reference (unclipped); ``clipped``, ``regions``, ``range_bins``, ``surface_kinds``,
``two_pass`` and ``control`` are their own sections.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .control import ControlPoints, control_residuals
from .io import CC_SF_NAME, Cloud, EvalInputError, write_cloud_with_distance
from .reference import CloudReference, MeshReference, load_reference
from .stats import Region, by_label, by_range, by_regions, clipped, summary

TWO_PASS_ASSUMPTION = (
    "Both passes are assumed of equal quality with independent errors along the surface normal: "
    "each distance is (point of A) - (one point of B, the nearest within B's fitted plane) along its normal, so var(d) = "
    "sigma_A^2 + sigma_B^2 = 2 sigma^2 and the per-pass precision is sigma = RMS / sqrt(2). "
    "Systematic differences between the passes (e.g. trajectory or boresight errors seen from "
    "opposite directions) are included in the RMS; the mean shows their common part.")


@dataclass
class EvaluationResult:
    """distance_m (N,) signed, NaN = no reference; xyz (N, 3) of the evaluated points; report: the
    dict written to report.json; cloud: the input cloud (for the scalar-field output) or None;
    label: per-point reference label (scene surface kind) or None; extra["reference_index"]: for a
    two-pass evaluation, the index of the matched point of the other pass (-1: none), and
    extra["reference_normal"] (N, 3) the unit normal each distance was measured along (NaN: none), so
    per-point covariances of both passes can be combined into a predicted precision
    (:mod:`mls_georef.evaluate.predict`)."""

    distance_m: np.ndarray
    xyz: np.ndarray
    report: dict
    cloud: Cloud | None = None
    label: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def evaluate_cloud(points_xyz: np.ndarray, reference: Any, clip: float | None = None,
                   regions: list[Region] | None = None, range_m: np.ndarray | None = None,
                   range_bins: np.ndarray | list | None = None, control: ControlPoints | None = None,
                   control_radius_m: float = 0.2, two_pass: bool = False, cloud: Cloud | None = None,
                   progress=None) -> EvaluationResult:
    """Signed distances of points (N, 3) to ``reference`` and the report (see module docstring).

    two_pass: the reference is the other pass (a CloudReference, method "nearest"); adds the
    ``two_pass`` section with precision_m = RMS / √2 of the (clipped if clip) distances."""
    xyz = np.asarray(points_xyz, np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) == 0:
        raise EvalInputError(f"the cloud must be a non-empty (N, 3) array, got shape {xyz.shape}")
    if not np.all(np.isfinite(xyz)):
        raise EvalInputError("the cloud holds non-finite coordinates")
    if isinstance(reference, (str, Path)):
        reference = load_reference(reference, two_pass=two_pass)
    elif isinstance(reference, tuple):
        reference = MeshReference(reference[0], reference[1])
    elif isinstance(reference, np.ndarray):
        reference = CloudReference(reference, method="nearest" if two_pass else "plane")
    if two_pass and not isinstance(reference, CloudReference):
        raise EvalInputError("two-pass mode needs the other pass as a reference point cloud")
    rd = reference.signed_distance(xyz, progress=progress)
    d = rd.distance_m
    n_ref = int(np.isfinite(d).sum())
    top = summary(d)
    report: dict[str, Any] = {
        "count": top["count"], "mean_m": top["mean_m"], "median_m": top["median_m"], "std_m": top["std_m"],
        "rms_m": top["rms_m"],
        "all": top,
        "points_in_cloud": int(len(xyz)),
        "no_reference_count": int(len(xyz) - n_ref),
        "no_reference_note": "points without a reference surface near them (reference cloud: fewer than "
                             "min_neighbours within radius_m; mesh: farther than max_distance_m if set); "
                             "excluded from every figure",
        "reference": reference.describe(),
        "sign": "positive on the side the reference normal points to (counter-clockwise winding; outside solids, above ground)",
        "units": "m",
    }
    if clip is not None:
        report["clipped"] = clipped(d, clip)
    if regions:
        report["regions"] = by_regions(d, xyz, regions, clip)
    if range_bins is not None:
        if range_m is None:
            report["range_bins"] = {"error": "no range per point in the cloud (a 'range' column or LAS extra dimension is needed)"}
        else:
            report["range_bins"] = by_range(d, range_m, np.asarray(range_bins, float), clip)
    if rd.label is not None:
        report["surface_kinds"] = by_label(d, rd.label, clip)
    if two_pass:
        use = report["clipped"] if clip is not None else top
        rms = use["rms_m"]
        report["two_pass"] = {
            "rms_difference_m": rms,
            "mean_difference_m": use["mean_m"],
            "count": use["count"],
            "precision_m": rms / math.sqrt(2.0) if rms is not None else None,
            "precision_robust_m": (use["nmad_m"] / math.sqrt(2.0)) if use["nmad_m"] is not None else None,
            "clipped_at_m": clip,
            "assumption": TWO_PASS_ASSUMPTION,
        }
    if control is not None:
        report["control"] = control_residuals(xyz, control, radius_m=control_radius_m)
    extra = {}
    if rd.reference_index is not None:
        extra["reference_index"] = rd.reference_index      # two-pass: the matched point of the other pass
    if rd.normal is not None:
        extra["reference_normal"] = rd.normal              # two-pass: the unit normal d was measured along
    if rd.fit_rms is not None:
        extra["reference_fit_rms"] = rd.fit_rms            # two-pass: RMS residual of that plane fit [m]
    return EvaluationResult(d, xyz, report, cloud, rd.label, extra)


def _json_safe(o):
    if isinstance(o, dict):
        return {k: _json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_safe(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def write_outputs(result: EvaluationResult, out_dir: str | Path, cloud: Cloud | None = None,
                  figures: bool = True) -> dict[str, Path]:
    """DIR/report.json, histogram.png, planview.png and the cloud with the distance scalar field
    (cloud_c2m.las with extra dimension C2M_signed_distances when the input was LAS, else
    cloud_c2m.ply with property scalar_C2M_signed_distances). Returns the paths by role."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise EvalInputError(f"{out}: cannot create the output directory ({exc.strerror})") from None
    cloud = cloud or result.cloud or Cloud(result.xyz)
    paths = {"report": out / "report.json"}
    paths["cloud"] = write_cloud_with_distance(cloud, result.distance_m, out)
    if figures:
        from .plots import histogram_png, planview_png
        clip = result.report.get("clipped", {}).get("clip_m")
        paths["histogram"] = out / "histogram.png"
        histogram_png(result.distance_m, paths["histogram"], clip)
        paths["planview"] = out / "planview.png"
        planview_png(result.xyz, result.distance_m, paths["planview"], clip)
    rep = dict(result.report)
    rep["outputs"] = {k: p.name for k, p in paths.items()}
    rep["scalar_field"] = CC_SF_NAME
    with open(paths["report"], "w") as fh:
        json.dump(_json_safe(rep), fh, indent=2)
        fh.write("\n")
    return paths
