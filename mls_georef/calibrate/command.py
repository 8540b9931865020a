"""Calibrate the laser in base_link from reference planes, or simulate a calibration field.

``mls calibrate run SURVEY.yaml -o OUT`` or ``mls calibrate run BAG [BAG ...] --planes PLANES.yaml
-o OUT``: lever arm Δ [m] and boresight α, β, γ [deg] of the laser in base_link from static stations
scanning TLS-georeferenced reference planes (Gauss-Helmert model, variance component estimation).
Writes OUT/calibration.yaml (the contract's calibration YAML: values, σ, correlation; ready for
georef) and OUT/report.md with PNG figures.

``mls calibrate simulate-tls BAG|SCENARIO.yaml -o DIR``: the TLS polar observations of every target
of a simulated scene from one georeferenced TLS station (PLANES.yaml + CSV per plane).

``mls calibrate simulate FIELD.yaml [--compare FIELD2.yaml] [--monte-carlo N] [-o OUT]``: the
network simulator: predicted σ [mm, deg] and correlations of the six parameters, partial
redundancies per group and per station attitude, plane sensitivities; a Monte Carlo compares the
empirical scatter of N noisy realisations with the prediction.

Example (a simulated survey end to end):
  mls simulate config/scenarios/calibration_survey.yaml -o cal_bag
  mls calibrate simulate-tls cal_bag -o cal_tls
  mls calibrate run cal_bag --planes cal_tls/planes.yaml -o cal_out
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from mls.errors import MlsError

EPILOG_RUN = """\
two inputs (docs/calibration.md):
 BAGS:   BAG [BAG ...] --planes PLANES.yaml (format: mls_georef/calibrate/bags.py): static stations
         found where the trajectory stands still (fusion of the bag; --truth-poses: the simulator's
         /truth/odometry) or given by --stations WINDOWS.yaml; per station the averaged base_link
         pose with the trajectory's σ and the /scan returns of the window; the initial calibration
         is --calibration INITIAL.yaml or the bag's mls.calibration metadata.
 SURVEY: SURVEY.yaml (format: mls_georef/calibrate/survey.py): the initial calibration YAML, the
         reference planes as TLS polar observations (CSV se_m,ze_deg,re_deg per plane with the
         georeferenced TLS station) or Cartesian points (CSV x_m,y_m,z_m[,cxx_m2..czz_m2]), and per
         static station its averaged base_link pose (ENU m, roll/pitch/yaw deg) and its raw
         returns (CSV scan,step,range_m). Returns are assigned to planes automatically (initial
         calibration, distance threshold, edge margin, robust fit; optional crop_steps) and
         averaged per station and step.
outputs: OUT/calibration.yaml (lever_arm_m, boresight_deg, sigma, correlation), OUT/report.md
         (+ correlation.png, redundancy.png): parameters and σ, correlations, variance factors,
         partial redundancies, global test, outliers, points per plane and station.
example: mls simulate config/scenarios/calibration_survey.yaml -o /tmp/cal_bag
         mls calibrate simulate-tls /tmp/cal_bag -o /tmp/cal_tls
         mls calibrate run /tmp/cal_bag --planes /tmp/cal_tls/planes.yaml -o /tmp/calib
         mls calibrate simulate config/fields/paper.yaml --write-survey /tmp/survey
         mls calibrate run /tmp/survey/survey.yaml -o /tmp/calib2
