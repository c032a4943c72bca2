"""A stream's sender on a deadline schedule, fed by the loop only when it asks.

At each deadline (``start + k / rate_hz``) the sender's thread arms a
hand-over and the loop's next tick is the frame; ``consume`` pays nothing
while unarmed. So the rate does not drift with the time a send takes, and
what is sent leaves right after its tick. A stall longer than a period skips
ahead instead of sending a burst.

Two ways to send an armed frame:

* on the thread (the default): ``consume`` hands over one snapshot and the
  thread encodes and sends it, so the loop pays only the copy; the thread
  starts no send that would still hold the GIL when the loop wakes
  (:func:`puppet.threads.courtesy`, ``foxglove_lateness_ratio``);
* ``inline = True``: ``consume`` encodes and sends it on the loop's thread
  (non-blocking sends only; connecting and retries stay on the thread). For
  a small frame this is the shorter way out: no thread wake-up and no cold
  start between the tick and its datagrams (``vmc_tick_to_datagram_us_p99``
  in ``puppet bench interop``), for the frame's encoding in the loop's tick.
"""

from __future__ import annotations

import threading
import time
from collections import deque

from puppet.clock import Clock
from puppet.health import HealthState, OutputStatus
from puppet.sink import Tick
from puppet.threads import courtesy, follow_loop, name_this_thread
from puppet.types import Health


class DeadlineSender:
    """Subclasses implement ``send(tick)``; ``start_sending()`` once ready, ``close()`` at the end.

    With ``inline = True`` they also implement ``ready()`` and ``connect()``:
    the thread connects before it arms, and ``send`` runs on the loop's thread.
    """

    inline = False

    def __init__(self, name: str, kind: str, rate_hz: float, clock: Clock) -> None:
        self.name = name
        self.rate_hz = rate_hz
        self.clock = clock
        self.sent = 0
        self.errors = 0
        self.state = HealthState(name, kind, clock)
        self.latency_s: deque[float] = deque(maxlen=4096)  # tick handed over → sent
        self.send_times: deque[float] = deque(maxlen=4096)
        self.cpu_s = 0.0  # the sending's CPU time so far (the thread's, and the loop's inline)
        self._inline_cpu_s = 0.0
        self._send_s = 0.0  # how long a send holds the GIL, about (the recent longest)
        self._cv = threading.Condition()
        self._armed = False
        self._handed: tuple[Tick, float] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"{kind}:{name}", daemon=True)

    def send(self, tick: Tick) -> bool:  # pragma: no cover - abstract
        """Send one tick; False when it failed (reported through ``fail``) or was dropped."""
        raise NotImplementedError

    def ready(self) -> bool:
        """Inline senders: whether ``send`` can go now (connected)."""
        return True

    def connect(self) -> bool:
        """Inline senders: connect on the thread (may block); False when it failed."""
        return True

    def sending_detail(self) -> str:
        """What the output's health says while it works."""
        return ""

    def start_sending(self) -> None:
        self._thread.start()

    def consume(self, tick: Tick) -> None:
        if not self._armed:  # between deadlines the loop pays nothing
            return
        if self.inline:
            self._armed = False
            start, cpu0 = time.perf_counter(), time.thread_time()
            self._sent(self._send_guarded(tick), start)
            self._inline_cpu_s += time.thread_time() - cpu0
            return
        handed = (tick.snapshot(), time.perf_counter())
        with self._cv:
            self._handed = handed
            self._armed = False
            self._cv.notify()

    def stop_sending(self) -> None:
        self._stop.set()
        self._armed = False
        with self._cv:
            self._cv.notify()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def health(self) -> OutputStatus:
        return self.state.status()

    def fail(self, reason: str) -> None:
        """A failure: the output shows fault and retries with back-off."""
        self.errors += 1
        self.state.fault(reason)

    def _next_tick(self, timeout: float) -> tuple[Tick, float] | None:
        with self._cv:
            self._handed = None
            self._armed = True
            self._cv.wait_for(lambda: self._handed is not None or self._stop.is_set(), timeout)
            self._armed = False
            return self._handed

    def _send_guarded(self, tick: Tick) -> bool:
        try:
            return self.send(tick)
        except Exception as exc:  # a bug in one stream must not end its thread (or the loop)
            self.fail(f"{type(exc).__name__}: {exc}")
            return False

    def _sent(self, ok: bool, handed_at: float) -> None:
        if not ok:
            return
        now = time.perf_counter()
        self.sent += 1
        self.latency_s.append(now - handed_at)
        self.send_times.append(now)
        if self.state.health is not Health.OK:
            self.state.ok(self.sending_detail())

    def _arm_inline(self) -> None:
        if not self.ready():
            self._armed = False
            if not self.connect():
                return
        self._armed = True

    def _run(self) -> None:
        name_this_thread()
        cpu0 = time.thread_time()
        period = 1.0 / self.rate_hz
        deadline = time.perf_counter()
        while not self._stop.is_set():
            delay = deadline - time.perf_counter()
            if delay > 0 and self._stop.wait(delay):
                break
            deadline += period
            if self.state.health is Health.FAULT and not self.state.retry_due():
                continue
            follow_loop()  # not preempted for others while it holds the GIL a real-time loop needs
            if self.inline:
                self._arm_inline()
            else:
                handed = self._next_tick(period)
                if handed is not None:
                    courtesy(self._send_s)  # the send as one chunk between the loop's ticks
                    began = time.perf_counter()
                    self._sent(self._send_guarded(handed[0]), handed[1])
                    took = time.perf_counter() - began
                    self._send_s = max(took, 0.9 * self._send_s)  # a slow one counts a while
            now = time.perf_counter()
            self.cpu_s = time.thread_time() - cpu0 + self._inline_cpu_s
            if now - deadline > period:  # fell behind (a stall): skip ahead, no burst
                deadline = now
        self._armed = False
