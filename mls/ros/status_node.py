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
