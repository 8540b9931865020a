"""The thin ROS shell every mls node shares: QoS from the contract, CDR-bytes publishing, decoded
subscriptions, and the measured start/stop pattern (docs: shared research ros2-wheels §4).

- Nodes publish the CDR bytes of rosbags messages (:mod:`mls.messages`), so a live message and the
  same message in a bag are the same bytes; subscriptions are raw and decode with rosbags.
- :func:`run_node` installs its own SIGINT/SIGTERM handler (a flag), spins a SingleThreadedExecutor
  in a flag loop, then tears down in the order that exits 0 with nothing on stderr:
  ``executor.shutdown()`` -> ``node.destroy_node()`` -> ``rclpy.try_shutdown()``.
- Only ``--ros-args ...`` reaches rcl, so our own ``a:=b`` options are never taken for remaps.
"""
from __future__ import annotations

import importlib
import signal
import sys
import threading
import time
from typing import Any, Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from mls import bags, contract
from mls.contract import Durability, Qos, Reliability
from mls.errors import MlsError


def qos_profile(q: Qos) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=q.depth,
        reliability=ReliabilityPolicy.RELIABLE if q.reliability is Reliability.RELIABLE else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if q.durability is Durability.TRANSIENT_LOCAL else DurabilityPolicy.VOLATILE,
    )


_CLASSES: dict[str, type] = {}


def msg_class(msgtype: str) -> type:
    """'sensor_msgs/msg/LaserScan' -> the rclpy message class."""
    cls = _CLASSES.get(msgtype)
    if cls is None:
        pkg, kind, name = msgtype.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
        _CLASSES[msgtype] = cls
    return cls


class BytesPublisher:
    """Publish rosbags message objects (or CDR bytes) on a contract topic."""

    def __init__(self, node: Node, topic: contract.Topic | str, msgtype: str | None = None,
                 qos: Qos | None = None) -> None:
        if isinstance(topic, contract.Topic):
            name, msgtype, qos = topic.name, msgtype or topic.msgtype, qos or topic.qos
        else:
            name = topic
        assert msgtype is not None and qos is not None
        self.name, self.msgtype = name, msgtype
        self.pub = node.create_publisher(msg_class(msgtype), name, qos_profile(qos))
        self.count = 0

    def publish(self, msg: Any) -> bytes:
        raw = msg if isinstance(msg, bytes) else bags.serialize(msg, self.msgtype)
        self.pub.publish(raw)
        self.count += 1
        return raw

    @property
    def subscribers(self) -> int:
        return self.pub.get_subscription_count()


def subscribe(node: Node, topic: contract.Topic | str, callback: Callable[[Any], None], *,
              msgtype: str | None = None, reliable: bool = False, qos: Qos | None = None,
              raw_callback: Callable[[bytes], None] | None = None):
    """Subscribe with a raw subscription; ``callback`` receives the decoded rosbags message.
    Sensor topics are best-effort unless ``reliable``."""
    if isinstance(topic, contract.Topic):
        name, msgtype = topic.name, msgtype or topic.msgtype
        q = qos or topic.qos
    else:
        name, q = topic, qos or contract.QOS_DEFAULT
    if not reliable and q.durability is Durability.VOLATILE:
        q = q.best_effort()
    assert msgtype is not None

    def _cb(raw: bytes) -> None:
        if raw_callback is not None:
            raw_callback(raw)
        callback(bags.deserialize(raw, msgtype))

    return node.create_subscription(msg_class(msgtype), name, _cb, qos_profile(q), raw=True)


def ros_argv(argv: list[str] | None = None) -> list[str]:
    a = list(sys.argv if argv is None else argv)
    return [a[0]] + (a[a.index("--ros-args"):] if "--ros-args" in a else [])


class StopFlag:
    """Set by SIGINT/SIGTERM; nodes poll it."""

    def __init__(self) -> None:
        self.event = threading.Event()

    def install(self) -> "StopFlag":
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, lambda *_: self.event.set())
        return self

    def is_set(self) -> bool:
        return self.event.is_set()


def make_executor(kind: str | None = None):
    """The EventsExecutor (2.5-4x less CPU than the single-threaded one, measured), unless ``kind``
    or MLS_EXECUTOR is "single" (SingleThreadedExecutor; needed for subscription callbacks that take
    the message info, which the EventsExecutor of rclpy 7.1 cannot call). Never the multi-threaded
    one (it went into a busy loop under load). Both run in the flag loop of :func:`run_node`."""
    import os

    if (kind or os.environ.get("MLS_EXECUTOR", "events")) == "single":
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def run_node(factory: Callable[[], Node], argv: list[str] | None = None, *,
             spin_timeout_s: float = 0.05, on_tick: Callable[[Node], None] | None = None,
             check_params: tuple[str, list] | None = None, executor: str | None = None) -> int:
    """Run one node until SIGINT/SIGTERM, then shut down cleanly. Returns the exit code.

    ``check_params`` = (node name, Param list): --params-file sections for that node are checked
    first. A node that cannot start because of a user error (MlsError, e.g. a bad parameter file)
    prints one line and returns 2."""
    args = ros_argv(argv)
    if check_params is not None:
        from mls.ros.params import check_params_file, params_files

        try:
            for f in params_files(args):
                check_params_file(f, *check_params)
        except MlsError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    stop = StopFlag().install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    ex = make_executor(executor)
    code = 0
    try:
        try:
            node = factory()
        except MlsError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        ex.add_node(node)
        while not stop.is_set():
            ex.spin_once(timeout_sec=spin_timeout_s)
            if on_tick is not None:
                on_tick(node)
            if getattr(node, "done", False):
                break
        code = int(getattr(node, "exit_code", 0))
    except ExternalShutdownException:
        pass
    finally:
        ex.shutdown()
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def wait_for(predicate: Callable[[], bool], timeout_s: float = 10.0, spin: Callable[[], None] | None = None,
             period_s: float = 0.02) -> bool:
    """Poll until predicate() is true (spinning if given) or the timeout passes."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if spin is not None:
            spin()
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()
