"""Live fusion and georef nodes at 1x real time: grid stamps, CPU, publish jitter and cloud latency.

A simulated bag is replayed (1x) into the fusion and georef nodes, each its own process; this
process subscribes /odometry, /imu/data_raw, /scan and /points (raw: it only reads stamps), and a
plain 100 Hz sleep loop runs beside them as the control (the machines here are shared, so jitter is
judged against it in the same run).
The publish interval is taken from the DDS source timestamp of each /odometry sample, which the
writer sets when the node publishes it: that is the node's own timing. The interval at which the
samples reach this process adds this process's delivery and executor jitter, and is printed beside
it, as is the replay's /imu/data_raw publish interval (what drives the node).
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


def sleep_loop(stop: threading.Event, out: list, cpu: list) -> None:
    """100 Hz plain sleep loop: its intervals [s] into out; then its CPU share of one core into cpu
    (almost all of it the cost of waking up, which grows when the host is busy)."""
    c0, w0 = time.thread_time(), time.monotonic()
    last = w0
    while not stop.is_set():
        time.sleep(0.01)
        now = time.monotonic()
        out.append(now - last)
        last = now
    cpu.append((time.thread_time() - c0) / (time.monotonic() - w0) * 100)


def steady_p99(times_ms: np.ndarray) -> float:
    """p99 of the intervals between successive times [ms], after the first 5 % (start-up)."""
    d = np.diff(times_ms)
    return float(np.percentile(d[int(len(d) * 0.05):], 99))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--domain", type=int, default=91)
    args = ap.parse_args()
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

    from mls import contract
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

    from mls.cdr import read_header
    from mls.ros.runtime import msg_class, qos_profile

    rclpy.init()
    node = rclpy.create_node("bench_live")
    odom_rx, scan_rx, points_rx, odom_stamps, odom_src, imu_src = [], {}, {}, [], [], []

    def raw_sub(topic, cb):
        node.create_subscription(msg_class(topic.msgtype), topic.name, cb, qos_profile(contract.QOS_SENSOR_SUB),
                                 raw=True)

    def on_odom(raw, info):
        odom_rx.append(time.monotonic())
        odom_stamps.append(read_header(raw)[0])
        odom_src.append(info["source_timestamp"])

    raw_sub(contract.ODOMETRY, on_odom)
    raw_sub(contract.IMU_RAW, lambda raw, info: imu_src.append(info["source_timestamp"]))
    raw_sub(contract.SCAN, lambda raw: scan_rx.setdefault(read_header(raw)[0], time.monotonic()))
    raw_sub(contract.POINTS, lambda raw: points_rx.setdefault(read_header(raw)[0], time.monotonic()))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    stop = threading.Event()
    spin = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.05) for _ in iter(lambda: stop.is_set(), True)])
    spin.start()
    time.sleep(4.0)   # nodes start, warm up and match
    control: list = []
    control_cpu: list = []
    stop_loop = threading.Event()
    loop = threading.Thread(target=sleep_loop, args=(stop_loop, control, control_cpu))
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
    cpu = (cpu1.user + cpu1.system - cpu0.user - cpu0.system) / wall * 100
    lat = np.array([(points_rx[t] - scan_rx[t]) * 1e3 for t in points_rx if t in scan_rx])
    dropped = len([t for t in scan_rx if t not in points_rx])
    print(f"control: plain 100 Hz sleep loop, p99 interval {ctl_p99:.2f} ms, CPU {control_cpu[0]:.2f} % of one core "
          f"(waking up; it grows when the host is busy)")
    print(f"fusion:  {len(stamps)} poses, all on the 10 ms grid: {on_grid}")
    print(f"fusion:  CPU {cpu:.1f} % of one core (limit 15 %)")
    p99 = steady_p99(np.array(odom_src, np.int64) * 1e-6)
    print(f"fusion:  publish interval p99 {p99:.2f} ms, {p99 - ctl_p99:+.2f} ms vs the sleep loop (limit +1 ms)")
    print(f"         (as delivered to this process p99 {steady_p99(np.array(odom_rx) * 1e3):.2f} ms; the replay's "
          f"/imu/data_raw publish interval p99 {steady_p99(np.array(imu_src, np.int64) * 1e-6):.2f} ms at 5 ms)")
    if len(lat):
        lp99 = float(np.percentile(lat, 99))
        print(f"georef:  {len(lat)} clouds, latency from scan arrival p50 {np.median(lat):.2f} ms, p99 {lp99:.2f} ms, "
              f"{lp99 - ctl_p99:+.2f} ms vs the sleep loop p99 (limit +10 ms)")
    print(f"georef:  scans without a cloud: {dropped} of {len(scan_rx)} (the first ~1 s precedes the alignment)")
    print(f"nodes exited with {codes}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
