"""``puppet devices``: each family's probe against the wire-level mocks, and its safety rules."""

from __future__ import annotations

import json
import os
import pty
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from puppet.cli import main
from puppet.driver import Scope
from puppet.drivers.dynamixel import probe as dxl
from puppet.drivers.dynamixel import protocol as p
from puppet.drivers.serial_board.probe import recognise

REPO = Path(__file__).resolve().parents[2]


def devices_json(*args: str) -> dict[str, Any]:
    env = dict(os.environ, PYTHONPATH=str(REPO), PUPPET_PURE="1")
    out = subprocess.run(
        [sys.executable, "-m", "puppet", "devices", "--json", "--only-mocks", *args],
        capture_output=True, text=True, env=env, timeout=60, check=True,
    )  # fmt: skip
    assert "Traceback" not in out.stderr
    return json.loads(out.stdout)


def test_every_mock_family_is_found_with_its_details() -> None:
    found = devices_json("--mock", "hid,dynamixel,serial_board,midi,osc,vmc", "--listen-s", "0.5")
    by = {f["family"]: f for f in found["found"]}
    assert set(by) == {"hid", "dynamixel", "serial", "midi", "osc", "vmc"}
    hid = by["hid"]
    assert hid["details"]["vid_pid"] == "054c:09cc" and hid["details"]["usage"] == "0001:0005"
    assert hid["options"]["vid"] == 0x054C and hid["options"]["serial"] == "PUPPET-MOCK-0001"
    assert hid["details"]["udev_rule"] in (True, False)
    d = by["dynamixel"]
    # the mock answers only at its own baud (1M), as a real bus does: the scan finds that one
    assert d["details"]["baud"] == 1_000_000 and d["details"]["ids"] == [1, 2, 3]
    assert set(d["details"]["models"].values()) == {"XM430-W350"}
    assert d["options"] == {"port": "mock:waldo-bus", "baud": 1_000_000, "ids": "1-3"}
    s = by["serial"]
    assert s["details"]["protocol"] == "csv" and s["options"]["fields"] == [
        "t",
        "p0",
        "p1",
        "p2",
        "p3",
    ]
    assert by["midi"]["options"]["port"] == "mock:faders"
    assert "/fader/1" in by["osc"]["details"]["addresses"]
    assert any(a.startswith("/VMC/Ext/") for a in by["vmc"]["details"]["addresses"])


def test_text_report_says_what_the_ping_does(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["devices", "--only-mocks", "--mock", "dynamixel", "--listen-s", "0.2"]) == 0
    text = capsys.readouterr().out
    assert "3 × XM430-W350" in text and "1000000 baud" in text
    assert "PING changes nothing" in text
    assert "hid        none" in text


def test_unknown_mock_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["devices", "--mock", "theremin"]) == 2
    err = capsys.readouterr().err
    assert "theremin" in err and "hid" in err and len(err.strip().splitlines()) == 1


def _pty() -> tuple[int, str]:
    master, slave = pty.openpty()
    import tty

    tty.setraw(master)
    tty.setraw(slave)
    return master, os.ttyname(slave)


def test_a_talking_port_gets_nothing_written() -> None:
    """A port that sends on its own (an unknown device) is never pinged."""
    master, path = _pty()
    stop = threading.Event()
    received = bytearray()

    def babble() -> None:
        while not stop.is_set():
            os.write(master, b"\x13\x37garbage\x00")
            time.sleep(0.005)
            import select

            while select.select([master], [], [], 0)[0]:
                received.extend(os.read(master, 1024))

    t = threading.Thread(target=babble, daemon=True)
    t.start()
    try:
        assert dxl.probe(path, {}) is None
    finally:
        stop.set()
        t.join()
    assert received == b""


def test_a_silent_port_gets_only_pings() -> None:
    """A silent port (nothing there) receives one broadcast PING per baud rate and nothing else."""
    master, path = _pty()
    assert dxl.probe(path, {}) is None
    import select

    data = b""
    while select.select([master], [], [], 0.05)[0]:
        data += os.read(master, 4096)
    ping = p.packet(p.BROADCAST_ID, p.PING)
    assert data == ping * len(dxl.BAUDS)


@pytest.mark.parametrize(
    ("protocol", "fields", "ok"),
    [("keyvalue", ["t", "p0", "p1", "p2"], True), ("binary", None, False)],
)
def test_serial_probe_recognises_each_board_format(
    protocol: str, fields: list[str] | None, ok: bool
) -> None:
    from puppet.drivers.serial_board.driver import SerialBoardDriver
    from puppet.mocks.serial_board.server import SerialBoardMock, SerialMockOptions

    mock = SerialBoardMock("b", SerialMockOptions(protocol=protocol, pots=3))  # type: ignore[arg-type]
    link = mock.start()
    try:
        found = SerialBoardDriver.discover(Scope(serial_ports=[link], system=False, listen_s=0.5))
    finally:
        mock.stop()
    assert len(found) == 1 and found[0].details["protocol"] == protocol
    assert found[0].options.get("fields") == fields
    assert found[0].ok is ok  # binary needs its fields described before a config can use it


