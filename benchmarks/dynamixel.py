"""Dynamixel read rates through the wire-timed emulator (``puppet bench dynamixel --json``).

For N = 10 and 30 servos at 1 and 4 Mbaud:

* ``dxl_read_hz_n{N}_{1m|4m}`` — full read cycles per second of
  :class:`drivers.dynamixel.driver.DynamixelDriver` (Fast Sync Read, validated,
  pipelined, samples built);
* ``dxl_limit_hz_n{N}_{1m|4m}`` — the Fast Sync Read wire limit: instruction
  (14 + N bytes) plus reply (8 + 8N bytes) at 10 bits per byte, plus the
  emulator's configured turnaround; return delay 0;
* ``dxl_ratio_n{N}_{1m|4m}`` — read / limit (target ≥ 0.9);
* ``dxl_sdk_hz_n{N}_{1m|4m}`` — the plain ``GroupSyncRead.txRxPacket`` loop of
  the SDK's examples, same emulator, same run (target: read ≥ 1.5× this);
* ``dxl_cpu_us_per_cycle`` — the driver thread's CPU time per cycle, N = 10 at
  4 Mbaud (target ≤ 50 µs).

The emulator runs in its own process (as a real bus would be outside ours),
busy-waiting the last 200 µs before each reply so its timing is true to the
wire; each run takes a fresh one.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from drivers.dynamixel import protocol as p

TURNAROUND_US = 20.0
CASES = [(10, 1_000_000, "1m"), (30, 1_000_000, "1m"), (10, 4_000_000, "4m"), (30, 4_000_000, "4m")]


def limit_hz(n: int, baud: int, turnaround_us: float = TURNAROUND_US) -> float:
    wire = p.wire_time_s((14 + n) + (8 + 8 * n), baud)
    return 1.0 / (wire + turnaround_us * 1e-6)


class _Emulator:
    def __init__(self, n: int, baud: int) -> None:
        root = Path(__file__).resolve().parent.parent
        env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        cmd = [
            sys.executable,
            "-m",
            "mocks.dynamixel.cli",
            "--ids",
            f"1-{n}",
            "--baud",
            str(baud),
            "--turnaround-us",
            str(TURNAROUND_US),
            "--motion",
            "sine",
            "--spin-us",
            "200",
        ]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env, cwd=root)
        assert self.proc.stdout is not None
        self.path = self.proc.stdout.readline().strip()
        if not self.path:
            raise RuntimeError("the emulator did not print a port path")

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def _ours(path: str, n: int, baud: int, seconds: float) -> tuple[float, float]:
    from drivers.dynamixel.driver import DynamixelDriver, DynamixelOptions
    from puppet.clock import MONOTONIC

    opts = DynamixelOptions(port=path, baud=baud, ids=f"1-{n}", rate_hz=0.0, method="fast_sync")
    drv = DynamixelDriver("bench", opts, MONOTONIC)
    drv.open()
    try:
        for _ in range(20):
            drv.read(0.05)
        full = 0
        cycles = 0
        cpu0, t0 = time.thread_time(), time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            if len(drv.read(0.05)) == n:
                full += 1
            cycles += 1
        wall = time.perf_counter() - t0
        cpu = time.thread_time() - cpu0
    finally:
        drv.close()
    return full / wall, cpu / max(cycles, 1) * 1e6


def _sdk(path: str, n: int, baud: int, seconds: float) -> float:
    import dynamixel_sdk as sdk
    import dynamixel_sdk.port_handler as port_handler

    port_handler.LATENCY_TIMER = 16  # as shipped: the examples do not change it
    port = sdk.PortHandler(path)
    port.baudrate = baud
    port.openPort()
    ph = sdk.PacketHandler(2.0)
    group = sdk.GroupSyncRead(port, ph, 132, 4)
    for i in range(1, n + 1):
        group.addParam(i)
    try:
        ok = 0
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            if group.txRxPacket() == sdk.COMM_SUCCESS:
                for i in range(1, n + 1):
                    if group.isAvailable(i, 132, 4):
                        group.getData(i, 132, 4)
                ok += 1
        return ok / (time.perf_counter() - t0)
    finally:
        port.closePort()


def run(quick: bool = False) -> dict[str, float | int]:
    seconds = 0.4 if quick else 2.0
    cases = CASES[2:3] if quick else CASES
    out: dict[str, Any] = {}
    for n, baud, tag in cases:
        emu = _Emulator(n, baud)
        try:
            hz, cpu = _ours(emu.path, n, baud, seconds)
            sdk_hz = _sdk(emu.path, n, baud, seconds)
        finally:
            emu.close()
        lim = limit_hz(n, baud)
        out[f"dxl_read_hz_n{n}_{tag}"] = round(hz, 1)
        out[f"dxl_limit_hz_n{n}_{tag}"] = round(lim, 1)
        out[f"dxl_ratio_n{n}_{tag}"] = round(hz / lim, 3)
        out[f"dxl_sdk_hz_n{n}_{tag}"] = round(sdk_hz, 1)
        if (n, tag) == (10, "4m"):
            out["dxl_cpu_us_per_cycle"] = round(cpu, 1)
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
