"""SCIP 2.0 codec for the Hokuyo UTM-30LX-EW: pure functions, no sockets, no rclpy.

Framing (all ASCII, LF-terminated lines; see /work/shared/research/drivers-protocols.md §1)::

    host -> sensor : CMD[params][;tag] LF
    sensor -> host : <echo of the request line> LF
                     <status 2 chars><sum> LF
                     [<payload line><sum> LF]*      (range data: 64-char blocks + sum)
                     LF                              (empty line ends the response)

* checksum of a line: ``(sum(bytes) & 0x3F) + 0x30`` over the content before the sum char; for the
  ``KEY:value;s`` lines of VV/PP/II the sum covers the text before the ``;``.
* values: 6-bit groups, MSB first, each + 0x30; 2 chars (12 bit), 3 chars (18 bit ranges and
  intensities), 4 chars (24-bit millisecond timer, wraps every 2**24 ms = 4.66 h).
* range data may straddle two 64-char lines: block payloads are concatenated before decoding.

Units: ranges in millimetres (uint32 array), intensities raw sensor units, timer in milliseconds.
Anything malformed raises :class:`ScipError` (a named :class:`mls.errors.MlsError`); stream users
count and drop it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mls.errors import MlsError

#: Status codes that are not errors for any command (00 ok, 99 scan data follows).
OK_STATUSES = frozenset({"00", "99"})
#: Command-specific non-error statuses (BM 02 laser already on; TM 02/03/04 mode already set/not set;
#: RB 01 = "send again to confirm").
CMD_OK_STATUSES = {"BM": frozenset({"02"}), "TM": frozenset({"02", "03", "04"}), "RB": frozenset({"01"})}
#: Streaming status codes that are counted and skipped (sensor momentarily unstable).
SKIP_STATUSES = frozenset({"0M"})

DATA_LINE_CHARS = 64
TIMER_MASK = 0xFFFFFF


class ScipError(MlsError):
    """A SCIP response that is malformed, fails a checksum, or carries an error status."""

    def __init__(self, message: str, kind: str = "format", status: str | None = None):
        super().__init__(message)
        self.kind = kind          # 'format' | 'checksum' | 'echo' | 'status' | 'truncated'
        self.status = status


# --------------------------------------------------------------------------------------- checksum
def checksum(content: bytes) -> int:
    """The SCIP sum character (as an int) of a line's content."""
    return (sum(content) & 0x3F) + 0x30


def with_sum(content: bytes) -> bytes:
    """Append the sum character to a line's content."""
    return content + bytes((checksum(content),))


def kv_line(key: str, value: str) -> bytes:
    """A VV/PP/II parameter line ``KEY:value;s`` (sum over ``KEY:value``)."""
    body = f"{key}:{value}".encode("ascii")
    return body + b";" + bytes((checksum(body),))


def status_line(status: str) -> bytes:
    return with_sum(status.encode("ascii"))


# --------------------------------------------------------------------------------------- values
def encode(value: int, nchars: int) -> bytes:
    """Encode a non-negative int in ``nchars`` 6-bit characters (2, 3 or 4)."""
    v = int(value)
    if v < 0 or v >= 1 << (6 * nchars):
        raise ScipError(f"SCIP: value {value} does not fit in {nchars} characters", "format")
    return bytes(((v >> (6 * (nchars - 1 - i))) & 0x3F) + 0x30 for i in range(nchars))


def decode(chars: bytes) -> int:
    """Decode a 2/3/4-char SCIP value."""
    v = 0
    for c in chars:
        d = c - 0x30
        if d < 0 or d > 0x3F:
            raise ScipError(f"SCIP: byte 0x{c:02x} is not a SCIP value character", "format")
        v = (v << 6) | d
    return v


def encode_array(values: np.ndarray, nchars: int = 3) -> bytes:
    """Vectorised :func:`encode` of an int array (concatenated, no line breaks)."""
    v = np.asarray(values, dtype=np.int64).ravel()
    if v.size and (v.min() < 0 or v.max() >= 1 << (6 * nchars)):
        raise ScipError(f"SCIP: a value does not fit in {nchars} characters", "format")
    shifts = np.arange(nchars - 1, -1, -1, dtype=np.int64) * 6
    out = ((v[:, None] >> shifts[None, :]) & 0x3F) + 0x30
    return out.astype(np.uint8).tobytes()


def decode_array(payload: bytes, nchars: int = 3) -> np.ndarray:
    """Vectorised decode of concatenated ``nchars``-char values -> uint32 array."""
    if len(payload) % nchars:
        raise ScipError(f"SCIP: {len(payload)} data chars are not a multiple of {nchars}", "truncated")
    a = np.frombuffer(payload, dtype=np.uint8).astype(np.int64) - 0x30
    if a.size and (a.min() < 0 or a.max() > 0x3F):
        raise ScipError("SCIP: data block holds a non-SCIP character", "format")
    a = a.reshape(-1, nchars)
    v = np.zeros(a.shape[0], dtype=np.int64)
    for i in range(nchars):
        v = (v << 6) | a[:, i]
    return v.astype(np.uint32)


