"""The three GNSS frame checksums: NMEA XOR, NovAtel CRC-32, UBX Fletcher-8.

- NMEA 0183: XOR of every byte strictly between ``$`` and ``*``, two hex digits.
- NovAtel OEM6/7: CRC-32, reflected polynomial 0xEDB88320, init 0, no final XOR, over the bytes
  strictly between ``#`` and ``*`` (ASCII) or over header + payload (binary). zlib's CRC-32 uses
  init and final XOR 0xFFFFFFFF, so ``zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF`` is NovAtel's.
- UBX: 8-bit Fletcher over class, id, length and payload: ``a = (a + x) & 255; b = (b + a) & 255``.
"""
from __future__ import annotations

import zlib
from functools import reduce
from operator import xor


def nmea_xor(body: bytes) -> int:
    """XOR of the bytes between ``$`` and ``*``."""
    return reduce(xor, body, 0)


def novatel_crc32(data: bytes) -> int:
    """NovAtel's CRC-32 (reflected 0xEDB88320, init 0, no final XOR)."""
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


def ubx_fletcher(data: bytes) -> tuple[int, int]:
    """UBX 8-bit Fletcher checksum (CK_A, CK_B) over class..payload.

    CK_A is the byte sum; CK_B = sum over i of (n - i) * x_i, both mod 256, which is the running
    form of the Fletcher recurrence evaluated without a Python loop per byte.
    """
    n = len(data)
    ck_a = sum(data) & 0xFF
    # sum_i (n - i) * x_i  ==  n * sum(x) - sum(i * x_i)
    ck_b = (n * sum(data) - sum(i * x for i, x in enumerate(data))) & 0xFF
    return ck_a, ck_b
