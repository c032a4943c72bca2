"""``puppet monitor`` through a pty, as a person uses it: wiggle, filter, copy, quit."""

from __future__ import annotations

import base64
import os
import sys
import textwrap
from pathlib import Path

import pexpect
import pytest

from puppet.monitor import bar, osc52

REPO = Path(__file__).resolve().parents[2]

# A pad whose right stick alone is swept, beside a waldo that holds still.
CONFIG = """
[rig]
file = "{rig}"

[[mocks]]
name = "pad"
kind = "hid"
[mocks.options]
device = "ds4"
[mocks.options.script]
right_x = {{ shape = "sine", period_s = 1.0, amplitude = 0.9 }}

[[devices]]
name = "pad0"
driver = "hid"
[devices.options]
path = "mock:pad"

[[mocks]]
name = "bus"
kind = "dynamixel"
[mocks.options]
ids = "1-2"
baud = 1000000
motion = "still"

[[devices]]
name = "waldo"
driver = "dynamixel"
[devices.options]
port = "mock:bus"
baud = 1000000
ids = "1-2"
"""


@pytest.fixture
def config(tmp_path: Path) -> Path:
    path = tmp_path / "m.toml"
    path.write_text(textwrap.dedent(CONFIG.format(rig=REPO / "puppet" / "data" / "demo.toml")))
    return path


def spawn(*args: str) -> pexpect.spawn:
    env = dict(os.environ, PYTHONPATH=str(REPO), PUPPET_PURE="1", TERM="xterm")
    return pexpect.spawn(
        sys.executable, ["-m", "puppet", "monitor", *args],
        env=env, encoding="utf-8", timeout=30, dimensions=(60, 140),
    )  # fmt: skip


@pytest.mark.slow
def test_wiggled_channel_is_highlighted_filter_copy_and_quit(config: Path) -> None:
    child = spawn(str(config))
    try:
        child.expect("waldo/2/position")  # every device's channels are listed
        child.expect(r"last moved: pad0/right_x")  # the swept stick, not a still servo
        child.expect(r"\x1b\[7m▶ pad0/right_x")  # its row in reverse video
        child.send("2")
        child.expect("showing waldo only")
        child.expect(r"waldo/1/position")
        child.send("c")
        encoded = base64.b64encode(b"pad0/right_x").decode()
        child.expect(r"\x1b\]52;c;" + encoded)  # the clipboard escape
        child.expect("copied: pad0/right_x")
        child.send("0")
        child.expect("showing every device")
        child.send("q")
        child.expect(pexpect.EOF)
    finally:
        child.close()
    assert child.exitstatus == 0
    assert "Traceback" not in (child.before or "")


@pytest.mark.slow
def test_ctrl_c_leaves_cleanly(config: Path) -> None:
    child = spawn(str(config))
    try:
        child.expect("last moved")
        child.sendintr()
        child.expect(pexpect.EOF)
    finally:
        child.close()
    assert child.exitstatus == 0 and "Traceback" not in (child.before or "")


def test_once_prints_a_plain_snapshot_of_the_demo(capsys: pytest.CaptureFixture[str]) -> None:
    from puppet.cli import main

    assert (
        main(["monitor", "--once", "--duration", "3.0"]) == 0
    )  # the demo starts slowly on a loaded machine
    out = capsys.readouterr().out
    assert "\x1b[" not in out
    assert "sig/breath" in out and "waldo/1/position" in out and "pad0/right_x" in out
    assert "last moved: " in out and "last moved: —" not in out


def test_bad_config_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from puppet.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("[rig\n")
    assert main(["monitor", str(bad)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_bar_and_osc52() -> None:
    assert bar(0.0, -1.0, 1.0, 5) == "··█··"
    assert bar(1.0, 0.0, 1.0, 4) == "···█"
    assert bar(5.0, 0.0, float("inf"), 3) == "   "
    assert osc52("a/b") == "\x1b]52;c;YS9i\x07"


class _FakeDaemon:
    """Just what the view reads: a channel table, the config's devices, statuses."""

    def __init__(self) -> None:
        from types import SimpleNamespace

        from puppet.channels import ChannelTable
        from puppet.clock import MONOTONIC
        from puppet.types import ChannelSpec

        self.channels = ChannelTable()
        for cid in ("pad0/x", "pad0/y", "imu/ax"):
            self.channels.declare(ChannelSpec(cid, minimum=-1.0, maximum=1.0))
        self.config = SimpleNamespace(
            devices=[SimpleNamespace(name="pad0"), SimpleNamespace(name="imu")],
            source=Path("fake.toml"),
        )
        self.devices: list[object] = []
        self.pumps: list[object] = []
        self.clock = MONOTONIC

    def set(self, cid: str, value: float, t: float) -> None:
        from puppet.types import Sample

        self.channels.update(Sample(cid, value, t, t))


def test_noise_does_not_steal_the_highlight_from_a_wiggle() -> None:
    from puppet.monitor import Monitor

    d = _FakeDaemon()
    view = Monitor(d)
    t = 0.0
    for k in range(50):
        t = k * 0.02
        d.set("imu/ax", 0.01 * (-1) ** k, t)  # jitter of 1 % of the range
        d.set("pad0/y", 0.3 if k == 25 else 0.0, t)  # one wiggle
        d.set("pad0/x", 0.0, t)
        view.update(t)
    assert view.last_moved == "pad0/y"
    screen = view.screen(now=t)
    assert "\x1b[7m▶ pad0/y" in screen and "last moved: pad0/y" in screen


def test_tab_walks_the_devices_then_all() -> None:
    from puppet.monitor import Monitor

    d = _FakeDaemon()
    view = Monitor(d)
    for want in ("pad0", "imu", ""):
        assert view.handle_key("\t")
        assert view.device_filter == want
    assert not view.handle_key("q")
    view.handle_key("c")
    assert "nothing moved yet" in view.message


def test_a_channel_that_never_stops_does_not_keep_the_highlight() -> None:
    from puppet.monitor import Monitor

    d = _FakeDaemon()
    view = Monitor(d)
    t = 0.0
    for k in range(100):
        t = k * 0.02
        d.set("imu/ax", -1.0 + 0.02 * k, t)  # a ramp that never rests (a counter, a drift)
        d.set("pad0/x", 0.5 if 60 <= k < 70 else 0.0, t)  # grabbed once, after a rest
        view.update(t)
        if k == 40:
            assert view.last_moved == "imu/ax"
    assert view.last_moved == "pad0/x"
