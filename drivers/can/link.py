"""One python-can bus, read by the driver's own thread or by a Notifier.

``reader = "direct"`` (the default): the pump's thread calls ``bus.recv``
itself, so each frame wakes one thread instead of two (the Notifier's, then
the pump's through a queue): less GIL traffic beside the loop. A failing
``recv`` is recorded like the Notifier's ``on_error`` below.

``reader = "notifier"``: a Notifier drains the bus into a queue. It gets a
listener with ``on_error``: without one its thread dies silently on the first
exception (python-can's ``Notifier``: an exception in a listener ends its thread). Either way an error is recorded, the driver's
reader sees ``failed`` and re-creates the link.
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
MIN_DRAIN_S = 0.005  # a read(0) still drains what is buffered, for this long at most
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
    def __init__(self, bus: Any, reader: str = "direct") -> None:
        import can

        self.bus = bus
        self.frames: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.failed = threading.Event()
        self.failure: Exception | None = None
        self._notifier: Any = None
        if reader == "notifier":
            self._notifier = can.Notifier(bus, [_QueueListener(self)], timeout=NOTIFIER_TIMEOUT_S)

    @classmethod
    def connect(
        cls,
        interface: str,
        channel: Any,
        bitrate: int | None,
        extra: Mapping[str, Any],
        reader: str = "direct",
    ) -> BusLink:
        import can

        kwargs = dict(extra)
        if bitrate is not None:
            kwargs["bitrate"] = bitrate
        return cls(can.Bus(interface=interface, channel=channel, **kwargs), reader)

    def drain(self, timeout: float) -> list[Any]:
        """Frames received so far, waiting up to ``timeout`` for the first."""
        if self._notifier is None:
            return self._recv(timeout)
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

    def _recv(self, timeout: float) -> list[Any]:
        if self.failed.is_set():
            return []
        recv = self.bus.recv
        timeout = max(timeout, 0.0)
        # A deadline as well as a count: over a serial adapter (slcan) a host that
        # fell behind always finds another complete line, so a count alone can hold
        # one read for seconds while nothing reaches the pump. What is left stays
        # buffered for the next read.
        deadline = time.monotonic() + max(timeout, MIN_DRAIN_S)
        out: list[Any] = []
        try:
            first = recv(timeout)
            if first is None:
                return []
            out.append(first)
            while len(out) < MAX_BATCH and time.monotonic() < deadline:
                if (msg := recv(0)) is None:
                    break
                out.append(msg)
        except Exception as exc:  # as the Notifier's on_error: the driver re-creates the link
            self.failure = exc
            self.failed.set()
        return out  # frames read before a failure are good frames: keep them

    def send(self, msg: Any) -> None:
        self.bus.send(msg, timeout=0.1)

    def close(self) -> None:
        try:
            if self._notifier is not None:
                self._notifier.stop(timeout=1.0)
        finally:
            # A bus that failed may fail again on shutdown.
            with contextlib.suppress(Exception):
                self.bus.shutdown()
