"""Helpers for the CAN tests: drivers built from TOML-like tables, waiting, reading."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from puppet.clock import MONOTONIC
from puppet.config.schema import Where, parse
from puppet.drivers.can.driver import CanDriver
from puppet.mocks.can.server import CanNodeMock
from puppet.types import Health

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def make_driver(table: dict[str, Any], name: str = "imu") -> CanDriver:
    opts = parse(CanDriver.Options, table, Where(str(CONFIGS / "test.toml"), "devices[0].options"))
    return CanDriver(name, opts, MONOTONIC)


def wait_for(pred: Callable[[], bool], timeout: float = 5.0, step: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()


DEADLINE_S = 8.0  # what a loaded two-core machine may take; a quiet one takes milliseconds


def collect(
    driver: CanDriver, done: Callable[[dict[str, float]], bool], timeout: float = DEADLINE_S
) -> dict[str, float]:
    """Latest value per channel, read until ``done(got)`` or the deadline."""
    got: dict[str, float] = {}
    end = time.monotonic() + timeout
    while not done(got) and time.monotonic() < end:
        got.update({s.channel: s.value for s in driver.read(0.05)})
    return got


def has(*channels: str) -> Callable[[dict[str, float]], bool]:
    return lambda got: all(c in got for c in channels)


def health_of(pump: Any) -> Health:
    return pump.status().health  # type: ignore[no-any-return]


def imu_table(mock: CanNodeMock, **extra: Any) -> dict[str, Any]:
    table: dict[str, Any] = {
        "interface": mock.options.transport,
        "channel": f"mock:{mock.name}",
        "dbc": "can/sensors.dbc",
        "messages": [{"message": "imu_orientation"}, {"message": "encoders_a"}],
    }
    if mock.options.encoders == 0:  # a message the mock never sends would read as stale
        table["messages"] = [{"message": "imu_orientation"}]
    if mock.options.transport == "slcan":
        table["bus"] = {"sleep_after_open": 0}
    table.update(extra)
    return table
