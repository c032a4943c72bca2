"""``driver = "midi"``: a MIDI input port through mido (python-rtmidi on a real system).

Channels (values normalised; ``<d>`` is the device name):

* ``<d>/cc/<n>``: controller ``n`` in 0..1 (``value / 127``); a controller
  listed in ``cc14`` is a 14-bit pair (MSB ``n``, LSB ``n + 32``) in 0..1
  (``/ 16383``), updated at the LSB as the MIDI spec pairs them;
* ``<d>/nrpn/<p>`` and ``<d>/rpn/<p>``: parameter ``p`` (14-bit number from
  CC 99/98 or 101/100) from Data Entry (CC 6, 38) in 0..1;
* ``<d>/note/<n>``: velocity in 0..1 (0 at note off), ``<d>/note/<n>/gate``
  1 while held, ``<d>/note/<n>/pressure`` polyphonic aftertouch;
* ``<d>/pressure`` channel aftertouch, ``<d>/pitch`` pitch bend in −1..1,
  ``<d>/program`` the last program change (an event; its number).

With ``split_channels`` every name gets the MIDI channel first
(``<d>/ch10/note/36``); otherwise ``channel`` picks one (0: all merged).
The port is matched by a case-insensitive substring of its name; a port that
vanishes takes the device offline and it reopens when the port is back.
"""

from __future__ import annotations

import contextlib
import os
import queue
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from puppet import mockhub
from puppet.clock import Clock
from puppet.config.schema import Where, opt
from puppet.driver import DriverBase, Found, Scope
from puppet.errors import DeviceNotFound, DriverError
from puppet.types import ChannelSpec, Sample

SCAN_S = 0.5  # how often the port list is checked for the open port


@dataclass(frozen=True)
class MidiOptions:
    port: str = opt("", doc="substring of the input port's name; 'mock:NAME' for a mock")
    backend: str = opt("", doc="mido backend module; empty: $MIDO_BACKEND or rtmidi")
    channel: int = opt(0, min=0, max=16, doc="MIDI channel 1-16 to read; 0: all")
    split_channels: bool = False
    cc14: tuple[int, ...] = ()  # controllers 0-31 sent as MSB/LSB pairs
    queue: int = opt(65536, min=16, max=10_000_000, doc="messages kept between reads")

    def check(self, where: Where) -> None:
        for i, cc in enumerate(self.cc14):
            if not 0 <= cc <= 31:
                raise where.key("cc14").index(i).error("a controller number 0..31 (the MSB)", cc)