def data_block(payload: bytes) -> bytes:
    """Cut a data payload into 64-char lines, each + sum + LF (no final empty line)."""
    out = bytearray()
    for i in range(0, len(payload), DATA_LINE_CHARS):
        out += with_sum(payload[i:i + DATA_LINE_CHARS]) + b"\n"
    return bytes(out)


def join_data_lines(lines: list[bytes]) -> bytes:
    """Check each data line's sum and concatenate the payloads (vectorised for full lines)."""
    if not lines:
        return b""
    full = [ln for ln in lines[:-1]]
    last = lines[-1]
    if len(last) < 2 or len(last) > DATA_LINE_CHARS + 1:
        raise ScipError(f"SCIP: data line of {len(last)} chars", "truncated")
    parts: list[bytes] = []
    if full:
        if any(len(ln) != DATA_LINE_CHARS + 1 for ln in full):
            raise ScipError("SCIP: a data line inside a block is not 64 chars + sum", "truncated")
        arr = np.frombuffer(b"".join(full), dtype=np.uint8).reshape(len(full), DATA_LINE_CHARS + 1)
        sums = (arr[:, :DATA_LINE_CHARS].sum(axis=1, dtype=np.int64) & 0x3F) + 0x30
        bad = np.nonzero(sums != arr[:, DATA_LINE_CHARS])[0]
        if bad.size:
            raise ScipError(f"SCIP: checksum error on data line {int(bad[0]) + 1}", "checksum")
        parts.append(arr[:, :DATA_LINE_CHARS].tobytes())
    if checksum(last[:-1]) != last[-1]:
        raise ScipError(f"SCIP: checksum error on data line {len(lines)}", "checksum")
    parts.append(last[:-1])
    return b"".join(parts)


# --------------------------------------------------------------------------------------- responses
@dataclass
class Response:
    """One SCIP response: echo line, status (2 chars), and the payload lines (sums still on)."""

    echo: bytes
    status: str
    lines: list[bytes] = field(default_factory=list)

    @property
    def command(self) -> str:
        return self.echo[:2].decode("ascii", "replace")


def split_response(raw: bytes) -> Response:
    """Split one response (without its final empty line) into echo, checked status, lines."""
    lines = raw.replace(b"\r\n", b"\n").split(b"\n")
    while lines and lines[-1] == b"":
        lines.pop()
    if len(lines) < 2:
        raise ScipError(f"SCIP: response too short ({raw[:40]!r})", "truncated")
    echo, st = lines[0], lines[1]
    if len(st) == 3:
        if checksum(st[:2]) != st[2]:
            raise ScipError(f"SCIP: status line {st!r} fails its checksum", "checksum")
    elif len(st) != 2:   # some sensors answer a bare 2-char status to malformed commands
        raise ScipError(f"SCIP: malformed status line {st[:10]!r}", "format")
    return Response(echo, st[:2].decode("ascii", "replace"), lines[2:])


def status_ok(command: str, status: str) -> bool:
    return status in OK_STATUSES or status in CMD_OK_STATUSES.get(command[:2], ())


def parse_response(raw: bytes, sent: bytes | None = None) -> Response:
    """Parse a response; check the echo against the command ``sent`` (without LF) and the status.

    Raises ScipError(kind='echo') on a stale/foreign echo, kind='status' for an error status.
    """
    r = split_response(raw)
    if sent is not None and r.echo != sent.rstrip(b"\r\n"):
        raise ScipError(f"SCIP: echo {r.echo[:20]!r} does not match command {sent[:20]!r}", "echo")
    if not status_ok(r.command, r.status):
        raise ScipError(f"SCIP: command {r.command} answered status {r.status}", "status", r.status)
    return r


def parse_kv(r: Response) -> dict[str, str]:
    """VV/PP/II payload lines ``KEY:value;s`` -> {KEY: value}, each sum checked."""
    out: dict[str, str] = {}
    for ln in r.lines:
        semi = len(ln) - 2                  # the sum char itself may be ';' (0x3B)
        colon = ln.find(b":")
        if semi < 1 or colon < 0 or colon > semi or ln[semi] != 0x3B:
            raise ScipError(f"SCIP: malformed parameter line {ln[:30]!r}", "format")
        body = ln[:semi]
        if checksum(body) != ln[-1]:
            # urg_c also accepts a sum that includes the ';'
            if checksum(ln[:-1]) != ln[-1]:
                raise ScipError(f"SCIP: parameter line {ln[:30]!r} fails its checksum", "checksum")
        out[body[:colon].decode("ascii", "replace")] = body[colon + 1:].decode("ascii", "replace")
    return out


@dataclass
class ScanData:
    """A decoded MD/ME/GD/GE scan: sensor timer (ms, 24 bit, not unwrapped), ranges mm, intensities."""

    timer_ms: int
    ranges_mm: np.ndarray
    intensities: np.ndarray | None
    echo: bytes


