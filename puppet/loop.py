"""The fixed-rate loop: sleep, then spin for the last stretch, then tick.

``time.sleep`` (clock_nanosleep since 3.11) wakes tens to hundreds of µs late
(timer slack, the scheduler's wake-up latency); sleeping until ``spin_s`` before
the deadline and busy-waiting the rest brings p99 lateness to tens of µs
(``loop_lateness_us_p99_1khz`` in ``puppet bench core``). Missed deadlines are counted as
overruns and the schedule skips ahead instead of bursting to catch up.

With ``realtime_priority`` the loop's thread asks for ``SCHED_FIFO`` (Linux):
it then wakes ahead of every ordinary thread and process on the machine, the
way audio and motion-control loops run. Without the privilege (root,
CAP_SYS_NICE or an ``rtprio`` limit) it stays an ordinary thread.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from puppet.threads import LOOP, announce_loop, name_this_thread

log = logging.getLogger(__name__)


class RingStats:
    """The last ``size`` values of a per-tick measure, for percentiles."""

    def __init__(self, size: int = 16384) -> None:
        self.buf = np.zeros(size)
        self.n = 0

    def add(self, value: float) -> None:
        self.buf[self.n % len(self.buf)] = value
        self.n += 1

    def values(self) -> np.ndarray:
        return self.buf[: min(self.n, len(self.buf))]

    def percentile(self, p: float) -> float:
        v = self.values()
        return float(np.percentile(v, p)) if len(v) else 0.0

    def max(self) -> float:
        v = self.values()
        return float(v.max()) if len(v) else 0.0


@dataclass
class LoopStats:
    """Achieved rate, lateness percentiles, overruns and time per stage (µs)."""

    rate_hz: float
    ticks: int = 0
    overruns: int = 0
    started: float = 0.0
    lateness: RingStats = field(default_factory=RingStats)
    work: RingStats = field(default_factory=RingStats)
    stages: dict[str, RingStats] = field(default_factory=dict)
    last_tick: float = 0.0

    def stage(self, name: str, seconds: float) -> None:
        ring = self.stages.get(name)
        if ring is None:
            ring = self.stages[name] = RingStats()
        ring.add(seconds)

    def achieved_hz(self) -> float:
        span = self.last_tick - self.started
        return (self.ticks - 1) / span if self.ticks > 1 and span > 0 else 0.0

    def summary(self) -> dict[str, float]:
        out = {
            "rate_hz": self.rate_hz,
            "achieved_hz": round(self.achieved_hz(), 2),
            "ticks": self.ticks,
            "overruns": self.overruns,
            "lateness_us_p50": round(self.lateness.percentile(50) * 1e6, 1),
            "lateness_us_p99": round(self.lateness.percentile(99) * 1e6, 1),
            "lateness_us_max": round(self.lateness.max() * 1e6, 1),
            "tick_us_p50": round(self.work.percentile(50) * 1e6, 1),
            "tick_us_p99": round(self.work.percentile(99) * 1e6, 1),
        }
        for name, ring in self.stages.items():
            out[f"{name}_us_p50"] = round(ring.percentile(50) * 1e6, 1)
        return out


class FixedRateLoop:
    """Calls ``tick(now)`` at ``rate_hz`` on its own thread until stopped."""

    def __init__(
        self,
        tick: Callable[[float], None],
        rate_hz: float,
        *,
        spin_s: float = 0.0002,
        name: str = "loop",
        realtime_priority: int | None = None,
        realtime_required: bool = False,
    ) -> None:
        self.tick = tick
        self.period = 1.0 / rate_hz
        self.spin_s = spin_s
        self.realtime_priority = realtime_priority
        self.realtime_required = realtime_required  # warn when it cannot be had
        self.realtime = False  # whether the thread got it
        self.stats = LoopStats(rate_hz)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.error: BaseException | None = None

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _go_realtime(self) -> None:
        priority = self.realtime_priority
        if priority is None:
            return
        try:  # pid 0: this thread only (Linux schedules threads)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (AttributeError, OSError) as exc:
            report = log.warning if self.realtime_required else log.info
            report(
                "loop: real-time priority %d not granted (%s): running as an ordinary thread "
                "(grant it with CAP_SYS_NICE or an rtprio limit, see docs/architecture.md)",
                priority,
                exc.strerror if isinstance(exc, OSError) else "not on this platform",
            )
            return
        self.realtime = True
        LOOP.priority = priority  # readers and senders follow it (threads.follow_loop)

    def _run(self) -> None:
        name_this_thread()
        self._go_realtime()
        clock = time.perf_counter
        stats = self.stats
        period, spin = self.period, self.spin_s
        deadline = clock()
        stats.started = deadline
        try:
            while not self._stop.is_set():
                now = clock()
                remaining = deadline - now
                if remaining > spin:
                    time.sleep(remaining - spin)
                while clock() < deadline:
                    pass
                start = clock()
                stats.lateness.add(start - deadline)
                self.tick(start)
                end = clock()
                stats.work.add(end - start)
                stats.ticks += 1
                stats.last_tick = start
                deadline += period
                if end > deadline:
                    stats.overruns += 1
                    missed = int((end - deadline) / period) + 1
                    deadline += missed * period
                announce_loop(deadline - spin, spin + end - start)  # see threads.courtesy
        except BaseException as exc:  # surfaced by the daemon as a runtime failure
            self.error = exc
            raise
        finally:
            announce_loop(-math.inf, 0.0)
            if self.realtime:
                LOOP.priority = 0
