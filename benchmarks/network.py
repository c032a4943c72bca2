"""Network benchmarks: stations in their own processes streaming to a stage, on loopback.

Keys (``puppet bench network --json``; targets in ``benchmarks/network_targets.json``):

* ``net_sample_latency_us_p50`` / ``_p99`` — a station's device read (its
  receive time) → the sample in the stage's channel table, one station,
  10 channels at 1 kHz published on each read (``batch = "read"``), both
  processes on this machine's one monotonic clock (``retime = false``), so
  the difference is the latency itself. Target ≤ 500 / ≤ 2,000.
* ``net_sample_latency_us_p50_tick`` / ``_p99_tick`` — the same through the
  default per-tick batches of the throughput run (a sample waits for its
  station's next tick: up to 4 ms at 250 Hz).
* ``net_samples_per_s`` — samples the stage received per second from 3
  stations × 100 channels at 250 Hz (75,000/s offered);
  ``net_offered_samples_per_s`` what the stations generated, ``net_drops``
  batches lost on the way or in the stage's queue (target 0).
* ``net_cpu_share_station`` (the mean of the three station processes) /
  ``net_cpu_share_stage`` — CPU time / wall time while streaming (one core = 1.0).
* ``net_clock_offset_error_us`` — |estimated − true| offset of a station
  whose clock is moved by a known 73.4 ms, after it settled (the median of
  the readings over the run; ``_max`` the worst). Target ≤ 200.
* ``net_stage_lateness_us_p99_3_stations`` / ``_no_stations`` and
  ``net_stage_lateness_ratio`` — the stage loop's lateness p99 with three
  stations streaming vs the same stage with none running; both stages also
  read a local 10-channel device at 250 Hz (a show's stage has its own
  gamepad; an idle loop's lateness is near zero and makes no ratio). Target ≤ 1.2.

Every process shares the machine's cores: on a loaded machine the figures
swing with the load.
"""

from __future__ import annotations

import contextlib
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from puppet.config import load
from puppet.daemon import Daemon
from puppet.types import Sample

RIG = '[[rig.joints]]\nname = "root"\nkind = "ball"\n'
TRUE_OFFSET_S = 0.0734


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _station_toml(name: str, port: int, channels: int, rate_hz: float, batch: str) -> str:
    chans = ", ".join(f'{{ name = "c{i}", kind = "sine" }}' for i in range(channels))
    return RIG + textwrap.dedent(f"""
        [daemon]
        rate_hz = 250.0
        [network]
        stage = "bench"
        station = "{name}"
        connect = ["tcp/127.0.0.1:{port}"]
        [[devices]]
        name = "sig"
        driver = "signal"
        [devices.options]
        rate_hz = {rate_hz}
        channels = [{chans}]
        [[outputs]]
        name = "net"
        kind = "station"
        [outputs.options]
        batch = "{batch}"
        """)


def _stage_toml(port: int, stations: Sequence[str], retime: bool) -> str:
    devices = "".join(
        textwrap.dedent(f"""
        [[devices]]
        name = "{name}"
        driver = "station"
        [devices.options]
        station = "{name}"
        retime = {str(retime).lower()}
        """)
        for name in stations
    )
    network = f'[daemon]\nrate_hz = 250.0\n[network]\nstage = "bench"\nport = {port}\n'
    # the stage's own device (the body gamepad of a show): in the runs with and without stations
    pad = ", ".join(f'{{ name = "c{i}", kind = "sine" }}' for i in range(10))
    local = f'[[devices]]\nname = "pad"\ndriver = "signal"\n[devices.options]\nrate_hz = 250.0\nchannels = [{pad}]\n'
    return RIG + network + local + devices


@contextlib.contextmanager
def _stations(
    tmp: Path, configs: dict[str, str], offsets: dict[str, float]
) -> Iterator[list[subprocess.Popen[str]]]:
    env = dict(os.environ, PUPPET_PURE="1")
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    procs = []
    try:
        for name, text in configs.items():
            path = tmp / f"{name}.toml"
            path.write_text(text)
            cmd = [sys.executable, "-m", "puppet.benchmarks.network_station", str(path)]
            cmd.append(repr(offsets.get(name, 0.0)))
            procs.append(
                subprocess.Popen(
                    cmd, env=env, text=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
                )
            )
        yield procs
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)


def _stage(tmp: Path, text: str) -> Daemon:
    path = tmp / "stage.toml"
    path.write_text(text)
    return Daemon(load(path))


