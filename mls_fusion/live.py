"""The live node's input path without ROS: hold raw input messages until an output falls due.

Every message that reaches a node costs a wake-up, and on the shared VMs here code that runs right
after one is several times slower than the same code warm (measured: decoding one IMU message 6.7 µs
in a loop, 45 µs paced at the sensor rate). The filter applies its inputs only when a grid output
falls due (mls_fusion.filter), so the node can keep the raw bytes of everything that arrives in
between and decode and process it all in one burst when the IMU sample that completes the next
output arrives. The outputs, their values and the moment they are published stay the same; only the
decoding moves. Before the filter has started, and for a malformed IMU message, nothing is held.
"""
from __future__ import annotations

from mls.cdr import read_header
from mls_fusion.filter import FusionFilter


class InputBatcher:
    """``put(topic, raw)`` keeps a raw (CDR) message and says whether to process the held ones now;
    ``take()`` hands them over in arrival order. ``max_held`` bounds the wait when no IMU data come."""

    def __init__(self, filt: FusionFilter, imu_topic: str, max_held: int = 64) -> None:
        self.filter = filt
        self.imu_topic = imu_topic
        self.max_held = max_held
        self._held: list[tuple[str, bytes]] = []

    def __len__(self) -> int:
        return len(self._held)

    def put(self, topic: str, raw: bytes) -> bool:
        self._held.append((topic, raw))
        if len(self._held) >= self.max_held:
            return True
        if topic != self.imu_topic:
            return False
        try:
            t_ns, _ = read_header(raw)
        except ValueError:
            return True          # not little-endian CDR: let the decoder count it now
        return self.filter.output_due(t_ns)

    def take(self) -> list[tuple[str, bytes]]:
        held, self._held = self._held, []
        return held
