"""``driver = "station"``: a station's devices as one device of this stage.

The station's raw channels (``[[outputs]] kind = "station"`` there) appear
here as ``<name>/<device>/<channel>``, re-timed into this daemon's clock, with
the same staleness, hold/ease and health as a local device: a station that
goes quiet is ``stale``; one whose session ends (its liveliness token on
``…/alive`` withdrawn) or that stays silent ``offline_after_s`` is ``offline``
(the read fails; the pump opens it again with its back-off), and
``ok`` again by itself once it is back (Zenoh dials the link again). Only
undecodable batches are a fault with the decoder's reason. A remote device in fault shows as a partial fault here.

The clock: pings on ``puppet/<stage>/<station>/clock`` (a Zenoh query the
station answers with its time), fast at first and then ``clock_hz``; the
offset of the minimum-RTT ping of a window, with the drift fitted through
those, re-times every sample. ``<name>/clock/offset_us`` and
``<name>/clock/rtt_us`` carry the estimate (so takes record it), and the
device's health detail shows it.

The zenoh-facing part is :mod:`puppet.network` (keys, codec, clock, the
shared session), part of the plugin API: this driver and the station
output must speak the same wire.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from puppet.clock import Clock
from puppet.config.schema import Where, opt
from puppet.driver import DriverBase, NoiseWatch
from puppet.errors import DeviceFault, DriverError
from puppet.network import keys
from puppet.network.clock import PING, PONG, ClockEstimator
from puppet.network.codec import CodecError, Decoder
from puppet.network.session import SHARED
from puppet.threads import courtesy, follow_loop
from puppet.types import ChannelSpec, Health, Sample

CLOCK_CHANNELS = ("clock/offset_us", "clock/rtt_us")
_FAST_PINGS = 16  # at start, to have a good estimate within a second


BATCH_S = 0.0005  # about one station batch's decoding and pumping, with margin


@dataclass(frozen=True)
class StationOptions:
    station: str
    stage: str = opt("", doc="the show's name (default: [network] stage)")
    channels: tuple[str, ...] = ()  # expected remote channels ("pad0/x"), checked by bindings
    stale_after_s: float = opt(0.25, min=0.001, doc="a remote channel is stale after this")
    offline_after_s: float = opt(2.0, min=0.05, doc="a silent station is offline after this")
    clock_hz: float = opt(4.0, min=0.1, max=100.0, doc="clock pings a second")
    retime: bool = opt(True, doc="move receive times into this daemon's clock (false: one clock)")
    queue: int = opt(4096, min=16, max=1_000_000, doc="batches kept between reads")

    def check(self, where: Where) -> None:
        for key in ("station", "stage"):
            value = getattr(self, key)
            if (value or key == "station") and not keys.valid_name(value):
                raise where.key(key).error("a name of letters, digits, '_', '.' or '-'", value)
        for i, name in enumerate(self.channels):
            parts = name.split("/")
            if len(parts) < 2 or not all(parts) or name in CLOCK_CHANNELS:
                raise where.key("channels").index(i).error("a remote '<device>/<channel>'", name)


class StationDriver(DriverBase):
    Options = StationOptions

    def __init__(self, name: str, options: StationOptions, clock: Clock) -> None:
        super().__init__(name, options, clock)
        self.estimator = ClockEstimator()
        self.bad = 0  # batches that did not decode
        self.dropped = 0  # batches the full queue lost
        self.decoder = Decoder()
        self.noise = NoiseWatch(clock)
        self.last_error = ""
        self._specs: dict[str, ChannelSpec] = {}
        # Listed channels are known before open (bindings are checked against them);
        # otherwise none are: the clock's join them at open, the rest as batches name them.
        for local in (*options.channels, *CLOCK_CHANNELS) if options.channels else ():
            self._declare(local)
        self._queue: collections.deque[tuple[bytes, float]] = collections.deque(
            maxlen=options.queue
        )
        self._wake = threading.Event()
        self._session: Any = None
        self._subs: list[Any] = []
        self._stop = threading.Event()
        self._pinger: threading.Thread | None = None
        self._clock_samples: list[Sample] = []
        self._lock = threading.Lock()
        self._last_batch = -math.inf
        self._opened_at = 0.0
        self._remote: dict[str, Any] = {}
        self._layouts: dict[int, np.ndarray] = {}
        self._alive: bool | None = None  # its liveliness token: None until Zenoh says
        self._stage = options.stage

    def _declare(self, local: str) -> None:
        cid = self.channel_id(local)
        if cid not in self._specs:
            clocky = local in CLOCK_CHANNELS
            self._specs[cid] = ChannelSpec(
                cid,
                unit="us" if clocky else "",
                stale_after_s=None if clocky else self.options.stale_after_s,
                description=f"station {self.options.station}: {local}",
            )

    def _adopt(self, layout_id: int, names: Sequence[str]) -> np.ndarray:
        """A new layout's channels declared; which of them are refused (the reserved clock names)."""
        refused = np.array([n in CLOCK_CHANNELS or n.count("/") < 1 for n in names], dtype=bool)
        for name, no in zip(names, refused.tolist()):
            if not no:
                self._declare(name)
        if len(self._layouts) > 64:  # a station restarting with new devices many times over
            self._layouts.clear()
        self._layouts[layout_id] = refused
        return refused

    def channels(self) -> Sequence[ChannelSpec]:
        return tuple(self._specs.values())

    # -- lifecycle -------------------------------------------------------------

    def open(self) -> None:
        section = SHARED.section
        if section is None:
            raise DriverError("no [network] section in the config (stage, station, endpoints)")
        station = self.options.station
        if not section.accepts(station):
            raise DeviceFault(
                f"station {station!r} is not one this stage accepts ([network] accept = "
                f"{list(section.accept)})"
            )
        self._stage = self.options.stage or section.stage
        try:
            self._session = SHARED.acquire()
        except Exception as exc:  # NetworkError: the session cannot open (port, TLS)
            raise DriverError(str(exc)) from None
        try:
            sub = self._session.declare_subscriber(
                keys.channels(self._stage, station), self._on_batch
            )
            self._subs = [sub]
            health = keys.health(self._stage, station)
            self._subs.append(self._session.declare_subscriber(health, self._on_health))
            alive = keys.alive(self._stage, station)
            self._alive = None
            liveliness = self._session.liveliness()
            self._subs.append(liveliness.declare_subscriber(alive, self._on_alive, history=True))
        except Exception as exc:
            self._release()
            raise DriverError(f"zenoh subscribe failed: {exc}") from None
        for local in CLOCK_CHANNELS:
            self._declare(local)
        self._opened_at = self.clock.now()
        self._last_batch = -math.inf
        self.noise.reset()
        self._stop.clear()
        self._pinger = threading.Thread(
            target=self._ping_loop, name=f"clock:{self.name}", daemon=True
        )
        self._pinger.start()
        super().open()

    def _close(self) -> None:
        self._stop.set()
        if self._pinger is not None and self._pinger is not threading.current_thread():
            self._pinger.join(2.0)
        self._release()

    def _release(self) -> None:
        for sub in self._subs:
            with contextlib.suppress(Exception):  # gone with the session already
                sub.undeclare()
        self._subs = []
        session, self._session = self._session, None
        if session is not None:
            SHARED.release(session)

    # -- zenoh callbacks (zenoh's threads: only queue) ---------------------------

    def _on_batch(self, sample: Any) -> None:
        if len(self._queue) == self._queue.maxlen:
            self.dropped += 1
        self._queue.append((sample.payload.to_bytes(), self.clock.now()))
        self._wake.set()

    def _on_alive(self, sample: Any) -> None:
        import zenoh

        self._alive = sample.kind == zenoh.SampleKind.PUT
        self._wake.set()

    def _on_health(self, sample: Any) -> None:
        try:
            body = json.loads(sample.payload.to_bytes())
            devices = {str(d["name"]): d for d in body["devices"]}
        except (ValueError, KeyError, TypeError):
            self.bad += 1
            return
        self._remote = devices

    # -- reading -----------------------------------------------------------------

    def read(self, timeout: float) -> Sequence[Sample]:
        if not self._queue and not self._clock_samples:
            self._wake.wait(timeout)
        self._wake.clear()
        follow_loop()  # not preempted for others while it holds the GIL the loop needs
        out: list[Sample] = []
        prefix = f"{self.name}/"
        while self._queue:
            # a batch (decoded here, then taken by the pump) as one chunk between the
            # loop's ticks (net_stage_lateness_ratio)
            courtesy(BATCH_S)
            payload, arrived = self._queue.popleft()
            try:
                batch = self.decoder.decode(payload)
            except CodecError as exc:
                self.bad += 1
                self.last_error = str(exc)
                self.noise.bad(arrived)
                continue
            self.noise.good(arrived)
            self._last_batch = arrived
            offset = 0.0  # retime = false: one clock already (one machine, PTP)
            if self.options.retime:
                estimate = self.estimator.offset_at(arrived)
                # before the first pong: the arrival time, latency included
                offset = arrived - batch.time if estimate is None else estimate
            refused = self._layouts.get(batch.layout_id)
            if refused is None:
                refused = self._adopt(batch.layout_id, batch.names)
            rows = batch.samples
            bad = refused[rows["index"]] | ~np.isfinite(rows["value"])
            if bad.any():
                self.bad += int(bad.sum())
                batch = dataclasses.replace(batch, samples=rows[~bad])
            out.extend(batch.to_samples(prefix, offset))
            break  # the pump takes this batch before the next courtesy check
        if self._clock_samples:
            with self._lock:
                out.extend(self._clock_samples)
                self._clock_samples = []
        if out:
            return out
        # Gone (the pump marks it offline and opens it again: a fresh subscription):
        # its liveliness token withdrawn, or silent too long (a partition keeps the
        # token until Zenoh's lease runs out). Quiet with the token there is stale.
        if self._alive is False:
            raise DriverError(f"station {self.options.station} left (its session closed)")
        silent = self.clock.now() - max(self._last_batch, self._opened_at)
        if silent > self.options.offline_after_s:
            raise DriverError(f"station {self.options.station} silent for {silent:.1f} s")
        return out

    def health(self) -> tuple[Health, str] | None:
        noise = self.noise.only_noise_s()
        if noise is not None:
            return Health.FAULT, f"only undecodable batches for {noise:.1f} s: {self.last_error}"
        now = self.clock.now()
        if now - self._last_batch > self.options.stale_after_s:
            return None  # the pump says stale
        for name, d in sorted(self._remote.items()):
            if d.get("health") in ("fault", "offline"):
                return (
                    Health.FAULT,
                    f"{self.options.station}/{name} {d.get('health')}: {d.get('detail', '')}",
                )
        return Health.OK, self.clock_detail()

    def clock_detail(self) -> str:
        offset, rtt = self.estimator.offset_at(self.clock.now()), self.estimator.rtt()
        if offset is None or rtt is None:
            return "clock: waiting for the first pong"
        return f"offset {offset * 1e6:+.0f} µs rtt {rtt * 1e6:.0f} µs"

    def clock_status(self) -> dict[str, Any]:
        """For ``puppet run --json``: the clock estimate and the link's counters."""
        offset, rtt = self.estimator.offset_at(self.clock.now()), self.estimator.rtt()
        return {
            "station": self.options.station,
            "offset_us": None if offset is None else offset * 1e6,
            "rtt_us": None if rtt is None else rtt * 1e6,
            "drift_ppm": self.estimator.drift * 1e6,
            "pings": self.estimator.pings,
            "lost_batches": self.decoder.lost,
            "bad_batches": self.bad,
            "dropped_batches": self.dropped,
        }

    # -- the clock -----------------------------------------------------------------

    def _ping_loop(self) -> None:
        key = keys.clock(self._stage, self.options.station)
        sent = 0
        while not self._stop.is_set():
            session = self._session
            if session is None:
                return
            self._ping(session, key)
            sent += 1
            period = 0.05 if sent < _FAST_PINGS else 1.0 / self.options.clock_hz
            if self._stop.wait(period):
                return

    def _ping(self, session: Any, key: str) -> None:
        got: list[tuple[float, float, float]] = []

        def on_reply(reply: Any) -> None:
            t1 = self.clock.now()
            with contextlib.suppress(Exception):  # an error reply or a bad pong: no sample
                t0, ts = PONG.unpack(reply.ok.payload.to_bytes())
                got.append((t0, ts, t1))

        t0 = self.clock.now()
        done = threading.Event()
        try:
            import zenoh

            handler = zenoh.handlers.Callback(on_reply, done.set)
            session.get(key, handler, payload=PING.pack(t0), timeout=1.0)
        except Exception:  # the session closed under us: the next open pings again
            return
        # The query leaves during get(): time it from the call's middle, not its start
        # (the call's own cost would count as the way out only and skew the offset).
        sent = (t0 + self.clock.now()) / 2
        end = t0 + 1.5
        while not done.wait(0.05) and not self._stop.is_set() and self.clock.now() < end:
            pass
        for echoed, ts, t1 in got:
            if echoed == t0:
                self.estimator.add(min(sent, t1), ts, t1)
        offset, rtt = self.estimator.offset_at(t0), self.estimator.rtt()
        if offset is not None and rtt is not None and got:
            t = self.clock.now()
            with self._lock:
                self._clock_samples += [
                    Sample(self.channel_id(CLOCK_CHANNELS[0]), offset * 1e6, None, t),
                    Sample(self.channel_id(CLOCK_CHANNELS[1]), rtt * 1e6, None, t),
                ]
            self._wake.set()
