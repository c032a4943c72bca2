"""Read a take into arrays: header, raw samples, targets, solved joints, events.

Reading verifies the file (:mod:`puppet.take.verify`): a damaged take (torn,
CRC-failing, without its summary, with counts that disagree) is refused with
:class:`~puppet.errors.DamagedTake` unless ``salvage=True``, which reads every
intact message and keeps the damage on :attr:`Take.damage`.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mcap.records import Message

from puppet.errors import DamagedTake, TakeError
from puppet.rig.skeleton import Skeleton
from puppet.take import format as fmt
from puppet.take.rigdata import skeleton_from_dict
from puppet.take.verify import Damage, Scan, scan_take

Array = npt.NDArray[np.float64]


def iter_messages(path: Path) -> Iterator[tuple[str, Message]]:
    """(topic, message) of every intact message in file order (damage is skipped)."""
    yield from scan_take(path).messages


@dataclass
class RawSamples:
    """Every raw sample, flattened: ``channel[k]`` indexes ``names``."""

    names: list[str]
    channel: npt.NDArray[np.intp]
    value: Array
    device_time: Array  # NaN where the device has no clock
    receive_time: Array
    device: list[str]  # per sample
    seq: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Each sample's number in the daemon's order (format 2); -1 in older takes."""

    def series(self, name: str) -> tuple[Array, Array]:
        """(receive times, values) of one channel."""
        if name not in self.names:
            raise TakeError(f"no raw channel {name!r} (have: {', '.join(self.names)})")
        sel = self.channel == self.names.index(name)
        return self.receive_time[sel], self.value[sel]


