"""A daemon in its own process on a clock moved by a known offset (``puppet bench network``).

``python -m puppet.benchmarks.network_station CONFIG [OFFSET_S]`` runs until
SIGTERM/SIGINT and prints ``ready`` once started: the offset is what the stage
should estimate, so the benchmark (and the tests) know the true answer.
"""

from __future__ import annotations

import signal
import sys
import threading
import time

from puppet.config import load
from puppet.daemon import Daemon


class OffsetClock:
    """The monotonic clock moved by ``offset`` seconds (a station whose clock is off)."""

    def __init__(self, offset: float) -> None:
        self.offset = offset

    def now(self) -> float:
        return time.perf_counter() + self.offset

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


def main(argv: list[str]) -> int:
    offset = float(argv[1]) if len(argv) > 1 else 0.0
    daemon = Daemon(load(argv[0]), clock=OffsetClock(offset))
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    daemon.start()
    print("ready", flush=True)
    try:
        daemon.wait(None, stop)
    finally:
        daemon.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
