"""Control tables of the emulated servo models (addresses from the ROBOTIS e-Manual).

Kept apart from the driver's own model table on purpose: the emulator is the
test oracle, so it must not share the driver's idea of where things live.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class Field:
    address: int
    size: int
    signed: bool = False
    writable: bool = True


@dataclass(frozen=True)
class ServoModel:
    name: str
    number: int
    table_size: int
    eeprom_end: int  # writes below this need torque off
    ticks_per_rev: float
    max_rpm: float  # no-load speed: what profile velocity 0 means
    velocity_unit_rpm: float
    fast_read: bool  # supports Fast Sync/Bulk Read
    fields: dict[str, Field] = field(default_factory=dict)
    defaults: dict[str, int] = field(default_factory=dict)

    def f(self, name: str) -> Field | None:
        return self.fields.get(name)


XM430_W350 = ServoModel(
    name="XM430-W350",
    number=1020,
    table_size=228,
    eeprom_end=64,
    ticks_per_rev=4096.0,
    max_rpm=46.0,
    velocity_unit_rpm=0.229,
    fast_read=True,
    fields={
        "model_number": Field(0, 2, writable=False),
        "firmware": Field(6, 1, writable=False),
        "id": Field(7, 1),
        "baud_rate": Field(8, 1),
        "return_delay": Field(9, 1),
        "operating_mode": Field(11, 1),
        "homing_offset": Field(20, 4, signed=True),
        "torque_enable": Field(64, 1),
        "led": Field(65, 1),
        "status_return_level": Field(68, 1),
        "hardware_error_status": Field(70, 1, writable=False),
        "bus_watchdog": Field(98, 1, signed=True),
        "profile_acceleration": Field(108, 4),
        "profile_velocity": Field(112, 4),
        "goal_position": Field(116, 4, signed=True),
        "moving": Field(122, 1, writable=False),
        "present_current": Field(126, 2, signed=True, writable=False),
        "present_velocity": Field(128, 4, signed=True, writable=False),
        "present_position": Field(132, 4, signed=True, writable=False),
        "present_voltage": Field(144, 2, writable=False),
        "present_temperature": Field(146, 1, writable=False),
    },
    defaults={
        "model_number": 1020,
        "firmware": 48,
        "baud_rate": 1,
        "return_delay": 250,
        "operating_mode": 3,
        "status_return_level": 2,
        "present_voltage": 120,
        "present_temperature": 30,
        "goal_position": 2048,
    },
)

XL320 = ServoModel(
    name="XL-320",
    number=350,
    table_size=53,
    eeprom_end=24,
    ticks_per_rev=1024.0 * 360.0 / 300.0,  # 0..1023 over 300°
    max_rpm=114.0,
    velocity_unit_rpm=0.111,
    fast_read=False,
    fields={
        "model_number": Field(0, 2, writable=False),
        "firmware": Field(2, 1, writable=False),
        "id": Field(3, 1),
        "baud_rate": Field(4, 1),
        "return_delay": Field(5, 1),
        "torque_enable": Field(24, 1),
        "led": Field(25, 1),
        "goal_position": Field(30, 2),
        "profile_velocity": Field(32, 2),  # "Moving Speed" on this model
        "present_position": Field(37, 2, writable=False),
        "present_velocity": Field(39, 2, writable=False),
        "present_current": Field(41, 2, writable=False),  # "Present Load"
        "present_voltage": Field(45, 1, writable=False),
        "present_temperature": Field(46, 1, writable=False),
        "moving": Field(49, 1, writable=False),
        "hardware_error_status": Field(50, 1, writable=False),
    },
    defaults={
        "model_number": 350,
        "firmware": 29,
        "baud_rate": 3,
        "return_delay": 250,
        "present_voltage": 74,
        "present_temperature": 30,
        "goal_position": 512,
    },
)

# Same control table as the XM430 (no current sensing: "Present Load" at 126), faster.
XL430_W250 = replace(
    XM430_W350,
    name="XL430-W250",
    number=1060,
    max_rpm=57.0,
    defaults={**XM430_W350.defaults, "model_number": 1060},
)

MODELS: dict[str, ServoModel] = {m.name: m for m in (XM430_W350, XL430_W250, XL320)}
