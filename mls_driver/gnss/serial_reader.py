"""The receiver link: a pyserial port (``/dev/ttyUSB0``, a pty) or a TCP URL (``socket://host:port``).

:class:`SerialLink` reads whatever bytes are waiting (up to ``max_chunk``), waiting at most
``timeout_s``; a link that vanishes (tty unplugged, pty closed, TCP peer closed) raises
:class:`DeviceGone`, so the node layer can report it and retry :meth:`SerialLink.open`.
:class:`GnssReader` couples a link with a :class:`~mls_driver.gnss.decoder.GnssDecoder`:
``poll() -> (raw bytes, solutions)``; the raw bytes go to ``/gnss/raw`` as read.
"""
from __future__ import annotations

import serial

from mls.errors import MlsError

from mls_driver.gnss.decoder import GnssDecoder
from mls_driver.gnss.solutions import Solution


class GnssLinkError(MlsError):
    """The GNSS receiver link cannot be opened (message names the port)."""


class DeviceGone(GnssLinkError):
    """The receiver link disappeared while open (tty gone, TCP closed); reopen to retry."""


class SerialLink:
    """A pyserial link to ``port`` (a device path or any pyserial URL, e.g. ``socket://127.0.0.1:5000``)."""

    def __init__(self, port: str, baudrate: int = 115200, timeout_s: float = 0.1, max_chunk: int = 65536):
        self.port = port
        self.baudrate = int(baudrate)
        self.timeout_s = float(timeout_s)
        self.max_chunk = int(max_chunk)
        self._is_socket = port.startswith("socket://")
        self._ser = None

    @property
    def is_open(self) -> bool:
        return self._ser is not None

    def open(self) -> "SerialLink":
        """Open the port; :class:`GnssLinkError` naming it when that fails."""
        self.close()
        try:
            self._ser = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=self.timeout_s)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise GnssLinkError(f"GNSS port {self.port}: cannot open ({exc})") from None
        return self

    def read(self) -> bytes:
        """Bytes waiting (b'' after ``timeout_s`` without data); :class:`DeviceGone` if the link vanished."""
        if self._ser is None:
            raise DeviceGone(f"GNSS port {self.port}: not open")
        try:
            n = self._ser.in_waiting
            data = self._ser.read(min(max(1, n), self.max_chunk))
            if data and self._is_socket:
                # socket:// reports at most 1 byte waiting: drain the rest without blocking; a
                # peer that closed meanwhile is reported on the next read, after these bytes
                self._ser.timeout = 0
                try:
                    data += self._ser.read(self.max_chunk - len(data))
                except (serial.SerialException, OSError):
                    pass
                finally:
                    if self._ser is not None:
                        self._ser.timeout = self.timeout_s
        except (serial.SerialException, OSError) as exc:
            self.close()
            raise DeviceGone(f"GNSS port {self.port}: device gone ({exc})") from None
        return data

    def write(self, data: bytes) -> None:
        """Send bytes to the receiver (configuration commands)."""
        if self._ser is None:
            raise DeviceGone(f"GNSS port {self.port}: not open")
        try:
            self._ser.write(data)
        except (serial.SerialException, OSError) as exc:
            self.close()
            raise DeviceGone(f"GNSS port {self.port}: device gone ({exc})") from None

    def close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # noqa: BLE001 - closing a vanished device may fail; it is closed either way
                pass

    def __enter__(self) -> "SerialLink":
        return self.open() if self._ser is None else self

    def __exit__(self, *exc) -> None:
        self.close()


class GnssReader:
    """Link + decoder. ``poll()`` reads one chunk and decodes it; raises :class:`DeviceGone`."""

    def __init__(self, link: SerialLink, decoder: GnssDecoder | None = None):
        self.link = link
        self.decoder = decoder or GnssDecoder()

    def poll(self) -> tuple[bytes, list[Solution]]:
        data = self.link.read()
        return data, (self.decoder.feed(data) if data else [])
