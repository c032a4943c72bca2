"""The channel table: the latest value of every channel, written by reader threads.

Reader threads write single array elements (atomic under the GIL); the loop
copies a consistent-enough frame at the start of each tick. Nothing here
allocates per sample, so a 1 kHz CAN IMU costs a dict lookup and two stores.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable

import numpy as np

from puppet.types import ChannelSpec, Sample

CAPACITY = 4096


class ChannelTable:
    def __init__(self, capacity: int = CAPACITY) -> None:
        self.capacity = capacity
        self.values = np.zeros(capacity)
        self.stamps = np.full(capacity, -math.inf)  # receive time of the latest sample
        self.counts = np.zeros(capacity, dtype=np.int64)
        self.stale_after = np.full(capacity, 0.5)
        self.specs: dict[str, ChannelSpec] = {}
        self._index: dict[str, int] = {}
        self._names: list[str] = []
        self._lock = threading.Lock()
        # Held while a batch of samples is applied (and handed to raw taps) and
        # while the loop copies its frame, so ``seq`` orders samples against ticks.
        self.lock = threading.Lock()
        self.seq = 0  # samples applied so far

    def __len__(self) -> int:
        return len(self._names)

    def index(self, channel: str) -> int:
        """Slot of a channel, allocated on first use (by a binding or a sample)."""
        i = self._index.get(channel)
        if i is not None:
            return i
        with self._lock:
            i = self._index.get(channel)
            if i is None:
                i = len(self._names)
                if i >= self.capacity:
                    raise OverflowError(f"more than {self.capacity} channels")
                self._names.append(channel)
                self._index[channel] = i
            return i

    def declare(self, spec: ChannelSpec) -> None:
        """Record a channel's spec; ``stale_after_s=None`` (event channels) never goes stale."""
        i = self.index(spec.id)
        self.specs[spec.id] = spec
        self.stale_after[i] = math.inf if spec.stale_after_s is None else spec.stale_after_s

    def names(self) -> list[str]:
        return list(self._names)

    def update(self, sample: Sample) -> None:
        i = self._index.get(sample.channel)
        if i is None:
            i = self.index(sample.channel)
        self.values[i] = sample.value
        self.stamps[i] = sample.receive_time
        self.counts[i] += 1

    def update_many(self, samples: Iterable[Sample]) -> None:
        n = 0
        for s in samples:
            self.update(s)
            n += 1
        self.seq += n

    def fresh(self, now: float, n: int, out: np.ndarray) -> None:
        """``out[:n]`` = which channels have a sample younger than their stale time."""
        np.less_equal(now - self.stamps[:n], self.stale_after[:n], out=out[:n])
