"""The ``[record]`` config section (also the recorder output's options)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from puppet.config.schema import Where, opt, parse, suggest


@dataclass(frozen=True)
class PassSection:
    """A layered pass over an earlier take, ``[record.pass]``: ``puppet play --config CONFIG``.

    ``arm`` names joints, dofs or device channels performed live between
    ``punch_in`` and ``punch_out`` (take seconds; default: its end); the
    rest plays the take. ``record`` records the composite into ``[record] dir``.
    """

    take: Path
    arm: tuple[str, ...]
    punch_in: float = opt(0.0, min=0.0, doc="take time (s) where the live pass starts")
    punch_out: float | None = None
    pre_roll: float = opt(2.0, min=0.0, doc="seconds of take before the punch-in")
    crossfade: float = opt(0.25, min=0.0, doc="seconds of each crossfade")
    record: bool = True

    def check(self, where: Where) -> None:
        if not self.arm:
            raise where.key("arm").error("at least one joint, dof or channel", "[]")
        if self.punch_out is not None and self.punch_out < self.punch_in:
            raise where.key("punch_out").error(
                f"a time ≥ punch_in ({self.punch_in})", self.punch_out
            )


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
    pass_: PassSection | None = None  # TOML ``[record.pass]``


def parse_record_section(table: dict[str, Any], where: Where, skeleton: Any) -> RecordSection:
    """Validate ``[record]``; relative ``dir`` is relative to the config file."""
    section = parse(RecordSection, table, where)
    if section.pass_ is not None and skeleton is not None:
        # Joints and dofs are checked here; channels ("device/name") when the
        # bindings are known, as the pass starts.
        known = [*skeleton.names, *skeleton.dof_names]
        for i, name in enumerate(section.pass_.arm):
            if "/" not in name and name not in known:
                raise (
                    where.key("pass")
                    .key("arm")
                    .index(i)
                    .error("a joint, dof or device channel of the rig", name, suggest(name, known))
                )
    return section
