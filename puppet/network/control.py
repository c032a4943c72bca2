"""One take across a show: record start/stop and markers broadcast on ``…/control``.

``[[outputs]] kind = "take-control"`` on every daemon of a show. The *lead*
(by default the daemon whose config has ``driver = "station"`` devices: the
stage) publishes, on ``puppet/<stage>/<its station>/control``, every take its
recorder starts or stops (with the take's name) and every marker; *followers*
(the stations, a remote recorder) subscribe to every station's control key
and post the same commands to their own loop, so their recorders record under
the stage's take name. A follower also writes a ``take.sync`` event into its
take: the stage's time of the command, its own time on receipt and the offset
estimate (``offset_s`` = own clock − stage clock) that ``puppet take merge``
re-times by when no finer clock record (``clock`` events) is there.

Messages are JSON: ``{"cmd": "record.start" | "record.stop" | "marker",
"take": NAME, "t": stage time, "from": station, "seq": n, "data": {…}}``.
Reliable and blocking (a missed stop is a take that never ends); they are a
few a minute.
"""

from __future__ import annotations

import contextlib
import json
import logging
import queue
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from puppet.clock import MONOTONIC, Clock
from puppet.config.schema import opt
from puppet.health import HealthState, OutputStatus
from puppet.network import keys
from puppet.network.session import SHARED, NetworkError, acquire_shared, network_section
from puppet.sink import Event, SinkContext, Tick
from puppet.threads import name_this_thread

log = logging.getLogger(__name__)

START, STOP, MARK = "record.start", "record.stop", "marker"
SYNC = "take.sync"
COMMANDS = (START, STOP, MARK)


@dataclass(frozen=True)
class TakeControlOptions:
    """``lead``: publish this daemon's takes (default: when it has station devices)."""

    lead: bool | None = None
    repeat_s: float = opt(1.0, min=0.05, max=60.0, doc="the lead repeats a running take's start")


def is_stage(config: Any) -> bool:
    return any(getattr(d, "driver", "") == "station" for d in getattr(config, "devices", ()))


def parse_command(payload: bytes) -> dict[str, Any] | None:
    """A control message, or None for anything else (logged by the caller)."""
    try:
        data = json.loads(payload)
    except ValueError:
        return None
    if not isinstance(data, dict) or data.get("cmd") not in COMMANDS:
        return None
    if not isinstance(data.get("t"), int | float) or not isinstance(data.get("from"), str):
        return None
    if data["cmd"] == START and not isinstance(data.get("take"), str):
        return None
    return data


