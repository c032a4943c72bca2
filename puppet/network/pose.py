"""Solved poses over Zenoh: the stage publishes, remote viewers and recorders subscribe.

``[[outputs]] kind = "pose"`` publishes every tick on ``puppet/<stage>/<station>/pose``
(the daemon's own ``[network]`` names) and answers a query on the same key
with the *description* the receiving side needs before the first pose: the
rig, the dof and target names, the config text and the loop rate (JSON).

A pose message is binary, little-endian: ``"PPOS"``, a version byte, the
counts of joint values and targets, the tick index, the stage's daemon time
and its wall clock, then the joint values and the targets as float64. Binary
because a 60-dof rig at 250 Hz is 15,000 numbers a second: float64 keeps a
remote take bit-identical to the stage's, and decoding is one ``frombuffer``.

Publishing runs on its own thread behind a bounded queue (the loop never
waits on the network); the publisher drops rather than blocks under
congestion and is ``express`` (no batching delay): a late pose is worth less
than the next one.
"""

from __future__ import annotations

import contextlib
import json
import logging
import queue
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from puppet.clock import MONOTONIC, Clock
from puppet.config.schema import opt
from puppet.errors import PuppetError
from puppet.health import HealthState, OutputStatus
from puppet.network import keys
from puppet.network.section import NetworkSection
from puppet.network.session import SHARED, NetworkError, acquire_shared, network_section
from puppet.sink import SinkContext, Tick
from puppet.take.rigdata import skeleton_to_dict
from puppet.threads import name_this_thread

log = logging.getLogger(__name__)

MAGIC = b"PPOS"
VERSION = 1
_HEAD = struct.Struct("<4sB3xIIQdd")  # magic, version, n_q, n_targets, tick, t, wall
DESCRIPTION = "puppet-pose"


class PoseError(PuppetError):
    """A pose message or description that cannot be read (says which byte or key)."""


@dataclass(frozen=True)
class PoseFrame:
    """One received pose. ``t`` is the stage's daemon clock, ``received`` the receiver's."""

    tick: int
    t: float
    wall: float
    q: np.ndarray
    targets: np.ndarray
    received: float = 0.0


def encode_pose(tick: int, t: float, wall: float, q: np.ndarray, targets: np.ndarray) -> bytes:
    qa = np.ascontiguousarray(q, dtype="<f8")
    ta = np.ascontiguousarray(targets, dtype="<f8")
    return _HEAD.pack(MAGIC, VERSION, qa.size, ta.size, tick, t, wall) + qa.tobytes() + ta.tobytes()


