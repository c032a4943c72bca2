"""SIGTERM and Ctrl-C stop the daemon cleanly: devices closed, sinks flushed, exit 0."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_and_finishes_the_take(tmp_path: Path, sig: signal.Signals) -> None:
    takes = tmp_path / "takes"
    proc = subprocess.Popen(
        [sys.executable, "-m", "puppet.cli", "run", "--record", str(takes), "--status", "off"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not list(takes.glob("*.mcap.partial")):
            time.sleep(0.1)
        assert list(takes.glob("*.mcap.partial")), "recording never started"
        time.sleep(1.0)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "stopped:" in out
    finished = list(takes.glob("*.mcap"))
    assert len(finished) == 1 and not list(takes.glob("*.partial"))  # flushed and renamed
    info = subprocess.run(
        [sys.executable, "-m", "puppet.cli", "take", "info", str(finished[0])],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert info.returncode == 0, info.stderr
