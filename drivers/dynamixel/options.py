"""The ``[[devices]] driver = "dynamixel"`` options: port, servo IDs, read method, calibration."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from puppet.config.schema import Where, opt
from puppet.drivers.dynamixel import protocol as p
from puppet.drivers.dynamixel.models import MODELS

FIELDS = ("position", "velocity", "current")


def parse_ids(spec: str | tuple[int, ...] | list[int]) -> list[int]:
    """``"1-6,9"`` or a list → sorted unique IDs in 0..252."""
    ids: list[int] = []
    if isinstance(spec, str):
        for part in spec.replace(" ", "").split(","):
            if "-" in part:
                a, b = part.split("-", 1)
                ids.extend(range(int(a), int(b) + 1))
            elif part:
                ids.append(int(part))
    else:
        ids = [int(i) for i in spec]
    if not ids or any(not 0 <= i <= p.MAX_ID for i in ids):
        raise ValueError(f"IDs must be in 0..{p.MAX_ID}: {spec!r}")
    return sorted(set(ids))


@dataclass(frozen=True)
class JointCalibration:
    zero: float | None = opt(None, doc="ticks at joint angle 0 (default: the model's center)")
    direction: int = opt(1, min=-1, max=1, doc="+1 or -1")
    gear_ratio: float = opt(1.0, doc="servo turns per joint turn")

    def check(self, where: Where) -> None:
        if self.direction not in (-1, 1):
            raise where.key("direction").error("+1 or -1", self.direction)
        if self.gear_ratio == 0 or not math.isfinite(self.gear_ratio):
            raise where.key("gear_ratio").error("a non-zero number", self.gear_ratio)


@dataclass(frozen=True)
class DynamixelOptions:
    port: str = opt("", doc='"/dev/serial/by-id/…" or "mock:NAME"')
    serial: str = opt(
        "", doc="adapter serial number: find the port in by_id_dir (survives re-plug)"
    )
    by_id_dir: str = opt("/dev/serial/by-id", doc="where to look for serial")
    baud: int = opt(1_000_000, min=9600, max=4_500_000)
    ids: str | tuple[int, ...] = opt("1", doc='servo IDs: "1-6,9" or [1, 2, 3]')
    model: str = opt("XM430-W350", doc='servo model, or "auto" (from PING)')
    read: tuple[str, ...] = opt(("position",), doc="any of position, velocity, current")
    method: Literal["auto", "fast_sync", "sync", "fast_bulk", "bulk"] = opt("auto")
    mode: Literal["waldo", "monitor"] = opt("waldo", doc="waldo: torque off at open")
    joints: dict[str, JointCalibration] = opt(default_factory=dict, doc="per-ID calibration")  # noqa: RUF009
    rate_hz: float = opt(
        250.0, min=0.0, doc="read cycles per second (0: as fast as the bus allows)"
    )
    latency_timer_ms: float = opt(
        1.0, min=0.0, doc="USB latency assumed in timeouts (SDK constant)"
    )
    return_delay_us: float | None = opt(None, min=0, max=508, doc="set Return Delay Time at open")
    misses_to_stale: int = opt(3, min=1)
    retry_s: float = opt(0.5, min=0.01, doc="probe a stale servo this often")
    pipeline: bool = opt(True, doc="send the next request before decoding the last reply")

    def id_list(self) -> list[int]:
        """The servo IDs, sorted (``ids`` was checked at load)."""
        return parse_ids(self.ids)

    def check(self, where: Where) -> None:
        if not self.port and not self.serial:
            raise where.key("port").error(
                'a port ("/dev/serial/by-id/…", "mock:NAME") or serial = …'
            )
        try:
            ids = parse_ids(self.ids)
        except ValueError:
            raise where.key("ids").error('IDs like "1-6,9" or [1, 2] in 0..252', self.ids) from None
        if self.model != "auto" and self.model not in MODELS:
            raise where.key("model").error("one of auto, " + ", ".join(MODELS), self.model)
        for f in self.read:
            if f not in FIELDS:
                raise where.key("read").error("any of " + ", ".join(FIELDS), f)
        if "position" not in self.read:
            raise where.key("read").error('a list that includes "position"', self.read)
        for key in self.joints:
            if not key.isdigit() or int(key) not in ids:
                raise where.key("joints").key(key).error(f"a servo ID from ids {ids}", key)

    @property
    def fields(self) -> tuple[str, ...]:
        """The fields read, in channel order (position first)."""
        return tuple(f for f in FIELDS if f in self.read)
