"""The base of every mls node: parameters, the system YAML, and /diagnostics at 1 Hz."""
from __future__ import annotations

import time

from rclpy.node import Node

from mls import contract
from mls import messages as M
from mls.ros.params import Param, declare, system_config
from mls.ros.runtime import BytesPublisher


class MlsNode(Node):
    """Declares ``PARAMS`` (+ system_config), loads the system YAML, publishes diagnostics()."""

    PARAMS: list[Param] = []
    HARDWARE_ID = ""

    def __init__(self, name: str, load_system: bool = True) -> None:
        super().__init__(name)
        self.p = declare(self, self.PARAMS)
        self.system = system_config(self.p) if load_system else None
        self.diag_pub = BytesPublisher(self, contract.DIAGNOSTICS)
        self.create_timer(1.0, self._publish_diagnostics)
        self.done = False
        self.exit_code = 0

    def diagnostics(self) -> list[tuple[str, int, str, str, dict]]:
        return []

    def _publish_diagnostics(self) -> None:
        statuses = [(f"{self.get_name()}: {n}", lvl, msg, hw or self.HARDWARE_ID, vals)
                    for n, lvl, msg, hw, vals in self.diagnostics()]
        if statuses:
            self.diag_pub.publish(M.diagnostic_array(time.time_ns(), statuses))
