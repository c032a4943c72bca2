"""One entry per driver family for the conformance suite: a driver on its wire-level mock.

A family is a function that starts its mock (stopped by the ``ExitStack``) and
returns a :class:`Rig`: a factory for drivers connected to it and the faults
the suite injects. A new driver joins the suite with one function and one line
in :data:`FAMILIES`.
"""

from __future__ import annotations

import contextlib
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from puppet.clock import MONOTONIC
from puppet.config.schema import Where, parse
from puppet.driver import Driver

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@dataclass
class Rig:
    """A running mock and how to reach it and hurt it."""

    driver: Callable[[], Driver]  # a new driver on the mock, not opened
    channels: frozenset[str]  # ids the driver must declare once open
    # The device goes away (its endpoint fails) and comes back (the same name, or
    # found again); None where the family has no endpoint of its own to unplug.
    unplug: Callable[[], object] | None
    plug: Callable[[], object] | None
    # Start (True) / stop (False) sending only undecodable data; None where the
    # family has no wire to garble.
    garbage: Callable[[bool], None] | None = None
    # The device stops sending (for the rest of the test), its endpoint still there.
    silence: Callable[[], object] | None = None


def _options(cls: type[Any], table: dict[str, Any]) -> Any:
    return parse(cls.Options, table, Where(str(CONFIGS / "conformance.toml"), "devices[0].options"))


def signal(stack: contextlib.ExitStack) -> Rig:
    from puppet.mocks.signal import SignalDriver

    options = _options(
        SignalDriver,
        {"rate_hz": 200, "channels": [{"name": "a"}, {"name": "b", "kind": "square"}]},
    )
    drivers: list[SignalDriver] = []

    def make() -> Driver:
        drivers.append(SignalDriver("sig", options, MONOTONIC))
        return drivers[-1]

    def set_present(present: bool) -> None:
        for d in drivers:
            d.present = present

    def silence() -> None:
        for d in drivers:
            d.silent = True

    return Rig(
        make,
        frozenset({"sig/a", "sig/b"}),
        lambda: set_present(False),
        lambda: set_present(True),
        silence=silence,
    )


def serial(stack: contextlib.ExitStack) -> Rig:
    from puppet.drivers.serial_board.driver import SerialBoardDriver
    from puppet.mocks.serial_board.cli import snippet
    from puppet.mocks.serial_board.server import SerialBoardMock, SerialMockOptions

    mock = SerialBoardMock("conformance-serial", SerialMockOptions(protocol="binary", rate_hz=200))
    mock.start()
    stack.callback(mock.stop)
    table = tomllib.loads(snippet(f"mock:{mock.name}", "binary", 4, 200))["devices"][0]["options"]
    options = _options(SerialBoardDriver, table)

    def garbage(on: bool) -> None:
        mock.babbling = on

    def silence() -> None:
        mock.paused = True

    return Rig(
        lambda: SerialBoardDriver("pots", options, MONOTONIC),
        frozenset(f"pots/p{i}" for i in range(4)),
        mock.unplug,
        mock.plug,
        garbage,
        silence,
    )


def hid(stack: contextlib.ExitStack) -> Rig:
    from puppet.drivers.hid.driver import HidDriver
    from puppet.mocks.hid.player import Wave
    from puppet.mocks.hid.server import HidReplayMock, HidReplayOptions

    mock = HidReplayMock(
        "conformance-hid",
        HidReplayOptions(device="ds4", script={"right_x": Wave(period_s=1.0)}, rate_hz=200),
    )
    endpoint = mock.start()
    stack.callback(mock.stop)
    device = endpoint.device
    options = _options(HidDriver, {"path": f"mock:{mock.name}"})
    from puppet import mockhub

    mockhub.publish(mock.name, endpoint)
    stack.callback(mockhub.withdraw, mock.name)

    def garbage(on: bool) -> None:
        if on:
            device.garble(10**6, "bad_id")
        else:
            device.ungarble()

    return Rig(
        lambda: HidDriver("pad", options, MONOTONIC),
        frozenset({"pad/right_x", "pad/left_x", "pad/cross"}),
        device.unplug,
        device.replug,
        garbage,
        lambda: mock.player.stop() if mock.player else None,
    )


