"""One python-can bus plus the Notifier thread that drains it into a queue.

The Notifier gets a listener with ``on_error``: without one its thread dies
silently on the first exception (REFERENCE.md, CAN). Here an error is
recorded, the driver's reader sees ``failed`` and re-creates the link.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Mapping
from typing import Any

# Bounded drain per read: keeps one read() short even after a long stall.
MAX_BATCH = 8192
NOTIFIER_TIMEOUT_S = 0.05


class _QueueListener:
    """A ``can.Listener``: frames into a queue, errors into ``failure``."""

    def __init__(self, link: BusLink) -> None:
        self._link = link

    def __call__(self, msg: Any) -> None:
        self._link.frames.put(msg)

    def on_message_received(self, msg: Any) -> None:
        self._link.frames.put(msg)

    def on_error(self, exc: Exception) -> None:
        self._link.failure = exc
        self._link.failed.set()
        # The Notifier retries recv at once after a handled error; a broken
        # port would spin, so pause until the driver tears this link down.
        time.sleep(NOTIFIER_TIMEOUT_S)

    def stop(self) -> None:
        pass


class BusLink:
    def __init__(self, bus: Any) -> None:
        import can

        self.bus = bus
        self.frames: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.failed = threading.Event()
        self.failure: Exception | None = None
        self._notifier = can.Notifier(bus, [_QueueListener(self)], timeout=NOTIFIER_TIMEOUT_S)

    @classmethod
    def connect(
        cls, interface: str, channel: Any, bitrate: int | None, extra: Mapping[str, Any]
    ) -> BusLink:
        import can

        kwargs = dict(extra)
        if bitrate is not None:
            kwargs["bitrate"] = bitrate
        return cls(can.Bus(interface=interface, channel=channel, **kwargs))

    def drain(self, timeout: float) -> list[Any]:
        """Frames received so far, waiting up to ``timeout`` for the first."""
        try:
            first = self.frames.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return []
        out = [first]
        get = self.frames.get_nowait
        try:
            while len(out) < MAX_BATCH:
                out.append(get())
        except queue.Empty:
            pass
        return out

    def send(self, msg: Any) -> None:
        self.bus.send(msg, timeout=0.1)

    def close(self) -> None:
        try:
            self._notifier.stop(timeout=1.0)
        finally:
            # A bus that failed may fail again on shutdown.
            with contextlib.suppress(Exception):
                self.bus.shutdown()
