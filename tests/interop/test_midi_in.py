"""MIDI in through mido's port API, on the socket backend: CCs, 14-bit, NRPN, notes, hot-plug."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import mido
import pytest

from puppet import mockhub
from puppet.clock import MONOTONIC
from puppet.drivers.midi.driver import MidiDriver, MidiOptions
from puppet.errors import DeviceNotFound, DriverError
from puppet.mocks.midi.device import MidiDeviceMock, MidiMockOptions


@pytest.fixture(autouse=True)
def midi_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("PUPPET_MIDI_DIR", str(tmp_path))
    return tmp_path


def cc(control: int, value: int, channel: int = 0) -> mido.Message:
    return mido.Message("control_change", control=control, value=value, channel=channel)


def rig(**options: object) -> tuple[MidiDeviceMock, MidiDriver]:
    mock = MidiDeviceMock("box", MidiMockOptions(port="nanoKONTROL2 MIDI 1", rate_hz=0))
    mockhub.publish("box", mock.start())
    driver = MidiDriver("midi", MidiOptions(port="mock:box", **options), MONOTONIC)  # type: ignore[arg-type]
    driver.open()
    end = time.monotonic() + 2
    while not mock.connected and time.monotonic() < end:
        time.sleep(0.01)
    return mock, driver


def read(driver: MidiDriver, want: int, timeout: float = 3.0) -> list[tuple[str, float]]:
    got: list[tuple[str, float]] = []
    end = time.monotonic() + timeout
    while len(got) < want and time.monotonic() < end:
        got += [(s.channel, s.value) for s in driver.read(0.05)]
    return got


def test_controllers_notes_bend_and_programs_become_channels() -> None:
    mock, driver = rig(cc14=(7,))
    try:
        mock.send(
            [
                cc(1, 127),
                cc(7, 64), cc(39, 1),  # 14-bit: (64 << 7 | 1) / 16383
                mido.Message("note_on", note=36, velocity=127),
                mido.Message("polytouch", note=36, value=64),
                mido.Message("note_off", note=36, velocity=40),
                mido.Message("pitchwheel", pitch=-8192),
                mido.Message("aftertouch", value=127),
                mido.Message("program_change", program=5),
            ]
        )  # fmt: skip
        got = read(driver, want=11)
    finally:
        driver.close()
        mock.stop()
    assert got == [
        ("midi/cc/1", 1.0),
        ("midi/cc/7", 64 * 128 / 16383),
        ("midi/cc/7", (64 << 7 | 1) / 16383),
        ("midi/note/36", 1.0),
        ("midi/note/36/gate", 1.0),
        ("midi/note/36/pressure", 64 / 127),
        ("midi/note/36", 0.0),
        ("midi/note/36/gate", 0.0),
        ("midi/pitch", -1.0),
        ("midi/pressure", 1.0),
        ("midi/program", 5.0),
    ]


def test_nrpn_and_channel_selection() -> None:
    mock, driver = rig(channel=2, split_channels=True)
    try:
        mock.send([cc(1, 10, channel=0)])  # channel 1: not ours
        mock.send([cc(99, 1, 1), cc(98, 2, 1), cc(6, 100, 1), cc(38, 3, 1)])
        got = read(driver, want=2)
    finally:
        driver.close()
        mock.stop()
    assert got == [
        ("midi/ch2/nrpn/130", (100 << 7) / 16383),
        ("midi/ch2/nrpn/130", (100 << 7 | 3) / 16383),
    ]


def test_a_port_that_vanishes_goes_offline_and_comes_back() -> None:
    mock, driver = rig()
    try:
        mock.unplug()
        with pytest.raises(DriverError):
            end = time.monotonic() + 3
            while time.monotonic() < end:
                driver.read(0.05)
        driver.close()
        with pytest.raises(DeviceNotFound):
            driver.open()
        mock.plug()
        driver.open()
        end = time.monotonic() + 2
        while not mock.connected and time.monotonic() < end:
            time.sleep(0.01)
        mock.send([cc(3, 0)])
        assert read(driver, want=1) == [("midi/cc/3", 0.0)]
    finally:
        driver.close()
        mock.stop()


def test_ports_match_by_substring_through_the_backend() -> None:
    mock = MidiDeviceMock("m", MidiMockOptions(port="Launch Control XL", rate_hz=0))
    mock.start()
    try:
        driver = MidiDriver(
            "lc", MidiOptions(port="launch control", backend="puppet.mocks.midi.backend"), MONOTONIC
        )
        driver.open()
        assert driver._port_name == "Launch Control XL"
        driver.close()
        assert "Launch Control XL" in mido.Backend("puppet.mocks.midi.backend").get_input_names()
    finally:
        mock.stop()


def test_without_a_backend_the_driver_uses_rtmidi(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MIDO_BACKEND", raising=False)
    driver = MidiDriver("faders", MidiOptions(port="nanoKONTROL"), MONOTONIC)
    with contextlib.suppress(DeviceNotFound):  # no MIDI system here (or no such port)
        driver.open()
    assert driver._backend.name == "mido.backends.rtmidi"  # mido's default, the system's MIDI
    driver.close()


def test_a_machine_without_midi_is_one_clear_health_line(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from puppet.drivers.midi import driver as midi
    from puppet.pump import DevicePump
    from puppet.types import Health

    monkeypatch.delenv("MIDO_BACKEND", raising=False)
    monkeypatch.setattr(midi, "ALSA_SEQUENCER", str(tmp_path / "no-seq"))  # as on this machine
    pump = DevicePump(MidiDriver("faders", MidiOptions(port="nanoKONTROL"), MONOTONIC), MONOTONIC)
    pump.start()
    try:
        end = time.monotonic() + 3
        while not pump.status().detail.startswith("open failed") and time.monotonic() < end:
            time.sleep(0.01)
        status = pump.status()
    finally:
        pump.stop()
    assert status.health is Health.OFFLINE
    assert status.detail == (
        f"open failed: no MIDI system: {tmp_path / 'no-seq'} is absent (no ALSA sequencer)"
        " for mido.backends.rtmidi"
    )
    assert "\n" not in status.detail


def test_puppet_mock_midi_is_a_fader_box_another_process_reads() -> None:
    import json
    import subprocess
    import sys

    box = subprocess.Popen(
        [sys.executable, "-m", "puppet", "mock", "midi", "--port", "box 7", "--cc14", "7",
         "--rate", "200", "--duration", "5", "--json"],
        stdout=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        assert box.stdout is not None
        hello = json.loads(box.stdout.readline())
        assert hello["port"] == "box 7" and hello["backend"] == "puppet.mocks.midi.backend"
        driver = MidiDriver(
            "box", MidiOptions(port="box", backend=hello["backend"], cc14=(7,)), MONOTONIC
        )
        driver.open()
        try:
            names = {name for name, _ in read(driver, want=50)}
        finally:
            driver.close()
        assert {"box/cc/1", "box/cc/2", "box/cc/3", "box/cc/7"} <= names
        assert "box/cc/39" not in names  # the LSB went into cc/7's 14 bits
    finally:
        box.terminate()
        box.wait(5)


def test_puppet_mock_midi_refuses_bad_options(capsys: pytest.CaptureFixture[str]) -> None:
    from puppet.mocks.midi.cli import main

    assert main(["--cc14", "40", "--duration", "0.01"]) == 2
    assert "--cc14" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--cc", "1,x"])
