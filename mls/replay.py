"""Replay a bag into the running graph with its recorded timing and QoS (like ros2 bag play).

Publishes the stored CDR bytes at the recorded receive times scaled by --rate, optionally with
/clock (from the bag's receive times, or from the header stamps) so nodes run on sim time. With
--wait-subscribers N it first waits (up to --wait-timeout) until every replayed topic has N matched
subscribers, so nothing at the start is lost.

Example:  mls replay runs/walk1 --rate 2 --clock 100 --topics /scan /imu/data_raw --remap /scan:=/scan2
"""
from __future__ import annotations

import argparse

from mls.errors import MlsError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="bag directory or .mcap file")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="playback rate factor (default 1.0)")
    p.add_argument("--clock", type=float, nargs="?", const=40.0, default=None, metavar="HZ",
                   help="publish /clock at HZ (default 40 when given without a value)")
    p.add_argument("--clock-from", choices=("receive", "header"), default="receive",
                   help="/clock from the bag's receive times or the messages' header stamps")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="play at most S seconds of the bag")
    p.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="replay only these topics")
    p.add_argument("-l", "--loop", action="store_true", help="play again from the start when done")
    p.add_argument("-m", "--remap", nargs="+", default=[], metavar="OLD:=NEW", help="publish OLD as NEW")
    p.add_argument("--wait-subscribers", type=int, default=0, metavar="N",
                   help="wait until every topic has N matched subscribers before publishing")
    p.add_argument("--wait-timeout", type=float, default=10.0, metavar="S", help="how long to wait for them")
    p.add_argument("--best-effort", action="store_true", help="publish best-effort instead of reliable")


def parse_remaps(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        if ":=" not in item:
            raise MlsError(f"--remap {item!r}: expected OLD:=NEW")
        old, new = item.split(":=", 1)
        out[old] = new
    return out


def run(args: argparse.Namespace) -> int:
    from mls.ros.replay_node import ReplayNode, ReplayOptions
    from mls.ros.runtime import StopFlag, ros_argv

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    opts = ReplayOptions(bag=args.bag, rate=args.rate, start_offset_s=args.start_offset, topics=args.topics,
                         remap=parse_remaps(args.remap), loop=args.loop, clock_hz=args.clock,
                         clock_from=args.clock_from, wait_subscribers=args.wait_subscribers,
                         wait_timeout_s=args.wait_timeout, reliable=not args.best_effort,
                         duration_s=args.duration)
    stop = StopFlag().install()
    rclpy.init(args=ros_argv(["mls"]), signal_handler_options=SignalHandlerOptions.NO)
    ex = SingleThreadedExecutor()
    node = None
    try:
        node = ReplayNode(opts)
        ex.add_node(node)
        node.wait_for_subscribers(lambda: ex.spin_once(timeout_sec=0.01))
        sent = node.play(lambda t=0.0: ex.spin_once(timeout_sec=t), stop.is_set)
        # let reliable writers deliver the tail before tearing down
        t_end = __import__("time").monotonic() + 0.5
        while __import__("time").monotonic() < t_end and not stop.is_set():
            ex.spin_once(timeout_sec=0.05)
        print(f"replayed {sent} messages from {args.bag}")
        return 0
    finally:
        ex.shutdown()
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
