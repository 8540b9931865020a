"""The recorder node: subscribes to topics as raw CDR and writes rosbag2 MCAP bags.

QoS follows the offers as rosbag2 does: reliable only if every publisher of a topic is reliable,
transient local only if every publisher is. Receive times are the node's clock (ROS time, so
/clock under use_sim_time). custom_data (system YAML, calibration, map origin) goes into every
bag's metadata and, at start, into a sidecar file beside the MCAP so a bag cut short by SIGKILL
or power loss still carries it (``mls bag recover`` restores the rest).
"""
from __future__ import annotations

import errno
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mls import bags, contract
from mls.ros.runtime import msg_class


@dataclass
class RecorderOptions:
    out: Path
    topics: list[str] = field(default_factory=list)   # empty = all
    custom_data: dict[str, str] = field(default_factory=dict)
    max_duration_s: float | None = None
    min_free_bytes: int = 512 * 2**20
    poll_period_s: float = 0.1
    node_name: str = "mls_recorder"
    compress: bool = False


class RecorderError(bags.BagError):
    """The recorder cannot start (disk nearly full, output exists)."""


def free_bytes(path: Path) -> int:
    p = path
    while not p.exists():
        p = p.parent
    return shutil.disk_usage(p).free


#: ROS parameters of the recorder node (``ros2 run mls recorder_node``; `mls record` sets them itself).
PARAMS = [
    ("output", "", "bag directory to create (empty: runs/<UTC date-time>)"),
    ("topics", [""], "topics to record (empty: every topic)"),
    ("system_config", "", "system YAML stored in the bag (empty: config/system.yaml)"),
    ("calibration_file", "", "calibration YAML stored in the bag (empty: the system YAML's)"),
    ("max_duration_s", 0.0, "split into bags of at most this many seconds (0: no split)"),
    ("min_free_mb", 512.0, "refuse to start below this much free disk [MiB]"),
]


def options_from_parameters(node: Node) -> RecorderOptions:
    """RecorderOptions from the node's ROS parameters (declared here)."""
    from rcl_interfaces.msg import ParameterDescriptor

    v = {}
    for name, default, doc in PARAMS:
        node.declare_parameter(name, default, ParameterDescriptor(description=doc))
        v[name] = node.get_parameter(name).value
    from mls.record import custom_data_for

    out = v["output"] or time.strftime("runs/%Y%m%dT%H%M%SZ", time.gmtime())
    return RecorderOptions(out=Path(out), topics=[t for t in v["topics"] if t],
                           custom_data=custom_data_for(Path(v["system_config"]) if v["system_config"] else None,
                                                       Path(v["calibration_file"]) if v["calibration_file"] else None),
                           max_duration_s=v["max_duration_s"] or None, min_free_bytes=int(v["min_free_mb"] * 2**20))