def decode_scan(r: Response, with_intensity: bool, expected_steps: int | None = None) -> ScanData:
    """Decode the payload of a scan response (timestamp line + data lines)."""
    if not r.lines:
        raise ScipError("SCIP: scan response without timestamp", "truncated")
    ts = r.lines[0]
    if len(ts) != 5 or checksum(ts[:4]) != ts[4]:
        raise ScipError(f"SCIP: bad timestamp line {ts[:10]!r}", "checksum" if len(ts) == 5 else "truncated")
    timer = decode(ts[:4])
    payload = join_data_lines(r.lines[1:])
    nchars = 6 if with_intensity else 3
    if expected_steps is not None and len(payload) != expected_steps * nchars:
        raise ScipError(f"SCIP: scan holds {len(payload)} data chars, expected {expected_steps * nchars}",
                        "truncated")
    vals = decode_array(payload, 3)
    if with_intensity:
        return ScanData(timer, vals[0::2].copy(), vals[1::2].copy(), r.echo)
    return ScanData(timer, vals, None, r.echo)


def decode_stream_scan(raw: bytes, stream_cmd: bytes, with_intensity: bool, expected_steps: int) -> ScanData | None:
    """One response of an MD/ME stream -> ScanData, or None for the stream's ack (status 00).

    Checks the echo (first 13 chars = the command without the scan count), the status (99; '0M'
    raises kind='unstable'; others kind='status'), every sum and the number of values."""
    r = split_response(raw)
    if len(r.echo) < 15 or r.echo[:13] != stream_cmd[:13]:
        raise ScipError(f"SCIP: echo {r.echo[:20]!r} is not the stream's {stream_cmd[:13]!r}", "echo")
    if r.status in SKIP_STATUSES:
        raise ScipError(f"SCIP: stream status {r.status} (sensor unstable)", "unstable", r.status)
    if r.status != "99":
        if r.status == "00" and not r.lines:
            return None
        raise ScipError(f"SCIP: stream status {r.status}", "status", r.status)
    return decode_scan(r, with_intensity, expected_steps)


def md_command(start: int, end: int, cluster: int = 1, skip: int = 0, nscans: int = 0,
               intensity: bool = False, tag: str | None = None) -> bytes:
    """The MD (or ME) request line without LF: MDsssseeeeccinn[;tag]."""
    if not (0 <= start <= end <= 9999 and 1 <= cluster <= 99 and 0 <= skip <= 9 and 0 <= nscans <= 99):
        raise ScipError(f"SCIP: invalid MD parameters start={start} end={end} cluster={cluster} "
                        f"skip={skip} nscans={nscans}", "format")
    cmd = f"{'ME' if intensity else 'MD'}{start:04d}{end:04d}{cluster:02d}{skip:1d}{nscans:02d}"
    if tag:
        cmd += ";" + tag
    return cmd.encode("ascii")


def scan_steps(start: int, end: int, cluster: int) -> int:
    """Number of values in a scan of steps start..end grouped by ``cluster``."""
    return -(-(end - start + 1) // cluster)


class TimerUnwrapper:
    """Unwrap the sensor's 24-bit millisecond timer into a monotonically extended int (ms).

    ``delta = (t1 - t0) & 0xFFFFFF`` (urg_node / urg_node2); a reset (RS/RT) is seen as a huge
    forward delta, so call :meth:`reset` after sending one.
    """

    def __init__(self) -> None:
        self._last: int | None = None
        self._total = 0
        self.wraps = 0

    def reset(self) -> None:
        self._last = None
        self._total = 0

    def __call__(self, raw_ms: int) -> int:
        raw_ms &= TIMER_MASK
        if self._last is None:
            self._total = raw_ms
        else:
            d = (raw_ms - self._last) & TIMER_MASK
            if d > TIMER_MASK // 2:        # small step backwards (reordered/duplicate): keep sign
                d -= TIMER_MASK + 1
            if raw_ms < self._last and d > 0:
                self.wraps += 1
            self._total += d
        self._last = raw_ms
        return self._total


class ResponseSplitter:
    """Incremental splitter of a byte stream into SCIP responses (ends at an empty line).

    ``feed(bytes) -> list[bytes]`` of complete responses (without the final empty line). Accepts
    LF, CR or CRLF. A runaway response without an end (garbage) is dropped past ``max_bytes``.
    """

    def __init__(self, max_bytes: int = 1 << 16) -> None:
        self._buf = bytearray()
        self.max_bytes = max_bytes
        self.overflows = 0
        self._cr = False

    def feed(self, data: bytes) -> list[bytes]:
        if self._cr and data[:1] == b"\n":      # CRLF split across two reads
            data = data[1:]
        if data:
            self._cr = data[-1:] == b"\r"
        if b"\r" in data:
            data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        self._buf += data
        out: list[bytes] = []
        start = 0
        buf = self._buf
        while True:
            while start < len(buf) and buf[start] == 0x0A:   # stray empty lines between responses
                start += 1
            i = buf.find(b"\n\n", start)
            if i < 0:
                break
            out.append(bytes(buf[start:i + 1]))
            start = i + 2
        del buf[:start]
        if len(buf) > self.max_bytes:
            self.overflows += 1
            del buf[:]
        return out

    def pending(self) -> int:
        return len(self._buf)
