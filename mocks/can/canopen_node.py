"""A CANopen IMU node: object dictionary from an EDS, TPDOs encoded by canopen.

It announces boot-up (0x700 + id), waits for NMT "start" unless
``autostart``, then sends each enabled TPDO at its EDS event timer.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

EDS_PATH = Path(__file__).resolve().parents[2] / "configs" / "can" / "imu-node.eds"

NMT_START = 0x01
NMT_STOP = 0x02
NMT_PREOP = 0x80


class CanopenImu:
    def __init__(
        self,
        node_id: int,
        eds: Path = EDS_PATH,
        *,
        autostart: bool = False,
        tilt_deg: float = 20.0,
        period_s: float = 4.0,
    ) -> None:
        import canopen

        self.node_id = node_id
        self.network = canopen.Network()  # no bus: the mock's transport carries frames
        self.node = canopen.LocalNode(node_id, str(eds))
        self.network.add_node(self.node)
        tpdo: Any = self.node.tpdo
        tpdo.read(from_od=True)
        self.maps = [m for m in tpdo.map.values() if m.enabled and m.map]
        self.operational = autostart
        self.tilt_deg = tilt_deg
        self.period_s = period_s
        self._booted = False
        self._next: dict[int, float] = {}
        self.counter = 0
        self.sent = 0

    def on_frame(self, frame_id: int, data: bytes) -> None:
        if frame_id == 0x000 and len(data) >= 2 and data[1] in (0, self.node_id):
            if data[0] == NMT_START:
                self.operational = True
            elif data[0] in (NMT_STOP, NMT_PREOP):
                self.operational = False

    def _set(self, pdo_map: Any, t: float) -> None:
        w = 2 * math.pi / self.period_s
        values = {
            "Orientation.Roll": self.tilt_deg * math.sin(w * t),
            "Orientation.Pitch": 0.6 * self.tilt_deg * math.sin(2 * w * t),
            "Orientation.Yaw": 10.0 * math.sin(0.25 * w * t),
            "Angular rate.Rate X": self.tilt_deg * w * math.cos(w * t),
            "Angular rate.Rate Y": 1.2 * self.tilt_deg * w * math.cos(2 * w * t),
            "Angular rate.Rate Z": 2.5 * w * math.cos(0.25 * w * t),
        }
        for var in pdo_map.map:
            if var.name == "Sequence counter":
                var.raw = self.counter
            elif var.name in values:
                var.raw = round(values[var.name] / (var.od.factor or 1))

    def due(self, now: float) -> list[tuple[int, bool, bytes]]:
        out: list[tuple[int, bool, bytes]] = []
        if not self._booted:
            self._booted = True
            out.append((0x700 + self.node_id, False, b"\x00"))  # boot-up
        if not self.operational:
            return out
        for pdo_map in self.maps:
            period = (pdo_map.event_timer or 10) / 1000.0
            due = self._next.setdefault(pdo_map.cob_id, now)
            if now - due > 10 * period:
                due = now
            if due <= now:
                self._set(pdo_map, now)
                out.append((pdo_map.cob_id, False, bytes(pdo_map.data)))
                self._next[pdo_map.cob_id] = due + period
                self.sent += 1
                if any(v.name == "Sequence counter" for v in pdo_map.map):
                    self.counter = (self.counter + 1) % 256
        return out

    def next_due(self) -> float:
        return min(self._next.values(), default=math.inf) if self.operational else math.inf