"""

EPILOG_TLS = """\
input:   a simulated bag (its mls.scene metadata) or a scenario YAML; every scene target is sampled
         on a grid (--spacing, inside its edges shrunk by --margin) and observed from one levelled,
         georeferenced TLS station (--position X Y Z [m, map ENU], --yaw [deg]) with white noise
         (--sigma SE_M ZE_DEG RE_DEG, default the paper's 0.0011 m 0.0032 deg 0.0051 deg).
         Targets facing away from the TLS are skipped; occlusions are not modelled.
output:  DIR/planes.yaml (mls_reference_planes: TLS σ, TLS station, one entry per plane) and
         DIR/planes/<target>.csv (se_m, ze_deg, re_deg), the --planes input of `calibrate run`.
example: mls calibrate simulate-tls /tmp/cal_bag -o /tmp/cal_tls --position 0 0 1.6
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
    sub = parser.add_subparsers(dest="calibrate_command", metavar="{run,simulate,simulate-tls}")
    sub.required = True
    r = sub.add_parser("run", help="estimate the calibration from a survey", epilog=EPILOG_RUN,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Estimate lever arm [m] and boresight [deg] of the laser in base_link.")
    r.add_argument("inputs", type=Path, nargs="+", metavar="SURVEY.yaml | BAG",
                   help="one SURVEY.yaml, or one or more bags (then --planes is required)")
    r.add_argument("-o", "--output", type=Path, required=True, help="output directory")
    b = r.add_argument_group("bag input")
    b.add_argument("--planes", type=Path, default=None, metavar="PLANES.yaml", help="the reference planes (TLS)")
    b.add_argument("--stations", default="auto", metavar="auto|WINDOWS.yaml",
                   help="station windows: found where the trajectory stands still (auto, default) or a file")
    b.add_argument("--calibration", type=Path, default=None, metavar="INITIAL.yaml",
                   help="initial calibration (default: the first bag's mls.calibration metadata)")
    b.add_argument("--truth-poses", action="store_true",
                   help="station poses from /truth/odometry instead of the fusion (simulations, debugging)")
    b.add_argument("--pose-noise", type=float, nargs=3, default=None, metavar=("XYZ_M", "RP_DEG", "YAW_DEG"),
                   help="with --truth-poses: draw a pose error per station with these σ (the survey "
                        "simulator's station-pose errors, e.g. the paper's 0.0105 0.16 0.32); --seed")
    b.add_argument("--seed", type=int, default=1, help="seed of --pose-noise")
    b.add_argument("--min-still-s", type=float, default=4.0, help="shortest station window [s] (default 4)")
    b.add_argument("--still", type=float, nargs=2, default=[0.01, 0.3], metavar=("SPEED_MPS", "RATE_DPS"),
                   help="standing still: speed [m/s] and attitude rate [deg/s] below these, after a 1 s "
                        "moving average (default 0.01 0.3)")
    b.add_argument("--trim-s", type=float, default=0.5, help="cut from both ends of a found window [s] (default 0.5)")
    b.add_argument("--sigma-laser", type=float, nargs=2, default=[0.01, 0.01], metavar=("D_M", "A_DEG"),
                   help="a-priori σ of one raw return: range [m], angle [deg] (default 0.01 0.01)")
    b.add_argument("--tie-yaw", action="store_true", help="one attitude group (σψ/σφθ kept), as the paper")
    b.add_argument("--assign", type=float, nargs=2, default=[0.10, 0.03], metavar=("DIST_M", "MARGIN_M"),
                   help="plane assignment: largest distance to a plane [m], edge margin [m] (default 0.10 0.03)")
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
    t = sub.add_parser("simulate-tls", help="TLS observations of a simulated scene's targets", epilog=EPILOG_TLS,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Simulated TLS polar observations of the reference planes (PLANES.yaml).")
    t.add_argument("source", type=Path, metavar="BAG|SCENARIO.yaml", help="a simulated bag or a scenario")
    t.add_argument("-o", "--output", type=Path, required=True, help="output directory")
    t.add_argument("--position", type=float, nargs=3, default=[0.0, 0.0, 1.6], metavar=("X", "Y", "Z"),
                   help="TLS position [m, map ENU] (default 0 0 1.6)")
    t.add_argument("--yaw", type=float, default=0.0, help="TLS yaw [deg] (default 0)")
    t.add_argument("--spacing", type=float, default=0.05, help="grid spacing on a target [m] (default 0.05)")
    t.add_argument("--margin", type=float, default=0.02, help="edge margin on a target [m] (default 0.02)")
    t.add_argument("--sigma", type=float, nargs=3, default=None, metavar=("SE_M", "ZE_DEG", "RE_DEG"),
                   help="TLS σ (default the paper's 0.0011 0.0032 0.0051)")
    t.add_argument("--seed", type=int, default=1, help="noise seed")


def run(args: argparse.Namespace) -> int:
    if args.calibrate_command == "run":
        return _run(args)
    if args.calibrate_command == "simulate-tls":
        return _simulate_tls(args)
    return _simulate(args)


def _simulate_tls(args) -> int:
    from mls_georef.calibrate.tls_sim import PAPER_TLS_SIGMA, write_tls_planes
    path = write_tls_planes(args.source, args.output, position_m=args.position, yaw_deg=args.yaw,
                            spacing_m=args.spacing, margin_m=args.margin,
                            sigma=tuple(args.sigma) if args.sigma else PAPER_TLS_SIGMA, seed=args.seed)
    print(f"planes: {path}")
    return 0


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


def calibrate_survey(survey_path, out_dir: Path, *, vce: bool = True, fixed=(), truth_path: Path | None = None,
                     source: str | None = None, notes: list[str] | None = None):
    """Core of ``run``: survey -> adjustment (+VCE) -> calibration YAML and report.
    ``survey_path``: a SURVEY.yaml path or a :class:`~mls_georef.calibrate.survey.Survey` (bags);
    ``source``: how the report names the input; ``notes``: extra report lines (station windows).
    Returns (AdjustmentResult, VceResult | None, Calibration)."""
    from mls_georef.calibrate.ghm import adjust
    from mls_georef.calibrate.report import calibration_report
    from mls_georef.calibrate.survey import Survey, load_survey, survey_problem
    from mls_georef.calibrate.vce import estimate_variance_components
    from mls_georef.calibration import Calibration, dump_calibration, load_calibration
    t0 = time.perf_counter()
    survey = survey_path if isinstance(survey_path, Survey) else load_survey(survey_path)
    source = source or str(survey_path)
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
                     comment=f"mls calibrate run {source}: Gauss-Helmert plane calibration"
                             f"{' with VCE' if vce else ''}; sigma a posteriori")
    truth = None
    if truth_path is not None:
        tc = load_calibration(truth_path)
        truth = np.concatenate([tc.lever_arm_m, np.radians(tc.boresight_deg)])
    extra = [f"Survey: `{source}`; {len(survey.stations)} stations, {len(survey.plane_names)} planes.",
             f"Returns: {asg.n_returns} valid, {asg.n_assigned} assigned to planes, {asg.n_robust_rejected} "
             f"rejected by the robust fit; {prob.laser.n} averaged observations (per station and step).",
             f"Time: input {t1 - t0:.2f} s, adjustment{' + VCE' if vce else ''} {t2 - t1:.2f} s.", ""]
    extra += list(notes or [])
    if v is not None:
        extra += ["VCE factors (σ̂_j/σ_j): " + ", ".join(f"{g} {np.sqrt(f):.3f}" for g, f in sorted(v.factors.items())), ""]
    calibration_report(res, v, out_dir, title="Extrinsic calibration of the laser in base_link", truth=truth, extra=extra)
    return res, v, cal


def station_notes(infos) -> list[str]:
    """Report lines: the station windows taken from the bags and their averaged poses."""
    lines = ["Stations from bags (window [s since the bag's start], scans, trajectory epochs averaged):", "",
             "| station | bag | start s | end s | scans | epochs |", "|---|---|---|---|---|---|"]
    lines += [f"| {i.name} | {i.bag} | {i.start_s:.2f} | {i.end_s:.2f} | {i.n_scans} | {i.n_epochs} |" for i in infos]
    return lines + [""]


def _run(args) -> int:
    from mls_georef.calibrate.field import PARAM_LABELS, PARAM_SCALE
    inputs = list(args.inputs)
    is_survey = len(inputs) == 1 and inputs[0].is_file() and inputs[0].suffix in (".yaml", ".yml")
    if is_survey:
        if args.planes is not None:
            raise CalibrateArgumentError(f"{inputs[0]}: --planes is for bag input (a SURVEY.yaml names its planes)")
        res, v, cal = calibrate_survey(inputs[0], args.output, vce=not args.no_vce, fixed=args.fix_group,
                                       truth_path=args.truth)
    else:
        from mls_georef.calibrate.bags import BagOptions, bag_survey
        if args.planes is None:
            raise CalibrateArgumentError(f"{inputs[0]}: bag input needs --planes PLANES.yaml (the reference planes)")
        if args.min_still_s <= 0 or args.trim_s < 0 or min(args.sigma_laser) <= 0 or min(args.still) <= 0:
            raise CalibrateArgumentError("--min-still-s, --still and --sigma-laser must be positive, "
                                         "--trim-s not negative")
        opt = BagOptions(truth_poses=args.truth_poses, min_still_s=args.min_still_s, trim_s=args.trim_s,
                         max_speed_mps=args.still[0], max_rate_dps=args.still[1],
                         laser_d=args.sigma_laser[0], laser_a=np.radians(args.sigma_laser[1]), tie_yaw=args.tie_yaw)
        if args.pose_noise is not None:
            if not args.truth_poses or min(args.pose_noise) <= 0:
                raise CalibrateArgumentError("--pose-noise needs --truth-poses and three positive σ")
            opt.pose_noise = (args.pose_noise[0], np.radians(args.pose_noise[1]), np.radians(args.pose_noise[2]))
            opt.seed = args.seed
        if min(args.assign) < 0:
            raise CalibrateArgumentError("--assign: distance and margin must not be negative")
        opt.assignment.update(distance_m=args.assign[0], margin_m=args.assign[1])
        windows = None if args.stations == "auto" else Path(args.stations)
        survey, infos = bag_survey(inputs, args.planes, windows_path=windows, calibration_path=args.calibration,
                                   opt=opt)
        print(f"{len(infos)} stations: " + ", ".join(f"{i.name} {i.start_s:.1f}-{i.end_s:.1f} s" for i in infos))
        res, v, cal = calibrate_survey(survey, args.output, vce=not args.no_vce, fixed=args.fix_group,
                                       truth_path=args.truth, source=" ".join(map(str, inputs)),
                                       notes=station_notes(infos))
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


class CalibrateArgumentError(MlsError):
    """The command line of ``mls calibrate`` combines inputs that do not fit together."""
