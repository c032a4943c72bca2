"""Stations in their own processes and a stage in this one, on loopback."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
STATION_PROC = Path(__file__).with_name("station_proc.py")

RIG = """
[[rig.joints]]
name = "root"
kind = "ball"
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def station_config(
    tmp: Path, station: str, network: str, *, channels: int = 2, rate_hz: float = 250.0
) -> Path:
    chans = ", ".join(
        f'{{ name = "c{i}", kind = "sine", frequency = 1.0 }}' for i in range(channels)
    )
    text = f"""
    [daemon]
    rate_hz = {rate_hz}
    [network]
    stage = "show1"
    station = "{station}"
    {network}
    [[devices]]
    name = "sig"
    driver = "signal"
    [devices.options]
    rate_hz = {rate_hz}
    channels = [{chans}]
    [[outputs]]
    name = "net"
    kind = "station"
    """
    path = tmp / f"{station}.toml"
    path.write_text(RIG + textwrap.dedent(text))
    return path


def stage_config(
    tmp: Path, network: str, stations: dict[str, str], *, rate_hz: float = 250.0
) -> Path:
    devices = "".join(
        f"""
    [[devices]]
    name = "{name}"
    driver = "station"
    stale_after_s = 0.3
    [devices.options]
    station = "{name}"
    {options}
    """
        for name, options in stations.items()
    )
    text = f"""
    [daemon]
    rate_hz = {rate_hz}
    [network]
    stage = "show1"
    {network}
    {devices}
    """
    path = tmp / "stage.toml"
    path.write_text(RIG + textwrap.dedent(text))
    return path


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    e["PUPPET_PURE"] = "1"
    return e


def start_station(
    config: Path, offset_s: float = 0.0, prefix: tuple[str, ...] = ()
) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [*prefix, sys.executable, str(STATION_PROC), str(config), repr(offset_s)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(), cwd=ROOT,
    )  # fmt: skip
    return proc


def stop(proc: subprocess.Popen[str], kill: bool = False) -> None:
    if proc.poll() is None:
        proc.kill() if kill else proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


def until(check: Callable[[], Any], timeout: float, what: str) -> Any:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = check()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
