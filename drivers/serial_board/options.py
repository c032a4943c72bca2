"""Config options of the serial sensor-board driver (``driver = "serial"``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from puppet.config.schema import Where, opt

FieldType = Literal["u8", "i8", "u16", "i16", "u32", "i32", "f32"]


@dataclass(frozen=True)
class ChannelScale:
    """Scaling and unit for one named value: ``value * scale + offset``."""

    name: str
    scale: float = 1.0
    offset: float = 0.0
    unit: str = ""
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class BinaryField:
    name: str
    type: FieldType = "u16"


@dataclass(frozen=True)
class BinaryFraming:
    """``sync… [length] payload checksum``; the checksum covers length + payload."""

    fields: tuple[BinaryField, ...] = ()
    sync: tuple[int, ...] = opt((0xAA, 0x55), doc="bytes that start a frame")
    length_byte: bool = opt(True, doc="a payload-length byte follows the sync")
    byte_order: Literal["little", "big"] = "little"
    checksum: Literal["sum8", "xor8", "crc8", "crc16_ccitt", "none"] = "sum8"

    def check(self, where: Where) -> None:
        if not self.fields:
            raise where.key("fields").error("at least one field", found="an empty list")
        if not self.sync or any(not 0 <= b <= 255 for b in self.sync):
            raise where.key("sync").error("one or more byte values 0..255", list(self.sync))


@dataclass(frozen=True)
class SerialOptions:
    port: str = opt(
        doc="/dev/ttyUSB0, /dev/serial/by-id/usb-… (globs allowed), a pyserial URL, or mock:NAME"
    )
    baudrate: int = opt(115200, min=50, max=12_000_000)
    protocol: Literal["csv", "keyvalue", "binary"] = "csv"
    fields: tuple[str, ...] = opt(
        (),
        doc="csv: column names (empty: t, v1, v2, …; '_' skips one); keyvalue: the only keys accepted",
    )
    separator: str = opt(",", doc="csv column separator")
    pair_separator: str = opt("", doc="keyvalue: between pairs; empty: spaces or commas")
    assign: str = opt("=", doc="keyvalue: between a name and its value")
    binary: BinaryFraming | None = None
    time_field: str | None = opt(
        "t", doc="field holding the board's timestamp; none: no device time"
    )
    time_scale: float = opt(0.001, min=0.0, doc="board time units → seconds (ms by default)")
    counter: str | None = opt(None, doc="field that counts frames, for drop detection")
    counter_modulus: int = opt(256, min=2)
    channels: tuple[ChannelScale, ...] = opt(
        (), doc="scaling/units; also declares channels up front"
    )
    rate_hz: float | None = opt(None, min=0.01, doc="expected frames/s; drives staleness")
    max_line: int = opt(256, min=8, doc="longer lines are garbage: resync at the next newline")
    dtr: bool | None = opt(None, doc="force DTR (many Arduinos reset when it rises)")
    settle_s: float = opt(
        0.0, min=0.0, max=10.0, doc="ignore input this long after open (boot text)"
    )

    def check(self, where: Where) -> None:
        if self.protocol == "binary" and self.binary is None:
            raise where.key("binary").error("a [binary] framing table for protocol = 'binary'")
        if self.protocol != "binary" and self.binary is not None:
            raise where.key("protocol").error(
                "'binary' when a binary framing is given", self.protocol
            )
        if self.protocol == "csv" and not self.separator:
            raise where.key("separator").error("a non-empty separator")
