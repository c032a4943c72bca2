"""Recover ``.partial`` leftovers of a crash into readable takes.

Normal MCAP readers refuse a file without its summary. A linear scan keeps
every message up to the first torn or CRC-failing record (everything before
the last sync), and a rewrite gives a finished take. The partial file is
removed only once the rewrite is fsynced and renamed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from puppet.errors import TakeError
from puppet.take import format as fmt
from puppet.take.reader import iter_messages
from puppet.take.writer import PARTIAL, TakeWriter


@dataclass(frozen=True)
class Recovered:
    source: Path
    path: Path | None  # None: nothing usable (no header survived), file moved aside
    messages: int


def recover_file(partial: Path) -> Recovered:
    if not partial.name.endswith(PARTIAL):
        raise TakeError(f"{partial} is not a .partial take")
    final = partial.with_name(partial.name[: -len(PARTIAL)])
    if final.exists():
        stem = final.name[: -len(".mcap")] if final.name.endswith(".mcap") else final.name
        n = 1
        while (final := partial.with_name(f"{stem}.recovered-{n}.mcap")).exists():
            n += 1
    messages = list(iter_messages(partial))
    header = next((json.loads(m.data) for t, m in messages if t == fmt.HEADER), None)
    if header is None:
        broken = partial.with_name(partial.name + ".unreadable")
        os.replace(partial, broken)
        return Recovered(partial, None, 0)
    header = {**header, "recovered": True}
    tmp = final.with_name(final.name + ".recovering")
    tmp.unlink(missing_ok=True)  # leftovers of a recovery that was itself interrupted
    partial_of(tmp).unlink(missing_ok=True)
    writer = TakeWriter(tmp, header)
    count = 0
    for topic, msg in messages:
        if topic == fmt.HEADER:
            continue
        writer.copy(topic, msg.log_time, msg.data)  # same bytes, same times
        count += 1
    writer.finish()
    os.replace(tmp, final)
    partial.unlink()
    return Recovered(partial, final, count)


def partial_of(path: Path) -> Path:
    return path.with_name(path.name + PARTIAL)


def recover_dir(directory: Path) -> list[Recovered]:
    """Recover every ``*.mcap.partial`` in a folder (what the recorder does at start)."""
    if not directory.is_dir():
        return []
    return [recover_file(p) for p in sorted(directory.glob("*.mcap" + PARTIAL))]
