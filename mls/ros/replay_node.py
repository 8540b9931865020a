"""The replay node: publishes a bag's messages with their recorded timing and QoS.

Like ``ros2 bag play``: ``rate``, ``start_offset``, topic selection, remapping, ``loop``, an optional
/clock (from the bag's receive times or from the header stamps). Before publishing it waits, with
a timeout, until each topic has as many matched subscribers as asked, so nothing at the start is
lost. Publishing is from a flag loop in the main thread: messages go out as the CDR bytes stored.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Iterator

from rclpy.node import Node

from mls import bags, contract
from mls import messages as M
from mls.contract import Reliability
from mls.ros.runtime import BytesPublisher


@dataclass
class ReplayOptions:
    bag: str
    rate: float = 1.0
    start_offset_s: float = 0.0
    topics: list[str] = field(default_factory=list)
    remap: dict[str, str] = field(default_factory=dict)
    loop: bool = False
    clock_hz: float | None = None
    clock_from: str = "receive"      # or "header"
    wait_subscribers: int = 0        # per topic
    wait_timeout_s: float = 10.0
    reliable: bool = True            # publish reliable (so reliable subscribers match)
    node_name: str = "mls_replay"
    duration_s: float | None = None


class ReplayNode(Node):
    def __init__(self, opts: ReplayOptions) -> None:
        super().__init__(opts.node_name)
        if opts.rate <= 0:
            raise bags.BagError(f"{opts.bag}: --rate must be > 0")
        self.opts = opts
        self.bag = bags.open_bag(opts.bag)
        if self.bag.damage:
            self.get_logger().warning(f"{opts.bag}: {self.bag.damage}")
        names = [t for t in self.bag.topics if not opts.topics or t in opts.topics]
        missing = [t for t in opts.topics if t not in self.bag.topics]
        if missing:
            raise bags.BagError(f"{opts.bag}: no topic {', '.join(missing)} in the bag "
                                f"(it has {', '.join(sorted(self.bag.topics))})")
        if opts.clock_hz is not None:
            names = [t for t in names if t != contract.CLOCK.name]
        self.topics = names
        self.pubs: dict[str, BytesPublisher] = {}
        for name in names:
            info = self.bag.topics[name]
            spec = contract.BY_NAME.get(name)
            q = spec.qos if spec else contract.QOS_DEFAULT
            if not opts.reliable and q.reliability is Reliability.RELIABLE:
                q = q.best_effort()
            self.pubs[name] = BytesPublisher(self, opts.remap.get(name, name), info.msgtype, q)
        self.clock_pub = (BytesPublisher(self, contract.CLOCK) if opts.clock_hz is not None else None)
        self.sent = 0
        self.done = False
        self.exit_code = 0

    def wait_for_subscribers(self, spin) -> bool:
        n = self.opts.wait_subscribers
        if n <= 0:
            return True
        t_end = time.monotonic() + self.opts.wait_timeout_s
        while time.monotonic() < t_end:
            spin()
            if all(p.subscribers >= n for p in self.pubs.values()):
                return True
            time.sleep(0.02)
        lacking = [name for name, p in self.pubs.items() if p.subscribers < n]
        self.get_logger().warning(f"subscribers did not match within {self.opts.wait_timeout_s} s on {lacking}")
        return False

    def _stream(self) -> Iterator[tuple[str, int, bytes, int]]:
        """(topic, receive ns, raw, clock ns) in receive order from the start offset."""
        start = self.bag.start_ns + int(self.opts.start_offset_s * 1e9)
        stop = None if self.opts.duration_s is None else start + int(self.opts.duration_s * 1e9)
        for topic, t, raw in self.bag.messages(topics=self.topics, raw=True, start_ns=start, stop_ns=stop):
            clock_ns = t
            if self.opts.clock_from == "header" and self.clock_pub is not None:
                try:
                    clock_ns = M.stamp_ns(bags.deserialize(raw, self.bag.topics[topic].msgtype))
                except Exception:
                    clock_ns = t
            yield topic, t, raw, clock_ns

    def play(self, spin, stop_flag) -> int:
        """Publish everything (again with ``loop``); returns the number of messages sent."""
        while True:
            t0_wall = time.monotonic()
            t0_bag = None
            next_clock = 0.0
            for topic, t, raw, clock_ns in self._stream():
                if stop_flag():
                    return self.sent
                if t0_bag is None:
                    t0_bag = t
                due = t0_wall + (t - t0_bag) / 1e9 / self.opts.rate
                while True:
                    now = time.monotonic()
                    if self.clock_pub is not None and now >= next_clock:
                        self.clock_pub.publish(self._clock_msg(clock_ns))
                        next_clock = now + 1.0 / self.opts.clock_hz
                    if now >= due or stop_flag():
                        break
                    spin(min(due - now, 0.005))
                self.pubs[topic].publish(raw)
                self.sent += 1
            if self.bag.damage:
                self.get_logger().warning(f"{self.opts.bag}: {self.bag.damage}")
            if not self.opts.loop or stop_flag():
                return self.sent

    @staticmethod
    def _clock_msg(t_ns: int):
        return M.T["rosgraph_msgs/msg/Clock"](clock=M.time_msg(t_ns))

    def close(self) -> None:
        self.bag.close()

