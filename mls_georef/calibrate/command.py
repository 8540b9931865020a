"""Calibrate the laser in base_link from reference planes, or simulate a calibration field.

``mls calibrate run SURVEY.yaml -o OUT``: lever arm Δ [m] and boresight α, β, γ [deg] of the laser
in base_link from static stations scanning TLS-georeferenced reference planes (Gauss-Helmert model,
variance component estimation). Writes OUT/calibration.yaml (the contract's calibration YAML:
values, σ, correlation; ready for georef) and OUT/report.md with PNG figures.

``mls calibrate simulate FIELD.yaml [--compare FIELD2.yaml] [--monte-carlo N] [-o OUT]``: the
network simulator: predicted σ [mm, deg] and correlations of the six parameters, partial
redundancies per group and per station attitude, plane sensitivities; a Monte Carlo compares the
empirical scatter of N noisy realisations with the prediction.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from mls.errors import MlsError

EPILOG_RUN = """\
inputs:  SURVEY.yaml (format: mls_georef/calibrate/survey.py): the initial calibration YAML, the
         reference planes as TLS polar observations (CSV se_m,ze_deg,re_deg per plane with the
         georeferenced TLS station) or Cartesian points (CSV x_m,y_m,z_m[,cxx_m2..czz_m2]), and per
         static station its averaged base_link pose (ENU m, roll/pitch/yaw deg) and its raw
         returns (CSV scan,step,range_m). Returns are assigned to planes automatically (initial
         calibration, distance threshold, edge margin, robust fit; optional crop_steps) and
         averaged per station and step.
outputs: OUT/calibration.yaml (lever_arm_m, boresight_deg, sigma, correlation), OUT/report.md
         (+ correlation.png, redundancy.png): parameters and σ, correlations, variance factors,
         partial redundancies, global test, outliers, points per plane and station.
example: mls calibrate simulate config/fields/paper.yaml --write-survey /tmp/survey
         mls calibrate run /tmp/survey/survey.yaml -o /tmp/calib
