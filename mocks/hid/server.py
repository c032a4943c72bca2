"""``HidReplayMock``: a HID gamepad the daemon starts from ``[[mocks]]``.

``start()`` returns a :class:`~mocks.hid.device.MockEndpoint`; a device with
``path = "mock:NAME"`` then runs the real :class:`~drivers.hid.driver.HidDriver`
against it. Either replays a recording with its timing, or — when ``script``
is given — sends reports at ``rate_hz`` through the device's descriptor with
the named channels following waves (``right_x = { shape = "sine", period_s = 6 }``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from puppet.config.schema import Where, opt
from puppet.mocks.control import ControlFile
from puppet.mocks.hid.device import MockEndpoint, MockHidBackend
from puppet.mocks.hid.player import (
    BUNDLED,
    Player,
    Wave,
    control_events,
    load_any,
    make_device,
    replay_events,
    script_events,
)


@dataclass(frozen=True)
class HidReplayOptions:
    device: str = opt("ps3", doc="bundled device: " + ", ".join(sorted(BUNDLED)))
    file: Path | None = None  # a hid-recorder file or descriptor instead of a bundled device
    speed: float = opt(1.0, min=0.01, doc="replay speed factor")
    loop: bool = opt(True, doc="replay again from the start when the recording ends")
    script: dict[str, Wave] = field(default_factory=dict)  # channel name → wave (scripted play)
    rate_hz: float = opt(250.0, min=1.0, max=8000.0, doc="report rate of scripted play")
    profile: str = opt("auto", doc="profile whose channel names the script uses")
    vid: int | None = opt(None, min=0, max=0xFFFF, doc="vendor id to announce")
    pid: int | None = opt(None, min=0, max=0xFFFF, doc="product id to announce")
    serial: str = opt("PUPPET-MOCK-0001", doc="serial number to announce")
    product: str = opt("", doc="product string to announce")
    control: str = opt(
        "",
        doc="a JSON file that moves the controls by hand (see mocks/control.py); "
        "overrides script and recording",
    )

    def check(self, where: Where) -> None:
        if self.file is None and self.device not in BUNDLED:
            raise where.key("device").error("one of " + ", ".join(sorted(BUNDLED)), self.device)


class HidReplayMock:
    Options = HidReplayOptions

    def __init__(self, name: str, options: HidReplayOptions | None = None) -> None:
        self.name = name
        self.options = options or HidReplayOptions()
        self.endpoint: MockEndpoint | None = None
        self.player: Player | None = None

    def start(self) -> Any:
        o = self.options
        rec = load_any(o.file if o.file is not None else o.device)
        if o.vid is not None:
            rec.vendor_id = o.vid
        if o.pid is not None:
            rec.product_id = o.pid
        device = make_device(rec, f"mock://{self.name}".encode(), o.serial, o.product)
        if o.control:
            events = control_events(rec, ControlFile(o.control), device, o.rate_hz, o.profile)
        elif o.script or not rec.events:
            events = script_events(rec, o.script, o.rate_hz, o.profile)
        else:
            events = replay_events(rec, o.speed, o.loop)
        self.player = Player(device, events)
        self.endpoint = MockEndpoint(MockHidBackend([device]), device)
        self.player.start()
        return self.endpoint

    def stop(self) -> None:
        if self.player is not None:
            self.player.stop()
            self.player = None
        if self.endpoint is not None:
            self.endpoint.device.unplug()
