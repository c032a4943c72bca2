"""OSC encoding shared by the streams (plain OSC, VMC): fixed-shape messages whose
floats are packed per frame, bundles within a datagram limit, quaternions as OSC sends them.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

# 4·q_a·q_b (a, b over x, y, z, w) as linear functions of a matrix's 9 entries plus a
# constant: one matmul gives every candidate row of Shepperd's method at once.
_OUTER = np.zeros((9, 16))
_OUTER_ONE = np.zeros(16)


def _outer_terms() -> None:
    terms = {  # (a, b): [(sign, row, col)…] and whether the constant 1 is added
        (0, 0): ([(1, 0, 0), (-1, 1, 1), (-1, 2, 2)], 1),
        (1, 1): ([(-1, 0, 0), (1, 1, 1), (-1, 2, 2)], 1),
        (2, 2): ([(-1, 0, 0), (-1, 1, 1), (1, 2, 2)], 1),
        (3, 3): ([(1, 0, 0), (1, 1, 1), (1, 2, 2)], 1),
        (0, 1): ([(1, 0, 1), (1, 1, 0)], 0),
        (0, 2): ([(1, 0, 2), (1, 2, 0)], 0),
        (1, 2): ([(1, 1, 2), (1, 2, 1)], 0),
        (3, 0): ([(1, 2, 1), (-1, 1, 2)], 0),
        (3, 1): ([(1, 0, 2), (-1, 2, 0)], 0),
        (3, 2): ([(1, 1, 0), (-1, 0, 1)], 0),
    }
    for (a, b), (entries, one) in terms.items():
        for cell in {4 * a + b, 4 * b + a}:
            for sign, i, j in entries:
                _OUTER[3 * i + j, cell] += sign
            _OUTER_ONE[cell] = one


_outer_terms()
_DIAGONAL = np.array([0, 5, 10, 15])


def quats_from_matrices(r: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(n, 3, 3)`` → unit quaternions ``(n, 4)`` as OSC sends them:
    (x, y, z, w), w ≥ 0.

    Shepperd's method as :func:`puppet.anim.quat.from_matrix` takes it (the
    row of the largest of 4w², 4x², 4y², 4z²), in a dozen numpy calls instead
    of fifty: for ``vmc_tick_to_datagram_us_p99``, a 55-bone frame's largest
    cost. ``tests/interop/test_fast_paths.py`` holds it to ``from_matrix``.
    """
    flat = np.asarray(r, dtype=float).reshape(-1, 9)
    outer = flat @ _OUTER
    outer += _OUTER_ONE
    n = len(flat)
    rows = np.arange(n)
    k = np.argmax(outer[:, _DIAGONAL], axis=1)
    q = outer.reshape(n, 4, 4)[rows, k]  # 4·q_k·q
    q *= (0.5 / np.sqrt(np.maximum(outer[rows, 5 * k], 1e-300)))[:, None]
    q *= np.where(q[:, 3:] < 0.0, -1.0, 1.0)
    q /= np.sqrt(np.einsum("ij,ij->i", q, q))[:, None]
    return q


def quat_from_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    """A rotation matrix → unit quaternion (x, y, z, w), w ≥ 0."""
    x, y, z, w = quats_from_matrices(np.asarray(r, dtype=float)[None, :3, :3])[0].tolist()
    return (x, y, z, w)


class Template:
    """One message whose leading arguments are fixed and whose last ``n`` are floats.

    python-osc encodes the fixed part once; per frame only the floats are
    packed (float32 big-endian, 4 bytes each, so they are the datagram's tail).
    Building every message with python-osc costs tens of µs each, close to a
    millisecond for a 22-bone VMC frame, held under the GIL the loop needs.
    """

    def __init__(self, address: str, fixed: list[Any], n: int) -> None:
        from pythonosc.osc_message_builder import OscMessageBuilder

        builder = OscMessageBuilder(address=address)
        for value in fixed:
            builder.add_arg(value)
        for _ in range(n):
            builder.add_arg(0.0, OscMessageBuilder.ARG_TYPE_FLOAT)
        dgram = builder.build().dgram
        self.address, self.fixed, self.n = address, fixed, n
        self.prefix = dgram[: len(dgram) - 4 * n]
        self.pack = struct.Struct(f">{n}f").pack

    def encode(self, values: Sequence[float]) -> bytes:
        return self.prefix + self.pack(*values)


_BUNDLE_HEAD = b"#bundle\x00" + struct.pack(">Q", 1)  # time tag 1: immediately


def bundles(messages: Sequence[bytes], max_bytes: int) -> list[bytes]:
    """OSC bundles of the messages in order, each at most ``max_bytes`` (unless one message is)."""
    out: list[bytes] = []
    parts: list[bytes] = []
    size = len(_BUNDLE_HEAD)
    for m in messages:
        item = struct.pack(">i", len(m)) + m
        if parts and size + len(item) > max_bytes:
            out.append(_BUNDLE_HEAD + b"".join(parts))
            parts, size = [], len(_BUNDLE_HEAD)
        parts.append(item)
        size += len(item)
    if parts:
        out.append(_BUNDLE_HEAD + b"".join(parts))
    return out


class FrameLayout:
    """A frame of fixed-shape messages laid out once as its bundles; per frame only the
    floats are written, all in one numpy assignment, into the datagrams' bytes.

    The messages are ``(prefix, n)``: the fixed bytes and the number of float32
    arguments that end them; they are split into bundles exactly as
    :func:`bundles` splits them (OSC sizes are multiples of 4, so every float
    sits on a 4-byte boundary of the buffer). For ``vmc_tick_to_datagram_us_p99``:
    packing a 55-bone frame message by message (``Template.encode`` and
    :func:`bundles`) costs several times this. ``tests/interop/test_fast_paths.py``
    holds the two to the same bytes.
    """

    def __init__(self, messages: Sequence[tuple[bytes, int]], max_bytes: int) -> None:
        self.offsets: list[int] = []  # each message's first byte in the buffer
        self.bounds: list[tuple[int, int]] = []  # each datagram's [start, end)
        start = end = 0
        for prefix, n in messages:
            size = len(prefix) + 4 * n
            if end > start and end - start + 4 + size > max_bytes:
                self.bounds.append((start, end))
                start = end
            if end == start:
                end += len(_BUNDLE_HEAD)
            self.offsets.append(end + 4)
            end += 4 + size
        if end > start:
            self.bounds.append((start, end))
        self.buffer = bytearray(end)
        slots: list[int] = []
        for (prefix, n), at in zip(messages, self.offsets):
            self.buffer[at - 4 : at + len(prefix)] = struct.pack(">i", len(prefix) + 4 * n) + prefix
            first = (at + len(prefix)) // 4
            slots += range(first, first + n)
        for a, _ in self.bounds:
            self.buffer[a : a + len(_BUNDLE_HEAD)] = _BUNDLE_HEAD
        self.slots = np.array(slots, dtype=np.intp)
        self.floats = len(slots)
        self._f32 = np.frombuffer(self.buffer, dtype=">f4")

    def put(self, message: int, prefix: bytes) -> None:
        """Replace message ``message``'s fixed bytes with others of the same length."""
        at = self.offsets[message]
        self.buffer[at : at + len(prefix)] = prefix

    def datagrams(self, values: np.ndarray) -> list[bytes]:
        """The bundles with ``values`` (every message's floats, in order) written in."""
        self._f32[self.slots] = values
        view = memoryview(self.buffer)
        return [bytes(view[a:b]) for a, b in self.bounds]
