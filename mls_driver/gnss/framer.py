"""Streaming framer for a mixed GNSS byte stream: NMEA, NovAtel ASCII and binary, u-blox UBX.

Feed arbitrary chunks (a serial read, a TCP segment, a whole file); complete, checksum-verified
frames come out in stream order. Whatever is not a valid frame is counted and dropped, and the
framer resynchronises on the next sync pattern. It never raises on any input.

Frame kinds and their sync patterns:

- ``nmea``: ``$`` printable ASCII ``*HH`` CR LF (XOR checksum; a missing CR is tolerated)
- ``novatel_ascii``: ``#`` printable ASCII ``*HHHHHHHH`` CR LF (CRC-32)
- ``novatel_binary``: ``AA 44 12``, 28-byte header (length at offset 3, payload length at 8),
  payload, CRC-32 (LE)
- ``ubx``: ``B5 62``, class, id, payload length (LE), payload, Fletcher CK_A CK_B

Counting rules (:class:`FramerCounters`):

- ``checksum_errors``: a complete frame whose checksum does not match.
- ``truncated``: a frame cut short: another frame's sync appears before it ends (ASCII), a binary
  frame that fails its check while a binary sync or a CR LF + ``$``/``#`` lies inside its claimed
  span, or a partial frame still pending at :meth:`GnssFramer.flush`.
- ``malformed``: an ASCII frame broken by a non-printable byte or a bad checksum field, a frame longer
  than its kind allows, or a binary header with an impossible length.
- ``garbage_bytes``: bytes outside any frame (including the bytes of dropped frames).
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field, fields
from typing import NamedTuple

from mls_driver.gnss.checksums import novatel_crc32, ubx_fletcher

NMEA = "nmea"
NOVATEL_ASCII = "novatel_ascii"
NOVATEL_BINARY = "novatel_binary"
UBX = "ubx"

#: The longest ASCII frame accepted (NMEA allows 82; proprietary sentences and NovAtel logs are longer).
MAX_ASCII_FRAME = 2048
#: The longest binary payload accepted [bytes] (UBX, NovAtel).
MAX_BINARY_PAYLOAD = 8192

_SYNC = re.compile(rb"[$#]|\xaa\x44\x12|\xb5\x62")
# A printable body without another frame's start; ';' '"' ',' '.' etc. are all allowed.
_NMEA = re.compile(rb"\$([\x20-\x22\x25-\x29\x2b-\x7e]*)\*([0-9A-Fa-f]{2})\r?\n")
_NOVA = re.compile(rb"#([\x20-\x22\x25-\x29\x2b-\x7e]*)\*([0-9A-Fa-f]{8})\r?\n")
# What an incomplete (still growing) ASCII frame may look like at the end of the buffer.
_NMEA_PART = re.compile(rb"\$[\x20-\x22\x25-\x29\x2b-\x7e]*(?:\*[0-9A-Fa-f]{0,2}\r?)?")
_NOVA_PART = re.compile(rb"#[\x20-\x22\x25-\x29\x2b-\x7e]*(?:\*[0-9A-Fa-f]{0,8}\r?)?")
_INNER_SYNC = re.compile(rb"\xaa\x44\x12|\xb5\x62|\n[$#]")
_U2 = struct.Struct("<H")
_U4 = struct.Struct("<I")


def _sync_prefix_len(buf: bytearray, pos: int, n: int) -> int:
    """Length of a binary sync prefix at the very end of buf[pos:n] (0, 1 or 2)."""
    if n - pos >= 2 and buf[n - 2] == 0xAA and buf[n - 1] == 0x44:
        return 2
    if n - pos >= 1 and buf[n - 1] in (0xAA, 0xB5):
        return 1
    return 0


class Frame(NamedTuple):
    """One verified frame: its kind and its complete bytes (sync to checksum, line end included)."""

    kind: str
    data: bytes


@dataclass
class FramerCounters:
    """What the framer saw, for ``/diagnostics``. ``bytes_in`` counts every byte fed."""

    bytes_in: int = 0
    frames: int = 0
    nmea: int = 0
    novatel_ascii: int = 0
    novatel_binary: int = 0
    ubx: int = 0
    checksum_errors: int = 0
    truncated: int = 0
    malformed: int = 0
    garbage_bytes: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def dropped(self) -> int:
        """Frames counted and dropped (checksum errors + truncated + malformed)."""
        return self.checksum_errors + self.truncated + self.malformed


@dataclass
class GnssFramer:
    """Stateful framer: ``feed(chunk) -> list[Frame]``; ``flush()`` at end of stream."""

    counters: FramerCounters = field(default_factory=FramerCounters)
    _buf: bytearray = field(default_factory=bytearray, repr=False)

    def feed(self, chunk: bytes) -> list[Frame]:
        """Append a chunk and return every frame completed by it (never raises)."""
        try:
            self.counters.bytes_in += len(chunk)
            self._buf += chunk
        except TypeError:
            return []
        return self._scan(final=False)

    def flush(self) -> list[Frame]:
        """End of stream: frames still pending are counted as truncated; the buffer empties."""
        out = self._scan(final=True)
        if self._buf:
            self.counters.garbage_bytes += len(self._buf)
            self._buf.clear()
        return out

    @property
    def pending(self) -> int:
        """Bytes buffered while waiting for a frame to complete."""
        return len(self._buf)

    # -- internals -------------------------------------------------------------------------
    def _scan(self, final: bool) -> list[Frame]:
        buf = self._buf
        c = self.counters
        out: list[Frame] = []
        pos = 0
        n = len(buf)
        while pos < n:
            m = _SYNC.search(buf, pos)
            if m is None:
                # keep a sync prefix split by the chunk boundary (B5 | AA | AA 44) unless final
                keep = 0 if final else _sync_prefix_len(buf, pos, n)
                c.garbage_bytes += n - pos - keep
                pos = n - keep
                break
            start = m.start()
            if start > pos:
                c.garbage_bytes += start - pos
            pos = start
            lead = buf[start]
            if lead == 0x24 or lead == 0x23:  # '$' or '#'
                nxt = self._ascii(buf, start, n, lead == 0x24, final, out)
            elif lead == 0xAA:
                nxt = self._novatel_binary(buf, start, n, final, out)
            else:
                nxt = self._ubx(buf, start, n, final, out)
            if nxt is None:  # incomplete: wait for more bytes
                break
            pos = nxt
        if pos:
            del buf[:pos]
        return out

    def _drop(self, start: int, counter: str) -> int:
        setattr(self.counters, counter, getattr(self.counters, counter) + 1)
        self.counters.garbage_bytes += 1
        return start + 1

    def _ascii(self, buf: bytearray, start: int, n: int, nmea: bool, final: bool, out: list) -> int | None:
        full, part = (_NMEA, _NMEA_PART) if nmea else (_NOVA, _NOVA_PART)
        m = full.match(buf, start)
        if m is not None:
            body = m.group(1)
            want = int(m.group(2), 16)
            if nmea:
                x = 0
                for b in body:
                    x ^= b
                ok = x == want
            else:
                ok = novatel_crc32(body) == want
            if not ok:
                self.counters.checksum_errors += 1
                self.counters.garbage_bytes += m.end() - start
                return m.end()
            end = m.end()
            if end - start > MAX_ASCII_FRAME:
                self.counters.malformed += 1
                self.counters.garbage_bytes += end - start
                return end
            self._emit(out, NMEA if nmea else NOVATEL_ASCII, bytes(buf[start:end]))
            return end
        p = part.match(buf, start)
        pend = p.end()
        if pend == n:  # everything so far fits: the frame is still arriving
            if pend - start > MAX_ASCII_FRAME:
                return self._drop(start, "malformed")
            if not final:
                return None
            return self._drop(start, "truncated")
        # broken at pend: another frame begins there (truncated) or an illegal byte (malformed)
        nb = buf[pend]
        if nb in (0x24, 0x23, 0xAA, 0xB5):
            return self._drop(start, "truncated")
        return self._drop(start, "malformed")

    def _novatel_binary(self, buf: bytearray, start: int, n: int, final: bool, out: list) -> int | None:
        if n - start < 10:
            return self._drop(start, "truncated") if final else None
        hlen = buf[start + 3]
        plen = _U2.unpack_from(buf, start + 8)[0]
        if hlen < 28 or hlen > 64 or plen > MAX_BINARY_PAYLOAD:
            return self._drop(start, "malformed")
        total = hlen + plen + 4
        if n - start < total:
            return self._drop(start, "truncated") if final else None
        body_end = start + hlen + plen
        if novatel_crc32(bytes(buf[start:body_end])) != _U4.unpack_from(buf, body_end)[0]:
            return self._bad_binary(buf, start, start + total)
        end = start + total
        self._emit(out, NOVATEL_BINARY, bytes(buf[start:end]))
        return end

    def _ubx(self, buf: bytearray, start: int, n: int, final: bool, out: list) -> int | None:
        if n - start < 6:
            return self._drop(start, "truncated") if final else None
        plen = _U2.unpack_from(buf, start + 4)[0]
        if plen > MAX_BINARY_PAYLOAD:
            return self._drop(start, "malformed")
        total = plen + 8
        if n - start < total:
            return self._drop(start, "truncated") if final else None
        body = bytes(buf[start + 2:start + 6 + plen])
        ck_a, ck_b = ubx_fletcher(body)
        if ck_a != buf[start + 6 + plen] or ck_b != buf[start + 7 + plen]:
            return self._bad_binary(buf, start, start + total)
        end = start + total
        self._emit(out, UBX, bytes(buf[start:end]))
        return end

    def _bad_binary(self, buf: bytearray, start: int, end: int) -> int:
        inner = _INNER_SYNC.search(buf, start + 2, end)
        return self._drop(start, "truncated" if inner is not None else "checksum_errors")

    def _emit(self, out: list, kind: str, data: bytes) -> None:
        c = self.counters
        c.frames += 1
        setattr(c, kind, getattr(c, kind) + 1)
        out.append(Frame(kind, data))
