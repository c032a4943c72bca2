"""``HidDriver``: any joystick, gamepad or HID controller, through hidapi.

It reads the report descriptor from the device and decodes every input report
with a compiled :class:`~drivers.hid.decoder.Decoder`, so no per-model code is
needed; :mod:`drivers.hid.profiles` only renames channels of known pads.

The backend is a seam: the real ``hid`` module (hidapi's libusb/hidraw build),
``hidraw`` (hidapi's hidraw-only build), or the module-shaped object of a
running mock (``backend = "mock:pad"``, or ``path = "mock:pad"`` for that
mock's device), so the same driver code runs on hardware and in tests.

Hot-plug: a read error (unplug) raises ``OSError``; the pump closes the driver
and reopens it with back-off. Each open re-enumerates and rebinds to the same
device by serial number, else by path, so a pad that comes back on another
hidraw node keeps its channels.
"""

from __future__ import annotations

import importlib
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from puppet import mockhub
from puppet.clock import Clock
from puppet.config.schema import Where, opt
from puppet.driver import DriverBase, Found, NoiseWatch, Scope
from puppet.drivers.hid.channels import ReportPlan, plan_channels
from puppet.drivers.hid.decoder import Decoder, SlotKind
from puppet.drivers.hid.descriptor import DescriptorError, parse_descriptor
from puppet.drivers.hid.profiles import PROFILES, Profile, find_profile
from puppet.drivers.hid.recording import load_descriptor_source
from puppet.drivers.hid.usages import GENERIC_DESKTOP
from puppet.errors import DeviceFault, DeviceNotFound, DriverError
from puppet.types import ChannelSpec, Health, Sample

UDEV_RULE = "configs/70-puppet-hid.rules"
UDEV_HINT = (
    f"install the udev rule shipped as {UDEV_RULE}: "
    f"`sudo cp {UDEV_RULE} /etc/udev/rules.d/ && sudo udevadm control --reload-rules "
    "&& sudo udevadm trigger`, then unplug and replug the device"
)

# Where udev looks for rules: the shipped rule counts as installed in any of them.
UDEV_DIRS = ("/etc/udev/rules.d", "/run/udev/rules.d", "/lib/udev/rules.d", "/usr/lib/udev/rules.d")


def udev_rule_installed(dirs: Sequence[str] = UDEV_DIRS) -> bool:
    name = Path(UDEV_RULE).name
    return any(os.path.exists(os.path.join(d, name)) for d in dirs)


# Application collections that are game controllers (the default match).
CONTROLLER_USAGES = frozenset(
    {(GENERIC_DESKTOP, 0x04), (GENERIC_DESKTOP, 0x05), (GENERIC_DESKTOP, 0x08)}
)


@dataclass(frozen=True)
class HidOptions:
    vid: int | None = opt(None, min=0, max=0xFFFF, doc="vendor id, e.g. 0x054c")
    pid: int | None = opt(None, min=0, max=0xFFFF, doc="product id, e.g. 0x09cc")
    serial: str | None = opt(None, doc="serial number (stable across ports)")
    usage_page: int | None = opt(None, min=0, max=0xFFFF, doc="top-level usage page")
    usage: int | None = opt(None, min=0, max=0xFFFF, doc="top-level usage (5 = gamepad)")
    path: str | None = opt(None, doc="hidapi path (/dev/hidraw3) or mock:NAME")
    index: int = opt(0, min=0, doc="which of several matching devices (0 = first)")
    backend: str = opt("hid", doc="hid (hidapi), hidraw (hidapi's hidraw build) or mock:NAME")
    profile: str = opt("auto", doc="auto (by VID/PID), none, or a profile name")
    include_vendor: bool = opt(False, doc="also expose vendor-page values as channels")
    descriptor: Path | None = None  # descriptor file, when the backend cannot read it
    repeat_s: float = opt(0.1, min=0.0, doc="re-send held values after this much silence (0: off)")
    max_reports_per_read: int = opt(64, min=1, doc="queued reports drained per read")
    changes_only: bool = opt(
        True, doc="between full sends every repeat_s, send only values that changed (repeat_s > 0)"
    )

    def check(self, where: Where) -> None:
        if self.profile not in ("auto", "none", *PROFILES):
            raise where.key("profile").error(
                "auto, none or one of " + ", ".join(sorted(PROFILES)), self.profile
            )
        if not (self.backend in ("hid", "hidraw") or self.backend.startswith(mockhub.PREFIX)):
            raise where.key("backend").error("hid, hidraw or mock:NAME", self.backend)

    @property
    def criteria(self) -> str:
        parts = [
            f"{k}={v:#06x}" if isinstance(v, int) else f"{k}={v!r}"
            for k, v in (
                ("vid", self.vid),
                ("pid", self.pid),
                ("serial", self.serial),
                ("usage_page", self.usage_page),
                ("usage", self.usage),
                ("path", self.path),
            )
            if v is not None
        ]
        return ", ".join(parts) or "any joystick, gamepad or multi-axis controller"


