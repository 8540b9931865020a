"""Run the whole job on the embedded default: the simulated walk through the live graph, processed and evaluated.

1. simulate the default walk (config/scenarios/default.yaml: a ~2 minute street walk with the
   paper's scanner mounting) into a bag with truth;
2. run the live graph on it: the device emulators play the bag in real time through the drivers,
   fusion and georef nodes (`mls launch --sim`), and the recorder records the raw topics;
3. process the recorded bag like a survey (EKF + RTS smoother, georeferenced LAS with per-point
   sigma, views);
4. evaluate it against the simulator's truth: the trajectory against the true one, the cloud
   against the true scene (`mls evaluate`).
Prints a short summary (trajectory accuracy, cloud accuracy, timing) with the paths of the LAS
file, the reports and the PNG views. Takes a few minutes on 2 cores (the live part runs at 1x);
--offline skips step 2 and processes the simulated bag directly (about a minute).

Example:  mls demo -o out/demo
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from mls.errors import MlsError


class DemoError(MlsError):
    """A step of the demo failed (names the step and where its log is)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", type=Path, default=Path("out/demo"),
                   help="folder for the bags and the products (default out/demo; replaced)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="simulate only the first S seconds")
    p.add_argument("--seed", type=int, default=None, help="simulator seed (default: the scenario's)")
    p.add_argument("--offline", action="store_true", help="skip the live graph: process the simulated bag itself")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def _live(sim_bag: Path, rec_bag: Path, log: Path, quiet: bool) -> float:
    """`mls launch --sim` on the simulated bag, recording; returns its wall time."""
    t0 = time.monotonic()
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with open(log, "w") as f:
        p = subprocess.Popen([sys.executable, "-m", "mls", "launch", "--sim", "--bag", str(sim_bag), "--record",
                              str(rec_bag), "--quiet"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
        assert p.stdout is not None
        for line in p.stdout:
            f.write(line)
            if not quiet and line.startswith("[launch]"):
                print("   " + line.rstrip(), flush=True)
        code = p.wait()
    if code != 0 or not rec_bag.exists():
        raise DemoError(f"the live graph failed (exit {code}); its log: {log}")
    return time.monotonic() - t0


def run(args: argparse.Namespace) -> int:
    from mls import contract
    from mls.bags import open_bag
    from mls.config import parse_system
    from mls.inputs import truth_trajectory
    from mls.process import process
    from mls_fusion.evaluation import errors_against_truth
    from mls_georef.evaluate.evaluate import evaluate_cloud, write_outputs
    from mls_georef.evaluate.io import read_cloud
    from mls_georef.evaluate.reference import load_reference
    from mls_sim.simulate import simulate

    t0 = time.monotonic()
    out: Path = args.output
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    sim_bag, rec_bag, products, evaluation = out / "sim_bag", out / "recorded_bag", out / "products", out / "evaluation"
    steps = 3 if args.offline else 4
    print(f"1/{steps} simulating the default walk into {sim_bag}", flush=True)
    sim = simulate(None, sim_bag, duration_s=args.duration, seed=args.seed, truth_points=False,
                   progress=not args.quiet)
    print(sim.summary(), flush=True)
    t_live = None
    source = sim_bag
    if not args.offline:
        print(f"2/{steps} running the live graph on it (emulators -> drivers -> fusion -> georef, "
              f"recording {rec_bag}; {sim.duration_s:.0f} s at 1x)", flush=True)
        t_live = _live(sim_bag, rec_bag, out / "launch.log", args.quiet)
        source = rec_bag
    print(f"{steps - 1}/{steps} processing {source} into {products}", flush=True)
    report = process(source, products, progress=not args.quiet)
    print(f"{steps}/{steps} evaluating against the simulator's truth into {evaluation}", flush=True)
    with open_bag(sim_bag) as b:
        origin = parse_system(b.custom_data[contract.META_SYSTEM]).map_origin
        truth = truth_trajectory(b, origin)
    from mls.trajectory import Trajectory

    traj = Trajectory.read_csv(products / "trajectory.csv", origin)
    traj_err = errors_against_truth(traj, truth)
    cloud = read_cloud(products / "cloud.las")
    result = evaluate_cloud(cloud.xyz, load_reference(sim_bag, kind="scene"), clip=0.1, cloud=cloud)
    files = write_outputs(result, evaluation, cloud=cloud)
    rep = result.report

    print()
    print("summary")
    print(f"  trajectory ({report['trajectory']}, {len(traj)} poses at 100 Hz) against truth: horizontal RMS "
          f"{traj_err['horizontal_rms_m'] * 1000:.1f} mm, vertical {traj_err['vertical_rms_m'] * 1000:.1f} mm; "
          f"roll {traj_err['roll_rms_deg']:.4f}°, pitch {traj_err['pitch_rms_deg']:.4f}°, yaw {traj_err['yaw_rms_deg']:.4f}°")
    print(f"  cloud ({report['cloud']['points']:,} points) against the true scene: RMS {rep['rms_m'] * 1000:.1f} mm, "
          f"mean {rep['mean_m'] * 1000:+.2f} mm, median {rep['median_m'] * 1000:+.2f} mm")
    timing = f"simulation {sim.elapsed_s:.0f} s, processing {report['timing_s']['total']:.0f} s"
    if t_live is not None:
        timing = f"simulation {sim.elapsed_s:.0f} s, live graph {t_live:.0f} s, processing {report['timing_s']['total']:.0f} s"
    print(f"  timing: {timing}, total {time.monotonic() - t0:.0f} s")
    print(f"  LAS:     {report['cloud']['files'].get('las')}")
    print(f"  reports: {products / 'report.json'}, {evaluation / 'report.json'}")
    views = [report["cloud"]["files"].get("topview_png")] + [str(v) for k, v in files.items() if str(v).endswith(".png")]
    print(f"  views:   {', '.join(v for v in views if v)}")
    return 0
