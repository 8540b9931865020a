"""Run a device emulator that speaks the real device's bytes: hokuyo (TCP), gnss or bridge (pty).

Devices:
  mls emulate hokuyo [--host 127.0.0.1] [--port 10940] [--bag BAG]   SCIP 2.0 server of a UTM-30LX-EW
  mls emulate gnss   [--format nmea|novatel|ubx|all] [--bag BAG]     GNSS receiver on a pseudo-terminal
  mls emulate bridge [--drift-ppm 20] [--bag BAG]                    the PPS/SCS trigger bridge on a pty
  mls emulate rig --bag BAG                                          all three playing one bag on one clock
Each serves the simulator's data from a bag (or a synthetic source without one), and injects faults
on request so drivers can be tested without hardware. `mls emulate <device> --help` for its options.

Example:  mls emulate hokuyo --port 10940 --bag walk_bag
"""
from __future__ import annotations

import argparse
import importlib

DEVICES = {
    "hokuyo": "mls_sim.emulators.hokuyo",
    "gnss": "mls_sim.emulators.gnss",
    "bridge": "mls_sim.emulators.bridge",
    "rig": "mls_sim.emulators.rig",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="device", metavar="<hokuyo|gnss|bridge|rig>", required=True)
    for name, modname in DEVICES.items():
        module = importlib.import_module(modname)
        doc = (module.__doc__ or "").strip()
        short = doc.splitlines()[0] if doc else name
        sp = sub.add_parser(name, help=short, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(sp)
        sp.set_defaults(_device_run=module.run)


def run(args: argparse.Namespace) -> int:
    return int(args._device_run(args) or 0)
