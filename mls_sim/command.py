"""Simulate a backpack MLS walk into a rosbag2 bag with truth (scanner, IMU, magnetometer, GNSS, timing).

Reads a scenario YAML (default: config/scenarios/default.yaml) and writes one rosbag2 bag directory
OUT (metadata.yaml + MCAP) holding the raw topics of the contract (/scan, /imu/data_raw, /imu/mag,
/gnss/fix, /gnss/baseline, /gnss/heading, /time/pps, /time/scs), the truth (/truth/odometry: base_link
in map at 200 Hz; /truth/points: the true hit point of every return) and, in the bag's custom_data,
the system YAML, the calibration the system believes, the true calibration, the map origin, the
scene and the resolved scenario, so that `mls process OUT` needs nothing else.
"""
from __future__ import annotations

import argparse


EPILOG = """\
units: the scenario's keys carry their units (_m metres, _deg degrees, _s seconds, _hz hertz, _ppm,
_ut microtesla ...); bag stamps are UTC Unix time derived from GPS time; ranges in metres, IMU in
rad/s and m/s^2 (specific force, +g on z when level), magnetic field in tesla, map = ENU at the origin.

examples:
  mls simulate -o walk_bag                          # the default ~113 s street walk
  mls simulate config/scenarios/default.yaml -o short --duration 30 --seed 7
  mls simulate my_scenario.yaml -o out --no-truth-points
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = __doc__
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("scenario", nargs="?", default=None, metavar="SCENARIO.yaml",
                        help="scenario file (default: config/scenarios/default.yaml)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT",
                        help="bag directory to write (must not exist unless --overwrite)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulate only the first S seconds of the walk")
    parser.add_argument("--seed", type=int, default=None, metavar="N",
                        help="random seed (default: the scenario's); the same seed gives the same bag")
    parser.add_argument("--no-truth-points", action="store_true",
                        help="leave out /truth/points (the true hit point of every return)")
    parser.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def run(args: argparse.Namespace) -> int:
    from mls_sim.simulate import simulate

    result = simulate(args.scenario, args.output, duration_s=args.duration, seed=args.seed,
                      truth_points=False if args.no_truth_points else None, overwrite=args.overwrite,
                      progress=not args.quiet)
    print(result.summary())
    return 0
