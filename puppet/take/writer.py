"""Write a take: ``NAME.mcap.partial`` while recording, renamed on finish.

:class:`TakeWriter` is synchronous and not thread-safe: the recorder calls it
from its own writer thread, offline tools (import, resolve, reduce) directly.
``sync()`` closes the MCAP chunk in progress, flushes and fsyncs, so a kill -9
loses at most what came after the last sync.
"""

from __future__ import annotations

import contextlib
import os
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from mcap.writer import CompressionType, Writer

from puppet import frames
from puppet.errors import TakeError
from puppet.rig.fk import ForwardKinematics
from puppet.rig.local import local_poses
from puppet.rig.pose import Pose
from puppet.take import format as fmt
from puppet.types import Sample

PARTIAL = ".partial"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._ -]{0,127}$")


def take_path(directory: Path, name: str) -> Path:
    """``directory/name.mcap`` for a safe take name; a name cannot leave the folder."""
    stem = name[:-5] if name.endswith(".mcap") else name
    if not _NAME.match(stem) or ".." in stem:
        raise TakeError(
            f"take name {name!r}: use letters, digits, '.', '_', '-' and spaces "
            "(no path separators, no '..', at most 128 characters)"
        )
    base = directory.resolve()
    path = (base / f"{stem}.mcap").resolve()
    if path.parent != base:
        raise TakeError(f"take name {name!r} would leave the takes folder {base}")
    return path


def partial_path(path: Path) -> Path:
    return path.with_name(path.name + PARTIAL)


