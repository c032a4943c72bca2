"""The devices of a config running for a calibration: raw samples and health, no outputs.

Runs the daemon (mocks, drivers, pumps) without the config's outputs, so
nothing moves while a person calibrates; a raw tap keeps what the flow records.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Sequence

from puppet.config.model import Config
from puppet.daemon import Daemon
from puppet.types import ChannelSpec, Health, Sample


class DeviceLost(Exception):
    """A device went away during a capture."""


class Session:
    def __init__(self, config: Config) -> None:
        self.config = dataclasses.replace(config, outputs=())
        self.daemon = Daemon(self.config)
        self.daemon.add_raw_tap(self._tap)
        self._lock = threading.Lock()
        self._latest: dict[str, float] = {}
        self._recording: dict[str, list[tuple[float, float]]] | None = None

    def start(self) -> None:
        self.daemon.start()

    def stop(self) -> None:
        self.daemon.stop()

    def _tap(self, device: str, samples: Sequence[Sample]) -> None:
        with self._lock:
            rec = self._recording
            for s in samples:
                self._latest[s.channel] = s.value
                if rec is not None and s.channel in rec:
                    rec[s.channel].append((s.receive_time, s.value))

    def latest(self, channel: str) -> float:
        with self._lock:
            return self._latest.get(channel, math.nan)

    def begin(self, channels: Sequence[str]) -> None:
        with self._lock:
            self._recording = {c: [] for c in channels}

    def end(self) -> dict[str, list[tuple[float, float]]]:
        with self._lock:
            rec, self._recording = self._recording or {}, None
        return rec

    def check(self, device: str) -> None:
        """Raise :class:`DeviceLost` when ``device`` is offline or at fault."""
        for pump in self.daemon.pumps:
            if pump.name == device:
                st = pump.status()
                if st.health in (Health.OFFLINE, Health.FAULT) and pump.samples > 0:
                    raise DeviceLost(f"device {device} went {st.health.value} ({st.detail})")

    def spec(self, channel: str) -> ChannelSpec | None:
        """What the channel's driver says it carries (its nominal range), once it is open."""
        for pump in self.daemon.pumps:
            if channel.split("/", 1)[0] == pump.name:
                for spec in pump.driver.channels():
                    if spec.id == channel:
                        return spec
        return None

    def wait_ready(self, device: str, timeout_s: float = 5.0) -> bool:
        """Wait until ``device`` sends samples."""
        end = self.daemon.clock.now() + timeout_s
        while self.daemon.clock.now() < end:
            for pump in self.daemon.pumps:
                if pump.name == device and pump.samples > 0:
                    return True
            threading.Event().wait(0.05)
        return False