(Bags with static stations are read by a later input layer; today the survey files are the input.)
"""

EPILOG_SIM = """\
FIELD.yaml: planes (name, centre_m, normal, width_m, height_m), stations (name, position_m,
rpy_deg), mounting (lever_arm_m, boresight_deg), sigma of the averaged observations (laser_d_m,
laser_a_deg, tls_se_m, tls_ze_deg, tls_re_deg, pose_xyz_m, pose_rp_deg, pose_yaw_deg), tie_yaw,
tls (position_m, yaw_deg, spacing_m), sampling; see config/fields/paper.yaml.
example: mls calibrate simulate config/fields/fig6_field1.yaml --compare config/fields/fig6_field2.yaml
         mls calibrate simulate config/fields/paper.yaml --monte-carlo 400 -o /tmp/paper_sim
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="calibrate_command", metavar="{run,simulate}")
    sub.required = True
    r = sub.add_parser("run", help="estimate the calibration from a survey", epilog=EPILOG_RUN,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Estimate lever arm [m] and boresight [deg] of the laser in base_link.")
    r.add_argument("survey", type=Path, help="SURVEY.yaml")
    r.add_argument("-o", "--output", type=Path, required=True, help="output directory")
    r.add_argument("--no-vce", action="store_true", help="keep the a-priori σ (no variance component estimation)")
    r.add_argument("--fix-group", action="append", default=[], metavar="GROUP",
                   help="keep this group's a-priori σ in the VCE (laser_d, laser_a, tls_se, tls_ze, "
                        "tls_re, tls_xyz, pose_xyz, pose_rp, pose_yaw, pose_att); repeatable")
    r.add_argument("--truth", type=Path, default=None,
                   help="calibration YAML of the truth (simulations): adds (est − truth)/σ to the report")
    s = sub.add_parser("simulate", help="network simulator of a calibration field", epilog=EPILOG_SIM,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Predicted precision/reliability of a calibration field (FIELD.yaml).")
    s.add_argument("field", type=Path, help="FIELD.yaml")
    s.add_argument("--compare", type=Path, default=None, metavar="FIELD2.yaml", help="a second field side by side")
    s.add_argument("--monte-carlo", type=int, default=0, metavar="N", help="N noisy realisations per field")
    s.add_argument("--seed", type=int, default=1, help="random seed of the Monte Carlo / survey")
    s.add_argument("-o", "--output", type=Path, default=None, help="write report.md and PNGs here")
    s.add_argument("--write-survey", type=Path, default=None, metavar="DIR",
                   help="also write a simulated survey of FIELD.yaml (SURVEY.yaml + CSV) into DIR")
    s.add_argument("--scans", type=int, default=20, help="raw scans per station in --write-survey (default 20)")


def run(args: argparse.Namespace) -> int:
    if args.calibrate_command == "run":
        return _run(args)
    return _simulate(args)


def _simulate(args) -> int:
    from mls.progress import Progress
    from mls_georef.calibrate.field import PARAM_LABELS, PARAM_SCALE, field_report_lines, load_field, monte_carlo, predict
    from mls_georef.calibrate.report import field_report
    fields = [load_field(args.field)] + ([load_field(args.compare)] if args.compare else [])
    preds, mcs = [], []
    for fs in fields:
        t0 = time.perf_counter()
        p = predict(fs)
        preds.append(p)
        print("\n".join(field_report_lines(p)))
        print(f"  (prediction {time.perf_counter() - t0:.2f} s)")
        mc = None
        if args.monte_carlo > 0:
            with Progress(f"monte carlo {fs.name}", total=args.monte_carlo, unit="runs") as pr:
                mc = monte_carlo(fs, args.monte_carlo, seed=args.seed, predicted=p.sigma, progress=pr)
            print(f"  Monte Carlo, {mc.n} runs (bound |ratio − 1| < 3/√(2N) = {mc.bound:.3f}):")
            for i in range(6):
                print(f"    {PARAM_LABELS[i]:<8} predicted {mc.predicted[i] * PARAM_SCALE[i]:8.4g}  empirical "
                      f"{mc.empirical[i] * PARAM_SCALE[i]:8.4g}  ratio {mc.ratio[i]:.3f}"
                      f"{'' if abs(mc.ratio[i] - 1) < mc.bound else '  OUTSIDE'}")
        mcs.append(mc)
    if len(preds) == 2:
        print("side by side: " + " | ".join(
            f"{PARAM_LABELS[i]} {preds[0].sigma[i] * PARAM_SCALE[i]:.4g} vs {preds[1].sigma[i] * PARAM_SCALE[i]:.4g}"
            for i in range(6)))
        print("mean pitch redundancy: " + " vs ".join(f"{p.r_att[:, 1].mean():.3f}" for p in preds))
    if args.output:
        path = field_report(preds, args.output, mcs)
        print(f"report: {path}")
    if args.write_survey:
        from mls_georef.calibrate.survey import write_survey
        path = write_survey(fields[0], args.write_survey, scans=args.scans, seed=args.seed)
        print(f"survey: {path}")
        from mls_georef.calibration import Calibration, dump_calibration
        fs = fields[0]
        dump_calibration(Calibration(fs.lever_arm, np.degrees(fs.boresight)), Path(args.write_survey) / "truth_calibration.yaml",
                         comment=f"true calibration of the simulated field '{fs.name}'")
    return 0


def calibrate_survey(survey_path: Path, out_dir: Path, *, vce: bool = True, fixed=(), truth_path: Path | None = None):
    """Core of ``run``: survey -> adjustment (+VCE) -> calibration YAML and report.
    Returns (AdjustmentResult, VceResult | None, Calibration)."""
    from mls_georef.calibrate.ghm import adjust
    from mls_georef.calibrate.report import calibration_report
    from mls_georef.calibrate.survey import load_survey, survey_problem
    from mls_georef.calibrate.vce import estimate_variance_components
    from mls_georef.calibration import Calibration, dump_calibration, load_calibration
    t0 = time.perf_counter()
    survey = load_survey(survey_path)
    prob, asg = survey_problem(survey)
    t1 = time.perf_counter()
    if vce:
        v = estimate_variance_components(prob, fixed=set(fixed))
        res = v.result
    else:
        v = None
        res = adjust(prob)
    t2 = time.perf_counter()
    sig = res.sigma_calib(aposteriori=True)
    cal = Calibration(res.calib[:3], np.degrees(res.calib[3:]), sig[:3], np.degrees(sig[3:]), res.correlation())
    out_dir.mkdir(parents=True, exist_ok=True)
    dump_calibration(cal, out_dir / "calibration.yaml",
                     comment=f"mls calibrate run {survey_path}: Gauss-Helmert plane calibration"
                             f"{' with VCE' if vce else ''}; sigma a posteriori")
    truth = None
    if truth_path is not None:
        tc = load_calibration(truth_path)
        truth = np.concatenate([tc.lever_arm_m, np.radians(tc.boresight_deg)])
    extra = [f"Survey: `{survey_path}`; {len(survey.stations)} stations, {len(survey.plane_names)} planes.",
             f"Returns: {asg.n_returns} valid, {asg.n_assigned} assigned to planes, {asg.n_robust_rejected} "
             f"rejected by the robust fit; {prob.laser.n} averaged observations (per station and step).",
             f"Time: input {t1 - t0:.2f} s, adjustment{' + VCE' if vce else ''} {t2 - t1:.2f} s.", ""]
    if v is not None:
        extra += ["VCE factors (σ̂_j/σ_j): " + ", ".join(f"{g} {np.sqrt(f):.3f}" for g, f in sorted(v.factors.items())), ""]
    calibration_report(res, v, out_dir, title="Extrinsic calibration of the laser in base_link", truth=truth, extra=extra)
    return res, v, cal


def _run(args) -> int:
    from mls_georef.calibrate.field import PARAM_LABELS, PARAM_SCALE
    res, v, cal = calibrate_survey(args.survey, args.output, vce=not args.no_vce, fixed=args.fix_group,
                                   truth_path=args.truth)
    sig = res.sigma_calib()
    for i in range(6):
        val = res.calib[i] if i < 3 else np.degrees(res.calib[i])
        print(f"{PARAM_LABELS[i].split(' ')[0]:<3} {val:12.5f} {'m' if i < 3 else 'deg'}   σ {sig[i] * PARAM_SCALE[i]:.4g} "
              f"{'mm' if i < 3 else 'deg'}")
    gt = res.global_test()
    print(f"σ̂0² = {gt['sigma0_sq']:.4f} (global test {'accepted' if gt['accepted'] else 'rejected'}), "
          f"redundancy {res.redundancy}")
    for w in res.warnings + (v.warnings if v else []):
        print(f"warning: {w}", file=sys.stderr)
    print(f"calibration: {args.output / 'calibration.yaml'}\nreport: {args.output / 'report.md'}")
    return 0


def main(argv=None) -> int:
    """Stand-alone entry (``python -m mls_georef.calibrate.command``) until mls/cli.py registers it."""
    p = argparse.ArgumentParser(prog="mls calibrate", description=__doc__.splitlines()[0])
    add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except MlsError as exc:
        print(f"mls calibrate: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
