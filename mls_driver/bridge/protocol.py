"""Trigger-bridge serial protocol (the paper's FPGA): framing, encoder, streaming decoder.

# Trigger-bridge protocol (v1)

(This section is docs/bridge-protocol.md; it is written from `mls_driver/bridge/protocol.py`'s
docstring and a test keeps the two equal.)

The bridge (an FPGA with a free-running tick counter) timestamps the GNSS receiver's PPS, the
Hokuyo's SCS (sync) pulse, the ADIS16488 data-ready and the HMC5883L reads with its counter, and
streams them to the host over a serial link (UART/USB-CDC, 8N1, default 921 600 Bd) as binary frames.

## Frame

| offset | size | field | notes |
|---|---|---|---|
| 0 | 2 | sync | `0xA5 0x5A` |
| 2 | 1 | type | see below |
| 3 | 1 | seq | frame counter mod 256 (all types); a gap means frames were lost on the link |
| 4 | 2 | length | payload length in bytes, little-endian (0..1024) |
| 6 | n | payload | little-endian unless stated |
| 6+n | 2 | crc | CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xor-out) over type, seq, length and payload, little-endian. Check value of "123456789" = 0x29B1 |

Ticks: unsigned 64-bit count of the bridge oscillator, nominal `TICK_HZ` = 10 MHz (100 ns); the
real frequency is off by tens of ppm and drifts: the host's clock model
(:mod:`mls_driver.bridge.clock`) maps ticks to GPS time from the PPS frames.

## Payloads

| type | name | payload |
|---|---|---|
| 0x01 | PPS | `u64 ticks` at the PPS rising edge; `u16 gps_week`, `u32 gps_tow_s` = the receiver's time tag of that PPS (the GPS second it marks, from the receiver's time message); `i8 leap_s` (GPS−UTC from the receiver, −128 = unknown); `u8 flags` (bit0 time tag valid, bit1 receiver time fix valid); `u32 pps_count` (edges seen since power-up) — 20 bytes |
| 0x02 | SCS | `u64 ticks` at the SCS edge; `u32 rotation` (edges since power-up, mod 2^32) — 12 bytes |
| 0x03 | IMU | `u64 ticks` at the ADIS16488 data-ready (end of the sample interval); then the register words as read, each `u16`: SEQ_CNT, SYS_E_FLAG, TEMP_OUT, then for X, Y, Z gyro, X, Y, Z accel, X, Y, Z delta angle, X, Y, Z delta velocity the pair `LOW, OUT` (the 32-bit value is OUT<<16 \\| LOW, two's complement) — 8 + 2·27 = 62 bytes |
| 0x04 | MAG | `u64 ticks` at the end of the HMC5883L read; 6 data bytes exactly as read from registers 0x03..0x08 (X MSB, X LSB, Z MSB, Z LSB, Y MSB, Y LSB: big-endian int16 in the order X, Z, Y); `u8 status` (register 0x09); `u8 gain` (CRB GN code 0..7) — 16 bytes |
| 0x05 | STATUS | `u64 ticks`; `u32 tick_hz` (nominal); `u32 fifo_overflows`, `u32 imu_dropped`, `u32 mag_dropped`, `u32 pps_glitches` (PPS edges the FPGA rejected as too close), `u32 frames_sent` — 32 bytes, sent once a second |

ADIS16488 scale factors (data sheet, Linux adis16480.c): gyro 0.02 °/s per LSB of the 16-bit OUT
word (0.02/65536 per LSB of the 32-bit value); accel 0.8 mg per 16-bit LSB; delta angle
720°/2^31 per 32-bit LSB; delta velocity 200 m/s / 2^31 per 32-bit LSB; temperature 0.00565 °C
per LSB, 0 = 25 °C. HMC5883L: gain code GN → 1370, 1090, 820, 660, 440, 390, 330, 230 LSB/gauss
(1 G = 1e-4 T); −4096 = overflow.

## Decoder behaviour

The decoder scans for the sync, checks the length (≤ 1024 and the size of the type) and the CRC;
a frame failing either is counted (`bad_crc`, `bad_length`, `unknown_type`) and the decoder resumes
the search one byte after that sync; bytes skipped while searching are counted
(`skipped_bytes`), as are sequence gaps (`seq_gaps`, `frames_lost`). It never raises.
"""
from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass
from typing import Union

SYNC = b"\xA5\x5A"
TICK_HZ = 10_000_000
MAX_PAYLOAD = 1024
HEADER = struct.Struct("<BBH")          # type, seq, length

