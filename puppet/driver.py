"""The driver contract: what every device driver implements.

A driver turns bytes from one device into timestamped :class:`Sample` s. It
never knows about the rig. The pump (:mod:`puppet.pump`) owns its lifecycle:
one reader thread per driver calls ``open``, then ``read`` in a loop, and
``close`` on failure or shutdown; it reconnects with back-off.

Rules for implementers:

* ``__init__(name, options, clock)`` does no I/O and imports no vendor library
  at module level (import it inside ``open``), so ``puppet check`` works
  without the hardware's libraries installed.
* ``read(timeout)`` returns within about ``timeout`` seconds: an empty list on
  silence, samples otherwise. It raises :class:`~puppet.errors.DriverError`
  (or ``OSError``) when the device is gone, :class:`~puppet.errors.DeviceFault`
  when it answers with a fault.
* ``channels()`` may grow after ``open`` (HID learns fields from the
  descriptor); channel ids are ``"<device name>/<local name>"``.
* ``health()`` may report a partial fault (one servo of a bus in alert) while
  samples keep flowing; return ``None`` when nothing special is going on. A
  device that sends only undecodable data is at fault (say what was wrong);
  some garbage among good data is counted, not a fault.
* ``detect()`` lists the devices of the family present on this machine
  (``puppet devices``), best effort and quick; ``discover(scope)`` says the
  same as :class:`Found` records (what it is, the options that match it,
  what to do next), looking also at the extra endpoints a :class:`Scope`
  names (a mock's pty, a mock HID backend). Probes never write to a port
  except with a question its family's devices answer harmlessly.
* ``close()`` may be called more than once, and before ``open``; the pump
  opens the same driver again after a failure.

``tests/drivers/test_conformance.py`` checks these rules for every built-in
driver against its mock.
"""

from __future__ import annotations

import glob
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

from puppet.clock import Clock
from puppet.types import ChannelSpec, Health, Sample


@runtime_checkable
class Driver(Protocol):
    """Everything the core calls on a driver (:class:`DriverBase` has the defaults)."""

    name: str
    Options: ClassVar[type[Any]]  # the ``[devices.options]`` dataclass (``NoOptions``: none)

    def channels(self) -> Sequence[ChannelSpec]: ...

    def open(self) -> None: ...

    def read(self, timeout: float) -> Sequence[Sample]: ...

    def close(self) -> None: ...

    def health(self) -> tuple[Health, str] | None: ...

    @classmethod
    def detect(cls) -> list[str]: ...


@dataclass
class Scope:
    """Where ``discover`` looks besides the machine's own devices."""

    serial_ports: list[str] = field(default_factory=list)  # extra ports to probe (a mock's pty)
    hid_backends: list[str] = field(default_factory=lambda: ["hid"])
    midi_backends: list[str] = field(default_factory=lambda: [""])  # "": mido's default
    osc_listen: list[str] = field(default_factory=lambda: ["127.0.0.1:9000"])
    vmc_listen: list[str] = field(default_factory=lambda: ["127.0.0.1:39539", "127.0.0.1:39540"])
    listen_s: float = 1.0  # how long to listen for senders and board lines
    system: bool = True  # also the machine's own ports (/dev/serial/by-id, …)
    claimed: set[str] = field(default_factory=set)  # ports an earlier family recognised


@dataclass
class Found:
    """One detected device: enough to show it and to write its ``[[devices]]`` block."""

    family: str  # the driver's registry name
    name: str  # what a person calls it ("Wireless Controller", "3 × XM430-W350")
    address: str  # where it is: a port, a HID path, a UDP address
    options: dict[str, object] = field(default_factory=dict)  # ``[devices.options]`` matching it
    details: dict[str, object] = field(default_factory=dict)  # VID:PID, IDs, baud, line format …
    hints: list[str] = field(default_factory=list)  # what to do (a missing udev rule …)
    ok: bool = True  # False: present but not usable as it is (no permission, unrecognised)

    def as_dict(self) -> dict[str, object]:
        return {
            "family": self.family,
            "name": self.name,
            "address": self.address,
            "ok": self.ok,
            "options": dict(self.options),
            "details": dict(self.details),
            "hints": list(self.hints),
        }


BY_ID = "/dev/serial/by-id"


