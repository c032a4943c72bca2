"""A mock station: a Zenoh session publishing channel batches as ``[[outputs]] kind = "station"`` does.

For the driver conformance suite and tests: sine channels ``<device>/<channel>``
at ``rate_hz`` on ``puppet/<stage>/<station>/channels``, health once a second,
clock pongs on ``…/clock``; ``unplug()`` closes its session (the station is
gone), ``plug()`` opens it again, ``garbage = True`` sends undecodable bytes,
``paused = True`` sends nothing.
"""

from __future__ import annotations

import json
import math
import threading
import time
from typing import Any

from puppet.network import keys
from puppet.network.clock import PING, PONG
from puppet.network.codec import Encoder
from puppet.network.section import NetworkSection
from puppet.network.session import close_session, open_session
from puppet.types import Sample


class StationMock:
    def __init__(
        self,
        section: NetworkSection,
        channels: tuple[str, ...] = ("pad/x", "pad/y"),
        rate_hz: float = 200.0,
    ) -> None:
        self.section = section
        self.channels = channels
        self.rate_hz = rate_hz
        self.garbage = False
        self.paused = False
        self.sent = 0
        self._lock = threading.Lock()
        self._session: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self.plug()
        self._thread = threading.Thread(target=self._run, name="mock-station", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.unplug()

    def plug(self) -> None:
        with self._lock:
            if self._session is not None:
                return
            session = open_session(self.section)
            s = self.section
            self._pub = session.declare_publisher(keys.channels(s.stage, s.station), express=True)
            self._health = session.declare_publisher(keys.health(s.stage, s.station))
            self._queryable = session.declare_queryable(keys.clock(s.stage, s.station), self._pong)
            self._token = session.liveliness().declare_token(keys.alive(s.stage, s.station))
            self._encoder = Encoder()
            self._session = session

    def unplug(self) -> None:
        with self._lock:
            session, self._session = self._session, None
        close_session(session)

    def _pong(self, query: Any) -> None:
        payload = query.payload
        if payload is not None:
            (t0,) = PING.unpack(payload.to_bytes())
            query.reply(query.key_expr, PONG.pack(t0, time.perf_counter()))

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_health = 0.0
        while not self._stop.wait(period):
            with self._lock:
                if self._session is None or self.paused:
                    continue
                now = time.perf_counter()
                if self.garbage:
                    self._pub.put(b"PB\x09garbage" + bytes(20))
                    continue
                samples = [
                    Sample(c, math.sin(now + i), None, now) for i, c in enumerate(self.channels)
                ]
                self._pub.put(self._encoder.encode(samples, now))
                self.sent += 1
                if now >= next_health:
                    next_health = now + 1.0
                    body = {"time": now, "devices": [{"name": "pad", "health": "ok", "detail": ""}]}
                    self._health.put(json.dumps(body).encode())
