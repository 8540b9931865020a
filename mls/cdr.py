"""Fast CDR encoding of messages of one fixed layout (the simulator's and the nodes' high-rate topics).

A template message is serialized once by rosbags with sentinel values in the slots that vary
(stamp, float64 fields); the sentinels' byte offsets are found in the CDR bytes, and N messages are
then a tiled byte array with the columns written in place. The bytes are identical to what
``mls.bags.serialize`` gives for the same values (a test checks this).
"""
from __future__ import annotations

import struct
from typing import Any

import numpy as np

from mls.bags import serialize

_SEC, _NSEC = 0x1234_5678, 0x1ABC_DEF0


_HEADER = struct.Struct("<iII")


def read_header(raw: bytes) -> tuple[int, int]:
    """(stamp ns, byte offset of the first float64 after the header) of a little-endian CDR message
    whose first field is a std_msgs/Header, without a full decode; ValueError for anything else."""
    if len(raw) < 16 or raw[1] != 1:
        raise ValueError("not little-endian CDR")
    sec, nsec, slen = _HEADER.unpack_from(raw, 4)
    return sec * 1_000_000_000 + nsec, 4 + ((12 + slen + 7) // 8) * 8


def sentinel(k: int) -> float:
    """A float64 unlikely to occur in a message by chance (distinct per slot k)."""
    return (k + 1) * 1.234567890123e-200


class CdrTemplate:
    """``CdrTemplate(build, msgtype, slots)``: build(stamp_ns, values) makes a message whose slots
    (names in ``slots``) hold the given values; encode() fills N messages at once."""

    def __init__(self, build, msgtype: str, slots: list[str]) -> None:
        self.slots = list(slots)
        vals = {name: sentinel(k) for k, name in enumerate(self.slots)}
        raw = serialize(build(_SEC * 1_000_000_000 + _NSEC, vals), msgtype)
        self.raw = np.frombuffer(raw, np.uint8).copy()
        self.stamp_off = self._find(raw, struct.pack("<iI", _SEC, _NSEC), "stamp")
        self.off = {name: self._find(raw, struct.pack("<d", vals[name]), name) for name in self.slots}
        self.msgtype = msgtype

    @staticmethod
    def _find(raw: bytes, pat: bytes, what: str) -> int:
        i = raw.find(pat)
        if i < 0 or raw.find(pat, i + 1) >= 0:
            raise AssertionError(f"CDR template: slot {what} not found exactly once")
        return i

    def encode(self, t_ns, columns: dict[str, Any]) -> list[bytes]:
        t = np.asarray(t_ns, np.int64)
        n = len(t)
        buf = np.tile(self.raw, (n, 1))
        sec, nsec = np.divmod(t, 1_000_000_000)
        so = self.stamp_off
        buf[:, so:so + 4] = sec.astype("<i4").view(np.uint8).reshape(n, 4)
        buf[:, so + 4:so + 8] = nsec.astype("<u4").view(np.uint8).reshape(n, 4)
        for name in self.slots:
            o = self.off[name]
            col = np.ascontiguousarray(np.broadcast_to(np.asarray(columns[name], "<f8"), (n,)))
            buf[:, o:o + 8] = col.view(np.uint8).reshape(n, 8)
        return [row.tobytes() for row in buf]

    def encode_values(self, t_ns: int, values: np.ndarray) -> bytes:
        """One message from the slot values in slot order (float64, shape (len(slots),)): the live
        nodes' path, a few µs. Slots that lie next to each other in the message are written as one
        block, so a pose with its covariance is two copies."""
        buf = bytearray(self._raw_bytes)
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        struct.pack_into("<iI", buf, self.stamp_off, sec, nsec)
        raw = np.ascontiguousarray(values, "<f8").tobytes()
        if len(raw) != 8 * len(self.slots):
            raise ValueError(f"CDR template {self.msgtype}: {len(raw) // 8} values for {len(self.slots)} slots")
        for off, b0, b1 in self._runs:
            buf[off:off + b1 - b0] = raw[b0:b1]
        return bytes(buf)

    @property
    def _runs(self) -> list[tuple[int, int, int]]:
        """(message byte offset, value byte start, value byte end) of each block of consecutive slots."""
        r = getattr(self, "_r", None)
        if r is None:
            r = []
            for k, name in enumerate(self.slots):
                o = self.off[name]
                if r and r[-1][0] + (r[-1][2] - r[-1][1]) == o and r[-1][2] == 8 * k:
                    r[-1] = (r[-1][0], r[-1][1], 8 * k + 8)
                else:
                    r.append((o, 8 * k, 8 * k + 8))
            self._r = r
        return r

    @property
    def _raw_bytes(self) -> bytes:
        b = getattr(self, "_rb", None)
        if b is None:
            b = self._rb = self.raw.tobytes()
        return b
