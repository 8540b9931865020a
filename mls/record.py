"""Record topics of the running graph into a rosbag2 bag (MCAP), readable by rosbags, mcap and ros2 bag.

Subscribes to the given topics (default: all) with the QoS their publishers offer, stores receive
times, and writes the system YAML, the calibration and the map origin into the bag's metadata
(custom_data mls.system / mls.calibration / mls.map_origin). SIGINT or SIGTERM closes the bag
cleanly; after SIGKILL or power loss run `mls bag recover OUT`. Refuses to start when the disk is
nearly full and stops cleanly (keeping what it wrote) when it fills.

Example:  mls record -o runs/walk1 --max-duration 600
"""
from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from mls import contract
from mls.config import default_system_path, load_system
from mls.errors import MlsError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record (default: every topic seen)")
    p.add_argument("-o", "--output", required=True, type=Path, help="bag directory to create (must not exist)")
    p.add_argument("--config", type=Path, default=None,
                   help="system YAML stored in the bag (default: config/system.yaml)")
    p.add_argument("--calibration", type=Path, default=None,
                   help="calibration YAML stored in the bag (default: the system YAML's 'calibration')")
    p.add_argument("--max-duration", type=float, default=None, metavar="S",
                   help="split into bags OUT_000, OUT_001, ... of at most S seconds each")
    p.add_argument("--min-free-mb", type=float, default=512.0,
                   help="refuse to start below this much free disk [MiB]; stop at a quarter of it (default 512)")
    p.add_argument("--compress", action="store_true", help="zstd-compress MCAP chunks")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (wall time)")


def custom_data_for(config: Path | None, calibration: Path | None) -> dict[str, str]:
    """The mls.* metadata entries a bag carries, from the system YAML and calibration files."""
    sys_path = config or default_system_path()
    system = load_system(sys_path)
    out = {contract.META_SYSTEM: Path(sys_path).read_text()}
    cal = calibration or system.calibration_path
    if cal is not None:
        if not Path(cal).is_file():
            raise MlsError(f"{cal}: calibration file not found")
        out[contract.META_CALIBRATION] = Path(cal).read_text()
    if system.map_origin is not None:
        out[contract.META_MAP_ORIGIN] = yaml.safe_dump(system.map_origin.as_dict(), sort_keys=False)
    return out


def run(args: argparse.Namespace) -> int:
    import time

    from mls.ros.recorder_node import RecorderNode, RecorderOptions
    from mls.ros.runtime import run_node

    if args.output.exists():
        raise MlsError(f"{args.output}: already exists (choose another output)")
    opts = RecorderOptions(out=args.output, topics=list(args.topics),
                           custom_data=custom_data_for(args.config, args.calibration),
                           max_duration_s=args.max_duration, min_free_bytes=int(args.min_free_mb * 2**20),
                           compress=args.compress)
    holder: dict = {}
    t_end = None if args.duration is None else time.monotonic() + args.duration

    def factory():
        holder["node"] = RecorderNode(opts)
        return holder["node"]

    def tick(node):
        if t_end is not None and time.monotonic() >= t_end:
            node.done = True

    code = run_node(factory, ["mls"], on_tick=tick)
    node = holder.get("node")
    if node is not None:
        total = sum(node.counts.values())
        for path in node.paths:
            print(f"wrote {path}")
        for topic, n in sorted(node.counts.items()):
            print(f"  {topic}: {n}")
        print(f"{total} messages" + (f"; stopped: {node.stopped_reason}" if node.stopped_reason else ""))
    return code


def main(argv: list[str] | None = None) -> int:
    """``ros2 run mls recorder_node --ros-args -p output:=DIR ...`` (ROS parameters instead of flags)."""
    from mls.ros.recorder_node import RecorderNode
    from mls.ros.runtime import run_node

    return run_node(lambda: RecorderNode(None), argv)
