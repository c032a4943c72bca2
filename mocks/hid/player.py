"""What a mock HID device sends: a real recording with its timing, or a script.

Bundled devices (real captures, see recordings/README.md):
``ps3`` and ``wbuzz`` are recordings (descriptor + timed reports); ``ds4`` and
``asus`` are descriptors only, for scripted play.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from puppet.drivers.hid.channels import plan_channels
from puppet.drivers.hid.decoder import CompiledReport, Decoder, Slot
from puppet.drivers.hid.descriptor import parse_descriptor
from puppet.drivers.hid.profiles import find_profile
from puppet.drivers.hid.recording import Recording, load_descriptor_source, read_recording
from puppet.mocks.control import ControlFile
from puppet.mocks.hid.device import DeviceInfo, MockHidDevice
from puppet.mocks.hid.encode import denormalize, encode, rest_value
from puppet.threads import name_this_thread

RECORDINGS = Path(__file__).parent / "recordings"

# name → (file, vendor id, product id, product string)
BUNDLED: dict[str, tuple[str, int, int, str]] = {
    "ps3": ("sony-ps3-controller_054c_0268.hid", 0x054C, 0x0268, "Sony PLAYSTATION(R)3 Controller"),
    "wbuzz": ("namtai-wbuzz_054c_1000.hid", 0x054C, 0x1000, "Namtai Wbuzz"),
    "ds4": ("sony-ds4-usb_054c_09cc.rdesc", 0x054C, 0x09CC, "Wireless Controller"),
    "asus": ("asus-gamepad.rdesc", 0x0B05, 0x0000, "Asus Gamepad"),
}


def bundled_path(name: str) -> Path:
    if name not in BUNDLED:
        raise KeyError(f"no bundled HID device {name!r} (known: {', '.join(sorted(BUNDLED))})")
    return RECORDINGS / BUNDLED[name][0]


def load_bundled(name: str) -> Recording:
    """A bundled device as a Recording (descriptor-only ones have no events)."""
    file, vid, pid, product = BUNDLED[name]
    path = bundled_path(name)
    if file.endswith(".hid"):
        rec = read_recording(path)
    else:
        rec = Recording(path.read_bytes())
    rec.vendor_id, rec.product_id, rec.name = vid, pid, rec.name or product
    return rec


def load_any(source: str | Path) -> Recording:
    """A bundled name, a hid-recorder file, or a descriptor file/hex."""
    if isinstance(source, str) and source in BUNDLED:
        return load_bundled(source)
    descriptor, rec = load_descriptor_source(str(source))
    return rec if rec is not None else Recording(descriptor)


def make_device(rec: Recording, path: bytes, serial: str = "", product: str = "") -> MockHidDevice:
    desc = parse_descriptor(rec.descriptor)
    page, usage = 0, 0
    if desc.applications:
        page, usage = desc.applications[0] >> 16, desc.applications[0] & 0xFFFF
    info = DeviceInfo(
        path=path,
        vendor_id=rec.vendor_id,
        product_id=rec.product_id,
        serial_number=serial,
        product_string=product or rec.name,
        usage_page=page,
        usage=usage,
    )
    return MockHidDevice(rec.descriptor, info)


@dataclass(frozen=True)
class Wave:
    """A scripted control: ``offset + amplitude * shape((t / period_s) + phase)``."""

    shape: Literal["sine", "triangle", "square", "saw", "constant"] = "sine"
    period_s: float = 4.0
    amplitude: float = 1.0
    offset: float = 0.0
    phase: float = 0.0  # in periods

    def at(self, t: float) -> float:
        u = t / self.period_s + self.phase if self.period_s > 0 else self.phase
        frac = u - math.floor(u)
        if self.shape == "sine":
            s = math.sin(2 * math.pi * u)
        elif self.shape == "triangle":
            s = 4 * abs(frac - 0.5) - 1
        elif self.shape == "square":
            s = 1.0 if frac < 0.5 else -1.0
        elif self.shape == "saw":
            s = 2 * frac - 1
        else:
            s = 0.0
        return self.offset + self.amplitude * s


def replay_events(
    rec: Recording, speed: float = 1.0, loop: bool = True
) -> Iterator[tuple[float, bytes]]:
    """The recording's reports at their times (seconds from start), looped without a jump in time."""
    if not rec.events:
        return
    t0 = rec.events[0][0]
    gaps = [b[0] - a[0] for a, b in zip(rec.events, rec.events[1:])]
    period = rec.events[-1][0] - t0 + (sum(gaps) / len(gaps) if gaps else 0.01)
    base = 0.0
    while True:
        for t, data in rec.events:
            yield (base + t - t0) / speed, data
        if not loop:
            return
        base += period