class MidiDriver(DriverBase):
    Options = MidiOptions

    def __init__(self, name: str, options: MidiOptions, clock: Clock) -> None:
        super().__init__(name, options, clock)
        self._specs: dict[str, ChannelSpec] = {}
        self._queue: queue.Queue[tuple[Any, float]] = queue.Queue(options.queue)
        self._port: Any = None
        self._backend: Any = None
        self._port_name = ""
        self._next_scan = 0.0
        self.dropped = 0
        self._msb: dict[tuple[int, int], int] = {}  # (channel, cc) → MSB of a 14-bit pair
        self._param: dict[int, tuple[str, int, int]] = {}  # channel → (kind, msb, lsb)
        self._data_msb: dict[int, int] = {}
        self._cc14 = frozenset(options.cc14)
        self._lsb14 = frozenset(cc + 32 for cc in options.cc14)

    def channels(self) -> Sequence[ChannelSpec]:
        return tuple(self._specs.values())

    @classmethod
    def detect(cls) -> list[str]:
        try:
            import mido

            return [f"midi: {n}" for n in mido.get_input_names()]
        except Exception:  # no backend library or no system MIDI: nothing detected
            return []

    @classmethod
    def discover(cls, scope: Scope) -> list[Found]:
        """MIDI input ports of each backend (mido's default: rtmidi/ALSA)."""
        import mido

        found: list[Found] = []
        for name in scope.midi_backends:
            if not name and not scope.system:
                continue
            try:
                ports = mido.Backend(name or None, load=True).get_input_names()
            except Exception as exc:  # no rtmidi, no ALSA sequencer: say so, find the rest
                if name:
                    found.append(Found("midi", name, name, ok=False, hints=[str(exc)]))
                continue
            for port in ports:
                options: dict[str, object] = {"port": port}
                if name:
                    options["backend"] = name
                found.append(Found("midi", port, port, options=options,
                                   details={"backend": name or "default"}))  # fmt: skip
        return found

    def open(self) -> None:
        import mido

        where = mockhub.resolve(self.options.port)
        backend_name, wanted = self.options.backend, str(where)
        if isinstance(where, dict):  # a mock: its backend and port name
            backend_name, wanted = where["backend"], where["port"]
        self._backend = backend = mido.Backend(
            backend_name or None
        )  # None: $MIDO_BACKEND or rtmidi
        names = _input_names(backend)
        match = [n for n in names if wanted.lower() in n.lower()]
        if not match:
            raise DeviceNotFound(
                f"no MIDI input port matching {wanted!r} (ports: {', '.join(names) or 'none'})"
            )
        self._port_name = match[0]
        self._port = self._backend.open_input(self._port_name, callback=self._received)
        self._next_scan = time.monotonic() + SCAN_S
        super().open()

    def _received(self, message: Any) -> None:  # on the backend's thread
        item = (message, self.clock.now())
        try:
            self._queue.put_nowait(item)
        except queue.Full:  # drop the oldest: the newest state wins
            self.dropped += 1
            with contextlib.suppress(queue.Empty):
                self._queue.get_nowait()
            self._queue.put_nowait(item)

    def _close(self) -> None:
        if self._port is not None:
            self._port.close()
            self._port = None

    def read(self, timeout: float) -> Sequence[Sample]:
        if time.monotonic() >= self._next_scan:
            self._next_scan = time.monotonic() + SCAN_S
            if self._port_name not in self._backend.get_input_names():
                raise DriverError(f"MIDI port {self._port_name!r} went away")
        out: list[Sample] = []
        try:
            item = self._queue.get(timeout=timeout)
        except queue.Empty:
            return out
        while True:
            self._convert(*item, out)
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return out

    # -- messages → samples ------------------------------------------------------

    def _emit(self, ch: int, local: str, value: float, at: float, out: list[Sample]) -> None:
        if self.options.split_channels:
            local = f"ch{ch + 1}/{local}"
        channel = f"{self.name}/{local}"
        if channel not in self._specs:
            self._specs[channel] = ChannelSpec(channel, stale_after_s=None)
        out.append(Sample(channel, value, None, at))

    def _convert(self, m: Any, at: float, out: list[Sample]) -> None:
        kind = m.type
        ch = getattr(m, "channel", None)
        if ch is None:
            return  # clock, sysex, start/stop: not control values
        if self.options.channel and ch != self.options.channel - 1:
            return
        emit = self._emit
        if kind == "control_change":
            self._control(ch, m.control, m.value, at, out)
        elif kind == "note_on" or kind == "note_off":
            velocity = m.velocity if kind == "note_on" else 0
            emit(ch, f"note/{m.note}", velocity / 127, at, out)
            emit(ch, f"note/{m.note}/gate", 1.0 if velocity else 0.0, at, out)
        elif kind == "polytouch":
            emit(ch, f"note/{m.note}/pressure", m.value / 127, at, out)
        elif kind == "aftertouch":
            emit(ch, "pressure", m.value / 127, at, out)
        elif kind == "pitchwheel":
            emit(ch, "pitch", m.pitch / 8192 if m.pitch < 0 else m.pitch / 8191, at, out)
        elif kind == "program_change":
            emit(ch, "program", float(m.program), at, out)

    def _control(self, ch: int, cc: int, value: int, at: float, out: list[Sample]) -> None:
        if cc in (99, 101):  # NRPN / RPN parameter MSB
            kind = "nrpn" if cc == 99 else "rpn"
            self._param[ch] = (kind, value, self._param.get(ch, (kind, 0, 0))[2])
        elif cc in (98, 100):  # parameter LSB
            kind = "nrpn" if cc == 98 else "rpn"
            self._param[ch] = (kind, self._param.get(ch, (kind, 0, 0))[1], value)
        elif cc == 6 and ch in self._param:  # Data Entry MSB
            self._data_msb[ch] = value
            kind, msb, lsb = self._param[ch]
            self._emit(ch, f"{kind}/{msb << 7 | lsb}", (value << 7) / 16383, at, out)
        elif cc == 38 and ch in self._param:  # Data Entry LSB refines it
            kind, msb, lsb = self._param[ch]
            data = self._data_msb.get(ch, 0) << 7 | value
            self._emit(ch, f"{kind}/{msb << 7 | lsb}", data / 16383, at, out)
        elif cc in self._cc14:
            self._msb[(ch, cc)] = value
            self._emit(ch, f"cc/{cc}", (value << 7) / 16383, at, out)
        elif cc in self._lsb14:
            msb = self._msb.get((ch, cc - 32), 0)
            self._emit(ch, f"cc/{cc - 32}", (msb << 7 | value) / 16383, at, out)
        else:
            self._emit(ch, f"cc/{cc}", value / 127, at, out)


ALSA_SEQUENCER = "/dev/snd/seq"


def _input_names(backend: Any) -> list[str]:
    """The backend's input ports; a missing library or MIDI system is one clear line
    (:class:`DeviceNotFound`: offline, and tried again as for an unplugged device)."""
    rtmidi = backend.name.startswith("mido.backends.rtmidi")
    if rtmidi and sys.platform.startswith("linux") and backend.api in (None, "LINUX_ALSA"):
        if not os.path.exists(ALSA_SEQUENCER):  # rtmidi would print ALSA's own error each retry
            raise DeviceNotFound(
                f"no MIDI system: {ALSA_SEQUENCER} is absent (no ALSA sequencer) for {backend.name}"
            )
    try:
        backend.load()
    except ImportError as exc:
        hint = " (pip install python-rtmidi)" if rtmidi else ""
        raise DeviceNotFound(f"MIDI backend {backend.name} cannot load: {exc}{hint}") from None
    try:
        return list(backend.get_input_names())
    except Exception as exc:  # rtmidi's SystemError and the like: the system has no MIDI
        raise DeviceNotFound(f"no MIDI system for {backend.name}: {exc}") from None
