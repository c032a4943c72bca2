"""The mock behind each transport: slcan on a pty, a child process, the daemon."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from can_helpers import collect, has, imu_table, make_driver, wait_for

from puppet.mocks.can.server import CanMockOptions, CanNodeMock
from puppet.mocks.can.transports import SlcanTransport


def test_slcan_adapter_speaks_lawicel(can_mock: Any) -> None:
    mock: CanNodeMock = can_mock(transport="slcan", imu_rate_hz=200)
    driver = make_driver(imu_table(mock, bitrate=1_000_000))
    driver.open()
    try:
        got = collect(driver, has("imu/imu_orientation/roll", "imu/encoders_a/enc0"))
    finally:
        driver.close()
    assert abs(got["imu/imu_orientation/roll"]) <= 20.0 + 0.01
    assert "imu/encoders_a/enc0" in got
    adapter = mock.transport
    assert isinstance(adapter, SlcanTransport)
    # No gap invented: only frames the adapter dropped (a host too slow to read) are missing.
    assert all(spec.drops <= adapter.dropped[spec.frame_id] for spec in driver.specs())
    commands = adapter.commands
    assert "S8" in commands and "O" in commands  # 1 Mbit/s, channel opened
    assert wait_for(lambda: commands[-1] == "C")  # and closed on shutdown


@pytest.mark.slow
def test_separate_process_over_slcan() -> None:
    mock = CanNodeMock(
        "can-child", CanMockOptions(transport="slcan", process=True, imu_rate_hz=500)
    )
    endpoint = mock.start()
    try:
        assert Path(endpoint).exists()
        driver = make_driver(imu_table(mock))
        driver.open()
        try:
            got = collect(driver, has("imu/imu_orientation/pitch", "imu/encoders_a/enc2"))
        finally:
            driver.close()
    finally:
        mock.stop()
    assert "imu/imu_orientation/pitch" in got and "imu/encoders_a/enc2" in got


def test_virtual_process_mode_is_a_config_error() -> None:
    from puppet.config.schema import Where, parse
    from puppet.errors import ConfigError

    with pytest.raises(ConfigError, match="in-process only"):
        parse(CanMockOptions, {"process": True}, Where("x.toml", "mocks[0].options"))


def test_cli_prints_a_config_snippet_that_loads_from_any_folder(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from puppet.config import load
    from puppet.mocks.can.cli import main

    assert main(["--duration", "0.2", "--canopen", "5", "--name", "cli-test"]) == 0
    out = capsys.readouterr().out
    assert 'interface = "slcan"' in out and "sleep_after_open = 0" in out
    snippet = out[out.index("[[devices]]") : out.index("Ctrl-C")]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    config = elsewhere / "pasted.toml"
    config.write_text('[[rig.joints]]\nname = "root"\nkind = "ball"\n\n' + snippet)
    cfg = load(config)  # the DBC and EDS paths resolve: load checks both files exist
    assert [d.name for d in cfg.devices] == ["imu", "co_imu"]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("config", "device"),
    [
        ("can-imu", "torso_imu"),
        ("can-inline", "tilt"),
        ("can-canopen", "co_imu"),
        ("can-slcan", "imu"),
    ],
)
def test_daemon_runs_the_example_config(repo: Path, config: str, device: str) -> None:
    from puppet.daemon import Daemon

    daemon = Daemon.from_file(str(repo / "configs" / f"{config}.toml"))
    summary = daemon.run(1.2)
    status = {d["name"]: d for d in summary["devices"]}[device]
    assert status["health"] == "ok", status
    assert status["samples"] > 100 and status["errors"] == 0


@pytest.mark.parametrize("reader", ["direct", "notifier"])
def test_both_readers_deliver_every_frame_in_order(can_mock: Any, reader: str) -> None:
    mock: CanNodeMock = can_mock(transport="virtual", imu_rate_hz=500, encoders=3)
    driver = make_driver(imu_table(mock, reader=reader))
    driver.open()
    try:
        enough = has("imu/imu_orientation/pitch", "imu/encoders_a/enc2")
        got = collect(driver, lambda got: enough(got) and driver.frames > 100)
        frames, drops = driver.frames, driver.drops
        assert (driver._link._notifier is None) == (reader == "direct")  # type: ignore[union-attr]
    finally:
        driver.close()
    assert "imu/imu_orientation/pitch" in got and "imu/encoders_a/enc2" in got
    assert frames > 100 and drops == 0  # the counter signals see no gap either way


@pytest.mark.parametrize("rates", [True, False])
def test_imu_rates_off_sends_orientation_only(rates: bool) -> None:
    from puppet.mocks.can.nodes import SensorNodes

    nodes = SensorNodes(imu_rates=rates, imu_rate_hz=100.0, encoders=0)
    ids = {frame_id for t in (0.001, 0.011, 0.021) for frame_id, _, _ in nodes.due(t)}
    names = {nodes.db.get_message_by_frame_id(i).name for i in ids}
    assert names == ({"imu_orientation", "imu_rate"} if rates else {"imu_orientation"})
