"""Threads carry their Python names into the OS (what `top -H` shows)."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import pytest

from puppet.threads import name_this_thread


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux /proc")
def test_thread_name_reaches_the_kernel() -> None:
    seen: list[str] = []

    def run() -> None:
        assert name_this_thread()
        seen.append(Path(f"/proc/self/task/{threading.get_native_id()}/comm").read_text().strip())

    t = threading.Thread(target=run, name="pump:a_long_device_name")
    t.start()
    t.join(5)
    assert seen == ["pump:a_long_dev"]  # the kernel keeps 15 bytes


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux /proc")
def test_the_loop_and_a_pump_are_named() -> None:
    from puppet.loop import FixedRateLoop

    names: list[str] = []
    done = threading.Event()

    def tick(now: float) -> None:
        if not names:
            names.append(Path(f"/proc/self/task/{threading.get_native_id()}/comm").read_text())
            done.set()

    loop = FixedRateLoop(tick, 200.0, name="loop")
    loop.start()
    try:
        assert done.wait(5)
    finally:
        loop.stop()
    assert names[0].strip() == "loop"
