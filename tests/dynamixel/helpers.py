"""Shared setup for the Dynamixel tests: an in-process emulated bus and a driver on it."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from typing import Any

from drivers.dynamixel.driver import DynamixelDriver, DynamixelOptions
from mocks.dynamixel.server import BusMockOptions, DynamixelBusMock
from puppet.clock import MONOTONIC


@contextlib.contextmanager
def bus(**kw: Any) -> Iterator[DynamixelBusMock]:
    kw.setdefault("motion", "still")
    kw.setdefault("baud", 1_000_000)
    mock = DynamixelBusMock("test-bus", BusMockOptions(**kw))
    mock.start()
    try:
        yield mock
    finally:
        mock.stop()


def driver(mock: DynamixelBusMock, **kw: Any) -> DynamixelDriver:
    kw.setdefault("ids", mock.options.ids)
    kw.setdefault("baud", mock.options.baud)
    kw.setdefault("rate_hz", 0.0)
    kw.setdefault("model", "auto")
    kw.setdefault("latency_timer_ms", 4.0)  # generous timeouts: the test machine is shared
    return DynamixelDriver("waldo", DynamixelOptions(port=str(mock.link), **kw), MONOTONIC)


def read_for(drv: DynamixelDriver, seconds: float = 0.0, cycles: int = 0) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    end = time.perf_counter() + seconds
    n = 0
    while time.perf_counter() < end or n < cycles:
        for s in drv.read(0.05):
            out.setdefault(s.channel, []).append(s.value)
        n += 1
    return out


def ticks_to_rad(ticks: float, zero: float = 2048.0, tpr: float = 4096.0) -> float:
    return (ticks - zero) * 2 * math.pi / tpr
