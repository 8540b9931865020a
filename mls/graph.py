"""The live node graph as data: which nodes exist, how each is started, in which order.

One place for `mls launch`, the ROS 2 launch file (launch/mls.launch.py) and setup.py's entry
points; test/test_graph.py keeps the three consistent. Node names equal their section in
config/nodes.yaml (ROS parameters) and their executable is ``<name>_node``.
"""
from __future__ import annotations

from dataclasses import dataclass

from mls import contract


@dataclass(frozen=True)
class NodeSpec:
    name: str            # ROS node name == section of config/nodes.yaml
    module: str          # python -m <module> runs it; <module>:main is the entry point
    role: str            # one line for people

    @property
    def executable(self) -> str:
        return f"{self.name}_node"

    @property
    def entry_point(self) -> str:
        return f"{self.executable} = {self.module}:main"


DRIVERS = (
    NodeSpec("bridge", "mls_driver.bridge.node", "trigger bridge: IMU, magnetometer, PPS and SCS edges"),
    NodeSpec("hokuyo", "mls_driver.hokuyo.node", "Hokuyo UTM-30LX-EW over SCIP 2.0/TCP: /scan"),
    NodeSpec("gnss", "mls_driver.gnss.node", "RTK receiver and GNSS compass: /gnss/*"),
)
PROCESSING = (
    NodeSpec("fusion", "mls_fusion.node", "GNSS/IMU EKF: /odometry, /fix, /imu/data, /tf at 100 Hz"),
    NodeSpec("georef", "mls_georef.node", "georeferencing: /points, /points_laser"),
)
RECORDER = NodeSpec("recorder", "mls.record", "records the raw topics (and products) into a bag")

#: Start order: drivers first, then processing, the recorder last (it discovers topics as they come).
START_ORDER = DRIVERS + PROCESSING + (RECORDER,)
#: Stop order: sources first so consumers and the recorder see the tail, the recorder last.
STOP_ORDER = tuple(n.name for n in DRIVERS + PROCESSING + (RECORDER,))
ALL_NODES = START_ORDER
BY_NAME = {n.name: n for n in ALL_NODES}

#: Topics the recorder takes by default: the raw ones (what `mls process` needs) and /diagnostics.
RECORD_TOPICS = tuple(t.name for t in contract.RAW_TOPICS) + (contract.DIAGNOSTICS.name,)
