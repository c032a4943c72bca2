"""The ``[record]`` config section (also the recorder output's options)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from puppet.config.schema import Where, opt, parse


@dataclass(frozen=True)
class RecordSection:
    """Where takes go and what controls recording.

    ``toggle`` / ``mark`` name device channels (a button): a press (value
    crossing ``threshold`` upwards) starts or stops a take / drops a marker.
    """

    dir: Path = Path("takes")
    name: str = opt("take", doc="prefix of automatic take names")
    auto_start: bool = False
    sync_interval_s: float = opt(0.1, min=0.005, max=0.1, doc="flush + fsync period")
    raw: bool = True
    targets: bool = True
    solved: bool = True
    toggle: str = ""
    mark: str = ""
    threshold: float = 0.5
    queue: int = opt(200_000, min=16, doc="messages buffered before drops are counted")
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    recover: bool = True  # recover leftover .partial takes in dir at start


def parse_record_section(table: dict[str, Any], where: Where, skeleton: Any) -> RecordSection:
    """Validate ``[record]``; relative ``dir`` is relative to the config file."""
    del skeleton  # channels are checked when the devices are known, at start
    return parse(RecordSection, table, where)