def script_events(
    rec: Recording, script: Mapping[str, Wave], rate_hz: float, profile: str = "auto"
) -> Iterator[tuple[float, bytes]]:
    """Reports at ``rate_hz`` with the named channels following their waves, the rest at rest."""
    decoder = Decoder(parse_descriptor(rec.descriptor))
    plans = plan_channels(decoder, find_profile(profile, rec.vendor_id, rec.product_id), True)
    targets: list[tuple[CompiledReport, dict[Slot, Wave], list[int]]] = []
    known: set[str] = set()
    for rid, plan in plans.items():
        compiled = decoder.reports[rid]
        kinds = {s.index: s for s in plan.slots}  # the profile's reading (triggers 0..1)
        slots = [kinds.get(s.index, s) for s in compiled.slots]
        waves = {s: script[n] for s, n in zip(plan.slots, plan.names) if n in script}
        known.update(plan.names)
        targets.append((compiled, waves, [rest_value(s) for s in slots]))
    unknown = sorted(set(script) - known)
    if unknown:
        raise KeyError(
            f"script names {unknown} are not channels of this device (have: {sorted(known)})"
        )
    # The still slots never change: encode them once, then OR in the moving ones
    # (a fraction of the per-report work, on a thread that shares the loop's GIL).
    fast = []
    for compiled, waves, rest in targets:
        still = list(rest)
        for slot in waves:
            still[slot.index] = 0
        base = int.from_bytes(encode(compiled, still), "little")
        moving = [
            (
                slot,
                wave,
                (1 << compiled.slots[slot.index].size) - 1,
                compiled.slots[slot.index].bit_offset,
            )
            for slot, wave in waves.items()
        ]
        fast.append((compiled.length, base, moving))
    k = 0
    while True:
        t = k / rate_hz
        for length, base, moving in fast:
            word = base
            for slot, wave, mask, shift in moving:
                word |= (denormalize(slot, wave.at(t)) & mask) << shift
            yield t, word.to_bytes(length, "little")
        k += 1


def control_events(
    rec: Recording,
    control: ControlFile,
    device: MockHidDevice,
    rate_hz: float,
    profile: str = "auto",
) -> Iterator[tuple[float, bytes]]:
    """Reports at ``rate_hz`` with the channels the control file names where it puts them.

    ``"unplugged": true`` in the file unplugs ``device`` until it is set back.
    """
    decoder = Decoder(parse_descriptor(rec.descriptor))
    plans = plan_channels(decoder, find_profile(profile, rec.vendor_id, rec.product_id), True)
    reports = []
    for rid, plan in plans.items():
        compiled = decoder.reports[rid]
        kinds = {s.index: s for s in plan.slots}
        slots = [kinds.get(s.index, s) for s in compiled.slots]
        names = {s.index: n for s, n in zip(plan.slots, plan.names)}
        reports.append((compiled, slots, names))
    k = 0
    while True:
        unplugged = control.unplugged
        if unplugged and device.present:
            device.unplug()
        elif not unplugged and not device.present:
            device.replug()
        for compiled, slots, names in reports:
            raw = []
            for slot in slots:
                name = names.get(slot.index)
                value = control.value(name, math.nan) if name else math.nan
                raw.append(rest_value(slot) if math.isnan(value) else denormalize(slot, value))
            yield k / rate_hz, encode(compiled, raw)
        k += 1


class Player:
    """Pushes timed reports into a device from its own thread."""

    def __init__(
        self,
        device: MockHidDevice,
        events: Iterator[tuple[float, bytes]],
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.device = device
        self.events = events
        self.clock = clock
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hid-mock-player", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def _run(self) -> None:
        name_this_thread()
        start = self.clock()
        for t, data in self.events:
            delay = start + t - self.clock()
            if delay > 0 and self._stop.wait(delay):
                return
            if self._stop.is_set():
                return
            self.device.push(data)
            self.sent += 1
