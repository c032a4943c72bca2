"""A stage and stations in separate processes on loopback: channels, clock, drop-out, return."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from puppet.config import load
from puppet.daemon import Daemon
from puppet.take.reader import read_take
from puppet.take.recorder import RecorderSink
from puppet.types import Health, Sample
from tests.network.net_helpers import (
    free_port,
    stage_config,
    start_station,
    station_config,
    stop,
    until,
)

pytestmark = pytest.mark.slow


class Tap:
    """Every raw sample the stage sees, with when it saw it."""

    def __init__(self, daemon: Daemon) -> None:
        self.daemon = daemon
        self.seen: list[tuple[float, Sample]] = []
        daemon.add_raw_tap(self)

    def __call__(self, device: str, samples: Sequence[Sample]) -> None:
        now = self.daemon.clock.now()
        self.seen.extend((now, s) for s in samples)

    def channel(self, name: str) -> list[tuple[float, Sample]]:
        return [(t, s) for t, s in self.seen if s.channel == name]


def _health(daemon: Daemon, name: str) -> Health:
    return next(p.status().health for p in daemon.pumps if p.name == name)


def _fresh(daemon: Daemon, channel: str) -> bool:
    table = daemon.channels
    i = table.index(channel)
    return bool(daemon.clock.now() - table.stamps[i] <= table.stale_after[i])


def test_station_channels_reach_the_stage_retimed_and_come_back_after_a_kill(
    tmp_path: Path,
) -> None:
    port = free_port()
    station = station_config(tmp_path, "arms", f'connect = ["tcp/127.0.0.1:{port}"]')
    config = stage_config(tmp_path, f"port = {port}", {"arms": "offline_after_s = 1.0"})
    takes = tmp_path / "takes"
    stage = Daemon(load(config))
    stage.add_sink(RecorderSink.for_directory(takes, stage.config, stage.clock))  # --record
    tap = Tap(stage)
    stage.start()
    proc = start_station(station)
    try:
        until(lambda: tap.channel("arms/sig/c0"), 20, "the station's first samples")
        until(lambda: _health(stage, "arms") is Health.OK, 5, "the station ok")
        until(lambda: tap.channel("arms/clock/rtt_us"), 5, "a clock estimate")
        # re-timed into the stage clock: read on the station a little before the stage saw it
        recent = tap.channel("arms/sig/c0")[-50:]
        ages = [seen - s.receive_time for seen, s in recent]
        assert all(-0.005 < age < 0.25 for age in ages), ages
        assert {"arms/sig/c0", "arms/sig/c1"} <= set(stage.channels.names())
        until(lambda: stage.summary()["clocks"]["arms"]["pings"] >= 16, 10, "16 pongs")
        clock = stage.summary()["clocks"]["arms"]
        assert clock["pings"] > 0 and abs(clock["offset_us"]) < 5000 and clock["rtt_us"] > 0
        assert "offset" in next(p.status().detail for p in stage.pumps)

        ticks = stage.loop.stats.summary()["ticks"]
        stop(proc, kill=True)
        until(lambda: not _fresh(stage, "arms/sig/c0"), 3, "its channels stale after the kill")
        # its session gone (the liveliness token withdrawn): offline without waiting
        until(lambda: _health(stage, "arms") is Health.OFFLINE, 4, "offline")
        proc = start_station(station)
        until(lambda: _health(stage, "arms") is Health.OK, 20, "ok again after the restart")
        n = len(tap.channel("arms/sig/c0"))
        until(lambda: len(tap.channel("arms/sig/c0")) > n + 50, 5, "samples flowing again")
        assert stage.loop.stats.summary()["ticks"] > ticks  # the stage kept ticking throughout
    finally:
        stop(proc)
        stage.stop()
    # the take marks the gap (health events) and keeps the samples from both sides of it
    (path,) = takes.glob("*.mcap")
    take = read_take(path)
    health = [e["data"]["health"] for e in take.events if e.get("kind") == "health"]
    assert "offline" in health and "ok" in health[health.index("offline") :], health
    t, _ = take.raw.series("arms/sig/c0")
    gap = int(np.argmax(np.diff(t)))
    assert t[gap + 1] - t[gap] > 0.3 and gap >= 10 and len(t) - gap > 50  # before and after
    assert "arms/clock/offset_us" in take.raw.names


def test_a_known_clock_offset_is_estimated_and_removed(tmp_path: Path) -> None:
    port = free_port()
    true_offset = -0.25  # the station's clock runs 250 ms ahead: stage = station − 0.25 s
    station = station_config(tmp_path, "face", f'connect = ["tcp/127.0.0.1:{port}"]')
    stage = Daemon(load(stage_config(tmp_path, f"port = {port}", {"face": ""})))
    tap = Tap(stage)
    stage.start()
    proc = start_station(station, offset_s=-true_offset)
    try:
        until(lambda: len(tap.channel("face/clock/offset_us")) >= 16, 25, "16 pongs")
        offset_us = tap.channel("face/clock/offset_us")[-1][1].value
        # loose on a shared, loaded test machine; `puppet bench network` measures the error
        assert abs(offset_us - true_offset * 1e6) < 3000, offset_us
        seen, s = tap.channel("face/sig/c0")[-1]
        assert -0.005 < seen - s.receive_time < 0.1  # the 250 ms is gone from the times
    finally:
        stop(proc)
        stage.stop()


def test_a_station_started_before_its_stage_connects_once_it_is_up(tmp_path: Path) -> None:
    port = free_port()
    proc = start_station(station_config(tmp_path, "arms", f'connect = ["tcp/127.0.0.1:{port}"]'))
    try:
        time.sleep(2.0)  # the station dials a stage that is not there yet
        stage = Daemon(load(stage_config(tmp_path, f"port = {port}", {"arms": ""})))
        stage.start()
        try:
            until(lambda: _health(stage, "arms") is Health.OK, 20, "the early station")
        finally:
            stage.stop()
    finally:
        stop(proc)


def test_a_stage_refuses_a_station_it_does_not_accept(tmp_path: Path) -> None:
    config = stage_config(tmp_path, f'port = {free_port()}\naccept = ["face"]', {"arms": ""})
    stage = Daemon(load(config))
    stage.start()
    try:
        status = until(
            lambda: next(
                (p.status() for p in stage.pumps if p.status().health is Health.FAULT), None
            ),
            5,
            "the refusal",
        )
        assert "not one this stage accepts" in status.detail
    finally:
        stage.stop()
    time.sleep(0.1)