class TakeControl:
    """The lead publishes take commands, followers apply them (see the module doc)."""

    Options = TakeControlOptions

    def __init__(self, name: str, options: TakeControlOptions, clock: Clock = MONOTONIC) -> None:
        self.name = name
        self.options = options
        self.clock = clock
        self.state = HealthState(name, "take-control", clock)
        self.lead = False
        self.sent = 0
        self.applied = 0
        self.ignored = 0
        self._ctx: SinkContext | None = None
        self._session: Any = None
        self._entities: list[Any] = []
        self._out: queue.Queue[bytes | None] = queue.Queue(1024)
        self._thread: threading.Thread | None = None
        self._seq = 0
        self._station = ""
        self._key = ""
        self._open_take: str | None = None  # the lead's take in progress (announced)
        self._repeat_at = 0.0
        self._following: str | None = None  # the lead's take this follower records

    def start(self, ctx: SinkContext) -> None:
        section = network_section(ctx.config)
        if section is None:
            raise NetworkError(f"output {self.name!r} (take-control) needs a [network] section")
        self._ctx = ctx
        self._station = section.station
        self.lead = is_stage(ctx.config) if self.options.lead is None else self.options.lead
        self._key = keys.control(section.stage, section.station)
        self._every = keys.every_station(section.stage, "control")
        self._open()
        if self.lead:
            self._thread = threading.Thread(target=self._send, name=f"control:{self.name}")
            self._thread.daemon = True
            self._thread.start()

    def _open(self) -> None:
        import zenoh

        try:
            self._session = acquire_shared(self._ctx.config if self._ctx else None)
            if self.lead:
                pub = self._session.declare_publisher(
                    self._key,
                    congestion_control=zenoh.CongestionControl.BLOCK,
                    priority=zenoh.Priority.INTERACTIVE_HIGH,
                )
                self._entities = [pub]
                self.state.ok(f"leading on {self._key}")
            else:
                sub = self._session.declare_subscriber(self._every, self._on_message)
                self._entities = [sub]
                self.state.ok(f"following {self._every}")
        except Exception as exc:
            self._release()
            self.state.fault(f"{self._key}: {exc}")

    # -- lead ------------------------------------------------------------------

    def consume(self, tick: Tick) -> None:
        if not self.lead:
            if self._session is None and self.state.retry_due():
                self._open()
            return
        for ev in tick.events:
            self._enqueue(self._command(ev))
        if self._open_take is not None and tick.time >= self._repeat_at:
            # A station that joins (or restarts) during a take hears it within repeat_s.
            self._repeat_at = tick.time + self.options.repeat_s
            again = Event(START, tick.time, {"take": self._open_take, "repeat": True})
            self._enqueue(self._command(again))

    def _enqueue(self, message: bytes | None) -> None:
        if message is None:
            return
        try:
            self._out.put_nowait(message)
        except queue.Full:
            self.state.fault("control queue full: a take command was lost")

    def _command(self, ev: Event) -> bytes | None:
        data = dict(ev.data)
        if data.get("remote"):
            return None  # applied from another lead: never echoed
        if ev.kind in (START, STOP):
            if "take" not in data:
                return None  # a request to the recorder, not a take that started / stopped
            take = str(data.pop("take"))
            if not data.get("repeat"):
                self._open_take = take if ev.kind == START else None
                self._repeat_at = ev.time + self.options.repeat_s
        elif ev.kind == MARK:
            take = ""
        else:
            return None
        data.pop("name", None)
        self._seq += 1
        message = {"cmd": ev.kind, "take": take, "t": ev.time, "from": self._station}
        message.update(seq=self._seq, data=_jsonable(data))
        return json.dumps(message).encode()

    def _send(self) -> None:
        name_this_thread()
        while (message := self._out.get()) is not None:
            if not self._entities and self.state.retry_due():
                self._open()
            if not self._entities:
                self.state.fault(f"{self._key}: no session; a take command was lost")
                continue
            try:
                self._entities[0].put(message)
                self.sent += 1
            except Exception as exc:
                self.state.fault(f"{self._key}: put failed: {exc}")
                self._release()

    # -- follow ----------------------------------------------------------------

    def _on_message(self, sample: Any) -> None:
        key = keys.parse(str(sample.key_expr))
        data = parse_command(sample.payload.to_bytes())
        if data is None or key is None or key[1] == self._station:
            self.ignored += 1
            return
        ctx = self._ctx
        if ctx is None:
            return
        now = self.clock.now()
        origin = data["from"]
        cmd = data["cmd"]
        extra: dict[str, Any] = data["data"] if isinstance(data.get("data"), dict) else {}
        if cmd == START:
            if data["take"] == self._following:
                return  # a repeat of the take this station records already
            self._following = data["take"]
            name = self._free_name(data["take"])
            ctx.post_event(Event(START, now, {"name": name, "remote": origin}))
            sync = {
                "station": self._station,
                "stage": origin,
                "stage_time": float(data["t"]),
                "local_time": now,
                "offset_s": now - float(data["t"]),  # includes the one-way latency
                "estimate": "one-way",
                "take": data["take"],
                "late": bool(extra.get("repeat")),  # joined a take already running
            }
            ctx.post_event(Event(SYNC, now, sync))
        elif cmd == STOP:
            if self._following is None:
                return
            self._following = None
            ctx.post_event(Event(STOP, now, {"remote": origin}))
        else:
            ctx.post_event(Event(MARK, now, {**extra, "remote": origin}))
        self.applied += 1

    def _free_name(self, take: str) -> str:
        """The take's name, or ``<name>-r2``… when this station has one by that name
        already (it restarted during the take: the part before the restart is kept)."""
        config = self._ctx.config if self._ctx is not None else None
        section = (getattr(config, "sections", None) or {}).get("record")
        folder = Path(getattr(section, "dir", "takes"))
        name, n = take, 1
        while (folder / f"{name}.mcap").exists() or (folder / f"{name}.mcap.partial").exists():
            n += 1
            name = f"{take}-r{n}"
        return name

    # -- both --------------------------------------------------------------------

    def health(self) -> OutputStatus:
        return self.state.status()

    def _release(self) -> None:
        for entity in self._entities:
            with contextlib.suppress(Exception):
                entity.undeclare()
        self._entities = []
        if self._session is not None:
            SHARED.release(self._session)
            self._session = None

    def close(self) -> None:
        if self.lead and self._open_take is not None:
            # The recorder's own stop comes after the loop ended: tell the stations here.
            stop = Event(STOP, self.clock.now(), {"take": self._open_take, "at": "shutdown"})
            message = self._command(stop)
            if message is not None:
                self._out.put(message)
        if self._thread is not None and self._thread.is_alive():
            self._out.put(None)  # queued commands (the final stop) go out first
            self._thread.join(timeout=5)
        self._release()


def _jsonable(data: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, str | int | float | bool) or v is None:
            out[str(k)] = v
        else:
            out[str(k)] = str(v)
    return out
