"""The daemon: mocks → drivers → pump → loop (pipeline) → sinks, wired from a config."""

from __future__ import annotations

import gc
import logging
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from puppet import mockhub, registry
from puppet.channels import ChannelTable
from puppet.clock import MONOTONIC, Clock
from puppet.config.model import Config
from puppet.errors import PuppetError
from puppet.health import OutputStatus
from puppet.loop import FixedRateLoop
from puppet.pipeline import Pipeline
from puppet.pump import DevicePump
from puppet.sink import Event, Mailbox, Sink, SinkContext, Tick, sink_health
from puppet.types import ChannelSpec, DeviceStatus, Health, Sample

log = logging.getLogger("puppet.daemon")

RawCallback = Callable[[str, Sequence[Sample]], None]
STATUS_PERIOD_S = 0.1


class Daemon:
    def __init__(
        self, config: Config, clock: Clock = MONOTONIC, *, rate_hz: float | None = None
    ) -> None:
        self.config = config
        self.clock = clock
        self.rate_hz = rate_hz or config.daemon.rate_hz
        self.channels = ChannelTable()
        self.pipeline = Pipeline(config, self.channels)
        self.mailbox = Mailbox()
        self.sinks: list[Sink] = []
        self.sink_errors: dict[str, int] = {}
        self._raw_taps: list[RawCallback] = []
        self._mocks: list[tuple[str, Any]] = []
        self.pumps: list[DevicePump] = []
        d = config.daemon
        self.loop = FixedRateLoop(
            self._tick, self.rate_hz, spin_s=d.spin_s,
            realtime_priority=None if d.priority == "normal" else d.realtime_priority,
            realtime_required=d.priority == "realtime",
        )  # fmt: skip
        self._next_status = 0.0
        self._stopped = threading.Event()
        self._started = False
        self.devices: Sequence[DeviceStatus] = ()
        self.outputs: Sequence[OutputStatus] = ()
        self._unstarted: list[OutputStatus] = []  # sinks whose start failed
        # bound channels their opened device does not offer (the status display marks them)
        self.unbound_channels: frozenset[str] = frozenset()
        self._unbound_lock = threading.Lock()

    @classmethod
    def from_file(cls, path: str | None = None, **kwargs: Any) -> Daemon:
        from puppet.config import load

        return cls(load(path), **kwargs)

    # -- wiring -------------------------------------------------------------

    def add_sink(self, sink: Sink) -> None:
        """Add a sink before ``start`` (the recorder, the viewer's mailbox reader, …)."""
        self.sinks.append(sink)

    def add_raw_tap(self, callback: RawCallback) -> None:
        self._raw_taps.append(callback)

    def post_event(self, event: Event) -> None:
        self.pipeline.post_event(event)

    def sink_context(self) -> SinkContext:
        return SinkContext(
            skeleton=self.pipeline.skeleton,
            channel_names=self.channels.names,
            target_names=self.pipeline.mapping.names,
            config=self.config,
            raw_tap=self.add_raw_tap,
            post_event=self.post_event,
        )

    def _on_samples(self, device: str, samples: Sequence[Sample]) -> None:
        with self.channels.lock:  # taps see samples in the order the loop does
            self.channels.update_many(samples)
            for tap in self._raw_taps:
                tap(device, samples)

    def _on_channels(self, specs: Sequence[ChannelSpec]) -> None:
        for spec in specs:
            self.channels.declare(spec)
        if specs:
            self._check_bound(specs[0].id.split("/", 1)[0], {spec.id for spec in specs})

    def _check_bound(self, device: str, offered: set[str]) -> None:
        """Warn (once) about bound channels an opened device does not offer."""
        wanted = {
            src.channel
            for b in self.config.bindings
            for src in b.sources
            if src.channel.split("/", 1)[0] == device
        }
        missing = wanted - offered
        with self._unbound_lock:  # devices open on their own threads
            others = {c for c in self.unbound_channels if c.split("/", 1)[0] != device}
            new = missing - self.unbound_channels
            self.unbound_channels = frozenset(others | missing)
        for channel in sorted(new):
            log.warning(
                "binding channel %s: device %s does not offer it (it offers %s)",
                channel, device, ", ".join(sorted(offered)),
            )  # fmt: skip

    def start(self) -> None:
        """Start mocks, devices, sinks and the loop. Errors here are boundary errors."""
        cfg = self.config
        try:
            for m in cfg.mocks:
                mock = registry.load("mockserver", m.kind)(m.name, m.options)
                endpoint = mock.start()
                mockhub.publish(m.name, endpoint)
                self._mocks.append((m.name, mock))
                log.info("mock %s (%s) at %s", m.name, m.kind, endpoint)
            network = cfg.sections.get("network")
            if network is not None:  # the one Zenoh session station outputs and drivers share
                from puppet.network.session import SHARED

                SHARED.configure(network)
            ctx = self.sink_context()
            for o in cfg.outputs:
                if o.enabled:
                    sink = registry.load("output", o.kind)(o.name, o.options, self.clock)
                    self.sinks.append(sink)
            for sink in list(self.sinks):
                self._start_sink(sink, ctx)
            for d in cfg.devices:
                if not d.enabled:
                    continue
                driver = registry.load("driver", d.driver)(d.name, d.options, self.clock)
                self._on_channels(driver.channels())
                pump = DevicePump(
                    driver,
                    self.clock,
                    driver_kind=d.driver,
                    stale_after_s=d.stale_after_s,
                    read_timeout_s=d.read_timeout_s,
                    backoff_max_s=d.backoff_max_s,
                    on_samples=self._on_samples,
                    on_channels=self._on_channels,
                )
                self.pumps.append(pump)
            for pump in self.pumps:
                pump.start()
            self._started = True
            # Everything built so far lives for the whole show: keep it out of the
            # cyclic collector's scans, which otherwise stall the loop now and then.
            gc.freeze()
            self.loop.start()
        except BaseException:
            self.stop()
            raise

    def _start_sink(self, sink: Sink, ctx: SinkContext) -> None:
        """Start one sink; one that fails unexpectedly is left out and shown as a fault."""
        try:
            sink.start(ctx)
        except PuppetError:
            raise  # what the config asks cannot be served (a rig without the output's joints)
        except Exception as exc:
            log.error("sink %s failed to start: %s", sink.name, exc)
            self.sinks.remove(sink)
            reason = f"failed to start: {type(exc).__name__}: {exc}"
            name, kind, now = sink.name, type(sink).__name__, self.clock.now()
            self._unstarted.append(OutputStatus(name, kind, Health.FAULT, now, reason, 1, 0))

    def _tick(self, now: float) -> None:
        if now >= self._next_status:
            self._next_status = now + STATUS_PERIOD_S
            self.devices = tuple(p.status() for p in self.pumps)
            self.pipeline.devices = self.devices
            self.outputs = self.output_statuses()
        tick = self.pipeline.step(now)
        stats = self.loop.stats
        times = self.pipeline.times
        stats.stage("mapping", times.mapping)
        stats.stage("ik", times.ik)
        stats.stage("fk", times.fk)
        t0 = time.perf_counter()
        self._fan_out(tick)
        stats.stage("sinks", time.perf_counter() - t0)

    def _fan_out(self, tick: Tick) -> None:
        self.mailbox.put(tick)
        for sink in self.sinks:
            try:
                sink.consume(tick)
            except Exception as exc:  # a sink's failure is reported; the loop keeps running
                n = self.sink_errors.get(sink.name, 0) + 1
                self.sink_errors[sink.name] = n
                if n == 1 or n % 1000 == 0:
                    log.error("sink %s failed (%d times): %s", sink.name, n, exc)

    def wait(self, duration_s: float | None = None, stop: threading.Event | None = None) -> None:
        """Block until ``duration_s`` passes, ``stop`` is set, or the loop dies."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while self.loop.running:
            remaining = 0.2 if end is None else min(0.2, end - time.monotonic())
            if remaining <= 0:
                break
            if stop is not None and stop.wait(remaining):
                break
            if stop is None:
                time.sleep(remaining)

    def run(
        self, duration_s: float | None = None, stop: threading.Event | None = None
    ) -> dict[str, Any]:
        self.start()
        try:
            self.wait(duration_s, stop)
        finally:
            self.stop()
        if self.loop.error is not None:
            raise self.loop.error
        return self.summary()

    def stop(self) -> None:
        """Stop the loop, close devices, flush sinks, stop mocks. Idempotent."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        self.loop.stop()
        self.devices = tuple(p.status() for p in self.pumps)  # as they were while running
        self.outputs = self.output_statuses()
        for pump in self.pumps:
            pump.stop()
        for sink in self.sinks:
            try:
                sink.close()
            except Exception as exc:
                log.error("sink %s failed to close: %s", sink.name, exc)
        for name, mock in reversed(self._mocks):
            try:
                mock.stop()
            except Exception as exc:
                log.error("mock %s failed to stop: %s", name, exc)
            mockhub.withdraw(name)
        self.outputs = self.output_statuses()  # closing flushes: a take may fail there too

    def output_statuses(self) -> tuple[OutputStatus, ...]:
        """Health of every sink that reports one, and of any whose ``consume`` raised."""
        out = list(self._unstarted)
        for sink in self.sinks:
            status = sink_health(sink)
            failures = self.sink_errors.get(sink.name, 0)
            if status is None and failures:
                status = OutputStatus(
                    sink.name, type(sink).__name__, Health.FAULT, 0.0,
                    f"failed {failures} times in consume", failures, 0,
                )  # fmt: skip
            if status is not None:
                out.append(status)
        return tuple(out)

    def takes(self) -> list[dict[str, Any]]:
        """Every take any recorder wrote or tried to, with its state."""
        return [take for sink in self.sinks for take in getattr(sink, "takes", lambda: [])()]

    def exit_code(self) -> int:
        """1 when a take failed (the show went on, but a recording is incomplete), else 0."""
        return 1 if any(t.get("state") == "failed" for t in self.takes()) else 0

    def summary(self) -> dict[str, Any]:
        return {
            "loop": self.loop.stats.summary(),
            "devices": [
                d.as_dict() for d in (self.devices or tuple(p.status() for p in self.pumps))
            ],
            "outputs": [o.as_dict() for o in (self.outputs or self.output_statuses())],
            "takes": self.takes(),
            "sink_errors": dict(self.sink_errors),
            # stations' clock offsets and round trips (driver = "station")
            "clocks": {
                p.name: status()
                for p in self.pumps
                if callable(status := getattr(p.driver, "clock_status", None))
            },
        }
