"""Protocol 2.0's CRC-16 written for mypyc's native integers (compiled by the install).

Compiled, a byte is a few machine instructions: the CRC of a 10-servo Fast
Sync Read reply costs ≈ 1 µs. Inside the driver's read cycle that matters more
than a tight loop shows: the thread sleeps through every reply, its caches go
cold, and the interpreted check (``protocol``'s two-bytes-a-step table, 5 µs
warm) measured 30–37 µs there (docs/dynamixel.md). Interpreted, this form is
slower than that table, so ``protocol`` and ``link`` call it only when this
module was compiled (:data:`drivers.dynamixel.protocol.NATIVE_CRC`).
"""

from __future__ import annotations

from mypy_extensions import i64

POLY = 0x8005  # CRC-16/BUYPASS (also called UMTS): init 0, not reflected, no final xor


def _table() -> bytes:
    """The byte-at-a-time table as 512 bytes (high, low): indexing bytes is native."""
    out = bytearray()
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ POLY) if crc & 0x8000 else (crc << 1)
        crc &= 0xFFFF
        out += bytes((crc >> 8, crc & 0xFF))
    return bytes(out)


_T: bytes = _table()


def crc16_span(data: bytes, start: i64, end: i64, crc: i64) -> i64:
    """The CRC of ``data[start:end]``, continuing from ``crc`` (no slice is made)."""
    t = _T
    i = start
    while i < end:
        k = (((crc >> 8) ^ i64(data[i])) & 0xFF) << 1
        crc = ((crc << 8) & 0xFFFF) ^ ((i64(t[k]) << 8) | i64(t[k + 1]))
        i += 1
    return crc


def crc16(data: bytes, crc: i64 = 0) -> i64:
    return crc16_span(data, 0, len(data), crc)


def fast_sync_clean(buf: bytes, head_crc: i64, ids: bytes, lengths: bytes) -> bool:
    """Every segment of a Fast Sync/Bulk Read reply in order: error byte 0, the ID
    asked for, and its CRC (each one covers the whole stream before it) right.

    ``buf`` is the whole reply, its size and 8-byte header already checked;
    ``head_crc`` is the header's CRC, ``ids`` and ``lengths`` one byte per servo.
    """
    crc = head_crc
    pos: i64 = 8
    n: i64 = len(ids)
    k: i64 = 0
    while k < n:
        if buf[pos] != 0 or buf[pos + 1] != ids[k]:
            return False
        at = pos + 2 + i64(lengths[k])
        crc = crc16_span(buf, pos, at, crc)
        if crc != (i64(buf[at]) | (i64(buf[at + 1]) << 8)):
            return False
        crc = crc16_span(buf, at, at + 2, crc)
        pos = at + 2
        k += 1
    return True
