"""Start the live graph (trigger bridge, Hokuyo, GNSS, fusion, georef, recorder) as separate processes.

Each node runs in its own process with the ROS parameters of config/nodes.yaml and the system YAML
(--config, default config/system.yaml). The launcher shows each node's state, and on Ctrl-C or
SIGTERM stops them in order (drivers, processing, recorder last) and exits 0.
With --sim the device emulators play a simulated bag in real time in place of the hardware (one
`mls emulate rig` process: Hokuyo over TCP, GNSS and bridge on pseudo-terminals), so a laptop runs
the whole backpack; the system YAML and calibration then come from that bag. Without --bag it first
simulates the default walk.

Examples:
  mls launch                              # the backpack: devices from config/nodes.yaml
  mls launch --sim --record runs/demo     # emulated backpack playing the default walk, recorded
  mls launch --sim --bag walk_bag --no-record --duration 30
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

from mls import contract
from mls.config import config_dir, default_system_path, load_system
from mls.errors import MlsError
from mls.graph import DRIVERS, PROCESSING, RECORD_TOPICS, STOP_ORDER
from mls.supervisor import ChildSpec, Supervisor, SupervisorError


class LaunchError(MlsError):
    """The graph cannot be started (bad config, emulators not ready)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, default=None, help="system YAML (default config/system.yaml)")
    p.add_argument("--params", type=Path, default=None, help="ROS parameter file (default config/nodes.yaml)")
    p.add_argument("--sim", action="store_true", help="run the device emulators on a simulated bag instead of hardware")
    p.add_argument("--bag", type=Path, default=None, help="with --sim: the simulated bag to play (default: simulate)")
    p.add_argument("--scenario", type=Path, default=None, help="with --sim and no --bag: scenario to simulate")
    p.add_argument("--rate", type=float, default=1.0, help="with --sim: playback rate of the emulators (default 1)")
    p.add_argument("--lead-in", type=float, default=10.0, metavar="S",
                   help="with --sim: seconds the emulators wait for the nodes before the bag starts (default 10)")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="record the raw topics into this bag (default runs/<UTC time>)")
    p.add_argument("--no-record", action="store_true", help="do not start the recorder")
    p.add_argument("--record-products", action="store_true", help="also record /odometry and /points")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--quiet", action="store_true", help="do not echo the nodes' output")


def _python() -> str:
    return sys.executable


def node_argv(module: str, params_file: Path, system: Path, overrides: dict[str, str]) -> list[str]:
    argv = [_python(), "-m", module, "--ros-args", "--params-file", str(params_file),
            "-p", f"system_config:={system}"]
    for k, v in overrides.items():
        argv += ["-p", f"{k}:={v}"]
    return argv


