"""``driver = "can"``: sensors on a CAN bus through any python-can interface.

Frames are decoded three ways, all into one table keyed by frame id: DBC
messages (cantools), inline TOML layouts, CANopen TPDOs (canopen + EDS).
Channel ids are ``<device>/<message>/<signal>``.

Faults: error frames are counted; error-passive and bus-off report
``fault``; bus-off and a failed recv (or Notifier) re-create the bus, at most
``max_bus_restarts`` times per ``restart_window_s`` before raising
:class:`DeviceFault`. A message missing for ``stale_cycles`` cycles makes the
device ``stale`` (named in the detail); gaps in a counter signal count drops.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Sequence

from puppet import mockhub
from puppet.clock import Clock
from puppet.driver import DriverBase, Found, Scope
from puppet.drivers.can.bus_errors import BusCondition, classify, from_bus_state
from puppet.drivers.can.frames import FrameSpec, layout_spec
from puppet.drivers.can.layout import SignalField
from puppet.drivers.can.link import BusLink
from puppet.drivers.can.options import CanOptions, InlineMessage
from puppet.errors import DeviceFault, DriverError
from puppet.types import ChannelSpec, Health, Sample

STATE_POLL_S = 0.5
DEFAULT_STALE_S = 0.25


class CanDriver(DriverBase):
    Options = CanOptions
    options: CanOptions

    def __init__(self, name: str, options: CanOptions, clock: Clock) -> None:
        super().__init__(name, options, clock)
        self._specs: list[FrameSpec] | None = None
        self._channels: list[ChannelSpec] | None = None
        self._by_key: dict[tuple[int, bool], FrameSpec] = {}
        self._link: BusLink | None = None
        self._restart_times: collections.deque[float] = collections.deque()
        self._condition = BusCondition.ACTIVE
        self._condition_since = -math.inf
        self._last_error_at = -math.inf
        self._last_error = ""
        self._fault_detail = ""
        self._fault_until = -math.inf
        self._next_state_poll = 0.0
        self.error_frames = 0
        self.unknown_frames = 0
        self.frames = 0
        self.restarts = 0

    # -- frame table -----------------------------------------------------

    def specs(self) -> list[FrameSpec]:
        if self._specs is None:
            self._specs = self._compile()
            for spec in self._specs:
                if spec.key in self._by_key:
                    raise DriverError(f"{self.name}: frame id {spec.frame_id:#x} is decoded twice")
                self._by_key[spec.key] = spec
                prefix = spec.name
                spec.channel_ids = [self.channel_id(f"{prefix}/{s.name}") for s in spec.signals]
        return self._specs

    def _compile(self) -> list[FrameSpec]:
        opts = self.options
        specs = [_inline_spec(m) for m in opts.layout]
        if opts.dbc is not None:
            from puppet.drivers.can.dbc import dbc_spec, load_dbc

            db = load_dbc(opts.dbc, strict=opts.dbc_strict)
            specs += [dbc_spec(db, pick) for pick in opts.messages]
        if opts.canopen is not None:
            from puppet.drivers.can.canopen_pdo import tpdo_specs

            specs += tpdo_specs(opts.canopen)
        return specs

    def channels(self) -> Sequence[ChannelSpec]:
        if self._channels is None:
            self._channels = self._channel_specs()
        return self._channels

    def _channel_specs(self) -> list[ChannelSpec]:
        out = []
        for spec in self.specs():
            rate = 1.0 / spec.cycle_s if spec.cycle_s else None
            stale = self._stale_limit(spec) if spec.cycle_s else DEFAULT_STALE_S
            for cid, sig in zip(spec.channel_ids, spec.signals):
                out.append(
                    ChannelSpec(
                        cid,
                        unit=sig.unit,
                        minimum=-math.inf if sig.minimum is None else sig.minimum,
                        maximum=math.inf if sig.maximum is None else sig.maximum,
                        rate_hz=rate,
                        stale_after_s=stale,
                        description=f"{spec.name} ({spec.frame_id:#x})",
                    )
                )
        return out

    @property
    def drops(self) -> int:
        return sum(s.drops for s in self.specs())

    # -- lifecycle -------------------------------------------------------

    def open(self) -> None:
        self.specs()
        self._link = self._connect()
        now = self.clock.now()
        for spec in self.specs():
            spec.last_seen = now  # staleness counts from open, not from never
            spec.last_counter = None
        self._set_condition(BusCondition.ACTIVE, now)
        super().open()
        self._start_canopen()

    def _connect(self) -> BusLink:
        opts = self.options
        channel = mockhub.resolve(opts.channel)
        try:
            return BusLink.connect(opts.interface, channel, opts.bitrate, opts.bus, opts.reader)
        except (OSError, ValueError, ImportError) as exc:
            raise DriverError(
                f"{self.name}: cannot open {opts.interface} {channel}: {exc}"
            ) from exc
        except Exception as exc:  # can.CanError and interface-specific errors
            raise DriverError(
                f"{self.name}: cannot open {opts.interface} {channel}: {exc}"
            ) from exc

    def _start_canopen(self) -> None:
        co = self.options.canopen
        if co is None or not co.nmt_start or self._link is None:
            return
        import can

        # NMT "start remote node" (CiA 301): command 0x01, node id.
        msg = can.Message(arbitration_id=0x000, data=[0x01, co.node_id], is_extended_id=False)
        try:
            self._link.send(msg)
        except (
            Exception
        ) as exc:  # a listen-only interface cannot send; the node may be started already
            self._last_error = f"NMT start not sent: {exc}"

    def _close(self) -> None:
        if self._link is not None:
            link, self._link = self._link, None
            link.close()

    # -- reading ---------------------------------------------------------

    def read(self, timeout: float) -> Sequence[Sample]:
        link = self._link
        if link is None:
            raise DriverError(f"{self.name}: not open")
        if link.failed.is_set():
            self._restart(f"bus failed: {link.failure}")
        elif self._condition is BusCondition.BUS_OFF:
            self._restart("bus-off")
        link = self._link
        assert link is not None
        frames = link.drain(timeout)
        now = self.clock.now()
        if now >= self._next_state_poll:
            self._poll_state(link, now)
        use_ts = self.options.timestamps == "interface"
        samples: list[Sample] = []
        by_key = self._by_key
        for msg in frames:
            if msg.is_error_frame:
                self._on_error_frame(msg, now)
                continue
            spec = by_key.get((msg.arbitration_id, msg.is_extended_id))
            if spec is None:
                self.unknown_frames += 1
                continue
            try:
                values = spec.decode(msg.data)
            except Exception:  # a malformed payload must not stop the bus
                self.unknown_frames += 1
                continue
            spec.count(values)
            spec.frames += 1
            spec.last_seen = now
            device_time = msg.timestamp if use_ts and msg.timestamp else None
            # Absent multiplexed signals decode as NaN, and a float signal can carry
            # NaN or inf: neither is a reading, the channel keeps its last value.
            samples.extend(
                Sample(cid, v, device_time, now)
                for cid, v in zip(spec.channel_ids, values)
                if math.isfinite(v)
            )
        self.frames += len(frames)
        return samples

    def _restart(self, why: str) -> None:
        """Re-create the bus, bounded; beyond the bound the device is at fault."""
        now = self.clock.now()
        window = self.options.restart_window_s
        while self._restart_times and now - self._restart_times[0] > window:
            self._restart_times.popleft()
        if len(self._restart_times) >= self.options.max_bus_restarts:
            raise DeviceFault(
                f"{why}; gave up after {len(self._restart_times)} bus restarts in {window:g} s"
            )
        self._restart_times.append(now)
        self.restarts += 1
        if self._link is not None:
            self._link.close()
            self._link = None
        try:
            self._link = self._connect()
        except DriverError as exc:
            self._open = False  # the pump's close() must not close twice
            raise DriverError(f"{why}; bus re-creation failed: {exc}") from exc
        self._set_condition(BusCondition.ACTIVE, now)
        # Report the fault for a while even though frames flow again.
        self._fault_detail = f"{why}: bus re-created ({self.restarts} restarts)"
        self._fault_until = now + self.options.error_hold_s
        self._start_canopen()

    def _on_error_frame(self, msg: object, now: float) -> None:
        self.error_frames += 1
        self._last_error_at = now
        condition = classify(msg)
        cls = getattr(msg, "arbitration_id", 0)
        self._last_error = condition.value if condition else f"error frame class {cls:#x}"
        if condition is not None:
            self._set_condition(condition, now)

    def _poll_state(self, link: BusLink, now: float) -> None:
        self._next_state_poll = now + STATE_POLL_S
        try:
            state = link.bus.state
        except Exception:  # interfaces without state reporting
            return
        condition = from_bus_state(state)
        if condition is not BusCondition.ACTIVE and condition is not self._condition:
            self._set_condition(condition, now)

    def _set_condition(self, condition: BusCondition, now: float) -> None:
        self._condition = condition
        self._condition_since = now

    # -- health ----------------------------------------------------------

    def health(self) -> tuple[Health, str] | None:
        now = self.clock.now()
        hold = self.options.error_hold_s
        errors = f"{self.error_frames} error frames"
        if self._condition is BusCondition.BUS_OFF:
            return Health.FAULT, f"bus-off ({errors})"
        if self._condition is BusCondition.PASSIVE:
            if now - self._last_error_at <= hold:
                return Health.FAULT, f"error-passive ({errors})"
            self._condition = BusCondition.ACTIVE  # quiet for a while: recovered
        if now < self._fault_until:
            return Health.FAULT, self._fault_detail
        stale = self._stale_messages(now)
        if stale:
            return Health.STALE, "no frames for: " + ", ".join(stale)
        if now - self._last_error_at <= hold:
            return Health.OK, f"{errors} (last: {self._last_error})"
        return None

    def _stale_limit(self, spec: FrameSpec) -> float:
        cycle = spec.cycle_s or 0.0
        return max(self.options.stale_cycles * cycle, self.options.min_stale_s)

    def _stale_messages(self, now: float) -> list[str]:
        out = []
        for spec in self.specs():
            if spec.cycle_s and now - spec.last_seen > self._stale_limit(spec):
                out.append(f"{spec.name} (cycle {spec.cycle_s * 1000:g} ms)")
        return out

    @classmethod
    def detect(cls) -> list[str]:
        """SocketCAN interfaces (ARPHRD_CAN = 280) present on this machine."""
        from pathlib import Path

        found = []
        for dev in sorted(Path("/sys/class/net").glob("*")):
            try:
                if (dev / "type").read_text().strip() == "280":
                    found.append(f"socketcan:{dev.name}")
            except OSError:
                continue
        return found

    # python-can backends that can list their channels without a vendor DLL hanging
    DETECT_INTERFACES = ("socketcan", "pcan", "kvaser", "gs_usb", "cantact", "ixxat", "vector")

    @classmethod
    def discover(cls, scope: Scope) -> list[Found]:
        """CAN channels python-can can see, plus SocketCAN links it may miss (down ones)."""
        found: dict[tuple[str, str], Found] = {}
        if not scope.system:
            return []
        try:
            import can

            configs = can.detect_available_configs(interfaces=list(cls.DETECT_INTERFACES))
        except Exception:  # python-can missing or a backend failing: sysfs below still works
            configs = []
        for c in configs:
            interface, channel = str(c.get("interface", "")), str(c.get("channel", ""))
            found[(interface, channel)] = Found(
                "can", f"{interface} {channel}", f"{interface}:{channel}",
                options={"interface": interface, "channel": channel},
                details={k: str(v) for k, v in c.items()},
            )  # fmt: skip
        for entry in cls.detect():
            channel = entry.split(":", 1)[1]
            if ("socketcan", channel) not in found:
                found[("socketcan", channel)] = Found(
                    "can", f"socketcan {channel}", entry,
                    options={"interface": "socketcan", "channel": channel},
                    hints=[f"link is down? `sudo ip link set {channel} up type can bitrate 1000000`"],
                )  # fmt: skip
        return list(found.values())


def _inline_spec(m: InlineMessage) -> FrameSpec:
    fields = [
        SignalField(
            name=s.name,
            start=s.start,
            length=s.length,
            little_endian=s.byte_order == "little_endian",
            signed=s.signed,
            is_float=s.float_,
            scale=s.scale,
            offset=s.offset,
            unit=s.unit,
            minimum=s.min,
            maximum=s.max,
        )
        for s in m.signals
    ]
    cycle_s = m.cycle_ms / 1000.0 if m.cycle_ms else None
    return layout_spec(m.name, m.id, m.extended, m.length, fields, cycle_s, m.counter)