class TakeWriter:
    """One take file. ``finish()`` writes the summary and renames ``.partial`` away."""

    def __init__(
        self,
        path: Path,
        header: dict[str, Any],
        *,
        compression: str = "zstd",
        chunk_size: int = 1024 * 1024,  # a damaged chunk costs at most this much
        skeleton: Any = None,
    ) -> None:
        self.path = Path(path)
        self.partial = partial_path(self.path)
        if self.path.exists():
            raise TakeError(f"take {self.path} already exists")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.chunk_size = chunk_size
        self._file: BinaryIO = open(self.partial, "xb")  # noqa: SIM115 - closed in finish/abort
        self.messages = 0
        self.closed = False
        self._skeleton = skeleton
        self._pose = Pose(skeleton) if skeleton is not None else None
        self._fk = ForwardKinematics(skeleton) if skeleton is not None else None
        try:
            self._start(header, compression)
        except BaseException:  # a full disk at the first sync: no empty .partial left behind
            self.abort()
            with contextlib.suppress(OSError):
                if self.partial.stat().st_size == 0:
                    self.partial.unlink()
            raise

    def _start(self, header: dict[str, Any], compression: str) -> None:
        comp = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }
        self._channels: dict[str, int] = {}
        full = {"format": fmt.FORMAT, "format_version": fmt.FORMAT_VERSION, **header}
        # log_time is wall-clock ns (Foxglove's time axis); a copied header keeps its offset
        full.setdefault(
            fmt.LOG_TIME_OFFSET,
            time.time_ns() - fmt.to_ns(float(full.get("start_time", 0.0))),
        )
        self._offset_ns = int(full[fmt.LOG_TIME_OFFSET])
        self.header = full
        # Data CRCs: a finished take's DataEnd covers every byte before it, so
        # `take info` finds damage outside the chunks' own CRCs too.
        self._mcap = Writer(
            self._file,
            chunk_size=self.chunk_size,
            compression=comp[compression],
            enable_data_crcs=True,
        )
        self._mcap.start(profile="", library=header.get("software", "puppet"))
        for topic, (schema_name, schema) in fmt.SCHEMAS.items():
            sid = self._mcap.register_schema(
                name=schema_name, encoding="jsonschema", data=fmt.encode(schema)
            )
            self._channels[topic] = self._mcap.register_channel(
                topic=topic, message_encoding="json", schema_id=sid
            )
        sid = self._mcap.register_schema(
            name=frames.SCHEMA_NAME, encoding="jsonschema", data=fmt.encode(frames.JSON_SCHEMA)
        )
        self._channels[fmt.TF] = self._mcap.register_channel(
            topic=fmt.TF, message_encoding="json", schema_id=sid
        )
        self._write(fmt.HEADER, float(full.get("start_time", 0.0)), full)
        self.sync()

    def _write(self, topic: str, t: float, message: dict[str, Any]) -> None:
        ns = fmt.to_ns(t) + self._offset_ns
        self._mcap.add_message(
            channel_id=self._channels[topic],
            log_time=ns,
            publish_time=ns,
            data=fmt.encode(message),
        )
        self.messages += 1

    def copy(self, topic: str, log_time: int, data: bytes) -> None:
        """Write an already-encoded message as it is (recovery, filtering)."""
        self._mcap.add_message(
            channel_id=self._channels[topic], log_time=log_time, publish_time=log_time, data=data
        )
        self.messages += 1

    def raw(self, device: str, samples: Sequence[Sample], seq: int | None = None) -> None:
        """One read batch; ``seq``: samples applied before it (see :mod:`format`)."""
        if not samples:
            return
        recv = [s.receive_time for s in samples]
        message: dict[str, Any] = {
            "t": recv[-1],
            "device": device,
            "channels": [s.channel for s in samples],
            "values": fmt.numbers([s.value for s in samples]),
            "device_times": [
                None if s.device_time is None else float(s.device_time) for s in samples
            ],
            "receive_times": recv,
        }
        if seq is not None:
            message["seq"] = seq
        self._write(fmt.RAW, recv[-1], message)

    def solved(
        self,
        t: float,
        q: np.ndarray,
        tick: int = 0,
        raw_seq: int | None = None,
        stale: Sequence[int] | np.ndarray | None = None,
        channels: Sequence[str] | None = None,
        *,
        transforms: bool = True,
    ) -> None:
        """One tick's joints; ``raw_seq``/``stale``/``channels``: its frame (see :mod:`format`).

        ``transforms=False``: no ``/puppet/tf`` message for it (the caller copies one).
        """
        message: dict[str, Any] = {"t": t, "tick": tick, "q": fmt.numbers(q)}
        if raw_seq is not None:
            message["raw_seq"] = raw_seq
        if stale is not None:
            message["stale"] = [int(i) for i in stale]
        if channels is not None:
            message["channels"] = list(channels)
        self._write(fmt.SOLVED, t, message)
        if transforms and self._pose is not None and self._fk is not None:  # Foxglove plays these
            np.copyto(self._pose.q, q)
            self._fk.compute(self._pose)
            sk = self._skeleton
            local = local_poses(self._pose.world, sk.parents)
            tf = frames.json_message(sk.names, sk.parents, local, fmt.to_ns(t) + self._offset_ns)
            self._write(fmt.TF, t, {"t": t, **tf})

    def targets(self, t: float, values: np.ndarray, tick: int = 0) -> None:
        self._write(fmt.TARGETS, t, {"t": t, "tick": tick, "values": fmt.numbers(values)})

    def event(self, t: float, kind: str, data: dict[str, Any] | None = None) -> None:
        self._write(fmt.EVENTS, t, {"t": t, "kind": kind, "data": dict(data or {})})

    def sync(self) -> None:
        """Close the chunk, flush and fsync: everything so far survives a crash."""
        self._mcap.flush()  # type: ignore[no-untyped-call]
        os.fsync(self._file.fileno())

    def finish(self) -> Path:
        """Write the summary, fsync, rename ``.partial`` → ``.mcap``; returns the path."""
        if self.closed:
            return self.path
        self._mcap.finish()  # type: ignore[no-untyped-call]
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self.closed = True
        os.replace(self.partial, self.path)
        _fsync_dir(self.path.parent)
        return self.path

    def discard(self) -> None:
        """Close and delete the ``.partial`` (offline tools: a failed write leaves nothing)."""
        self.abort()
        with contextlib.suppress(OSError):
            self.partial.unlink()

    def abort(self) -> None:
        """Close without finishing (after a write error): the ``.partial`` stays for recovery."""
        if self.closed:
            return
        self.closed = True
        with contextlib.suppress(OSError):
            self._file.close()


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
