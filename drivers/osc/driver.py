"""``driver = "osc"``: any OSC address into channels (TouchOSC, Open Stage Control, show control).

A message ``/fader/1 0.5`` becomes the channel ``<device>/fader/1``; a
message with several arguments becomes one channel per argument,
``<device>/xy/0`` and ``<device>/xy/1``; one without arguments (a trigger)
gives 1.0. Floats, integers and booleans (``T``/``F`` as 1/0) are values;
strings, blobs and nil are ignored. Bundles are unpacked; a bundle
time-tagged in the future is held until its time (at most ``max_hold_s``).
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from puppet.clock import Clock
from puppet.config.schema import Where, opt
from puppet.driver import DriverBase, Found, NoiseWatch, Scope
from puppet.drivers.osc.listener import UdpListener, check_listen
from puppet.drivers.osc.wire import Message, OscDecodeError, decode
from puppet.threads import follow_loop
from puppet.types import ChannelSpec, Health, Sample

BAD_HOLD_S = 2.0  # bad traffic shows in the device's health this long
BATCH_S = 150e-6  # decoding per read at most, so a flood's work comes in short turns


@dataclass(frozen=True)
class OscInOptions:
    listen: str = "127.0.0.1:9000"
    allow: tuple[str, ...] = ()  # networks that may send when listening beyond loopback
    queue: int = opt(
        4096, min=1, max=1_000_000, doc="datagrams kept per read; a flood drops the oldest"
    )
    max_datagram: int = opt(65507, min=16, max=65507)
    max_channels: int = opt(512, min=1, max=4096)
    max_hold_s: float = opt(10.0, min=0.0, doc="bundles time-tagged further ahead apply now")

    def check(self, where: Where) -> None:
        check_listen(self.listen, self.allow, where)


class UdpOscDriver(DriverBase):
    """What the OSC and VMC drivers share: the listener, decoding, bad-traffic health."""

    def __init__(self, name: str, options: Any, clock: Clock) -> None:
        super().__init__(name, options, clock)
        self.listener = UdpListener(
            options.listen, options.allow, options.queue, options.max_datagram, clock.now
        )
        self.counters = self.listener.counters
        self._specs: dict[str, ChannelSpec] = {}
        self._bad_seen = 0
        # no grace after open: a sender of nothing but bad datagrams is a fault at once
        self.noise = NoiseWatch(clock, after_s=BAD_HOLD_S)

    def channels(self) -> Sequence[ChannelSpec]:
        return tuple(self._specs.values())

    def open(self) -> None:
        self.listener.open()
        super().open()

    def _close(self) -> None:
        self.listener.close()

    def _declare(self, channel: str, stale_after_s: float | None) -> bool:
        """Make the channel known; False when the device is at its channel limit."""
        if channel in self._specs:
            return True
        if len(self._specs) >= self.options.max_channels:
            self.counters.bad("ignored", f"over {self.options.max_channels} channels: {channel}")
            return False
        self._specs[channel] = ChannelSpec(channel, stale_after_s=stale_after_s)
        return True

    decode = staticmethod(decode)  # datagram → messages (the VMC driver reads its frames faster)

    def _messages(self, timeout: float) -> list[tuple[Message, float]]:
        """Decoded messages with their datagram's arrival time; malformed ones counted.

        At most ``BATCH_S`` of decoding per read: under a flood the rest waits
        in the listener's queue for the next read, which first gives the loop
        its turn (:func:`puppet.threads.courtesy`).
        """
        follow_loop()  # not preempted for others while it holds the GIL a real-time loop needs
        out: list[tuple[Message, float]] = []
        decode, clock = self.decode, time.perf_counter
        datagrams = self.listener.poll(timeout, BATCH_S)
        start = clock()
        for k, (data, arrived) in enumerate(datagrams):
            if k and clock() > start + BATCH_S:
                self.listener.unread(datagrams[k:])
                time.sleep(clock() - start)  # a backlog: at most half of a CPU, in short turns
                break
            try:
                out += [(m, arrived) for m in decode(data)]
            except OscDecodeError as exc:
                self.counters.bad("malformed", str(exc))
        return out

    def health(self) -> tuple[Health, str] | None:
        now = self.clock.now()
        if self.counters.bad_total != self._bad_seen:
            self._bad_seen = self.counters.bad_total
            self.noise.bad(now)
        if now - self.noise.bad_at > BAD_HOLD_S:
            return None
        # only bad traffic of late: the sender is broken, not merely noisy
        state = Health.OK if self.noise.only_noise_s() is None else Health.FAULT
        return state, self.counters.summary()


class OscDriver(UdpOscDriver):
    Options = OscInOptions

    @classmethod
    def discover(cls, scope: Scope) -> list[Found]:
        """OSC senders heard on the scope's addresses (default 127.0.0.1:9000) within listen_s."""
        from puppet.drivers.osc.probe import listen_all

        return listen_all(scope.osc_listen, scope.listen_s, "osc")

    def __init__(self, name: str, options: OscInOptions, clock: Clock) -> None:
        super().__init__(name, options, clock)
        self._held: list[tuple[float, int, Message]] = []  # (due, order, message)
        self._ids: dict[tuple[str, int], list[str]] = {}  # (address, arguments) → channels
        self._order = 0

    def read(self, timeout: float) -> Sequence[Sample]:
        if self._held:
            timeout = max(0.0, min(timeout, self._held[0][0] - self.clock.now()))
        return self.samples_from(self._messages(timeout))

    def samples_from(self, messages: Sequence[tuple[Message, float]]) -> list[Sample]:
        """Samples from decoded messages (and their arrival times); held ones when due."""
        samples: list[Sample] = []
        wall, now = time.time(), self.clock.now()
        for m, arrived in messages:
            ahead = 0.0 if m.timetag is None else m.timetag - wall
            if 0.0 < ahead <= self.options.max_hold_s:
                self._order += 1
                heapq.heappush(self._held, (arrived + ahead, self._order, m))
                continue
            self._emit(m, arrived, samples)
        while self._held and self._held[0][0] <= now:
            _, _, m = heapq.heappop(self._held)
            self._emit(m, now, samples)
        if samples:
            self.noise.good(now)
        return samples

    def _emit(self, m: Message, arrived: float, out: list[Sample]) -> None:
        ids = self._ids.get((m.address, len(m.args)))
        if ids is None:
            ids = self._channel_ids(m.address, len(m.args))
        if not m.args:
            if self._declare(ids[0], None):
                out.append(Sample(ids[0], 1.0, m.timetag, arrived))
            return
        emitted = False
        for channel, arg in zip(ids, m.args):
            t = type(arg)
            if t is float or t is int or t is bool:
                emitted = True
                if self._declare(channel, None):
                    out.append(Sample(channel, float(arg), m.timetag, arrived))
        if not emitted:
            self.counters.bad("ignored", f"{m.address[:40]}: no numeric argument")

    def _channel_ids(self, address: str, n: int) -> list[str]:
        """The channel names of an address with ``n`` arguments."""
        base = f"{self.name}/{address.lstrip('/')}"
        ids = [base] if n <= 1 else [f"{base}/{i}" for i in range(n)]
        if len(self._ids) < 4 * self.options.max_channels:  # a flood of new addresses stops here
            self._ids[(address, n)] = ids
        return ids