T_PPS, T_SCS, T_IMU, T_MAG, T_STATUS = 0x01, 0x02, 0x03, 0x04, 0x05

_PPS = struct.Struct("<QHIbBI")
_SCS = struct.Struct("<QI")
_IMU = struct.Struct("<Q27H")
_MAG = struct.Struct("<Q6sBB")
_STATUS = struct.Struct("<QIIIIII")
SIZES = {T_PPS: _PPS.size, T_SCS: _SCS.size, T_IMU: _IMU.size, T_MAG: _MAG.size, T_STATUS: _STATUS.size}

LEAP_UNKNOWN = -128
PPS_FLAG_TAG_VALID = 0x01
PPS_FLAG_FIX_VALID = 0x02


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (binascii.crc_hqx with init 0xFFFF)."""
    return binascii.crc_hqx(data, 0xFFFF)


# ----------------------------------------------------------------------------------- events
@dataclass(frozen=True)
class PpsEvent:
    ticks: int
    gps_week: int
    gps_tow_s: int
    leap_s: int | None
    tag_valid: bool
    fix_valid: bool
    pps_count: int

    @property
    def gps_seconds(self) -> int:
        """GPS seconds since 1980-01-06 of the PPS edge (from the time tag)."""
        return self.gps_week * 604_800 + self.gps_tow_s


@dataclass(frozen=True)
class ScsEvent:
    ticks: int
    rotation: int


@dataclass(frozen=True)
class ImuRawEvent:
    """ADIS16488 words as read. 32-bit values are signed OUT<<16|LOW (see imu.py for units)."""

    ticks: int
    seq_cnt: int
    sys_e_flag: int
    temp_out: int            # signed 16-bit
    gyro: tuple[int, int, int]
    accel: tuple[int, int, int]
    delta_angle: tuple[int, int, int]
    delta_velocity: tuple[int, int, int]


@dataclass(frozen=True)
class MagRawEvent:
    ticks: int
    x: int
    y: int
    z: int
    status: int
    gain: int


@dataclass(frozen=True)
class StatusEvent:
    ticks: int
    tick_hz: int
    fifo_overflows: int
    imu_dropped: int
    mag_dropped: int
    pps_glitches: int
    frames_sent: int


Event = Union[PpsEvent, ScsEvent, ImuRawEvent, MagRawEvent, StatusEvent]


# ----------------------------------------------------------------------------------- encoder
def _s16(v: int) -> int:
    return v - 0x10000 if v & 0x8000 else v


def _s32(low: int, out: int) -> int:
    v = (out << 16) | low
    return v - (1 << 32) if v & 0x80000000 else v


def split32(v: int) -> tuple[int, int]:
    """Signed 32-bit value -> (LOW, OUT) register words."""
    u = int(v) & 0xFFFFFFFF
    return u & 0xFFFF, u >> 16


def frame(ftype: int, payload: bytes, seq: int = 0) -> bytes:
    body = HEADER.pack(ftype, seq & 0xFF, len(payload)) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


class BridgeEncoder:
    """Build frames with a running sequence number (the emulator's and the tests' side)."""

    def __init__(self) -> None:
        self.seq = 0

    def _f(self, ftype: int, payload: bytes) -> bytes:
        out = frame(ftype, payload, self.seq)
        self.seq = (self.seq + 1) & 0xFF
        return out

    def pps(self, ticks: int, gps_week: int, gps_tow_s: int, leap_s: int | None = 18,
            tag_valid: bool = True, fix_valid: bool = True, pps_count: int = 0) -> bytes:
        flags = (PPS_FLAG_TAG_VALID if tag_valid else 0) | (PPS_FLAG_FIX_VALID if fix_valid else 0)
        return self._f(T_PPS, _PPS.pack(ticks, gps_week, gps_tow_s,
                                        LEAP_UNKNOWN if leap_s is None else leap_s, flags, pps_count & 0xFFFFFFFF))

    def scs(self, ticks: int, rotation: int) -> bytes:
        return self._f(T_SCS, _SCS.pack(ticks, rotation & 0xFFFFFFFF))

    def imu(self, ticks: int, seq_cnt: int, sys_e_flag: int, temp_out: int, gyro, accel, dang, dvel) -> bytes:
        words = [seq_cnt & 0xFFFF, sys_e_flag & 0xFFFF, temp_out & 0xFFFF]
        for trio in (gyro, accel, dang, dvel):
            for v in trio:
                words.extend(split32(v))
        return self._f(T_IMU, _IMU.pack(ticks, *words))

    def mag(self, ticks: int, x: int, y: int, z: int, status: int = 1, gain: int = 1) -> bytes:
        data = struct.pack(">hhh", x, z, y)
        return self._f(T_MAG, _MAG.pack(ticks, data, status, gain))

    def status(self, ticks: int, fifo_overflows: int = 0, imu_dropped: int = 0, mag_dropped: int = 0,
               pps_glitches: int = 0, frames_sent: int = 0, tick_hz: int = TICK_HZ) -> bytes:
        return self._f(T_STATUS, _STATUS.pack(ticks, tick_hz, fifo_overflows, imu_dropped, mag_dropped,
                                              pps_glitches, frames_sent))


# ----------------------------------------------------------------------------------- decoder
def _decode_payload(ftype: int, p: bytes) -> Event:
    if ftype == T_IMU:
        w = _IMU.unpack(p)
        t, seq, sef, temp = w[0], w[1], w[2], _s16(w[3])
        v = [_s32(w[4 + 2 * i], w[5 + 2 * i]) for i in range(12)]
        return ImuRawEvent(t, seq, sef, temp, (v[0], v[1], v[2]), (v[3], v[4], v[5]), (v[6], v[7], v[8]),
                           (v[9], v[10], v[11]))
    if ftype == T_SCS:
        return ScsEvent(*_SCS.unpack(p))
    if ftype == T_PPS:
        t, wk, tow, leap, flags, cnt = _PPS.unpack(p)
        return PpsEvent(t, wk, tow, None if leap == LEAP_UNKNOWN else leap, bool(flags & PPS_FLAG_TAG_VALID),
                        bool(flags & PPS_FLAG_FIX_VALID), cnt)
    if ftype == T_MAG:
        t, data, st, gain = _MAG.unpack(p)
        x, z, y = struct.unpack(">hhh", data)
        return MagRawEvent(t, x, y, z, st, gain)
    return StatusEvent(*_STATUS.unpack(p))


class BridgeDecoder:
    """Streaming decoder: ``feed(bytes) -> list[Event]``; never raises; ``counters`` for /diagnostics."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._last_seq: int | None = None
        self.counters = {"frames": 0, "bad_crc": 0, "bad_length": 0, "unknown_type": 0,
                         "skipped_bytes": 0, "seq_gaps": 0, "frames_lost": 0, "bytes": 0}

    def reset(self) -> None:
        """Forget partial data (after the link was reopened)."""
        self._buf.clear()
        self._last_seq = None

    def feed(self, data: bytes) -> list[Event]:
        out: list[Event] = []
        try:
            self._feed(bytes(data), out)
        except Exception:          # defensive: a decoder bug must not kill the node
            self.counters["bad_length"] += 1
            self._buf.clear()
        return out

    def _feed(self, data: bytes, out: list[Event]) -> None:
        c = self.counters
        c["bytes"] += len(data)
        buf = self._buf
        buf += data
        pos = 0
        n = len(buf)
        while True:
            i = buf.find(SYNC, pos)
            if i < 0:
                keep = n - 1 if n > pos and buf[-1] == SYNC[0] else n   # a sync may straddle feeds
                c["skipped_bytes"] += keep - pos
                pos = keep
                break
            if i > pos:
                c["skipped_bytes"] += i - pos
            pos = i
            if n - pos < 6:
                break
            ftype, seq, length = HEADER.unpack_from(buf, pos + 2)
            size = SIZES.get(ftype)
            if size is None:
                c["unknown_type"] += 1
                pos += 1
                continue
            if length != size:
                c["bad_length"] += 1
                pos += 1
                continue
            end = pos + 6 + length + 2
            if end > n:
                break
            body = bytes(buf[pos + 2:pos + 6 + length])
            crc = buf[end - 2] | (buf[end - 1] << 8)
            if binascii.crc_hqx(body, 0xFFFF) != crc:
                c["bad_crc"] += 1
                pos += 1
                continue
            out.append(_decode_payload(ftype, body[4:]))
            c["frames"] += 1
            if self._last_seq is not None and seq != (self._last_seq + 1) & 0xFF:
                c["seq_gaps"] += 1
                c["frames_lost"] += (seq - self._last_seq - 1) & 0xFF
            self._last_seq = seq
            pos = end
        del buf[:pos]
