"""What the driver needs to know about each servo model (ROBOTIS e-Manual)."""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class Item:
    address: int
    size: int
    signed: bool = True


@dataclass(frozen=True)
class Model:
    name: str
    number: int
    ticks_per_rev: float
    center: int  # ticks at 0 rad (the middle of the range)
    velocity_unit_rpm: float
    current_unit_a: float
    fast_read: bool  # Fast Sync/Bulk Read (X-series firmware ≥ 45)
    torque_enable: int
    hardware_error_status: int
    return_delay: int
    goal_position: Item
    position: Item
    velocity: Item
    current: Item
    bus_watchdog: int | None = None
    profile_velocity: Item | None = None

    def block(self, fields: tuple[str, ...]) -> tuple[int, int]:
        """(start address, length) of the smallest contiguous read covering ``fields``."""
        items = [getattr(self, f) for f in fields]
        start = min(i.address for i in items)
        end = max(i.address + i.size for i in items)
        return start, end - start


XM430_W350 = Model(
    name="XM430-W350",
    number=1020,
    ticks_per_rev=4096.0,
    center=2048,
    velocity_unit_rpm=0.229,
    current_unit_a=0.00269,
    fast_read=True,
    torque_enable=64,
    hardware_error_status=70,
    return_delay=9,
    goal_position=Item(116, 4),
    position=Item(132, 4),
    velocity=Item(128, 4),
    current=Item(126, 2),
    bus_watchdog=98,
    profile_velocity=Item(112, 4, signed=False),
)

XL320 = Model(
    name="XL-320",
    number=350,
    ticks_per_rev=1024.0 * 360.0 / 300.0,
    center=512,
    velocity_unit_rpm=0.111,
    current_unit_a=0.001,  # "Present Load" in 0.1 % steps; reported as a fraction ×0.001
    fast_read=False,
    torque_enable=24,
    hardware_error_status=50,
    return_delay=5,
    goal_position=Item(30, 2, signed=False),
    position=Item(37, 2, signed=False),
    velocity=Item(39, 2, signed=False),
    current=Item(41, 2, signed=False),
    profile_velocity=Item(32, 2, signed=False),
)

# The X-series' common control table; "Present Load" (0.1 % steps) where the XM has current.
XL430_W250 = replace(XM430_W350, name="XL430-W250", number=1060, current_unit_a=0.001)

MODELS: dict[str, Model] = {m.name: m for m in (XM430_W350, XL430_W250, XL320)}
BY_NUMBER: dict[int, Model] = {m.number: m for m in MODELS.values()}

HARDWARE_ERRORS = {
    0x01: "input voltage",
    0x04: "overheating",
    0x08: "motor encoder",
    0x10: "electrical shock",
    0x20: "overload",
}


def describe_hardware_error(bits: int) -> str:
    names = [name for bit, name in HARDWARE_ERRORS.items() if bits & bit]
    return ", ".join(names) or f"0x{bits:02x}"
