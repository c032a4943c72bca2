"""OSC control input: addresses become channels; bundles, time tags, who may send."""

from __future__ import annotations

import socket
import time
from pathlib import Path

from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from puppet.clock import MONOTONIC
from puppet.drivers.osc.driver import OscDriver, OscInOptions
from puppet.drivers.osc.listener import UdpListener
from tests.configs import error_of


def message(address: str, *args: object) -> OscMessageBuilder:
    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a)
    return b


def bundle(timetag: float, *messages: OscMessageBuilder) -> bytes:
    b = OscBundleBuilder(timetag)
    for m in messages:
        b.add_content(m.build())
    return b.build().dgram


class Surface:
    """An OSC driver on a free loopback port, and a control surface sending to it."""

    def __init__(self, **options: object) -> None:
        self.driver = OscDriver("osc", OscInOptions(listen="127.0.0.1:0", **options), MONOTONIC)
        self.driver.open()
        self.port = self.driver.listener.address[1]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, *dgrams: bytes) -> None:
        for d in dgrams:
            self.sock.sendto(d, ("127.0.0.1", self.port))

    def read(self, want: int, timeout: float = 3.0) -> list[tuple[str, float, float | None]]:
        got: list[tuple[str, float, float | None]] = []
        end = time.monotonic() + timeout
        while time.monotonic() < end and len(got) < want:
            got += [(s.channel, s.value, s.device_time) for s in self.driver.read(0.05)]
        return got

    def close(self) -> None:
        self.driver.close()
        self.sock.close()


def test_addresses_and_arguments_become_channels() -> None:
    s = Surface()
    try:
        s.send(
            message("/fader/1", 0.5).build().dgram,
            message("/xy", 0.25, 0.75).build().dgram,
            message("/button", True).build().dgram,
            message("/count", 7).build().dgram,
            message("/go").build().dgram,
            message("/label", "hello").build().dgram,  # no number: ignored
        )
        got = s.read(want=6)
    finally:
        s.close()
    assert [(c, v) for c, v, _ in got] == [
        ("osc/fader/1", 0.5),
        ("osc/xy/0", 0.25),
        ("osc/xy/1", 0.75),
        ("osc/button", 1.0),
        ("osc/count", 7.0),
        ("osc/go", 1.0),
    ]
    assert {c.id for c in s.driver.channels()} == {c for c, _, _ in got}
    assert s.driver.counters.ignored == 1


def test_bundles_unpack_and_a_future_time_tag_waits_for_its_time() -> None:
    s = Surface()
    try:
        s.send(bundle(IMMEDIATELY, message("/a", 1.0), message("/b", 2.0)))
        assert [(c, v) for c, v, _ in s.read(want=2)] == [("osc/a", 1.0), ("osc/b", 2.0)]
        due = time.time() + 0.4
        sent = time.monotonic()
        s.send(bundle(due, message("/later", 3.0)))
        got = s.read(want=1)
        waited = time.monotonic() - sent
    finally:
        s.close()
    assert got and got[0][:2] == ("osc/later", 3.0) and abs(got[0][2] - due) < 1e-3
    assert waited >= 0.35


def test_loopback_by_default_and_an_allow_list_beyond(tmp_path: Path) -> None:
    base = '[rig]\njoints = [{ name = "a", kind = "hinge" }]\n[[devices]]\nname = "osc"\ndriver = "osc"\n[devices.options]\n'
    message_text = error_of(tmp_path, base + 'listen = "0.0.0.0:9000"\n')
    assert "devices[0].options.allow" in message_text and "0.0.0.0" in message_text
    assert "allow[0]" in error_of(
        tmp_path, base + 'listen = "0.0.0.0:9000"\nallow = ["192.168.1.0/33"]\n'
    )
    listener = UdpListener("0.0.0.0:0", allow=["192.168.1.0/24"])
    assert listener._source_ok("192.168.1.40") and listener._source_ok("127.0.0.1")
    assert not listener._source_ok("10.0.0.1")


def test_a_flood_of_new_addresses_stops_at_the_channel_limit() -> None:
    s = Surface(max_channels=10)
    try:
        s.send(*(message(f"/n/{i}", 1.0).build().dgram for i in range(50)))
        got = s.read(want=10)
        while s.driver.read(0.1) or s.driver.listener.pending:  # the rest, in short turns
            pass
    finally:
        s.close()
    assert len(got) == 10 and len(s.driver.channels()) == 10
    assert s.driver.counters.ignored == 40
