"""The per-tick batch of channel samples a station publishes.

Encoding: a fixed little-endian header, then (on a layout batch) the channel
names, then one numpy structured record per sample (``u2`` channel index,
``f8`` value, ``f8`` device time with NaN for none, ``i4`` receive time in
nanoseconds after the batch's base time). Why this and not JSON, CBOR or
protobuf: a batch of hundreds of samples encodes and decodes in one numpy
call (no per-sample Python loop at 75,000 samples a second), values stay
exact float64 (a merged take re-solves bit for bit), and 22 bytes a sample
with the names sent only when the layout changes and twice a second (a
late joiner waits at most that long) keeps a 100-channel station at 250 Hz
near half a megabyte a second. Decoding checks every length, index and
name: bad bytes raise :class:`CodecError` (the receiver counts it), never
anything else.
"""

from __future__ import annotations

import functools
import math
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from puppet.types import Sample

MAGIC = b"PB"
VERSION = 1
ENCODING = "application/x-puppet-batch;v=1"  # the Zenoh encoding the publisher sets
# magic, version, flags, sequence, base time (station clock), layout id, names, samples
_HEADER = struct.Struct("<2sBBIdIHI")
_FLAG_LAYOUT = 1
RECORD = np.dtype([("index", "<u2"), ("value", "<f8"), ("device", "<f8"), ("receive_ns", "<i4")])
MAX_CHANNELS = 65535
MAX_NAME = 255
_NS_RANGE = 2**31 - 1  # receive times within ±2.1 s of the base time


class CodecError(ValueError):
    """A batch that does not decode: says which byte and what was expected."""


@dataclass(frozen=True)
class Batch:
    """One decoded batch: samples with their channel names, times in the sender's clock."""

    seq: int
    time: float
    names: tuple[str, ...]
    samples: np.ndarray  # RECORD rows; ``index`` into ``names``
    layout_id: int

    def to_samples(self, prefix: str = "", offset: float = 0.0) -> list[Sample]:
        """Samples named ``prefix + name``, receive times moved by ``offset`` (into another clock)."""
        rows = self.samples
        names = _prefixed(self.names, prefix)[rows["index"]].tolist()
        receive = (rows["receive_ns"] * 1e-9 + (self.time + offset)).tolist()
        device_times = rows["device"]
        nan = np.isnan(device_times)
        device: list[float | None] = device_times.tolist()
        if nan.any():
            for i in np.flatnonzero(nan).tolist():
                device[i] = None
        return list(map(_SAMPLE, zip(names, rows["value"].tolist(), device, receive)))


# Samples straight from their fields in C (Sample(...) and Sample._make run Python per sample)
_SAMPLE = functools.partial(tuple.__new__, Sample)


@functools.lru_cache(maxsize=64)
def _prefixed(names: tuple[str, ...], prefix: str) -> np.ndarray:
    return np.array([prefix + n for n in names], dtype=object)


def layout_id(names: Sequence[str]) -> int:
    return zlib.crc32("\n".join(names).encode()) & 0xFFFFFFFF