def _can_mock(stack: contextlib.ExitStack, transport: Literal["virtual", "slcan"]) -> Any:
    from puppet.mocks.can.server import CanMockOptions, CanNodeMock

    mock = CanNodeMock(
        f"conformance-can-{transport}",
        CanMockOptions(transport=transport, imu_rate_hz=200, encoders=0),
    )
    mock.start()
    stack.callback(mock.stop)
    return mock


def _can_driver(mock: Any) -> Callable[[], Driver]:
    from puppet.drivers.can.driver import CanDriver

    table = {
        "interface": mock.options.transport,
        "channel": f"mock:{mock.name}",
        "dbc": "can/sensors.dbc",
        "messages": [{"message": "imu_orientation"}],
        "error_hold_s": 0.3,
    }
    if mock.options.transport == "slcan":
        table["bus"] = {"sleep_after_open": 0}
    options = _options(CanDriver, table)
    return lambda: CanDriver("imu", options, MONOTONIC)


CAN_CHANNELS = frozenset({"imu/imu_orientation/roll", "imu/imu_orientation/pitch"})


def can(stack: contextlib.ExitStack) -> Rig:
    """A node on a virtual bus: garbage is what a noisy bus delivers, error frames
    (the controller goes bus-off). Unplugging is the adapter's (``can_slcan``)."""
    from puppet.drivers.can import bus_errors

    mock = _can_mock(stack, "virtual")

    def garbage(on: bool) -> None:
        if on:
            mock.error_frame(bus_errors.ERR_BUSOFF)

    return Rig(_can_driver(mock), CAN_CHANNELS, None, None, garbage, lambda: mock.silence(1e6))


def can_slcan(stack: contextlib.ExitStack) -> Rig:
    """The same node behind an slcan adapter on a pty, which can be unplugged and
    whose serial line can carry noise."""
    mock = _can_mock(stack, "slcan")
    return Rig(
        _can_driver(mock),
        CAN_CHANNELS,
        mock.unplug,
        mock.plug,
        mock.babble,
        lambda: mock.silence(1e6),
    )


def dynamixel(stack: contextlib.ExitStack) -> Rig:
    from puppet.drivers.dynamixel.driver import DynamixelDriver
    from puppet.mocks.dynamixel.server import BusMockOptions, DynamixelBusMock

    mock = DynamixelBusMock(
        "conformance-dxl", BusMockOptions(ids="1-2", motion="sine", baud=1_000_000)
    )
    mock.start()
    stack.callback(mock.stop)
    options = _options(
        DynamixelDriver,
        {"port": str(mock.link), "ids": "1-2", "baud": 1_000_000, "rate_hz": 200.0,
         "latency_timer_ms": 30.0},
    )  # fmt: skip

    def garbage(on: bool) -> None:
        for dxl_id in (1, 2):
            if on:
                mock.inject("bad_crc", dxl_id, count=None)
            else:
                mock.clear(dxl_id)

    def silence() -> None:
        for dxl_id in (1, 2):
            mock.inject("silent", dxl_id, count=None)

    return Rig(
        lambda: DynamixelDriver("waldo", options, MONOTONIC),
        frozenset({"waldo/1/position", "waldo/2/position"}),
        lambda: mock.vanish(0.6),
        lambda: None,  # the emulator comes back by itself, on a new pty behind the link
        garbage,
        silence,
    )


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _udp(stack: contextlib.ExitStack, kind: Literal["osc", "vmc"]) -> Rig:
    from puppet.drivers.osc.driver import OscDriver
    from puppet.drivers.vmc.driver import VmcDriver
    from puppet.mocks.osc.sender import VMC_BONES, UdpSenderMock

    port = _free_udp_port()
    sender = UdpSenderMock("127.0.0.1", port, kind)
    sender.start()
    stack.callback(sender.stop)
    cls: Any = OscDriver if kind == "osc" else VmcDriver
    options = _options(cls, {"listen": f"127.0.0.1:{port}"})
    if kind == "osc":
        channels = frozenset({"osc/fader/1", "osc/xy/0", "osc/xy/1"})
    else:
        channels = frozenset(f"vmc/{b}.r{a}" for b in (*VMC_BONES, "root") for a in "xyz")

    def garbage(on: bool) -> None:
        sender.garbage = on

    def silence() -> None:
        sender.silent = True

    # a datagram stream has no endpoint of its own to unplug
    return Rig(lambda: cls(kind, options, MONOTONIC), channels, None, None, garbage, silence)


