"""Sensor nodes that produce frames on a schedule: an IMU and an encoder board.

Frames are encoded with cantools from ``configs/can/sensors.dbc``, the same
DBC the example configs decode with, so the mock and the driver agree only
through the wire format. Faults are injected here: dropped frames (counter
gaps) and silence.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DBC_PATH = Path(__file__).resolve().parents[2] / "configs" / "can" / "sensors.dbc"


@dataclass
class Periodic:
    """One message sent every ``period_s``; ``values(t)`` gives its signals."""

    message: Any  # cantools Message
    period_s: float
    values: Any  # Callable[[float], dict[str, float]]
    next_due: float = 0.0
    counter: int = 0
    sent: int = 0


class SensorNodes:
    """The IMU (orientation + rates) and an encoder board with up to six channels."""

    def __init__(
        self,
        *,
        imu: bool = True,
        imu_rates: bool = True,
        imu_rate_hz: float = 1000.0,
        encoders: int = 6,
        encoder_rate_hz: float = 100.0,
        tilt_deg: float = 20.0,
        period_s: float = 4.0,
    ) -> None:
        import cantools

        self.db: Any = cantools.database.load_file(str(DBC_PATH), strict=True)
        self.tilt_deg = tilt_deg
        self.period_s = period_s
        self._lock = threading.Lock()
        self._drop_pending = 0
        self._silent_until = -math.inf
        self.dropped = 0
        self.messages: list[Periodic] = []
        if imu:
            self._add("imu_orientation", imu_rate_hz, self._orientation)
            if imu_rates:
                self._add("imu_rate", imu_rate_hz, self._rates)
        if encoders > 0:
            self._add("encoders_a", encoder_rate_hz, lambda t: self._encoders(t, 0, encoders))
        if encoders > 3:
            self._add("encoders_b", encoder_rate_hz, lambda t: self._encoders(t, 3, encoders))

    def _add(self, name: str, rate_hz: float, values: Any) -> None:
        self.messages.append(Periodic(self.db.get_message_by_name(name), 1.0 / rate_hz, values))

    # Motion: a slow figure-of-eight tilt, the kind of thing a torso does.
    def _orientation(self, t: float) -> dict[str, float]:
        w = 2 * math.pi / self.period_s
        return {
            "roll": self.tilt_deg * math.sin(w * t),
            "pitch": 0.6 * self.tilt_deg * math.sin(2 * w * t),
            "yaw": 10.0 * math.sin(0.25 * w * t),
            "status": 1,
        }

    def _rates(self, t: float) -> dict[str, float]:
        w = 2 * math.pi / self.period_s
        return {
            "rate_x": self.tilt_deg * w * math.cos(w * t),
            "rate_y": 1.2 * self.tilt_deg * w * math.cos(2 * w * t),
            "rate_z": 2.5 * w * math.cos(0.25 * w * t),
        }

    def _encoders(self, t: float, first: int, count: int) -> dict[str, float]:
        out = {}
        for i in range(first, first + 3):
            amp = 90.0 if i < count else 0.0
            out[f"enc{i}"] = amp * math.sin(2 * math.pi * t / (2.0 + 0.5 * i))
        return out

    # -- fault injection ---------------------------------------------------

    def drop(self, frames: int) -> None:
        """Lose the next ``frames`` frames (their counters still advance)."""
        with self._lock:
            self._drop_pending += frames

    def silence(self, seconds: float, now: float) -> None:
        with self._lock:
            self._silent_until = now + seconds

    # -- schedule ------------------------------------------------------------

    def due(self, now: float) -> list[tuple[int, bool, bytes]]:
        """Frames whose time has come: (frame id, extended, payload)."""
        out = []
        for p in self.messages:
            if p.next_due == 0.0:
                p.next_due = now
            # Catch up at most a few periods after a stall instead of bursting.
            if now - p.next_due > 10 * p.period_s:
                p.next_due = now
            while p.next_due <= now:
                signals = p.values(p.next_due)
                signals["counter"] = p.counter
                p.counter = (p.counter + 1) % 256
                p.next_due += p.period_s
                with self._lock:
                    if now < self._silent_until:
                        continue
                    if self._drop_pending > 0:
                        self._drop_pending -= 1
                        self.dropped += 1
                        continue
                data = p.message.encode(signals, strict=False)
                p.sent += 1
                out.append((p.message.frame_id, p.message.is_extended_frame, data))
        return out

    def next_due(self) -> float:
        return min((p.next_due for p in self.messages), default=math.inf)
