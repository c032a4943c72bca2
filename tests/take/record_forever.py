"""Record synthetic ticks until killed; print each tick index known to be synced.

Used by the kill -9 test: ``python record_forever.py DIR``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from take_helpers import FakeContext, TickMaker, small_skeleton

from puppet.clock import MonotonicClock
from puppet.take.config import RecordSection
from puppet.take.recorder import RecorderSink
from puppet.types import Sample


def main() -> None:
    directory = Path(sys.argv[1])
    skeleton = small_skeleton()
    channels = [f"dev/{i}" for i in range(8)]
    fake = FakeContext(skeleton, channels, ["a", "b"])
    clock = MonotonicClock()
    sink = RecorderSink(
        "rec", RecordSection(dir=directory, auto_start=True, sync_interval_s=0.05), clock
    )
    sink.start(fake.ctx)
    maker = TickMaker(skeleton, len(channels), 2)
    last = -1
    index = 0
    print("ready", flush=True)
    while True:
        t = clock.now()
        fake.raw("dev", [Sample(c, float(index), None, t) for c in channels])
        sink.consume(maker.tick(index, t))
        index += 1
        if sink.synced_tick != last:
            last = sink.synced_tick
            print(f"synced {last}", flush=True)
        time.sleep(0.0005)


if __name__ == "__main__":
    main()
