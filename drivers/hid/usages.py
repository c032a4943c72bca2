"""Short, stable names for HID usages (the pieces of a channel id).

Only the pages a puppeteer's controllers use get words; anything else is named
by its numbers (``usage.000d.0030``, ``vendor.ff00.0021``) so a name never
depends on a lookup table being complete.
"""

from __future__ import annotations

GENERIC_DESKTOP = 0x01
SIMULATION = 0x02
GAME = 0x05
GENERIC_DEVICE = 0x06
KEYBOARD = 0x07
LED = 0x08
BUTTON = 0x09
ORDINAL = 0x0A
CONSUMER = 0x0C

HAT_SWITCH = GENERIC_DESKTOP << 16 | 0x39

_DESKTOP = {
    0x01: "pointer",
    0x02: "mouse",
    0x04: "joystick",
    0x05: "gamepad",
    0x06: "keyboard",
    0x07: "keypad",
    0x08: "multi_axis",
    0x30: "x",
    0x31: "y",
    0x32: "z",
    0x33: "rx",
    0x34: "ry",
    0x35: "rz",
    0x36: "slider",
    0x37: "dial",
    0x38: "wheel",
    0x39: "hat",
    0x3A: "counted_buffer",
    0x3B: "byte_count",
    0x3C: "motion_wakeup",
    0x3D: "start",
    0x3E: "select",
    0x40: "vx",
    0x41: "vy",
    0x42: "vz",
    0x43: "vbrx",
    0x44: "vbry",
    0x45: "vbrz",
    0x46: "vno",
    0x90: "dpad_up",
    0x91: "dpad_down",
    0x92: "dpad_right",
    0x93: "dpad_left",
}

_SIMULATION = {
    0xB0: "aileron",
    0xB1: "aileron_trim",
    0xB2: "anti_torque",
    0xB5: "collective",
    0xB6: "dive_brake",
    0xB8: "elevator",
    0xB9: "elevator_trim",
    0xBA: "rudder",
    0xBB: "throttle",
    0xBF: "toe_brake",
    0xC0: "trigger",
    0xC3: "wing_flaps",
    0xC4: "accelerator",
    0xC5: "brake",
    0xC6: "clutch",
    0xC7: "shifter",
    0xC8: "steering",
}

_GENERIC_DEVICE = {0x20: "battery", 0x21: "wireless_channel"}

_CONSUMER = {
    0x01: "consumer_control",
    0xB5: "next_track",
    0xB6: "previous_track",
    0xCD: "play_pause",
    0xE2: "mute",
    0xE9: "volume_up",
    0xEA: "volume_down",
    0x223: "home",
    0x224: "back",
}

_WORDS = {
    GENERIC_DESKTOP: _DESKTOP,
    SIMULATION: _SIMULATION,
    GENERIC_DEVICE: _GENERIC_DEVICE,
    CONSUMER: _CONSUMER,
}

_NUMBERED = {BUTTON: "button", ORDINAL: "ordinal", LED: "led", KEYBOARD: "key"}

# Axes centred at rest (sticks): normalised to −1..1. Other absolute values
# (triggers, sliders, throttles, pedals) go to 0..1.
BIPOLAR_AXES = frozenset(
    (GENERIC_DESKTOP << 16) | u for u in (0x30, 0x31, 0x32, 0x33, 0x34, 0x35, 0x40, 0x41, 0x42)
) | frozenset((SIMULATION << 16) | u for u in (0xB0, 0xB8, 0xBA, 0xC8))


def is_vendor_page(page: int) -> bool:
    return page >= 0xFF00


def usage_name(usage: int) -> str:
    """``0x00010030`` → ``"x"``, ``0x00090003`` → ``"button.3"``."""
    page, uid = usage >> 16, usage & 0xFFFF
    words = _WORDS.get(page)
    if words is not None and uid in words:
        return words[uid]
    if page in _NUMBERED:
        return f"{_NUMBERED[page]}.{uid}"
    if is_vendor_page(page):
        return f"vendor.{page:04x}.{uid:04x}"
    return f"usage.{page:04x}.{uid:04x}"
