"""Write a take again with changed solved joints (fill, smooth): everything else as it was.

Raw samples, targets and events are copied byte for byte; every solved tick
keeps its time, tick number and frame (``raw_seq``, ``stale``) with its new
``q``; Foxglove's ``/puppet/tf`` is written anew from the new joints when the
source had it. New events (what was changed where) and header ``extra`` keys
say what was done. The file appears only once finished (``.partial`` until then).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import TakeError
from puppet.progress import progress
from puppet.take import format as fmt
from puppet.take.reader import Take
from puppet.take.verify import scan_take
from puppet.take.writer import TakeWriter


def rewrite_solved(
    take: Take,
    q: np.ndarray,
    out: Path,
    *,
    events: list[tuple[float, str, dict[str, Any]]],
    extra: dict[str, Any],
) -> Path:
    """``take`` with solved rows ``q`` (same shape as ``take.q``) written to ``out``."""
    if q.shape != take.q.shape:
        raise TakeError(f"{out}: {q.shape} joint values for a take of {take.q.shape}")
    if out.resolve() == Path(take.path).resolve():
        raise TakeError(f"--out {out}: would overwrite the source take")
    scan = scan_take(take.path)
    has_tf = any(topic == fmt.TF for topic, _ in scan.messages)
    header = dict(take.header)
    header["extra"] = {**(header.get("extra") or {}), **extra}
    header["software"] = fmt.software_version()
    for key in ("format", "format_version", "recovered"):
        header.pop(key, None)
    writer = TakeWriter(out, header, skeleton=take.skeleton() if has_tf else None)
    try:
        row = 0
        for topic, msg in progress(scan.messages, "writing", unit="msg"):
            if topic in (fmt.HEADER, fmt.TF):
                continue
            if topic != fmt.SOLVED:
                writer.copy(topic, msg.log_time, msg.data)
                continue
            data = json.loads(msg.data)
            writer.solved(
                float(data["t"]),
                q[row],
                int(data.get("tick", row)),
                data.get("raw_seq"),
                data.get("stale"),
                data.get("channels"),
            )
            row += 1
        for t, kind, ev in events:
            writer.event(t, kind, ev)
        return writer.finish()
    except BaseException:
        writer.discard()
        raise
