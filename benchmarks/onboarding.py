"""Plugged-in to puppeteering: ``puppet bench onboarding``.

Keys:

* ``onboarding_s`` — the scripted newcomer's flow, end to end: ``puppet devices``
  (a process), ``puppet init`` for what it found (a process), then the written
  config loaded and run until a joint has moved by more than a degree. Wire-level
  mocks stand in for a gamepad and a Dynamixel waldo (``--mock hid,dynamixel``),
  so the probes, the starter config and the daemon are the real code paths.
  Most of it is the listening the probes do (``--listen-s``, 1 s by default) and
  ``init``'s look at each device's channels.
* ``onboarding_devices_s`` / ``onboarding_init_s`` / ``onboarding_run_to_moving_s``
  — the three steps.
* ``onboarding_moved`` — whether the puppet moved (the flow failed if not).

Reported, not asserted: the figures follow the machine's load.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

MOCKS = "hid,dynamixel"
MOVED_RAD = np.radians(1.0)


def _puppet(*args: str) -> float:
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH", "")) if p)
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "puppet", *args],
        check=True, capture_output=True, env=env, timeout=120,
    )  # fmt: skip
    return time.perf_counter() - t0


def run_to_moving(config: Path, limit_s: float = 10.0) -> tuple[float, bool]:
    """Seconds from loading ``config`` until a degree of freedom moved by a degree."""
    from puppet.config import load
    from puppet.daemon import Daemon

    t0 = time.perf_counter()
    daemon = Daemon(load(config))
    daemon.start()
    try:
        first = None
        while time.perf_counter() - t0 < limit_s:
            tick = daemon.mailbox.get()
            if tick is not None:
                q = np.array(tick.q)
                if first is None:
                    first = q
                elif np.max(np.abs(q - first)) > MOVED_RAD:
                    return time.perf_counter() - t0, True
            time.sleep(0.005)
        return time.perf_counter() - t0, False
    finally:
        daemon.stop()


def run(quick: bool = False) -> dict[str, Any]:
    listen = "0.5" if quick else "1.0"
    with tempfile.TemporaryDirectory(prefix="puppet-onboarding-") as tmp:
        t_devices = _puppet("devices", "--mock", MOCKS, "--listen-s", listen)
        t_init = _puppet("init", tmp, "--mock", MOCKS, "--listen-s", listen)
        t_run, moved = run_to_moving(Path(tmp) / "puppet.toml")
    return {
        "onboarding_s": round(t_devices + t_init + t_run, 2),
        "onboarding_devices_s": round(t_devices, 2),
        "onboarding_init_s": round(t_init, 2),
        "onboarding_run_to_moving_s": round(t_run, 2),
        "onboarding_moved": moved,
    }