def test_recognise_csv_and_keyvalue_lines() -> None:
    csv = b"partial\r\n" + b"".join(b"%d,%d,%d\r\n" % (i * 10, 500 + i, 7) for i in range(5))
    assert recognise(csv) == {
        "protocol": "csv", "fields": ["t", "p0", "p1"], "lines": 5,
        "min": [0.0, 500.0, 7.0], "max": [40.0, 504.0, 7.0], "clock": "t",
    }  # fmt: skip
    kv = b"x\n" + b"a0=1 a1=2\n" * 4
    assert recognise(kv)["protocol"] == "keyvalue"  # type: ignore[index]
    assert recognise(b"hello\nworld\nthis is\nnot a board\n") is None


@given(st.binary(max_size=400))
def test_recognise_never_raises_on_noise(data: bytes) -> None:
    result = recognise(data)
    assert result is None or result["protocol"] in ("csv", "keyvalue", "binary")


@given(st.lists(st.integers(0, 252), max_size=20, unique=True), st.binary(max_size=40))
def test_parse_pings_finds_every_reply_among_noise(ids: list[int], noise: bytes) -> None:
    data = noise + b"".join(p.status(i, 0, bytes((0x06, 0x04, 45))) for i in ids)
    found = dxl.parse_pings(data)
    assert set(ids) <= set(found)
    assert all(found[i] == (1030, 45) for i in ids)


def test_ids_spec() -> None:
    assert dxl._ids_spec([1, 2, 3, 7, 9, 10]) == "1-3,7,9-10"


def test_hid_finding_says_when_the_node_is_not_readable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from puppet.drivers.hid import driver as hid

    node = tmp_path / "hidraw9"
    node.write_bytes(b"")
    info = {
        "path": str(node).encode(), "vendor_id": 0x054C, "product_id": 0x09CC,
        "serial_number": "AB", "product_string": "Wireless Controller",
        "usage_page": 1, "usage": 5,
    }  # fmt: skip
    found = hid._found(info, "hid")
    assert found.options == {"vid": 0x054C, "pid": 0x09CC, "serial": "AB"}
    assert found.details["profile"] == "ds4"
    monkeypatch.setattr(os, "access", lambda path, mode: False)  # as a user without the rule
    found = hid._found(info, "hid")
    assert not found.ok and "sudo cp configs/70-puppet-hid.rules" in found.hints[0]


def test_udev_rule_is_looked_for_in_udevs_folders(tmp_path: Path) -> None:
    from puppet.drivers.hid.driver import udev_rule_installed

    assert not udev_rule_installed([str(tmp_path)])
    (tmp_path / "70-puppet-hid.rules").write_text("")
    assert udev_rule_installed([str(tmp_path)])


def test_a_missing_hid_library_is_a_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    from puppet.drivers.hid import driver as hid
    from puppet.errors import DriverError

    def missing(name: str) -> None:
        raise DriverError("hidapi is not installed (pip install hidapi)")

    monkeypatch.setattr(hid, "load_backend", missing)
    (found,) = hid.HidDriver.discover(Scope())
    assert not found.ok and "pip install hidapi" in found.hints[0]


def test_a_port_without_permission_says_dialout(monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    import serial

    from puppet.drivers.serial_board import probe as board

    def denied(port: str, baud: int, listen_s: float) -> bytes:
        raise serial.SerialException(errno.EACCES, f"could not open port {port}: Permission denied")

    monkeypatch.setattr(board, "listen", denied)
    found = board.probe("/dev/ttyUSB7", 0.1, {})
    assert found is not None and not found.ok and "dialout" in found.hints[0]


def test_a_bus_at_the_factory_baud_is_found_with_its_model() -> None:
    from puppet.mocks.dynamixel.server import BusMockOptions, DynamixelBusMock

    mock = DynamixelBusMock(
        "dx", BusMockOptions(ids="4", baud=57600, model="XL-320", check_baud=True)
    )
    link = mock.start()
    try:
        found = dxl.probe(link, {})
    finally:
        mock.stop()
    assert found is not None and found.details["ids"] == [4] and found.details["baud"] == 57600
    assert found.details["models"] == {"4": "XL-320"} and not found.hints
    assert dxl.model_name(1200) == "XL330-M288" and dxl.model_name(7) == "model 7"


def test_a_csv_header_names_the_fields() -> None:
    data = b"booting\r\nms,jaw,brow\r\n" + b"".join(b"%d,%d,%d\r\n" % (i, i, 3) for i in range(4))
    assert recognise(data)["fields"] == ["ms", "jaw", "brow"]  # type: ignore[index]
