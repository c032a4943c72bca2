"""``foxglove.FrameTransforms`` as protobuf bytes from a layout made once, for a fixed set of frames.

Building the SDK's message objects (three per joint) and letting it
serialise them cost most of a Foxglove frame's time, under the GIL the loop
needs. The frames never change, so the encoding is laid out once: per frame
only the timestamp's bytes and the 7 doubles of each transform are written,
each kind in one numpy assignment (``foxglove_lateness_ratio`` and
``foxglove_cpu_share`` in ``puppet bench interop``). Every double is written
even when it is 0 (valid protobuf, where the SDK would leave a zero out);
``tests/interop/test_fast_paths.py`` holds the bytes to the SDK's encoding.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def varint(n: int) -> bytes:
    out = bytearray()
    while True:
        low, n = n & 0x7F, n >> 7
        if n:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def _field(tag: int, payload: bytes) -> bytes:
    return bytes([tag]) + varint(len(payload)) + payload


def timestamp(stamp_ns: int) -> bytes:
    """A ``google.protobuf.Timestamp``'s fields (zeros left out, as proto3 does)."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return (b"\x08" + varint(sec) if sec else b"") + (b"\x10" + varint(nsec) if nsec else b"")


_VECTOR = b"".join(bytes([tag]) + bytes(8) for tag in (0x09, 0x11, 0x19))  # x, y, z
_QUATERNION = b"".join(bytes([tag]) + bytes(8) for tag in (0x09, 0x11, 0x19, 0x21))  # x, y, z, w


class TransformsLayout:
    """``(parent, child)`` frames → :meth:`encode` (stamp, values ``(n, 7)``: x, y, z, qx, qy, qz, qw)."""

    def __init__(self, frames: Sequence[tuple[str, str]]) -> None:
        self.frames = [(p.encode(), c.encode()) for p, c in frames]
        self._layouts: dict[int, tuple[bytearray, np.ndarray, np.ndarray]] = {}

    def _layout(self, stamp_size: int) -> tuple[bytearray, np.ndarray, np.ndarray]:
        """The bytes with a placeholder stamp, the stamps' byte indices, the doubles'."""
        buffer = bytearray()
        stamps: list[int] = []
        doubles: list[int] = []
        for parent, child in self.frames:
            body = bytearray(_field(0x0A, bytes(stamp_size)))
            stamp_at = len(body) - stamp_size
            body += _field(0x12, parent) + _field(0x1A, child)
            vector_at = len(body) + 2
            body += _field(0x22, _VECTOR)
            quaternion_at = len(body) + 2
            body += _field(0x2A, _QUATERNION)
            head = b"\x0a" + varint(len(body))
            base = len(buffer) + len(head)
            stamps += range(base + stamp_at, base + stamp_at + stamp_size)
            for at, n in ((vector_at, 3), (quaternion_at, 4)):
                for k in range(n):
                    first = base + at + 9 * k + 1  # after each double's tag byte
                    doubles += range(first, first + 8)
            buffer += head + body
        return buffer, np.array(stamps, dtype=np.intp), np.array(doubles, dtype=np.intp)

    def encode(self, stamp_ns: int, values: np.ndarray) -> bytes:
        stamp = timestamp(stamp_ns)
        layout = self._layouts.get(len(stamp))
        if layout is None:
            layout = self._layouts[len(stamp)] = self._layout(len(stamp))
        buffer, stamps, doubles = layout
        view = np.frombuffer(buffer, dtype=np.uint8)
        if len(stamp):
            view[stamps] = np.tile(np.frombuffer(stamp, dtype=np.uint8), len(self.frames))
        view[doubles] = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).ravel()
        return bytes(buffer)