class Launch:
    """The running graph: emulators (with --sim), nodes, recorder."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.sup = Supervisor(out=sys.stdout if not args.quiet else open(os.devnull, "w"),
                              on_line=self._on_line)
        self.rig_ready: dict[str, str] = {}
        self.rig_done = threading.Event()
        self.rig_running = threading.Event()
        self.workdir = Path(tempfile.mkdtemp(prefix="mls-launch-"))
        self.record_path: Path | None = None

    def _on_line(self, name: str, line: str) -> None:
        if name != "rig":
            return
        parts = line.split()
        if len(parts) >= 3 and parts[0] == "READY":
            self.rig_ready[parts[1]] = parts[2]
        elif line.startswith("RIG RUNNING"):
            self.rig_running.set()
        elif line.startswith("RIG DONE"):
            self.rig_done.set()

    # -- inputs ------------------------------------------------------------------------------
    def _sim_inputs(self) -> tuple[Path, Path, Path]:
        """(bag, system YAML, calibration YAML) for --sim, written from the bag's metadata."""
        from mls.bags import open_bag

        bag = self.args.bag
        if bag is None:
            from mls_sim.simulate import simulate

            bag = self.workdir / "sim_bag"
            print(f"[launch] simulating {self.args.scenario or 'the default walk'} into {bag}", flush=True)
            simulate(self.args.scenario, bag, truth_points=False, progress=not self.args.quiet)
        with open_bag(bag) as b:
            sys_text = b.custom_data.get(contract.META_SYSTEM)
            cal_text = b.custom_data.get(contract.META_CALIBRATION)
        if not sys_text or not cal_text:
            raise LaunchError(f"{bag}: not a simulated bag (no {contract.META_SYSTEM} / {contract.META_CALIBRATION})")
        cal = self.workdir / "calibration.yaml"
        cal.write_text(cal_text)
        system = self.workdir / "system.yaml"
        import yaml

        doc = yaml.safe_load(sys_text)
        doc["calibration"] = str(cal)
        system.write_text(yaml.safe_dump(doc, sort_keys=False))
        load_system(system)
        return Path(bag), system, cal

    # -- start / stop ------------------------------------------------------------------------
    def start(self) -> None:
        params = self.args.params or (config_dir() / "nodes.yaml")
        if not Path(params).is_file():
            raise LaunchError(f"{params}: ROS parameter file not found")
        overrides: dict[str, dict[str, str]] = {n.name: {} for n in DRIVERS + PROCESSING}
        if self.args.sim:
            bag, system, _ = self._sim_inputs()
            rig = [_python(), "-m", "mls", "emulate", "rig", "--bag", str(bag), "--hokuyo-port", "0",
                   "--rate", str(self.args.rate), "--lead-in", str(self.args.lead_in),
                   "--gnss-format", "novatel"]   # BESTPOS + HEADING2: positions and the compass baseline
            self.sup.start(ChildSpec("rig", rig))
            t_end = time.monotonic() + 60.0
            while len(self.rig_ready) < 3 and time.monotonic() < t_end:
                if self.sup.poll():
                    raise LaunchError("the emulator rig exited before its devices were ready")
                time.sleep(0.05)
            if len(self.rig_ready) < 3:
                raise LaunchError(f"the emulator rig did not report its devices (got {sorted(self.rig_ready)})")
            host, _, port = self.rig_ready.get("hokuyo", "127.0.0.1:10940").rpartition(":")
            overrides["hokuyo"] = {"ip_address": host, "ip_port": port}
            overrides["gnss"] = {"port": self.rig_ready.get("gnss", "")}
            overrides["bridge"] = {"port": self.rig_ready.get("bridge", "")}
        else:
            system = self.args.config or default_system_path()
            load_system(system)
        for spec in DRIVERS + PROCESSING:
            self.sup.start(ChildSpec(spec.name, node_argv(spec.module, params, system, overrides[spec.name])))
        if not self.args.no_record:
            out = self.args.record or Path(time.strftime("runs/%Y%m%dT%H%M%SZ", time.gmtime()))
            self.record_path = out
            topics = list(RECORD_TOPICS)
            if self.args.record_products:
                topics += [contract.ODOMETRY.name, contract.POINTS.name]
            argv = [_python(), "-m", "mls", "record", "-o", str(out), "--config", str(system), *topics]
            self.sup.start(ChildSpec("recorder", argv))

    def stop(self) -> dict[str, int | None]:
        order = ["rig", *STOP_ORDER]
        return self.sup.stop_all(order)

    def status_line(self) -> str:
        return "[launch] " + "  ".join(f"{n}:{s}" for n, s, _ in self.sup.status())


def run(args: argparse.Namespace) -> int:
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    launch = Launch(args)
    try:
        launch.start()
    except (SupervisorError, MlsError) as exc:
        launch.stop()
        raise LaunchError(str(exc)) from None
    print(launch.status_line(), flush=True)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    last = ""
    while not stop.is_set():
        time.sleep(0.2)
        for child in launch.sup.poll():
            print(f"[launch] {child.spec.name} exited with code {child.returncode}", flush=True)
        line = launch.status_line()
        if line != last:
            print(line, flush=True)
            last = line
        if launch.rig_done.is_set():
            print("[launch] the emulators finished the bag; stopping", flush=True)
            time.sleep(2.0)   # let the last messages through the graph
            break
        if t_end is not None and time.monotonic() >= t_end:
            break
    codes = launch.stop()
    print("[launch] stopped: " + ", ".join(f"{n}={c}" for n, c in codes.items()), flush=True)
    if launch.record_path is not None:
        print(f"[launch] recorded {launch.record_path}", flush=True)
    return 0
