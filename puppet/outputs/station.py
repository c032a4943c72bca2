"""``[[outputs]] kind = "station"``: this daemon as a station of a show over Zenoh.

Every tick it publishes one batch of the raw samples its devices read since
the last tick (as read: device and receive times, through the recorder's raw
tap) on ``puppet/<stage>/<station>/channels``, and/or the mapped targets on
``…/targets`` (:mod:`puppet.network.codec`); device health on ``…/health``
(JSON, on a change and once a second) and tick events on ``…/events``. It
answers the stage's clock pings on ``…/clock`` with its own clock, and holds
a Zenoh liveliness token on ``…/alive`` while its session is up.

One publisher per key, each ``express`` (sent at once, not held back to fill
a batch: Zenoh's batching saves bytes at the cost of latency, and a tick is
already a batch) with congestion control ``drop`` (a full link loses an old
batch instead of stalling the loop; the next tick carries newer values, and
the stage counts the gap) at ``real_time`` priority for channels, so they
overtake bulk traffic sharing the session.
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from puppet.clock import Clock
from puppet.config.schema import Where, opt
from puppet.health import HealthState, OutputStatus
from puppet.network import keys
from puppet.network.clock import PING, PONG
from puppet.network.codec import ENCODING, Encoder
from puppet.network.section import NetworkSection
from puppet.network.session import SHARED, configure_shared
from puppet.sink import SinkContext, Tick
from puppet.threads import name_this_thread
from puppet.types import Health, Sample

log = logging.getLogger("puppet.outputs.station")


@dataclass(frozen=True)
class StationOptions:
    raw: bool = opt(True, doc="publish the raw device channels as read")
    # "tick": one batch a tick of everything read since; "read": each device read at once
    # (the lowest latency, one message per read instead of per tick)
    batch: Literal["tick", "read"] = "tick"
    targets: bool = opt(False, doc="publish the mapped binding targets")
    health_period_s: float = opt(1.0, min=0.05, max=60.0, doc="health is re-sent this often")
    layout_every_s: float = opt(0.5, min=0.05, max=10.0, doc="channel names re-sent this often")


class StationOutput:
    """Publishes this daemon's channels, health and events to its stage.

    Health: ``offline`` until the session is open (opened on its own thread,
    retried with back-off: a stage that is not up yet never delays the
    loop), ``ok`` while publishing, ``fault`` with the reason otherwise.
    """

    Options = StationOptions

    @staticmethod
    def check_config(options: StationOptions, config: Any, where: Where) -> None:
        """A station needs its ``[network]`` (the show's and its own name)."""
        if "network" not in config.sections:
            raise (
                Where(where.file)
                .key("network")
                .error("a [network] section (stage, station) for the station output", "none")
            )

    def __init__(self, name: str, options: StationOptions, clock: Clock) -> None:
        self.name = name
        self.options = options
        self.clock = clock
        self.state = HealthState(name, "station", clock)
        self.sent = 0
        self.errors = 0
        self.pings = 0
        self._section: NetworkSection | None = None
        self._session: Any = None
        self._pubs: dict[str, Any] = {}
        self._queryable: Any = None
        self._token: Any = None
        self._raw: list[Sample] = []
        self._raw_lock = threading.Lock()
        self._raw_encoder = Encoder(options.layout_every_s)
        self._target_encoder = Encoder(options.layout_every_s)
        self._target_names: Sequence[str] = ()
        self._health_key: tuple[tuple[str, str], ...] = ()
        self._health_at = -1e18
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread = threading.Thread(
            target=self._connect_loop, name=f"station:{name}", daemon=True
        )

    # -- sink ---------------------------------------------------------------

    def start(self, ctx: SinkContext) -> None:
        self._section = configure_shared(ctx.config)
        self._target_names = ctx.target_names
        if self.options.raw:
            ctx.raw_tap(self._on_raw)
        self._thread.start()

    def _on_raw(self, device: str, samples: Sequence[Sample]) -> None:
        if not self._ready.is_set():  # before the session opens, samples would only pile up
            return
        if self.options.batch == "tick":
            with self._raw_lock:
                self._raw.extend(samples)
            return
        try:  # on the device's reader thread, under the channel table's lock: no waiting
            with self._raw_lock:
                data = self._raw_encoder.encode(samples, self.clock.now())
            self._pubs["channels"].put(data)
            self.sent += 1
        except Exception as exc:  # the session closed under us: consume reports the fault
            self.errors += 1
            log.debug("station %s: publish on read failed: %s", self.name, exc)

    def consume(self, tick: Tick) -> None:
        if not self._ready.is_set():
            return
        try:
            self._publish(tick)
        except Exception as exc:  # a closed session, a refused put: a fault, the loop goes on
            self.errors += 1
            self.state.fault(f"publish failed: {exc}")
            return
        if self.state.health is not Health.OK:
            self.state.ok(self._detail())

    def _publish(self, tick: Tick) -> None:
        if self.options.raw and self.options.batch == "tick":
            with self._raw_lock:
                raw, self._raw = self._raw, []
            self._pubs["channels"].put(self._raw_encoder.encode(raw, tick.time))
            self.sent += 1
        if self.options.targets:
            t = tick.time
            samples = [
                Sample(n, float(v), None, t) for n, v in zip(self._target_names, tick.targets)
            ]
            self._pubs["targets"].put(self._target_encoder.encode(samples, t))
        if tick.events:
            events = [{"kind": e.kind, "time": e.time, "data": dict(e.data)} for e in tick.events]
            self._pubs["events"].put(json.dumps(events, default=str).encode())
        state = tuple((d.name, d.health.value + d.detail) for d in tick.devices)
        if tick.devices and (
            state != self._health_key or tick.time - self._health_at >= self.options.health_period_s
        ):
            self._health_key, self._health_at = state, tick.time
            body = {
                "time": tick.time,
                "devices": [{**d.as_dict(), "since": d.since} for d in tick.devices],
            }
            self._pubs["health"].put(json.dumps(body).encode())

    def health(self) -> OutputStatus:
        return self.state.status()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)
        self._ready.clear()
        self._undeclare()

    # -- session --------------------------------------------------------------

    def _detail(self) -> str:
        s = self._section
        return f"publishing {keys.channels(s.stage, s.station)}" if s else ""

    def _connect_loop(self) -> None:
        name_this_thread()
        if self._section is None:
            self.state.fault("no [network] section in the config (stage, station)")
            return
        self.state.set(Health.OFFLINE, "opening the zenoh session")
        while not self._stop.is_set():
            try:
                self._declare(self._section)
            except Exception as exc:  # NetworkError, or zenoh's own error saying why
                self._undeclare()
                self.state.fault(str(exc))
                self._stop.wait(max(self.state.retry_in(), 0.1))
                self.state.retry_due()
                continue
            self._ready.set()
            self.state.ok(self._detail())
            return

    def _declare(self, s: NetworkSection) -> None:
        import zenoh

        self._session = SHARED.acquire()
        realtime = {"congestion_control": zenoh.CongestionControl.DROP, "express": True}
        for kind, priority, encoding in (
            ("channels", zenoh.Priority.REAL_TIME, ENCODING),
            ("targets", zenoh.Priority.REAL_TIME, ENCODING),
            ("health", zenoh.Priority.INTERACTIVE_HIGH, "application/json"),
            ("events", zenoh.Priority.INTERACTIVE_HIGH, "application/json"),
        ):
            key = getattr(keys, kind)(s.stage, s.station)
            self._pubs[kind] = self._session.declare_publisher(
                key, encoding=zenoh.Encoding(encoding), priority=priority, **realtime
            )
        self._queryable = self._session.declare_queryable(
            keys.clock(s.stage, s.station), self._pong
        )

    def _pong(self, query: Any) -> None:
        """A clock ping: echo the stage's t0 with this station's time, at once."""
        try:
            payload = query.payload
            (t0,) = PING.unpack(payload.to_bytes()) if payload is not None else (float("nan"),)
            query.reply(query.key_expr, PONG.pack(t0, self.clock.now()))
            self.pings += 1
        except Exception as exc:  # a malformed ping is ignored (zenoh calls this on its thread)
            log.debug("station %s: bad clock ping: %s", self.name, exc)

    def _undeclare(self) -> None:
        for obj in (self._token, self._queryable, *self._pubs.values()):
            with contextlib.suppress(Exception):  # already gone with its session
                obj.undeclare()
        self._pubs.clear()
        self._queryable = self._token = None
        session, self._session = self._session, None
        if session is not None:
            SHARED.release(session)
