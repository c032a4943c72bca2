"""Re-solve a take: its raw samples through a (changed) mapping, filters or IK.

The raw samples are replayed in file order into a fresh :class:`Pipeline`
built from the new config (or the config stored in the take), stepped at a
fixed rate on the take's own clock; the new take keeps the raw samples and
events (so it can be re-solved again) with new targets and joint values.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from puppet.errors import TakeError
from puppet.take import format as fmt
from puppet.take.reader import iter_messages, read_take
from puppet.take.rigdata import skeleton_to_dict
from puppet.take.writer import TakeWriter
from puppet.types import Sample


def load_config(take_header: dict[str, Any], config_path: Path | None) -> Any:
    from puppet.config import load
    from puppet.config.loader import from_dict

    if config_path is not None:
        return load(config_path)
    text = take_header.get("config")
    if not text:
        raise TakeError("the take has no config; pass --config")
    source = Path(take_header.get("config_path") or "take-config.toml")
    return from_dict(tomllib.loads(text), source)


def resolve_take(
    take_path: Path, out: Path, config_path: Path | None = None, rate_hz: float | None = None
) -> str:
    from puppet.pipeline import Pipeline

    take = read_take(take_path)
    if len(take.raw.value) == 0:
        raise TakeError(f"{take_path}: no raw samples to re-solve")
    config = load_config(take.header, config_path)
    pipeline = Pipeline(config)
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
    writer = TakeWriter(out, header)
    ticks = 0

    def step_until(limit: float) -> None:
        nonlocal ticks
        while ticks < len(schedule) and schedule[ticks] <= limit:
            now = schedule[ticks]
            tick = pipeline.step(now)
            writer.solved(now, tick.q, ticks)
            writer.targets(now, tick.targets, ticks)
            ticks += 1

    try:
        for topic, msg in iter_messages(take.path):
            if topic == fmt.RAW:
                data = json.loads(msg.data)
                recv = data["receive_times"]
                step_until(min(recv) - 1e-12)  # ticks before this batch arrived
                for ch, v, dt, rt in zip(
                    data["channels"], data["values"], data.get("device_times") or [], recv
                ):
                    if v is not None:
                        pipeline.channels.update(Sample(ch, float(v), dt, float(rt)))
                writer.copy(topic, msg.log_time, msg.data)
            elif topic == fmt.EVENTS:
                writer.copy(topic, msg.log_time, msg.data)
        step_until(float("inf"))
        writer.finish()
    except BaseException:
        writer.abort()
        raise
    return f"re-solved {take_path} → {out}: {ticks} ticks ({'at the recorded tick times' if rate_hz is None and len(take.times) > 1 else f'at {rate:.4g} Hz'}), {len(take.raw.value)} raw samples"