class RecorderNode(Node):
    def __init__(self, opts: RecorderOptions | None = None) -> None:
        super().__init__(opts.node_name if opts is not None else "recorder")
        if opts is None:
            opts = options_from_parameters(self)
        self.opts = opts
        free = free_bytes(opts.out.parent if opts.out.parent != Path("") else Path("."))
        if free < opts.min_free_bytes:
            raise RecorderError(f"{opts.out}: only {free / 2**20:.0f} MiB free on the disk "
                                f"(need {opts.min_free_bytes / 2**20:.0f} MiB); not starting")
        self.part = 0
        self.paths: list[Path] = []
        self.writer: bags.BagWriter | None = None
        self.part_start = time.monotonic()
        self.subs: dict[str, object] = {}
        self.types: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.stopped_reason: str | None = None
        self.done = False
        self.exit_code = 0
        self._open_part()
        from mls.ros.runtime import BytesPublisher

        self.diag_pub = BytesPublisher(self, contract.DIAGNOSTICS)
        self._last_counts: dict[str, int] = {}
        self.create_timer(opts.poll_period_s, self._discover)
        self.create_timer(1.0, self._housekeeping)
        self._discover()

    # -- bag parts ---------------------------------------------------------------------------
    def _part_path(self) -> Path:
        if self.opts.max_duration_s is None:
            return self.opts.out
        return self.opts.out.with_name(f"{self.opts.out.name}_{self.part:03d}")

    def _open_part(self) -> None:
        path = self._part_path()
        self.writer = bags.BagWriter(path, custom_data=self.opts.custom_data, compress=self.opts.compress)
        self.writer.open()
        side = path / "mls_custom_data.yaml"
        side.write_text(yaml.safe_dump(self.opts.custom_data, sort_keys=True))
        for name, msgtype in self.types.items():
            self.writer.add_topic(name, msgtype, self._qos_of(name))
        self.paths.append(path)
        self.part_start = time.monotonic()
        self.get_logger().info(f"recording to {path}")

    def _close_part(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def close(self) -> None:
        self._close_part()

    # -- discovery -----------------------------------------------------------------------------
    def _qos_of(self, topic: str):
        spec = contract.BY_NAME.get(topic)
        return spec.qos if spec else contract.QOS_DEFAULT

    def _adapted_qos(self, topic: str) -> QoSProfile | None:
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return None
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        transient = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                          reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)

    def _discover(self) -> None:
        if self.done:
            return
        wanted = set(self.opts.topics)
        for name, types in self.get_topic_names_and_types():
            if name in self.subs or (wanted and name not in wanted):
                continue
            if not wanted and name in ("/rosout", "/parameter_events"):
                continue
            msgtype = types[0]
            try:
                cls = msg_class(msgtype)
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f"{name}: type {msgtype} is not available here; not recorded")
                self.subs[name] = None
                continue
            qos = self._adapted_qos(name)
            if qos is None:
                continue
            self.types[name] = msgtype
            self.counts[name] = 0
            if self.writer is not None:
                self.writer.add_topic(name, msgtype, self._qos_of(name))
            self.subs[name] = self.create_subscription(
                cls, name, lambda raw, n=name: self._on_message(n, raw), qos, raw=True)
            self.get_logger().info(f"subscribed {name} [{msgtype}]")

    def _on_message(self, topic: str, raw: bytes) -> None:
        if self.writer is None:
            return
        try:
            self.writer.write(topic, self.get_clock().now().nanoseconds, raw)
            self.counts[topic] += 1
        except OSError as exc:
            self._stop("the disk is full" if exc.errno == errno.ENOSPC else f"write failed ({exc})")

    def _diagnostics(self) -> None:
        """/diagnostics: the bag, free disk, messages and rates per topic (rates over the last second)."""
        from mls import messages as M

        free_mb = free_bytes(self.opts.out) / 2**20
        vals = {"bag": str(self.paths[-1]) if self.paths else "", "free_mb": f"{free_mb:.0f}",
                "topics": len(self.counts), "messages": sum(self.counts.values())}
        for topic, n in sorted(self.counts.items()):
            vals[f"{topic} count"] = n
            vals[f"{topic} rate_hz"] = n - self._last_counts.get(topic, 0)
        self._last_counts = dict(self.counts)
        level = M.DIAG_OK if self.stopped_reason is None else M.DIAG_ERROR
        level = M.DIAG_WARN if level == M.DIAG_OK and free_mb < 4 * self.opts.min_free_bytes / 2**20 else level
        msg = "recording" if self.stopped_reason is None else f"stopped: {self.stopped_reason}"
        self.diag_pub.publish(M.diagnostic_array(time.time_ns(), [("recorder: bag", level, msg, "recorder", vals)]))

    def _housekeeping(self) -> None:
        self._diagnostics()
        if self.done:
            return
        if free_bytes(self.opts.out) < self.opts.min_free_bytes // 4:
            self._stop("the disk is nearly full")
            return
        if self.opts.max_duration_s is not None and time.monotonic() - self.part_start >= self.opts.max_duration_s:
            self._close_part()
            self.part += 1
            self._open_part()

    def _stop(self, reason: str) -> None:
        self.stopped_reason = reason
        self.get_logger().error(f"stopping: {reason}; what was written is kept")
        self._close_part()
        self.done = True
        self.exit_code = 1
