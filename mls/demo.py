"""Run the whole job on the embedded default: simulate the default walk, process it, report.

Simulates the default scenario (config/scenarios/default.yaml: a ~2 minute street walk with the
paper's scanner mounting) into a bag with truth, processes it like a recorded survey (EKF + RTS
smoother, georeferenced cloud with per-point sigma, LAS, PNG views), and prints a short summary:
trajectory accuracy against the simulator's truth, cloud accuracy against the true scene, timing,
and the paths of the LAS file, the report and the views.

Example:  mls demo -o out/demo
"""
from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", type=Path, default=Path("out/demo"),
                   help="folder for the bag and the products (default out/demo; replaced)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="simulate only the first S seconds")
    p.add_argument("--seed", type=int, default=None, help="simulator seed (default: the scenario's)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args: argparse.Namespace) -> int:
    from mls.process import process, summary_lines
    from mls_sim.simulate import simulate

    t0 = time.monotonic()
    out: Path = args.output
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    bag = out / "walk_bag"
    products = out / "products"
    print(f"1/2 simulating the default walk into {bag}")
    sim = simulate(None, bag, duration_s=args.duration, seed=args.seed, progress=not args.quiet)
    print(sim.summary())
    print(f"2/2 processing {bag} into {products}")
    report = process(bag, products, progress=not args.quiet)
    print()
    print("summary")
    for line in summary_lines(report):
        print("  " + line)
    files = report["cloud"]["files"]
    print(f"  LAS:    {files.get('las')}")
    print(f"  report: {products / 'report.json'}")
    print(f"  views:  {files.get('topview_png')}")
    print(f"  total:  {time.monotonic() - t0:.1f} s")
    return 0