def probe_serial_ports(
    scope: Scope, probe: Callable[[str, dict[str, object]], Found | None]
) -> list[Found]:
    """``probe(port, info)`` on every port :func:`serial_ports` lists, in parallel (each
    probe mostly waits on its port); the ports where it found something."""
    from concurrent.futures import ThreadPoolExecutor

    ports = serial_ports(scope)
    if not ports:
        return []
    with ThreadPoolExecutor(max_workers=min(8, len(ports))) as pool:
        results = pool.map(lambda info: probe(str(info["port"]), info), ports)
        return [f for f in results if f is not None]


def serial_ports(scope: Scope) -> list[dict[str, object]]:
    """Serial ports to probe: by-id names first (stable across re-plugs), with pyserial's
    USB description where it knows one, then the scope's extra ports; claimed ones left out."""
    out: dict[str, dict[str, object]] = {}
    if scope.system:
        described: dict[str, dict[str, object]] = {}
        try:
            from serial.tools import list_ports

            for p in list_ports.comports():
                if p.vid is None and not p.device.startswith(("/dev/ttyUSB", "/dev/ttyACM")):
                    continue  # legacy on-board UARTs (ttyS*): nothing is plugged there
                described[os.path.realpath(p.device)] = {
                    "vid_pid": f"{p.vid:04x}:{p.pid:04x}" if p.vid is not None else "",
                    "serial": p.serial_number or "",
                    "product": p.product or p.description or "",
                    "device": p.device,
                }
        except ImportError:
            pass
        by_id = sorted(glob.glob(os.path.join(BY_ID, "*")))
        for link in by_id:
            real = os.path.realpath(link)
            out[link] = dict(described.pop(real, {"device": real}), by_id=link)
        for real, info in sorted(described.items()):
            out[real] = info
    for port in scope.serial_ports:
        out.setdefault(port, {"device": os.path.realpath(port)})
    return [dict(info, port=port) for port, info in out.items() if port not in scope.claimed]


class NoiseWatch:
    """Tells noise among good data (counted) from nothing but noise (a fault).

    A wrong baud rate or protocol, or a broken cable, delivers bytes that never
    decode: once undecodable input has arrived for ``after_s`` with nothing good
    since, :meth:`only_noise_s` says for how long.
    """

    def __init__(self, clock: Clock, after_s: float = 0.5) -> None:
        self.clock = clock
        self.after_s = after_s
        self.good_at = -math.inf
        self.bad_at = -math.inf

    def reset(self) -> None:
        """On open: nothing seen yet, so the grace starts now."""
        self.good_at = self.clock.now()
        self.bad_at = -math.inf

    def good(self, now: float) -> None:
        self.good_at = now

    def bad(self, now: float) -> None:
        self.bad_at = now

    def only_noise_s(self) -> float | None:
        now = self.clock.now()
        quiet = now - self.good_at
        if (
            self.bad_at > self.good_at
            and quiet >= self.after_s
            and now - self.bad_at < self.after_s
        ):
            return quiet
        return None


@dataclass(frozen=True)
class NoOptions:
    """For drivers without options."""


class DriverBase:
    """Convenience base: stores name/options/clock, close-once, channel helper."""

    Options: ClassVar[type[Any]] = NoOptions

    def __init__(self, name: str, options: Any, clock: Clock) -> None:
        self.name = name
        self.options = options
        self.clock = clock
        self._open = False

    def channel_id(self, local: str) -> str:
        return f"{self.name}/{local}"

    def channels(self) -> Sequence[ChannelSpec]:
        return ()

    def open(self) -> None:
        self._open = True

    def read(self, timeout: float) -> Sequence[Sample]:  # pragma: no cover - abstract
        raise NotImplementedError

    def close(self) -> None:
        if self._open:
            self._open = False
            self._close()

    def _close(self) -> None:
        """Release resources; called at most once per successful ``open``."""

    def health(self) -> tuple[Health, str] | None:
        return None

    @classmethod
    def detect(cls) -> list[str]:
        """Devices of this family present on this machine (for ``puppet devices``)."""
        return []

    # Families with a higher order are probed after the lower ones have claimed their
    # ports: the Dynamixel ping goes only to ports no listening probe recognised.
    discover_order: ClassVar[int] = 0

    @classmethod
    def discover(cls, scope: Scope) -> list[Found]:
        """What ``detect`` finds, as records; families with more to say override it."""
        return [Found("", s, s) for s in cls.detect()]