def load_backend(name: str) -> Any:
    """The hidapi module (``hid`` or ``hidraw``) or a running mock's backend."""
    if name.startswith(mockhub.PREFIX):
        endpoint = mockhub.resolve(name)
        return getattr(endpoint, "backend", endpoint)
    try:
        module = importlib.import_module(name)
    except ImportError as exc:
        raise DriverError(f"hidapi is not installed (pip install hidapi): {exc}") from exc
    if not hasattr(module, "enumerate") or not hasattr(module, "device"):
        raise DriverError(
            f"the imported {name!r} module is not hidapi's (the PyPI package 'hid' is another "
            "project with the same import name): pip uninstall hid && pip install hidapi"
        )
    return module


def _as_bytes(path: Any) -> bytes:
    return path if isinstance(path, bytes) else str(path).encode()


def _as_str(path: Any) -> str:
    return path.decode(errors="replace") if isinstance(path, bytes) else str(path)


def describe_info(info: dict[str, Any]) -> str:
    return (
        f"{info.get('vendor_id', 0):04x}:{info.get('product_id', 0):04x} "
        f"{info.get('product_string') or '?'} at {_as_str(info.get('path', b''))}"
    )


def permission_message(path: str, exc: BaseException) -> str:
    """Why an open failed, with the udev hint when it is (or may be) permissions."""
    if sys.platform.startswith("linux"):
        node = path if path.startswith("/dev/") else ""
        if node and os.path.exists(node) and not os.access(node, os.R_OK | os.W_OK):
            return f"permission denied on {node}: {UDEV_HINT}"
        return f"cannot open {path}: {exc} (if this is a permission problem, {UDEV_HINT})"
    return f"cannot open {path}: {exc}"


