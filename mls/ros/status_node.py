"""The status node: listens to /diagnostics and keeps the latest status of every node."""
from __future__ import annotations

import time

from rclpy.node import Node

from mls import contract
from mls.ros.runtime import subscribe


class StatusNode(Node):
    def __init__(self, name: str = "mls_status") -> None:
        super().__init__(name)
        self.latest: dict[str, dict] = {}
        subscribe(self, contract.DIAGNOSTICS, self._on_diag, reliable=True)

    def _on_diag(self, msg) -> None:
        now = time.monotonic()
        for st in msg.status:
            self.latest[st.name] = {"level": int(st.level), "message": st.message, "hardware_id": st.hardware_id,
                                    "values": {kv.key: kv.value for kv in st.values}, "seen": now}


def watch(render, once: bool = False, wait_s: float = 3.0) -> int:
    """Spin a StatusNode; print ``render(latest, now) -> (text, worst level)`` once a second (or once
    after ``wait_s`` with ``once``: exit code 1 if any node reports an error)."""
    import sys

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from mls.ros.runtime import StopFlag, ros_argv

    stop = StopFlag().install()
    rclpy.init(args=ros_argv(["mls"]), signal_handler_options=SignalHandlerOptions.NO)
    ex = SingleThreadedExecutor()
    node = StatusNode()
    ex.add_node(node)
    code = 0
    try:
        t_end = time.monotonic() + wait_s
        next_draw = 0.0
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if once:
                if now >= t_end:
                    text, worst = render(node.latest, now)
                    print(text)
                    code = 1 if worst >= 2 else 0
                    break
            elif now >= next_draw:
                text, _ = render(node.latest, now)
                if sys.stdout.isatty():
                    sys.stdout.write("\x1b[H\x1b[2J")
                print(text, flush=True)
                next_draw = now + 1.0
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return code
