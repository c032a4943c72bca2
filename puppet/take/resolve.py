"""Re-solve a take: its raw samples through a (changed) mapping, filters or IK.

The raw samples are replayed in file order into a fresh :class:`Pipeline`
built from the new config (or the config stored in the take). A format 2 take
numbers its samples (``seq``) and its ticks (``raw_seq``, the samples in the
tick's frame), so each recorded tick is stepped exactly after its samples and
before any later one: with the same config the result is the recorded one.
Older takes (or ``--rate``) step by time instead: a tick sees the samples
received before it. The new take keeps the raw samples (numbered) and events,
so it can be re-solved again, with new targets and joint values.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from puppet.channels import ChannelTable
from puppet.errors import TakeError
from puppet.progress import progress
from puppet.take import format as fmt
from puppet.take.reader import scan_salvaging, take_from_scan
from puppet.take.rigdata import skeleton_to_dict
from puppet.take.writer import TakeWriter
from puppet.types import Sample


def load_config(take_header: dict[str, Any], config_path: Path | None) -> Any:
    from puppet.config import load
    from puppet.config.files import parse_toml
    from puppet.config.loader import from_dict

    if config_path is not None:
        return load(config_path)
    text = take_header.get("config")
    if not text:
        raise TakeError("the take has no config; pass --config")
    source = Path(take_header.get("config_path") or "take-config.toml")
    return from_dict(parse_toml(text, f"{source} (kept in the take)"), source)


class ReplayTable(ChannelTable):
    """A channel table whose freshness is the recorded one (``frame``) while set.

    Which channels were fresh depends on each driver's ``stale_after_s``, which
    the take does not know; the recorder keeps, per tick, which were not.
    """

    def __init__(self) -> None:
        super().__init__()
        self.frame: tuple[list[str], list[int]] | None = None
        self._slots: tuple[int, int, np.ndarray] | None = None  # (id(names), n, live index)

    def fresh(self, now: float, n: int, out: np.ndarray) -> None:
        if self.frame is None:
            super().fresh(now, n, out)
            return
        names, stale = self.frame
        if self._slots is None or self._slots[:2] != (id(names), n):
            where = {name: j for j, name in enumerate(names)}
            live = np.array([where.get(name, -1) for name in self.names()[:n]], dtype=np.intp)
            self._slots = (id(names), n, live)
        live = self._slots[2]
        fresh = np.ones(len(names) + 1, dtype=bool)
        fresh[stale] = False
        fresh[-1] = False  # a channel the live frame did not have yet
        out[:n] = fresh[live]


def resolve_take(
    take_path: Path,
    out: Path,
    config_path: Path | None = None,
    rate_hz: float | None = None,
    salvage: bool = False,
) -> str:
    from puppet.pipeline import Pipeline

    scan = scan_salvaging(take_path, salvage)  # read once: the take and the messages to copy
    take = take_from_scan(scan)
    if len(take.raw.value) == 0:
        raise TakeError(f"{take_path}: no raw samples to re-solve")
    config = load_config(take.header, config_path)
    exact = rate_hz is None and len(take.times) > 1 and take.exact_replay
    table = ReplayTable() if exact else ChannelTable()
    pipeline = Pipeline(config, table)
    rate = rate_hz or (take.rate_hz() if len(take.times) > 1 else config.daemon.rate_hz)
    period = 1.0 / rate
    text = None
    if config_path is not None:
        text = Path(config_path).read_text()
    header = {
        **{
            k: v
            for k, v in take.header.items()
            if k not in ("format", "format_version", "recovered")
        },
        "name": out.stem,
        "config": text if config_path is not None else take.header.get("config"),
        "config_path": str(Path(config_path).resolve())
        if config_path
        else take.header.get("config_path"),
        "rig": skeleton_to_dict(pipeline.skeleton),
        "dofs": list(pipeline.skeleton.dof_names),
        "targets": list(pipeline.mapping.names),
        "extra": {**take.header.get("extra", {}), "resolved_from": str(take_path)},
    }
    # Step at the recorded tick times (same dt for filters as live) unless a rate is given.
    start = float(take.times[0]) if len(take.times) else float(take.raw.receive_time.min())
    end = max(
        float(take.times[-1]) if len(take.times) else start, float(take.raw.receive_time.max())
    )
    if rate_hz is None and len(take.times) > 1:
        schedule = [float(t) for t in take.times]
    else:
        n = int((end - start) * rate) + 1
        schedule = [start + k * period for k in range(n)]
    # Exact: tick k is stepped once the first raw_seq[k] samples (in the daemon's
    # order) are applied, and before any later one, so its frame equals the live one.
    # Otherwise (format 1, or --rate): a tick sees the samples received before it.
    gates = [int(r) for r in take.raw_seq] if exact else []
    writer = TakeWriter(out, header)
    ticks = 0
    applied = 0  # next sample number: the new take's ticks record it as raw_seq
    frame_names: list[list[str]] = []  # the new take's frame names, once written

    def step(now: float) -> None:
        nonlocal ticks
        if isinstance(table, ReplayTable):
            table.frame = take.frames[ticks]
        tick = pipeline.step(now)
        n = len(tick.channels)
        names = None
        if not frame_names or n != len(frame_names[0]):  # the first tick, and growth
            frame_names[:] = [table.names()[:n]]
            names = frame_names[0]
        stale = np.flatnonzero(~tick.fresh[:n])
        writer.solved(now, tick.q, ticks, gates[ticks] if exact else applied, stale, names)
        writer.targets(now, tick.targets, ticks)
        ticks += 1

    def step_until_time(limit: float) -> None:
        while ticks < len(schedule) and schedule[ticks] <= limit:
            step(schedule[ticks])

    def step_until_seq(seq: int) -> None:
        while ticks < len(schedule) and gates[ticks] <= seq:
            step(schedule[ticks])

    try:
        for topic, msg in progress(scan.messages, "re-solving", unit="msg"):
            if topic == fmt.RAW:
                data = json.loads(msg.data)
                recv = data["receive_times"]
                n = len(data["channels"])
                first = data.get("seq")
                seq = applied if first is None else int(first)
                if not exact:
                    step_until_time(min(recv) - 1e-12)  # ticks before this batch arrived
                device_times = data.get("device_times") or [None] * n
                for j, (ch, v, dt, rt) in enumerate(
                    zip(data["channels"], data["values"], device_times, recv, strict=True)
                ):
                    if exact:
                        step_until_seq(seq + j)
                    # null is how JSON carries a NaN the device sent: apply it as read.
                    value = math.nan if v is None else float(v)
                    table.update(Sample(ch, value, dt, float(rt)))
                applied = seq + n
                if first is None:  # number the samples, so the new take replays exactly
                    data["seq"] = seq
                    writer.copy(topic, msg.log_time, fmt.encode(data))
                else:
                    writer.copy(topic, msg.log_time, msg.data)
            elif topic == fmt.EVENTS:
                writer.copy(topic, msg.log_time, msg.data)
        if exact:
            step_until_seq(sys.maxsize)
        step_until_time(math.inf)
        writer.finish()
    except BaseException:
        writer.discard()
        raise
    how = (
        "exactly, in the recorded sample order"
        if exact
        else "at the recorded tick times"
        if rate_hz is None and len(take.times) > 1
        else f"at {rate:.4g} Hz"
    )
    return (
        f"re-solved {take_path} → {out}: {ticks} ticks ({how}), {len(take.raw.value)} raw samples"
    )