class HidDriver(DriverBase):
    """Reads one HID device; channels come from its report descriptor."""

    Options = HidOptions

    def __init__(
        self, name: str, options: HidOptions, clock: Clock, *, backend: Any = None
    ) -> None:
        super().__init__(name, options, clock)
        self.options: HidOptions = options
        self._backend_override = backend
        self._dev: Any = None
        self._decoder: Decoder | None = None
        self._plans: dict[int, ReportPlan] = {}
        self._ids: dict[int, tuple[str, ...]] = {}
        self._held: dict[int, tuple[tuple[str, ...], Sequence[float]]] = {}
        self._channels: list[ChannelSpec] = []
        self._last_emit = 0.0
        self._last_full: dict[int, float] = {}  # per report id: when every value was last sent
        self._read_len = 0
        self.bound: dict[str, Any] | None = None  # enumeration info of the bound device
        self.profile: Profile | None = None
        self.rejected = 0
        self.reports = 0
        self.noise = NoiseWatch(clock)
        self._earlier = (0, 0)  # (wrong length, unknown id) counted by decoders of earlier opens

    # -- matching -------------------------------------------------------------

    def _backend(self) -> tuple[Any, Any]:
        """The backend to use and the exact path a ``mock:`` path option names (or None)."""
        if self._backend_override is not None:
            return self._backend_override, None
        o = self.options
        if o.path and o.path.startswith(mockhub.PREFIX):
            endpoint = mockhub.resolve(o.path)
            return endpoint.backend, endpoint.path
        return load_backend(o.backend), None

    def matches(self, info: dict[str, Any], exact_path: Any = None) -> bool:
        o = self.options
        if exact_path is not None:
            return _as_bytes(info.get("path", b"")) == _as_bytes(exact_path)
        if o.path is not None and _as_bytes(info.get("path", b"")) != _as_bytes(o.path):
            return False
        if o.vid is not None and info.get("vendor_id") != o.vid:
            return False
        if o.pid is not None and info.get("product_id") != o.pid:
            return False
        if o.serial is not None and (info.get("serial_number") or "") != o.serial:
            return False
        if o.usage_page is not None and info.get("usage_page") != o.usage_page:
            return False
        if o.usage is not None and info.get("usage") != o.usage:
            return False
        if all(v is None for v in (o.path, o.vid, o.pid, o.serial, o.usage_page, o.usage)):
            return (info.get("usage_page"), info.get("usage")) in CONTROLLER_USAGES
        return True

    def select(self, infos: Sequence[dict[str, Any]], exact_path: Any = None) -> dict[str, Any]:
        found = [i for i in infos if self.matches(i, exact_path)]
        if self.bound is not None:  # rebind: same serial, else same path
            serial = self.bound.get("serial_number") or ""
            same = [i for i in found if serial and (i.get("serial_number") or "") == serial]
            same = same or [i for i in found if i.get("path") == self.bound.get("path")]
            if same:
                return same[0]
        if len(found) <= self.options.index:
            seen = "; ".join(describe_info(i) for i in infos[:8]) or "no HID devices at all"
            what = self.options.criteria if exact_path is None else _as_str(exact_path)
            raise DeviceNotFound(
                f"{self.name}: no HID device matches {what}"
                + (f" (index {self.options.index})" if self.options.index else "")
                + f"; present: {seen}"
            )
        return found[self.options.index]

    # -- lifecycle ------------------------------------------------------------

    def open(self) -> None:
        backend, exact_path = self._backend()
        info = self.select(list(backend.enumerate()), exact_path)
        path = info.get("path", b"")
        dev = backend.device()
        try:
            dev.open_path(_as_bytes(path))
        except (OSError, ValueError) as exc:
            raise DriverError(f"{self.name}: {permission_message(_as_str(path), exc)}") from exc
        try:
            descriptor = self._read_descriptor(dev)
            self._setup(descriptor, info)
            dev.set_nonblocking(1)
        except BaseException:
            dev.close()
            raise
        self._dev = dev
        self.bound = dict(info)
        self._held.clear()
        self._last_full.clear()
        self._last_emit = self.clock.now()
        self.noise.reset()
        super().open()

    def _read_descriptor(self, dev: Any) -> bytes:
        if self.options.descriptor is not None:
            try:
                return load_descriptor_source(str(self.options.descriptor))[0]
            except (OSError, ValueError) as exc:
                raise DriverError(
                    f"{self.name}: descriptor {self.options.descriptor}: {exc}"
                ) from exc
        try:
            return bytes(dev.get_report_descriptor())
        except (AttributeError, OSError, ValueError) as exc:
            raise DriverError(
                f"{self.name}: cannot read the report descriptor ({exc}); "
                'set descriptor = "file.rdesc" in the device options'
            ) from exc

    def _setup(self, descriptor: bytes, info: dict[str, Any]) -> None:
        try:
            decoder = Decoder(parse_descriptor(descriptor))
        except DescriptorError as exc:  # the device answers, but with nothing we can decode
            raise DeviceFault(f"{self.name}: {exc}") from exc
        if not decoder.reports:
            raise DriverError(f"{self.name}: the report descriptor declares no input reports")
        self.profile = find_profile(
            self.options.profile, int(info.get("vendor_id") or 0), int(info.get("product_id") or 0)
        )
        if self._decoder is not None:
            old = self._decoder
            self._earlier = (self._earlier[0] + old.wrong_length, self._earlier[1] + old.unknown_id)
        self._decoder = decoder
        self._plans = plan_channels(decoder, self.profile, self.options.include_vendor)
        self._ids = {
            rid: tuple(self.channel_id(n) for n in plan.outputs)
            for rid, plan in self._plans.items()
        }
        # Longer than any valid report, so an overlong (garbled) one is seen whole and rejected.
        self._read_len = decoder.padded_length + 64
        stale = max(0.25, 3 * self.options.repeat_s) if self.options.repeat_s > 0 else None
        specs: dict[str, ChannelSpec] = {}
        for rid, plan in self._plans.items():
            for cid, kind in zip(self._ids[rid], plan.kinds):
                lo = 0.0 if kind in (SlotKind.UNIPOLAR, SlotKind.BUTTON, SlotKind.ARRAY) else -1.0
                specs.setdefault(
                    cid,
                    ChannelSpec(
                        cid,
                        "turn" if kind is SlotKind.HAT else "",
                        lo,
                        1.0,
                        stale_after_s=stale,
                        description=str(getattr(kind, "value", kind)),
                    ),
                )
        self._channels = list(specs.values())

    def _close(self) -> None:
        dev, self._dev = self._dev, None
        if dev is not None:
            dev.close()

    def channels(self) -> Sequence[ChannelSpec]:
        return self._channels

    # -- reading --------------------------------------------------------------

    def read(self, timeout: float) -> Sequence[Sample]:
        dev, decoder = self._dev, self._decoder
        if dev is None or decoder is None:
            raise DriverError(f"{self.name}: not open")
        data = dev.read(self._read_len, max(1, int(timeout * 1000)))
        now = self.clock.now()
        if not data:
            return self._repeat(now)
        samples: list[Sample] = []
        for _ in range(self.options.max_reports_per_read):
            self._decode_into(bytes(data), now, samples)
            data = dev.read(self._read_len, 0)  # drain what queued up meanwhile, without waiting
            if not data:
                break
            now = self.clock.now()
        if samples:
            self._last_emit = now
        return samples

    def _decode_into(self, data: bytes, now: float, out: list[Sample]) -> None:
        decoder = self._decoder
        assert decoder is not None
        decoded = decoder.decode(data)
        if decoded is None:
            self.rejected += 1
            self.noise.bad(now)
            return
        self.reports += 1
        self.noise.good(now)
        rid, raw = decoded
        plan = self._plans[rid]
        ids = self._ids[rid]
        values = plan.values(raw, decoder)
        held = self._held.get(rid)
        self._held[rid] = (ids, values)
        repeat = self.options.repeat_s
        if (
            held is None
            or not self.options.changes_only
            or repeat <= 0
            or now - self._last_full.get(rid, -math.inf) >= repeat
        ):
            self._last_full[rid] = now
            out.extend([Sample(c, v, None, now) for c, v in zip(ids, values)])
            return
        # Most of a gamepad's values sit still between reports: sending only
        # the moved ones keeps this thread's hold on the GIL short, and the
        # full send every repeat_s keeps the still ones fresh (stale after 3x).
        before = held[1]
        out.extend([Sample(c, v, None, now) for c, v, b in zip(ids, values, before) if v != b])

    def _repeat(self, now: float) -> list[Sample]:
        # HID devices may report only on change: silence means "unchanged", so
        # the held state is re-sent to keep channels fresh while still plugged.
        repeat = self.options.repeat_s
        if repeat <= 0 or not self._held or now - self._last_emit < repeat:
            return []
        self._last_emit = now
        return [
            Sample(c, v, None, now)
            for ids, values in self._held.values()
            for c, v in zip(ids, values)
        ]

    @property
    def decoder(self) -> Decoder | None:
        return self._decoder

    def health(self) -> tuple[Health, str] | None:
        noise_s = self.noise.only_noise_s()
        if noise_s is None:
            return None
        return Health.FAULT, (
            f"only undecodable reports for {noise_s:.1f} s ({self.rejected} rejected): "
            "the descriptor does not match what the device sends"
        )

    def stats(self) -> dict[str, int]:
        d = self._decoder
        return {
            "reports": self.reports,
            "rejected": self.rejected,
            "wrong_length": self._earlier[0] + (d.wrong_length if d else 0),
            "unknown_id": self._earlier[1] + (d.unknown_id if d else 0),
        }

    @classmethod
    def detect(cls) -> list[str]:
        try:
            backend = load_backend("hid")
            return [describe_info(i) for i in backend.enumerate()]
        except (DriverError, OSError):
            return []

    @classmethod
    def discover(cls, scope: Scope) -> list[Found]:
        """Game controllers on each backend, with the match rule (VID/PID, serial)
        a config keeps across ports, and whether this user may open them."""
        found: list[Found] = []
        for backend_name in scope.hid_backends:
            if backend_name == "hid" and not scope.system:
                continue
            try:
                infos = load_backend(backend_name).enumerate()
            except (DriverError, OSError) as exc:  # no hidapi: say so, installing it is the fix
                found.append(
                    Found(
                        "hid", "HID backend unavailable", backend_name, ok=False, hints=[str(exc)]
                    )
                )
                continue
            for info in infos:
                if (info.get("usage_page"), info.get("usage")) not in CONTROLLER_USAGES:
                    continue  # keyboards and mice are not puppeteering devices
                found.append(_found(info, backend_name))
        return found


