"""Show a live one-screen summary of the running graph for the operator.

Listens to /diagnostics of every node and prints, once a second, each node's state with the figures
an operator watches: the RTK solution type, the compass state, the clock lock of the trigger bridge,
scan and IMU rates, drops and decode errors, and the free disk. --once prints one snapshot after
--wait seconds and exits (1 if any node reports an error).

Example:  mls status            (Ctrl-C to leave)
"""
from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
#: Keys an operator looks for first, wherever a node reports them.
KEY_FIGURES = ("solution_type", "compass", "lock_state", "drift_ppm", "offset_ns", "rate_hz", "dropped",
               "checksum_errors", "mode", "state", "free_mb")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--once", action="store_true", help="print one snapshot and exit")
    p.add_argument("--wait", type=float, default=3.0, metavar="S", help="with --once: listen this long first")
    p.add_argument("--disk", type=Path, default=Path("."), help="folder whose free disk is shown (default .)")


def render(latest: dict[str, dict], disk: Path, now: float) -> tuple[str, int]:
    lines = [f"mls status  {time.strftime('%H:%M:%S')}   free disk: "
             f"{shutil.disk_usage(disk).free / 2**30:.1f} GiB at {disk.resolve()}"]
    worst = 0
    if not latest:
        lines.append("  (no /diagnostics yet: is the graph running on this ROS_DOMAIN_ID?)")
    for name in sorted(latest):
        st = latest[name]
        age = now - st["seen"]
        level = st["level"] if age < 5.0 else 3
        worst = max(worst, level if level != 3 else 1)
        figs = "  ".join(f"{k}={st['values'][k]}" for k in KEY_FIGURES if k in st["values"])
        lines.append(f"  {LEVELS.get(level, level):5s} {name:32s} {st['message'][:40]:40s} {figs}")
    return "\n".join(lines), worst


def run(args: argparse.Namespace) -> int:
    from mls.ros.status_node import watch

    return watch(lambda latest, now: render(latest, args.disk, now), once=args.once, wait_s=args.wait)
