"""``driver = "serial"``: a sensor board on a serial line.

Protocols: ``csv`` (``t,v1,v2,…``), ``keyvalue`` (``a0=512 a1=300``) and
``binary`` (sync, length, fixed payload, checksum). Garbage is skipped and
counted; a vanished port raises :class:`DriverError` so the pump reconnects,
re-resolving by-id links and globs. Channel ids are ``<device>/<field>``.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from typing import Any

from puppet.clock import Clock
from puppet.driver import DriverBase, Found, NoiseWatch, Scope, probe_serial_ports
from puppet.drivers.serial_board.options import ChannelScale, SerialOptions
from puppet.drivers.serial_board.port import detect, open_port, resolve
from puppet.drivers.serial_board.protocols import (
    BinaryParser,
    CsvParser,
    KeyValueParser,
    LineParser,
)
from puppet.errors import DriverError
from puppet.types import ChannelSpec, Health, Sample

PORT_TIMEOUT_S = 0.05
MIN_STALE_S = 0.05
DEFAULT_STALE_S = 0.5
BAD_HOLD_S = 1.0


class SerialBoardDriver(DriverBase):
    Options = SerialOptions
    options: SerialOptions

    def __init__(self, name: str, options: SerialOptions, clock: Clock) -> None:
        super().__init__(name, options, clock)
        self.parser: LineParser | BinaryParser = self._make_parser()
        self._scales: dict[str, ChannelScale] = {c.name: c for c in options.channels}
        self._ids: dict[str, str] = {}
        self._specs: list[ChannelSpec] = []
        self._ser: Any = None
        self._port_timeout = PORT_TIMEOUT_S
        self._settle_until = -math.inf
        self._last_counter: int | None = None
        self._bad_seen = 0
        self._bad_at = -math.inf
        self.noise = NoiseWatch(clock)
        self.path = ""
        self.drops = 0
        self.records = 0
        for name_ in self._declared_names():
            self._channel(name_)

    def _make_parser(self) -> LineParser | BinaryParser:
        o = self.options
        if o.protocol == "binary":
            assert o.binary is not None
            return BinaryParser(o.binary)
        if o.protocol == "keyvalue":
            return KeyValueParser(o.assign, o.pair_separator, o.max_line, o.fields)
        return CsvParser(o.fields, o.separator, o.max_line)

    def _declared_names(self) -> list[str]:
        o = self.options
        if o.protocol == "binary" and o.binary is not None:
            names = [f.name for f in o.binary.fields]
        else:
            names = [f for f in o.fields if f != "_"]
        names += [c.name for c in o.channels if c.name not in names]
        return [n for n in names if n != o.time_field]

    def _channel(self, local: str) -> str:
        cid = self._ids.get(local)
        if cid is None:
            cid = self._ids[local] = self.channel_id(local)
            scale = self._scales.get(local)
            rate = self.options.rate_hz
            self._specs.append(
                ChannelSpec(
                    cid,
                    unit=scale.unit if scale else "",
                    minimum=scale.min if scale and scale.min is not None else -math.inf,
                    maximum=scale.max if scale and scale.max is not None else math.inf,
                    rate_hz=rate,
                    stale_after_s=max(5.0 / rate, MIN_STALE_S) if rate else DEFAULT_STALE_S,
                )
            )
        return cid

    def channels(self) -> Sequence[ChannelSpec]:
        return self._specs

    # -- lifecycle -------------------------------------------------------

    def open(self) -> None:
        self.path = resolve(self.options.port)
        self._ser = open_port(self.path, self.options.baudrate, PORT_TIMEOUT_S, self.options.dtr)
        self._port_timeout = PORT_TIMEOUT_S
        self.parser.resync()
        self._last_counter = None
        self._settle_until = self.clock.now() + self.options.settle_s
        self.noise.reset()
        super().open()

    def _close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            # Closing a vanished port may fail; it is gone either way.
            with contextlib.suppress(Exception):
                ser.close()

    # -- reading ---------------------------------------------------------

    def read(self, timeout: float) -> Sequence[Sample]:
        ser = self._ser
        if ser is None:
            raise DriverError(f"{self.name}: not open")
        data = self._read_bytes(ser, timeout)
        now = self.clock.now()
        if not data:
            return []
        if now < self._settle_until:
            self.parser.resync()  # boot banner and half lines: not data
            return []
        records = self.parser.feed(data)
        if records:
            self.noise.good(now)
        return self._samples(records, now)

    def _read_bytes(self, ser: Any, timeout: float) -> bytes:
        import serial

        try:
            if abs(timeout - self._port_timeout) > 1e-3:
                ser.timeout = timeout
                self._port_timeout = timeout
            waiting = ser.in_waiting
            return bytes(ser.read(waiting or 1))
        except (serial.SerialException, OSError) as exc:
            raise DriverError(f"{self.name}: {self.path}: {exc}") from exc

    def _samples(self, records: list[list[tuple[str, float]]], now: float) -> list[Sample]:
        o = self.options
        time_field, counter = o.time_field, o.counter
        out: list[Sample] = []
        for record in records:
            self.records += 1
            device_time = None
            for key, value in record:
                if key == time_field:
                    device_time = value * o.time_scale
                    break
            for key, value in record:
                if key == time_field:
                    continue
                if key == counter:
                    self._count(int(value))
                scale = self._scales.get(key)
                if scale is not None:
                    value = value * scale.scale + scale.offset
                out.append(Sample(self._channel(key), float(value), device_time, now))
        return out

    def _count(self, value: int) -> None:
        if self._last_counter is not None:
            self.drops += (value - self._last_counter - 1) % self.options.counter_modulus
        self._last_counter = value

    # -- health ----------------------------------------------------------

    def health(self) -> tuple[Health, str] | None:
        now = self.clock.now()
        bad, skipped = self.parser.bad, self.parser.skipped
        if bad + skipped != self._bad_seen:
            self._bad_seen = bad + skipped
            self._bad_at = now
            self.noise.bad(now)
        what = "lines" if isinstance(self.parser, LineParser) else "frames"
        noise_s = self.noise.only_noise_s()
        if noise_s is not None:
            return (
                Health.FAULT,
                f"only line noise for {noise_s:.1f} s ({bad} bad {what}, {skipped} bytes "
                "skipped): check the baud rate and the protocol",
            )
        if now - self._bad_at <= BAD_HOLD_S:
            return (
                Health.OK,
                f"resynced: {bad} bad {what}, {skipped} bytes skipped, {self.drops} dropped",
            )
        return None

    @classmethod
    def detect(cls) -> list[str]:
        return detect()

    @classmethod
    def discover(cls, scope: Scope) -> list[Found]:
        """Boards streaming on a serial port, recognised by listening (never writing)."""
        from puppet.drivers.serial_board.probe import probe

        return probe_serial_ports(scope, lambda port, info: probe(port, scope.listen_s, info))
