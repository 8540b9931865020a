"""Live fusion and georef nodes at 1x real time: grid stamps, CPU, publish jitter and cloud latency.

A simulated bag is replayed (1x) into the fusion and georef nodes, each its own process; this
process subscribes /odometry, /scan and /points, and a plain 100 Hz sleep loop runs beside them as
the control (the machines here are shared, so jitter is judged against it in the same run).
Prints, with the issue's limits:
  fusion: every /odometry stamp on the 10 ms grid; CPU % of one core (<= 15 %); p99 of the
          /odometry publish interval minus the sleep loop's p99 (<= 1 ms)
  georef: p99 of the latency from a scan's arrival to its /points, minus the sleep loop's p99
          (<= 10 ms); scans dropped while poses were on time (0)
Usage: python bench/bench_live_nodes.py [--duration 40]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import yaml


def sleep_loop(stop: threading.Event, out: list) -> None:
    last = time.monotonic()
    while not stop.is_set():
        time.sleep(0.01)
        now = time.monotonic()
        out.append(now - last)
        last = now


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--domain", type=int, default=91)
    args = ap.parse_args()
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

    from mls import contract
    from mls import messages as M
    from mls.bags import open_bag
    from mls_sim.simulate import simulate

    work = Path(tempfile.mkdtemp(prefix="mls-bench-live-"))
    simulate(None, work / "bag", duration_s=args.duration, truth_points=False, progress=False)
    with open_bag(work / "bag") as b:
        (work / "system.yaml").write_text(b.custom_data[contract.META_SYSTEM])
        (work / "cal.yaml").write_text(b.custom_data[contract.META_CALIBRATION])
    env = dict(os.environ)
    log = open(work / "nodes.log", "w")
    fusion = subprocess.Popen([sys.executable, "-m", "mls_fusion.node", "--ros-args", "-p",
                               f"system_config:={work / 'system.yaml'}"], env=env, stdout=log, stderr=log)
    georef = subprocess.Popen([sys.executable, "-m", "mls_georef.node", "--ros-args", "-p",
                               f"system_config:={work / 'system.yaml'}", "-p", f"calibration_file:={work / 'cal.yaml'}"],
                              env=env, stdout=log, stderr=log)

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from mls.ros.runtime import subscribe

    rclpy.init()
    node = rclpy.create_node("bench_live")
    odom_rx, scan_rx, points_rx, odom_stamps = [], {}, {}, []
    subscribe(node, contract.ODOMETRY, lambda m: (odom_rx.append(time.monotonic()), odom_stamps.append(M.stamp_ns(m))))
    subscribe(node, contract.SCAN, lambda m: scan_rx.setdefault(M.stamp_ns(m), time.monotonic()))
    subscribe(node, contract.POINTS, lambda m: points_rx.setdefault(M.stamp_ns(m), time.monotonic()))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    stop = threading.Event()
    spin = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.05) for _ in iter(lambda: stop.is_set(), True)])
    spin.start()
    time.sleep(4.0)   # nodes start, warm up and match
    control: list = []
    stop_loop = threading.Event()
    loop = threading.Thread(target=sleep_loop, args=(stop_loop, control))
    loop.start()
    cpu0 = psutil.Process(fusion.pid).cpu_times()
    t0 = time.monotonic()
    rep = subprocess.run([sys.executable, "-m", "mls", "replay", str(work / "bag"), "--topics", "/imu/data_raw",
                          "/imu/mag", "/gnss/fix", "/gnss/baseline", "/scan", "--wait-subscribers", "1",
                          "--wait-timeout", "30"], env=env, capture_output=True, text=True)
    wall = time.monotonic() - t0
    cpu1 = psutil.Process(fusion.pid).cpu_times()
    time.sleep(1.0)
    stop_loop.set()
    loop.join()
    stop.set()
    spin.join()
    for p in (fusion, georef):
        p.send_signal(signal.SIGINT)
    codes = [p.wait(timeout=30) for p in (fusion, georef)]
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    if rep.returncode != 0:
        print(rep.stderr)
        return 1

    ctl_p99 = float(np.percentile(np.array(control) * 1e3, 99))
    stamps = np.array(odom_stamps, np.int64)
    on_grid = bool(np.all(stamps % 10_000_000 == 0)) if len(stamps) else False
    intervals = np.diff(np.array(odom_rx)) * 1e3
    steady = intervals[int(len(intervals) * 0.05):]
    cpu = (cpu1.user + cpu1.system - cpu0.user - cpu0.system) / wall * 100
    lat = np.array([(points_rx[t] - scan_rx[t]) * 1e3 for t in points_rx if t in scan_rx])
    dropped = len([t for t in scan_rx if t not in points_rx])
    print(f"control: plain 100 Hz sleep loop, p99 interval {ctl_p99:.2f} ms")
    print(f"fusion:  {len(stamps)} poses, all on the 10 ms grid: {on_grid}")
    print(f"fusion:  CPU {cpu:.1f} % of one core (limit 15 %)")
    p99 = float(np.percentile(steady, 99))
    print(f"fusion:  publish interval p99 {p99:.2f} ms, {p99 - ctl_p99:+.2f} ms vs the sleep loop (limit +1 ms)")
    if len(lat):
        lp99 = float(np.percentile(lat, 99))
        print(f"georef:  {len(lat)} clouds, latency from scan arrival p50 {np.median(lat):.2f} ms, p99 {lp99:.2f} ms, "
              f"{lp99 - ctl_p99:+.2f} ms vs the sleep loop p99 (limit +10 ms)")
    print(f"georef:  scans without a cloud: {dropped} of {len(scan_rx)} (the first ~1 s precedes the alignment)")
    print(f"nodes exited with {codes}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
