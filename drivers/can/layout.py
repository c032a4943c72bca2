"""Signal extraction from CAN payloads, with DBC bit numbering.

One compiled :class:`FrameLayout` per frame id decodes every selected signal
with integer shifts on the payload read as one big integer, which is several
times faster than decoding through cantools per frame. DBC messages are
compiled into the same form (see :mod:`drivers.can.dbc`), so inline TOML
layouts and DBC files share one tested path.

Bit numbering follows the DBC convention: bit ``b`` is bit ``b % 8`` of byte
``b // 8``. A little-endian (Intel) signal's start is its least significant
bit; a big-endian (Motorola) signal's start is its most significant bit.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SignalField:
    """One signal of a frame: where it sits and how raw becomes physical."""

    name: str
    start: int
    length: int
    little_endian: bool = True
    signed: bool = False
    is_float: bool = False
    scale: float = 1.0
    offset: float = 0.0
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None


def lsb_position(field: SignalField, frame_bytes: int) -> int:
    """Position of the signal's least significant bit in the payload integer.

    Little-endian payloads are read with ``int.from_bytes(data, "little")``,
    big-endian ones with ``"big"``; the position counts from that integer's LSB.
    """
    if field.little_endian:
        return field.start
    byte, bit = divmod(field.start, 8)
    msb = (frame_bytes - 1 - byte) * 8 + bit
    return msb - (field.length - 1)


class FrameLayout:
    """Decodes the selected signals of one frame id into physical values."""

    def __init__(self, length: int, fields: Sequence[SignalField]) -> None:
        if length < 1 or length > 64:
            raise ValueError(f"frame length must be 1..64 bytes, got {length}")
        self.length = length
        self.fields = tuple(fields)
        self.names = tuple(f.name for f in self.fields)
        self._little: list[tuple[int, int, int, bool, float, float]] = []
        self._big: list[tuple[int, int, int, bool, float, float]] = []
        self._order: list[tuple[bool, int]] = []
        self._floats: dict[int, tuple[str, int]] = {}
        for f in self.fields:
            pos = lsb_position(f, length)
            if pos < 0 or pos + f.length > length * 8:
                raise ValueError(f"signal {f.name!r} does not fit in {length} bytes")
            if f.is_float and f.length not in (32, 64):
                raise ValueError(f"float signal {f.name!r} must be 32 or 64 bits")
            target = self._little if f.little_endian else self._big
            if f.is_float:
                self._floats[len(self._order)] = ("<f" if f.length == 32 else "<d", f.length)
            entry = (pos, (1 << f.length) - 1, 1 << (f.length - 1), f.signed, f.scale, f.offset)
            self._order.append((f.little_endian, len(target)))
            target.append(entry)
        self._fast = None if self._floats else self._compile()

    def _compile(self) -> Callable[[int, int], list[float]]:
        """One arithmetic expression per field, built from our own integer and
        float constants only: ``(((x >> pos) & mask) ^ sign) - sign`` sign-extends
        without a branch. About 3x faster than the generic loop."""
        terms = []
        for is_little, j in self._order:
            pos, mask, sign, signed, scale, offset = (self._little if is_little else self._big)[j]
            word = "lo" if is_little else "hi"
            raw = f"(({word} >> {pos}) & {mask})"
            if signed:
                raw = f"(({raw} ^ {sign}) - {sign})"
            term = raw if scale == 1.0 else f"{raw} * {scale!r}"
            if offset:
                term = f"{term} + {offset!r}"
            terms.append(term)
        source = f"lambda lo, hi: [{', '.join(terms)}]"
        fn: Callable[[int, int], list[float]] = eval(source, {"__builtins__": {}})
        return fn

    def decode(self, data: bytes | bytearray) -> list[float]:
        """Physical values in field order; short payloads are zero-padded."""
        if len(data) < self.length:
            data = bytes(data) + bytes(self.length - len(data))
        elif len(data) > self.length:
            data = data[: self.length]
        little = int.from_bytes(data, "little") if self._little else 0
        big = int.from_bytes(data, "big") if self._big else 0
        if self._fast is not None:
            return self._fast(little, big)
        out: list[float] = []
        for i, (is_little, j) in enumerate(self._order):
            pos, mask, sign, signed, scale, offset = (self._little if is_little else self._big)[j]
            raw = ((little if is_little else big) >> pos) & mask
            if i in self._floats:
                fmt, bits = self._floats[i]
                value = struct.unpack(fmt, raw.to_bytes(bits // 8, "little"))[0]
            elif signed and raw & sign:
                value = raw - (mask + 1)
            else:
                value = raw
            out.append(value * scale + offset)
        return out
