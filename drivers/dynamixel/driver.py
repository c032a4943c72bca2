"""Dynamixel encoder driver: a waldo's servos (torque off) as joint-angle channels.

One driver reads one port (configure one device per port: the pump gives each
its own thread, so several ports read in parallel). Each cycle reads Present
Position (and optionally velocity and current) of every servo with Fast Sync
Read when the models allow it, Sync Read when they share a model, Bulk Read
otherwise. Replies are validated here (see :mod:`drivers.dynamixel.link`);
a servo that fails is retried alone, goes stale after ``misses_to_stale``
failures in a row and is probed every ``retry_s`` while the rest of the bus
keeps reading. A hardware alert (error bit 7) reads Hardware Error Status and
puts that servo, and the device's health, in ``fault``.

Channels: ``<name>/<id>/position`` (rad), ``/velocity`` (rad/s), ``/current`` (A).

The parts: :mod:`~drivers.dynamixel.options` (the config),
:mod:`~drivers.dynamixel.servo` (per-servo state), :mod:`~drivers.dynamixel.cycles`
(the read-cycle strategies) and :mod:`~drivers.dynamixel.lifecycle` (discovery,
probing); this module paces the cycles and owns the port.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

from puppet.clock import Clock
from puppet.driver import DriverBase, Found, Scope, probe_serial_ports
from puppet.drivers.dynamixel.cycles import ReadCycle, make_cycle
from puppet.drivers.dynamixel.lifecycle import discover, probe
from puppet.drivers.dynamixel.link import Link, LinkError
from puppet.drivers.dynamixel.models import MODELS
from puppet.drivers.dynamixel.options import FIELDS, DynamixelOptions, JointCalibration, parse_ids
from puppet.drivers.dynamixel.port import open_port_handler, resolve_port, warn_latency
from puppet.drivers.dynamixel.servo import Servos, _sample
from puppet.errors import DriverError
from puppet.types import ChannelSpec, Health, Sample

__all__ = ["FIELDS", "DynamixelDriver", "DynamixelOptions", "JointCalibration", "_sample"]


class DynamixelDriver(DriverBase):
    Options = DynamixelOptions

    @classmethod
    def tick_scale(cls, model: str) -> tuple[float, float] | None:
        """(ticks at the model's centre, ticks per turn) of a named model; None for "auto"."""
        m = MODELS.get(model)
        return None if m is None else (float(m.center), float(m.ticks_per_rev))

    def __init__(self, name: str, options: DynamixelOptions, clock: Clock) -> None:
        super().__init__(name, options, clock)
        self.ids = parse_ids(options.ids)
        self.fields = options.fields
        self.servos = Servos(name, options, clock)
        self.link: Link | None = None
        self.method = ""
        self.cycles = 0
        self._handler: Any = None
        self._reader: ReadCycle | None = None
        self._next_due = 0.0

    def channels(self) -> list[ChannelSpec]:
        units = {"position": "rad", "velocity": "rad/s", "current": "A"}
        rate = self.options.rate_hz or None
        stale = max(0.25, 5.0 / self.options.rate_hz) if self.options.rate_hz else 0.25
        return [
            ChannelSpec(
                self.channel_id(f"{i}/{f}"),
                units[f],
                rate_hz=rate,
                stale_after_s=stale,
                description=f"Dynamixel ID {i} {f}",
            )
            for i in self.ids
            for f in self.fields
        ]

    # -- lifecycle -----------------------------------------------------------------
    def open(self) -> None:
        o = self.options
        path = resolve_port(o.port, o.serial, Path(o.by_id_dir))
        warn_latency(path)
        self._handler = open_port_handler(path, o.baud, o.latency_timer_ms)
        self.link = Link(self._handler, o.baud, o.latency_timer_ms)
        try:
            self.method = discover(
                self.link, self.servos, self.ids, lambda i, f: self.channel_id(f"{i}/{f}")
            )
            self._reader = make_cycle(self.method, self.link, self.servos)
        except BaseException:
            self._close_handler()
            raise
        super().open()

    def _link(self) -> Link:
        if self.link is None:
            raise DriverError(f"{self.name}: not open")
        return self.link

    def _close(self) -> None:
        self._close_handler()

    def _close_handler(self) -> None:
        handler, self._handler, self.link = self._handler, None, None
        self._reader = None
        if handler is not None:
            with contextlib.suppress(Exception):  # the port may be gone (EIO after a re-plug)
                handler.closePort()

    # -- reading -------------------------------------------------------------------
    def read(self, timeout: float) -> list[Sample]:
        if self.options.rate_hz > 0:
            now = self.clock.now()
            wait = self._next_due - now
            if wait > 0:
                self.clock.sleep(min(wait, timeout))
                if self.clock.now() < self._next_due:
                    return []
            period = 1.0 / self.options.rate_hz
            due = (self._next_due or now) + period  # the first cycle sets the pace
            self._next_due = max(due, self.clock.now())
        try:
            return self._cycle()
        except LinkError as exc:
            # a serial exception leaves the SDK's handler unusable: drop it, the pump reopens
            self._close_handler()
            self._open = False
            raise DriverError(f"{self.name}: {exc}") from exc

    def _cycle(self) -> list[Sample]:
        self.cycles += 1
        out: list[Sample] = []
        if self._reader is not None:
            self._reader.run(out, self._next_due)
        if self.clock.now() >= self.servos.probe_due:
            link = self._link()
            if self._reader is not None:
                self._reader.finish()
            probe(link, self.servos, out)
            if self.servos.dirty:
                self.servos.dirty = False
                self._reader = make_cycle(self.method, link, self.servos)
        return out

    @property
    def pipelined(self) -> bool:
        """Whether the next cycle's request is already on the wire."""
        return self._reader is not None and self._reader.inflight

    # -- health ----------------------------------------------------------------------
    def health(self) -> tuple[Health, str] | None:
        return self.servos.health()

    def servo_status(self) -> dict[int, dict[str, Any]]:
        """Per-servo counters and state (for tests and ``puppet devices``); reads only."""
        return self.servos.status()

    @classmethod
    def detect(cls) -> list[str]:
        try:
            return sorted(
                str(Path("/dev/serial/by-id") / n) for n in Path("/dev/serial/by-id").iterdir()
            )
        except OSError:
            return []

    discover_order = 1  # after the listening probes: ping only ports that stayed silent

    @classmethod
    def discover(cls, scope: Scope) -> list[Found]:
        """Buses answering a broadcast PING (harmless: it changes nothing on a servo)."""
        from puppet.drivers.dynamixel.probe import probe as ping_probe

        return probe_serial_ports(scope, ping_probe)