def _found(info: dict[str, Any], backend: str) -> Found:
    path = _as_str(info.get("path", b""))
    vid, pid = int(info.get("vendor_id") or 0), int(info.get("product_id") or 0)
    serial = str(info.get("serial_number") or "")
    options: dict[str, object] = {"vid": vid, "pid": pid}
    if serial:
        options["serial"] = serial  # tells two identical pads apart, whatever port they are on
    if backend != "hid":
        options["backend"] = backend
    profile = find_profile("auto", vid, pid)
    hints: list[str] = []
    ok = True
    node = path if os.path.isabs(path) else ""  # hidraw's paths are nodes; libusb's are not
    if node and os.path.exists(node) and sys.platform.startswith("linux"):
        if not os.access(node, os.R_OK | os.W_OK):
            ok = False
            hints.append(f"no permission on {node}: {UDEV_HINT}")
        elif not udev_rule_installed():
            hints.append(
                f"readable now, but the udev rule is not installed ({UDEV_RULE}); "
                "without it the pad may be root-only after a replug"
            )
    return Found(
        "hid",
        str(info.get("product_string") or "HID device"),
        path,
        options=options,
        details={
            "vid_pid": f"{vid:04x}:{pid:04x}",
            "serial": serial,
            "manufacturer": str(info.get("manufacturer_string") or ""),
            "usage": f"{int(info.get('usage_page') or 0):04x}:{int(info.get('usage') or 0):04x}",
            "profile": profile.name if profile is not None else "none",
            "udev_rule": udev_rule_installed(),
        },
        hints=hints,
        ok=ok,
    )