def decode_pose(data: bytes, received: float = 0.0) -> PoseFrame:
    """A pose message; :class:`PoseError` names what is wrong and where."""
    if len(data) < _HEAD.size:
        raise PoseError(
            f"pose message of {len(data)} bytes: shorter than its {_HEAD.size}-byte head"
        )
    magic, version, n_q, n_t, tick, t, wall = _HEAD.unpack_from(data)
    if magic != MAGIC:
        raise PoseError(f"pose message: bytes 0-3 are {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise PoseError(f"pose message: byte 4 (version) is {version}, this reader knows {VERSION}")
    want = _HEAD.size + 8 * (n_q + n_t)
    if len(data) != want:
        raise PoseError(
            f"pose message: {len(data)} bytes, its head ({n_q} values, {n_t} targets) says {want}"
        )
    body = np.frombuffer(data, dtype="<f8", offset=_HEAD.size)
    return PoseFrame(tick, t, wall, body[:n_q].copy(), body[n_q:].copy(), received)


def describe(ctx: SinkContext, section: NetworkSection, rate_hz: float) -> dict[str, Any]:
    """The query reply: what a receiver needs to draw or record the poses."""
    config = ctx.config
    source = getattr(config, "source", None)
    text = None
    if source is not None:
        try:
            text = Path(source).read_text(encoding="utf-8")
        except OSError:
            text = None
    return {
        "format": DESCRIPTION,
        "version": VERSION,
        "stage": section.stage,
        "station": section.station,
        "rig": skeleton_to_dict(ctx.skeleton),
        "dofs": list(ctx.skeleton.dof_names),
        "targets": list(ctx.target_names),
        "config": text,
        "config_path": None if source is None else str(Path(source).resolve()),
        "rate_hz": rate_hz,
        "log_time_offset_ns": time.time_ns() - round(MONOTONIC.now() * 1e9),
    }


def check_description(data: Any, where: str) -> dict[str, Any]:
    if not isinstance(data, dict) or data.get("format") != DESCRIPTION:
        raise PoseError(f"{where}: not a puppet pose description")
    for key, kind in (("rig", dict), ("dofs", list), ("targets", list)):
        if not isinstance(data.get(key), kind):
            raise PoseError(f"{where}: key {key!r} missing or not a {kind.__name__}")
    return data


@dataclass(frozen=True)
class PoseOptions:
    """``[[outputs]] kind = "pose"`` options."""

    queue: int = opt(256, min=1, doc="poses buffered for the sender before drops")


class PoseSink:
    """Publishes every tick's solved pose; answers description queries."""

    Options = PoseOptions

    def __init__(self, name: str, options: PoseOptions, clock: Clock = MONOTONIC) -> None:
        self.name = name
        self.options = options
        self.clock = clock
        self.state = HealthState(name, "pose", clock)
        self.sent = 0
        self.drops = 0
        self._q: queue.Queue[bytes | None] = queue.Queue(options.queue)
        self._thread = threading.Thread(target=self._run, name=f"pose:{name}", daemon=True)
        self._session: Any = None
        self._pub: Any = None
        self._queryable: Any = None
        self._description = b""
        self._key = ""

    def start(self, ctx: SinkContext) -> None:
        section = network_section(ctx.config)
        if section is None:
            raise NetworkError(f"output {self.name!r} (pose) needs a [network] section")
        rate = float(getattr(getattr(ctx.config, "daemon", None), "rate_hz", 0.0) or 0.0)
        self._description = json.dumps(describe(ctx, section, rate)).encode()
        self._key = keys.pose(section.stage, section.station)
        self._config = ctx.config
        self._open()
        self._thread.start()

    def _open(self) -> None:
        import zenoh

        try:
            self._session = acquire_shared(self._config)
            self._pub = self._session.declare_publisher(
                self._key,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
            self._queryable = self._session.declare_queryable(self._key, self._answer)
            self.state.ok(f"publishing {self._key}")
        except Exception as exc:
            self._release()
            self.state.fault(f"{self._key}: {exc}")

    def _answer(self, query: Any) -> None:
        try:
            query.reply(self._key, self._description)
        except Exception as exc:  # a querier gone before the reply: nothing to do
            log.debug("pose %s: reply failed: %s", self.name, exc)

    def consume(self, tick: Tick) -> None:
        message = encode_pose(tick.index, tick.time, time.time(), tick.q, tick.targets)
        try:
            self._q.put_nowait(message)
        except queue.Full:
            self.drops += 1

    def _run(self) -> None:
        name_this_thread()
        while (message := self._q.get()) is not None:
            if self._pub is None:
                if self.state.retry_due():
                    self._open()
                if self._pub is None:
                    self.drops += 1
                    continue
            try:
                self._pub.put(message)
                self.sent += 1
            except Exception as exc:
                self.state.fault(f"{self._key}: put failed: {exc}")
                self._release()

    def health(self) -> OutputStatus:
        return self.state.status()

    def _release(self) -> None:
        for entity in (self._pub, self._queryable):
            if entity is not None:
                with contextlib.suppress(Exception):
                    entity.undeclare()
        self._pub = self._queryable = None
        if self._session is not None:
            SHARED.release(self._session)
            self._session = None

    def close(self) -> None:
        if self._thread.is_alive():
            self._q.put(None)
            self._thread.join(timeout=5)
        self._release()


class PoseFeed:
    """The receiving side: a stage's description, then its poses as they come."""

    def __init__(
        self, session: Any, stage: str, station: str = "stage", clock: Clock = MONOTONIC
    ) -> None:
        self.session = session
        self.key = keys.pose(stage, station)
        self.clock = clock
        self.received = 0
        self.errors = 0
        self.last_error = ""
        self._sub: Any = None

    def description(self, timeout_s: float = 5.0) -> dict[str, Any]:
        """Ask the stage for its rig and names; waits until it answers or ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            for reply in self.session.get(self.key, timeout=min(1.0, timeout_s)):
                ok = getattr(reply, "ok", None)
                if ok is None:
                    continue
                try:
                    data = json.loads(ok.payload.to_bytes())
                except ValueError as exc:
                    raise PoseError(f"{self.key}: the description is not JSON ({exc})") from None
                return check_description(data, self.key)
            if time.monotonic() >= deadline:
                raise NetworkError(
                    f"no stage answered on {self.key} within {timeout_s:g} s "
                    "(is the stage running with a pose output, and connected?)"
                )
            time.sleep(0.1)

    def subscribe(self, on_pose: Callable[[PoseFrame], None]) -> None:
        def handle(sample: Any) -> None:
            try:
                frame = decode_pose(sample.payload.to_bytes(), self.clock.now())
            except PoseError as exc:
                self.errors += 1
                self.last_error = str(exc)
                return
            self.received += 1
            on_pose(frame)

        self._sub = self.session.declare_subscriber(self.key, handle)

    def close(self) -> None:
        if self._sub is not None:
            with contextlib.suppress(Exception):
                self._sub.undeclare()
            self._sub = None
