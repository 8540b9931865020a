"""Inspect and repair bags: `mls bag info BAG`, `mls bag recover BAG -o OUT`.

info prints topics, types, counts, rates, the time span and the mls.* metadata a bag carries.
recover rewrites every complete message of a bag that a killed recorder left behind (no
metadata.yaml, a torn last chunk) into a new, complete bag, keeping its metadata.

Example:  mls bag recover runs/walk1 -o runs/walk1-fixed
"""
from __future__ import annotations

import argparse
from pathlib import Path

from mls import bags


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="bag_command", metavar="<info|recover>", required=True)
    i = sub.add_parser("info", help="topics, counts, rates, span and metadata of a bag")
    i.add_argument("bag")
    r = sub.add_parser("recover", help="rewrite the complete part of a torn bag into a new bag")
    r.add_argument("bag")
    r.add_argument("-o", "--output", required=True, type=Path)


def run(args: argparse.Namespace) -> int:
    if args.bag_command == "recover":
        n, damage = bags.recover(args.bag, args.output)
        print(f"{args.bag}: {damage or 'bag was complete'}")
        print(f"wrote {args.output} with {n} messages")
        return 0
    with bags.open_bag(args.bag) as bag:
        span = max(bag.end_ns - bag.start_ns, 1) / 1e9
        print(f"bag: {bag.path}")
        print(f"span: {span:.3f} s from {bag.start_ns / 1e9:.3f} (Unix s), {bag.message_count} messages")
        if bag.damage:
            print(f"damage: {bag.damage}")
        for name, info in sorted(bag.topics.items()):
            print(f"  {name:18s} {info.msgtype:45s} {info.count:8d}  {info.count / span:8.2f} Hz")
        for key in sorted(bag.custom_data):
            print(f"  metadata {key}: {len(bag.custom_data[key])} bytes")
    return 0