@dataclass
class Take:
    path: Path
    header: dict[str, Any]
    times: Array  # tick times of /solved
    q: Array  # (n_ticks, n_dofs)
    target_times: Array
    targets: Array  # (n_ticks, n_targets)
    raw: RawSamples
    events: list[dict[str, Any]] = field(default_factory=list)
    complete: bool = True
    raw_seq: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Per solved tick: raw samples (by ``seq``) in its frame (format 2); -1 in older takes."""
    frames: list[tuple[list[str], list[int]] | None] = field(default_factory=list)
    """Per solved tick: (the frame's channel names, indices of those not fresh), format 2."""
    damage: list[Damage] = field(default_factory=list)
    """What is damaged where (read with ``salvage=True``); empty for a complete take."""
    dropped: int | None = 0
    """Messages the summary counts that could not be read (None: no summary)."""

    @property
    def exact_replay(self) -> bool:
        """Whether every tick and raw sample is numbered, so re-solve can be exact."""
        return (
            len(self.raw_seq) == len(self.times)
            and bool(np.all(self.raw_seq >= 0))
            and bool(np.all(self.raw.seq >= 0))
            and len(self.frames) == len(self.times)
            and all(f is not None for f in self.frames)
        )

    @property
    def dofs(self) -> list[str]:
        return list(self.header.get("dofs", []))

    @property
    def target_names(self) -> list[str]:
        return list(self.header.get("targets", []))

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if len(self.times) > 1 else 0.0

    @property
    def start(self) -> float:
        return float(self.times[0]) if len(self.times) else 0.0

    def skeleton(self) -> Skeleton:
        return skeleton_from_dict(self.header["rig"])

    def dof(self, name: str) -> Array:
        if name not in self.dofs:
            raise TakeError(f"no dof {name!r} in take (have: {', '.join(self.dofs)})")
        return np.asarray(self.q[:, self.dofs.index(name)])

    def rate_hz(self) -> float:
        if len(self.times) < 2:
            return 0.0
        return float(1.0 / np.median(np.diff(self.times)))


def _floats(values: list[Any]) -> list[float]:
    return [np.nan if v is None else float(v) for v in values]


def read_take(path: str | Path, *, salvage: bool = False) -> Take:
    """A take's arrays; a damaged take raises :class:`DamagedTake` unless ``salvage``."""
    scan = scan_take(path)
    if not scan.complete and not salvage:
        raise damaged(scan)
    return take_from_scan(scan)


def read_take_salvaging(path: str | Path, salvage: bool) -> Take:
    """:func:`read_take` for commands with ``--salvage``: says on stderr what it dropped."""
    return take_from_scan(scan_salvaging(path, salvage))


def scan_salvaging(path: str | Path, salvage: bool) -> Scan:
    """The scan :func:`read_take_salvaging` reads (a command that also copies messages
    takes them from it rather than scanning the file again)."""
    scan = scan_take(path)
    if not scan.complete:
        if not salvage:
            raise damaged(scan)
        print(f"puppet take: {scan.salvage_note()}", file=sys.stderr)
    return scan


def damaged(scan: Scan) -> DamagedTake:
    hint = (
        "`puppet take recover` rewrites it"
        if scan.path.name.endswith(".partial")
        else "`puppet take info` shows the damage, --salvage reads what is intact"
    )
    return DamagedTake(f"{scan.path}: {scan.headline()}; {hint}")


READ_TOPICS = frozenset((fmt.HEADER, fmt.RAW, fmt.TARGETS, fmt.SOLVED, fmt.EVENTS))
"""The topics a :class:`Take` holds; ``/puppet/tf`` (half a take's bytes) is Foxglove's."""

Decoded = tuple[str, Message, dict[str, Any]]


def decode_messages(scan: Scan, topics: frozenset[str] = READ_TOPICS) -> Iterator[Decoded]:
    """(topic, message, its JSON object) of the scan's messages on ``topics``, in file order.

    Messages on other topics are not decoded: reading a take skips its frame
    transforms, and a tool that copies messages as they are decodes only the few
    it changes.
    """
    p = scan.path
    for topic, msg in scan.messages:
        if topic not in topics:
            continue
        try:
            data = json.loads(msg.data)
        except ValueError as exc:
            raise TakeError(f"{p}: a {topic} message at t={msg.log_time} ns is not JSON") from exc
        if not isinstance(data, dict):
            raise TakeError(f"{p}: a {topic} message at t={msg.log_time} ns is not a JSON object")
        yield topic, msg, data


def take_from_scan(scan: Scan, decoded: Iterable[Decoded] | None = None) -> Take:
    """The take in a verified scan (its intact messages).

    ``decoded``: the scan's messages on :data:`READ_TOPICS` as
    :func:`decode_messages` gives them, for a caller that needs them too
    (default: decoded here).
    """
    p = scan.path
    header: dict[str, Any] | None = None
    times: list[float] = []
    rows: list[list[float]] = []
    ttimes: list[float] = []
    trows: list[list[float]] = []
    names: list[str] = []
    index: dict[str, int] = {}
    ch: list[int] = []
    val: list[float] = []
    dev_t: list[float] = []
    rec_t: list[float] = []
    devs: list[str] = []
    seqs: list[int] = []
    tick_seqs: list[int] = []
    frames: list[tuple[list[str], list[int]] | None] = []
    frame_names: list[str] | None = None
    events: list[dict[str, Any]] = []
    for topic, msg, data in decode_messages(scan) if decoded is None else decoded:
        try:
            if topic == fmt.HEADER:
                header = data
            elif topic == fmt.SOLVED:
                times.append(float(data["t"]))
                rows.append(_floats(data["q"]))
                tick_seqs.append(int(data.get("raw_seq", -1)))
                if "channels" in data:
                    frame_names = list(data["channels"])
                stale = data.get("stale")
                ok = stale is not None and frame_names is not None
                frames.append((frame_names, list(stale)) if ok else None)  # type: ignore[arg-type]
            elif topic == fmt.TARGETS:
                ttimes.append(float(data["t"]))
                trows.append(_floats(data["values"]))
            elif topic == fmt.RAW:
                for c in data["channels"]:
                    if c not in index:
                        index[c] = len(names)
                        names.append(c)
                    ch.append(index[c])
                val.extend(_floats(data["values"]))
                dt = data.get("device_times") or [None] * len(data["channels"])
                dev_t.extend(_floats(dt))
                rec_t.extend(float(v) for v in data["receive_times"])
                devs.extend([data.get("device", "")] * len(data["channels"]))
                first = data.get("seq")
                n = len(data["channels"])
                seqs.extend(range(int(first), int(first) + n) if first is not None else [-1] * n)
            elif topic == fmt.EVENTS:
                events.append(data)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise TakeError(
                f"{p}: a {topic} message at t={msg.log_time} ns is malformed ({exc!r})"
            ) from exc
    if header is None and not scan.complete:
        raise DamagedTake(f"{p}: its header is lost: {scan.headline()}")
    if header is None or header.get("format") != fmt.FORMAT:
        raise TakeError(f"{p} is not a puppet take (no {fmt.HEADER} message)")
    n_dofs = len(header.get("dofs", []))
    n_targets = len(header.get("targets", []))
    raw = RawSamples(
        names,
        np.array(ch, dtype=np.intp),
        np.array(val, dtype=float),
        np.array(dev_t, dtype=float),
        np.array(rec_t, dtype=float),
        devs,
        np.array(seqs, dtype=np.int64),
    )
    return Take(
        path=p,
        header=header,
        times=np.array(times, dtype=float),
        q=np.array(rows, dtype=float).reshape(len(rows), n_dofs),
        target_times=np.array(ttimes, dtype=float),
        targets=np.array(trows, dtype=float).reshape(len(trows), n_targets),
        raw=raw,
        events=events,
        complete=scan.complete,
        raw_seq=np.array(tick_seqs, dtype=np.int64),
        frames=frames,
        damage=list(scan.damage),
        dropped=scan.dropped,
    )