def _until(check: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if check():
            return True
        time.sleep(0.05)
    return False


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class _Tap:
    """Latency of every sample the stage applies: its arrival minus its receive time."""

    def __init__(self, daemon: Daemon, prefix: str = "") -> None:
        self.clock = daemon.clock
        self.prefix = prefix
        self.on = False
        self.latency: list[float] = []
        self.count = 0
        daemon.add_raw_tap(self)

    def __call__(self, device: str, samples: Sequence[Sample]) -> None:
        if not self.on:
            return
        now = self.clock.now()
        for s in samples:
            if "/clock/" not in s.channel and device != "pad":
                self.count += 1
                self.latency.append(now - s.receive_time)


def _pct(values: list[float], q: float) -> float:
    return round(float(np.percentile(np.asarray(values) * 1e6, q)), 1) if values else float("nan")


def bench_latency(tmp: Path, seconds: float) -> dict[str, float]:
    port = _port()
    stage = _stage(tmp, _stage_toml(port, ["s1"], retime=False))
    tap = _Tap(stage)
    stage.start()
    try:
        with _stations(tmp, {"s1": _station_toml("s1", port, 10, 1000.0, "read")}, {}):
            _until(lambda: stage.pumps[1].status().samples > 1000, 20)
            tap.on = True
            time.sleep(seconds)
            tap.on = False
    finally:
        stage.stop()
    return {
        "net_sample_latency_us_p50": _pct(tap.latency, 50),
        "net_sample_latency_us_p99": _pct(tap.latency, 99),
    }


def bench_throughput(tmp: Path, seconds: float) -> dict[str, float]:
    port = _port()
    names = ["s1", "s2", "s3"]
    stage = _stage(tmp, _stage_toml(port, names, retime=False))
    tap = _Tap(stage)
    stage.start()
    try:
        configs = {n: _station_toml(n, port, 100, 250.0, "tick") for n in names}
        with _stations(tmp, configs, {}) as procs:
            _until(lambda: all(p.status().samples > 5000 for p in stage.pumps[1:]), 30)
            lost0 = sum(p.driver.decoder.lost + p.driver.dropped for p in stage.pumps[1:])  # type: ignore[attr-defined]
            cpu0 = [_cpu_s(p.pid) for p in procs]
            own0, wall0 = os.times(), time.perf_counter()
            tap.on = True
            time.sleep(seconds)
            tap.on = False
            wall = time.perf_counter() - wall0
            own1 = os.times()
            cpu1 = [_cpu_s(p.pid) for p in procs]
            lost = sum(p.driver.decoder.lost + p.driver.dropped for p in stage.pumps[1:]) - lost0  # type: ignore[attr-defined]
        lateness = stage.loop.stats.summary()["lateness_us_p99"]
    finally:
        stage.stop()
    station_share = statistics.mean((b - a) / wall for a, b in zip(cpu0, cpu1))
    stage_share = (own1.user + own1.system - own0.user - own0.system) / wall
    return {
        "net_samples_per_s": round(tap.count / wall),
        "net_offered_samples_per_s": 3 * 100 * 250,
        "net_drops": lost,
        "net_cpu_share_station": round(station_share, 3),
        "net_cpu_share_stage": round(stage_share, 3),
        "net_sample_latency_us_p50_tick": _pct(tap.latency, 50),
        "net_sample_latency_us_p99_tick": _pct(tap.latency, 99),
        "net_stage_lateness_us_p99_3_stations": lateness,
    }


def bench_idle_stage(tmp: Path, seconds: float) -> float:
    stage = _stage(tmp, _stage_toml(_port(), ["s1", "s2", "s3"], retime=False))
    stage.start()
    try:
        time.sleep(seconds)
        return float(stage.loop.stats.summary()["lateness_us_p99"])
    finally:
        stage.stop()


def bench_clock(tmp: Path, seconds: float) -> dict[str, float]:
    port = _port()
    stage = _stage(tmp, _stage_toml(port, ["s1"], retime=True))
    stage.start()
    errors: list[float] = []
    try:
        with _stations(
            tmp, {"s1": _station_toml("s1", port, 4, 250.0, "tick")}, {"s1": TRUE_OFFSET_S}
        ):
            driver: Any = stage.pumps[1].driver
            _until(lambda: driver.estimator.pings >= 24, 30)
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                offset = driver.estimator.offset_at(stage.clock.now())
                if offset is not None:
                    errors.append(abs(offset - (-TRUE_OFFSET_S)) * 1e6)
                time.sleep(0.1)
            rtt = driver.estimator.rtt()
    finally:
        stage.stop()
    return {
        "net_clock_offset_error_us": round(statistics.median(errors), 1)
        if errors
        else float("nan"),
        "net_clock_offset_error_us_max": round(max(errors), 1) if errors else float("nan"),
        "net_clock_rtt_us": round(rtt * 1e6, 1) if rtt is not None else float("nan"),
    }


def run(quick: bool = False) -> dict[str, Any]:
    s = 2.0 if quick else 8.0
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        out: dict[str, Any] = {}
        out.update(bench_latency(tmp, s))
        out.update(bench_throughput(tmp, s))
        idle = bench_idle_stage(tmp, s)
        out["net_stage_lateness_us_p99_no_stations"] = idle
        busy = out["net_stage_lateness_us_p99_3_stations"]
        out["net_stage_lateness_ratio"] = round(busy / idle, 2) if idle > 0 else float("nan")
        out.update(bench_clock(tmp, s))
    return out