class Encoder:
    """Batches a station's samples; sends the names on a change and every ``layout_every_s``."""

    def __init__(self, layout_every_s: float = 0.5) -> None:
        self.layout_every_s = layout_every_s
        self.seq = 0
        self._index: dict[str, int] = {}
        self._names: list[str] = []
        self._layout_id = layout_id(())
        self._layout_sent_at = -math.inf
        self._changed = True
        self.skipped = 0  # samples that cannot be sent (too many channels, name too long)

    def _channel(self, name: str) -> int | None:
        index = self._index.get(name)
        if index is None:
            if len(self._names) >= MAX_CHANNELS or len(name.encode()) > MAX_NAME:
                return None
            index = self._index[name] = len(self._names)
            self._names.append(name)
            self._layout_id = layout_id(self._names)
            self._changed = True
        return index

    def encode(self, samples: Sequence[Sample], time: float) -> bytes:
        """One batch of ``samples`` with base ``time`` (the sender's clock, seconds)."""
        rows = np.empty(len(samples), RECORD)
        if samples:
            channels, values, device, receive = zip(*samples)  # columns, transposed in C
            idx = list(map(self._index.get, channels))
            if None in idx:  # new channels (or ones that cannot travel: None again)
                idx = [self._channel(c) if i is None else i for i, c in zip(idx, channels)]
            known = np.array([i is not None for i in idx]) if None in idx else None
            rows["index"] = [0 if i is None else i for i in idx] if known is not None else idx
            rows["value"] = values
            rows["device"] = np.array(device, dtype=float)  # None → NaN
            dt = np.rint((np.array(receive) - time) * 1e9)
            keep = np.abs(dt) <= _NS_RANGE
            if known is not None:
                keep &= known
            rows["receive_ns"] = np.where(keep, dt, 0)
            if not keep.all():
                self.skipped += int((~keep).sum())
                rows = rows[keep]
        n = len(rows)
        with_layout = self._changed or time - self._layout_sent_at >= self.layout_every_s
        names = b""
        if with_layout:
            self._changed = False
            self._layout_sent_at = time
            names = b"".join(bytes((len(b),)) + b for b in (n.encode() for n in self._names))
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        header = _HEADER.pack(
            MAGIC, VERSION, _FLAG_LAYOUT if with_layout else 0, self.seq, time,
            self._layout_id, len(self._names) if with_layout else 0, n,
        )  # fmt: skip
        return header + names + rows.tobytes()


class Decoder:
    """Decodes batches of one sender; remembers its last few layouts."""

    def __init__(self, keep_layouts: int = 8) -> None:
        self.keep_layouts = keep_layouts
        self._layouts: dict[int, tuple[str, ...]] = {}
        self.last_seq: int | None = None
        self.lost = 0  # batches missing from the sequence (dropped on the way)

    def decode(self, data: bytes | bytearray | memoryview) -> Batch:
        buf = bytes(data)
        if len(buf) < _HEADER.size:
            raise CodecError(
                f"batch of {len(buf)} bytes: shorter than its {_HEADER.size}-byte header"
            )
        magic, version, flags, seq, time, lid, n_names, n = _HEADER.unpack_from(buf)
        if magic != MAGIC:
            raise CodecError(f"byte 0: expected magic {MAGIC!r}, found {magic!r}")
        if version != VERSION:
            raise CodecError(f"byte 2: expected batch version {VERSION}, found {version}")
        if not math.isfinite(time):
            raise CodecError(f"byte 8: expected a finite base time, found {time}")
        pos = _HEADER.size
        if flags & _FLAG_LAYOUT:
            names = []
            for _ in range(n_names):
                if pos >= len(buf):
                    raise CodecError(f"byte {pos}: batch ends inside its channel names")
                size = buf[pos]
                raw = buf[pos + 1 : pos + 1 + size]
                if len(raw) != size:
                    raise CodecError(f"byte {pos}: channel name of {size} bytes runs past the end")
                try:
                    names.append(raw.decode())
                except UnicodeDecodeError:
                    raise CodecError(f"byte {pos + 1}: channel name is not UTF-8") from None
                pos += 1 + size
            sent = tuple(names)
            if layout_id(sent) != lid:
                raise CodecError(f"byte 16: layout id {lid:#x} does not match the names sent")
            self._layouts[lid] = sent
            while len(self._layouts) > self.keep_layouts:
                del self._layouts[next(iter(self._layouts))]
        elif n_names:
            raise CodecError(f"byte 20: {n_names} names without the layout flag")
        known = self._layouts.get(lid)
        if known is None:
            raise CodecError(f"byte 16: layout {lid:#x} not seen yet (it comes twice a second)")
        if len(buf) - pos != n * RECORD.itemsize:
            raise CodecError(
                f"byte {pos}: expected {n} samples of {RECORD.itemsize} bytes, "
                f"found {len(buf) - pos} bytes"
            )
        rows = np.frombuffer(buf, RECORD, n, pos)
        if n and int(rows["index"].max()) >= len(known):
            raise CodecError(f"byte {pos}: a sample names channel index ≥ {len(known)}")
        if self.last_seq is not None:
            gap = (seq - self.last_seq - 1) & 0xFFFFFFFF
            if gap < 1 << 16:  # a larger jump is a restarted sender, not a loss
                self.lost += gap
        self.last_seq = seq
        return Batch(seq, time, known, rows, lid)