def osc(stack: contextlib.ExitStack) -> Rig:
    return _udp(stack, "osc")


def vmc(stack: contextlib.ExitStack) -> Rig:
    return _udp(stack, "vmc")


def midi(stack: contextlib.ExitStack) -> Rig:
    import os
    import tempfile

    from puppet.drivers.midi.driver import MidiDriver
    from puppet.mocks.midi.device import MidiDeviceMock, MidiMockOptions

    folder = stack.enter_context(tempfile.TemporaryDirectory())
    old = os.environ.get("PUPPET_MIDI_DIR")
    os.environ["PUPPET_MIDI_DIR"] = folder
    stack.callback(
        lambda: (
            os.environ.pop("PUPPET_MIDI_DIR")
            if old is None
            else os.environ.update(PUPPET_MIDI_DIR=old)
        )
    )
    mock = MidiDeviceMock("box", MidiMockOptions(port="conformance faders", ccs=(1, 2)))
    mock.start()
    stack.callback(mock.stop)
    options = _options(MidiDriver, {"port": "faders", "backend": "puppet.mocks.midi.backend"})

    def silence() -> None:
        mock.options = MidiMockOptions(port=mock.options.port, ccs=())

    # MIDI's parser skips stray bytes by design: there is no garbage to be a fault
    return Rig(
        lambda: MidiDriver("midi", options, MONOTONIC),
        frozenset({"midi/cc/1", "midi/cc/2"}),
        mock.unplug,
        mock.plug,
        silence=silence,
    )


def station(stack: contextlib.ExitStack) -> Rig:
    """Another daemon's devices over Zenoh: a mock station listening on a free loopback port."""
    import socket

    from puppet.drivers.station.driver import StationDriver
    from puppet.mocks.station import StationMock
    from puppet.network.section import NetworkSection
    from puppet.network.session import SHARED

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    mock = StationMock(NetworkSection(stage="conformance", station="mock", port=port))
    mock.start()
    stack.callback(mock.stop)
    SHARED.configure(NetworkSection(stage="conformance", connect=(f"tcp/127.0.0.1:{port}",)))
    stack.callback(SHARED.configure, None)
    # silence with the station's session up is stale, not gone: offline_after_s beyond the test
    options = _options(
        StationDriver,
        {"station": "mock", "offline_after_s": 30.0, "channels": ["pad/x", "pad/y"]},
    )

    def garbage(on: bool) -> None:
        mock.garbage = on

    def silence() -> None:
        mock.paused = True

    return Rig(
        lambda: StationDriver("arms", options, MONOTONIC),
        frozenset({"arms/pad/x", "arms/pad/y"}),
        mock.unplug,
        mock.plug,
        garbage,
        silence,
    )


FAMILIES: dict[str, Callable[[contextlib.ExitStack], Rig]] = {
    "osc": osc,
    "vmc": vmc,
    "midi": midi,
    "signal": signal,
    "serial": serial,
    "hid": hid,
    "can": can,
    "can_slcan": can_slcan,
    "dynamixel": dynamixel,
    "station": station,
}


@contextlib.contextmanager
def started(family: str) -> Iterator[Rig]:
    with contextlib.ExitStack() as stack:
        yield FAMILIES[family](stack)
