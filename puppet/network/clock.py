"""One clock for a show: a station's offset and round trip, from ping/pong.

The stage sends a ping at ``t0`` (its clock), the station answers with its
clock ``ts``, the answer arrives at ``t1``: ``rtt = t1 - t0`` and, if the two
legs took as long, ``offset = (t0 + t1) / 2 - ts`` (stage = station +
offset). A queued or delayed leg inflates the round trip and skews the
offset by up to half of it, so the estimate uses the minimum-RTT ping of a
sliding window (the least delayed, hence the least skewed), and a line
fitted through those picks over ``drift_window_s`` tracks the two crystals'
drift between pings.
"""

from __future__ import annotations

import math
import struct
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

PING = struct.Struct("<d")  # the stage's t0
PONG = struct.Struct("<dd")  # t0 echoed, the station's time
MAX_DRIFT = 500e-6  # a slope beyond ±500 ppm is noise, not a crystal


@dataclass(frozen=True)
class ClockSample:
    t0: float
    ts: float
    t1: float

    @property
    def rtt(self) -> float:
        return self.t1 - self.t0

    @property
    def offset(self) -> float:
        return (self.t0 + self.t1) / 2 - self.ts

    @property
    def mid(self) -> float:
        return (self.t0 + self.t1) / 2


class ClockEstimator:
    """Offset (stage − station, seconds), its drift and the round trip of one station."""

    def __init__(
        self, window: int = 16, drift_window_s: float = 60.0, min_drift_span_s: float = 5.0
    ) -> None:
        self.window: deque[ClockSample] = deque(maxlen=window)
        self.picks: deque[ClockSample] = deque()
        self.drift_window_s = drift_window_s
        self.min_drift_span_s = min_drift_span_s
        self.drift = 0.0  # seconds of offset per second
        self.pings = 0
        self._lock = threading.Lock()  # the pinger adds while the reader re-times

    def add(self, t0: float, ts: float, t1: float) -> None:
        """One answered ping (``t1 < t0`` or non-finite values are ignored)."""
        if not (math.isfinite(t0) and math.isfinite(ts) and math.isfinite(t1)) or t1 < t0:
            return
        with self._lock:
            self.pings += 1
            self.window.append(ClockSample(t0, ts, t1))
            best = min(self.window, key=lambda s: s.rtt)
            if not self.picks or self.picks[-1] is not best:
                self.picks.append(best)
            while self.picks and self.picks[0].mid < t1 - self.drift_window_s:
                self.picks.popleft()
            self.drift = self._fit_drift()

    def _fit_drift(self) -> float:
        if len(self.picks) < 3 or self.picks[-1].mid - self.picks[0].mid < self.min_drift_span_s:
            return 0.0
        t = np.array([p.mid for p in self.picks])
        o = np.array([p.offset for p in self.picks])
        slope = float(np.polyfit(t - t[-1], o, 1)[0])
        return max(-MAX_DRIFT, min(MAX_DRIFT, slope))

    @property
    def ready(self) -> bool:
        return bool(self.window)

    def best(self) -> ClockSample | None:
        with self._lock:
            return min(self.window, key=lambda s: s.rtt) if self.window else None

    def offset_at(self, t: float) -> float | None:
        """The offset at stage time ``t`` (None before the first answer)."""
        best = self.best()
        if best is None:
            return None
        return best.offset + self.drift * (t - best.mid)

    def rtt(self) -> float | None:
        """The window's minimum round trip (seconds)."""
        best = self.best()
        return None if best is None else best.rtt

    def last_rtt(self) -> float | None:
        with self._lock:
            return self.window[-1].rtt if self.window else None
