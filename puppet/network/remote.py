"""``puppet view --stage NAME`` and ``puppet record --stage NAME``: a show from elsewhere.

Both open their own Zenoh session (``--connect`` the stage, default
``tcp/127.0.0.1:7447``), ask the stage for its description (rig, names,
config: the ``pose`` output answers on ``puppet/<stage>/<station>/pose``)
and then follow its solved poses.

* ``view`` draws them in the viewer window; with no display (or
  ``--out FRAME.png``) it runs headless and renders the last pose it received
  offscreen (EGL), reporting what arrived (``--json``).
* ``record`` writes takes into ``--out DIR`` whenever the stage records (the
  take control's start/stop on ``…/control``, same take name), or at once
  with ``--take NAME``: the stage's solved poses and targets, its markers,
  and — when the stage also runs a ``station`` output — every raw channel it
  reads, its own devices' and the stations' (``face/pad/r2``), as its
  pipeline names and times them (stage clock), so ``puppet take resolve``
  and ``puppet render`` work on the result. (Zenoh peers do not relay for
  each other: the stations, which dial only the stage, are heard through it.)
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import queue
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from puppet.clock import MONOTONIC
from puppet.errors import PuppetError, TakeError
from puppet.network import keys
from puppet.network.pose import PoseFeed, PoseFrame
from puppet.network.section import DEFAULT_PORT, NetworkSection
from puppet.network.session import close_session, open_session
from puppet.sink import Mailbox, SinkContext, Tick
from puppet.take import format as fmt
from puppet.take.rigdata import skeleton_from_dict
from puppet.take.writer import TakeWriter, take_path


def _name(text: str) -> str:
    """An argparse type: a stage or station name (bad usage exits 2)."""
    if not keys.valid_name(text):
        raise argparse.ArgumentTypeError(f"{text!r}: a name of letters, digits, '_', '.' or '-'")
    return text


def _endpoint(text: str) -> str:
    proto, sep, address = text.partition("/")
    if not sep or not proto or not address:
        raise argparse.ArgumentTypeError(f"{text!r}: an endpoint like tcp/HOST:PORT")
    return text


def _section(args: argparse.Namespace, role: str) -> NetworkSection:
    connect = tuple(args.connect or (f"tcp/127.0.0.1:{DEFAULT_PORT}",))
    return NetworkSection(stage=args.stage, station=role, connect=connect, listen=())


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--stage", required=True, type=_name, help="the show's name ([network] stage)")
    p.add_argument(
        "--connect",
        action="append",
        type=_endpoint,
        metavar="ENDPOINT",
        help=f"the stage's endpoint (repeatable; default tcp/127.0.0.1:{DEFAULT_PORT})",
    )
    p.add_argument(
        "--from",
        dest="station",
        default="stage",
        type=_name,
        help="the stage's [network] station name",
    )
    p.add_argument("--wait", type=float, default=10.0, metavar="S", help="for the stage to answer")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")


def register(subparsers: Any) -> None:
    v = subparsers.add_parser(
        "view",
        help="watch a stage's character live from another process or machine",
        epilog="example:\n  puppet view --stage show1 --connect tcp/10.0.0.5:7447",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _common(v)
    v.add_argument("--out", type=Path, help="headless: render the last received pose to this PNG")
    v.add_argument("--size", default="640x480", help="WIDTHxHEIGHT of --out")
    v.add_argument("--headless", action="store_true", help="no window even with a display")
    v.add_argument("--json", action="store_true", help="print what arrived as JSON")
    v.set_defaults(func=_guard(cmd_view))
    r = subparsers.add_parser(
        "record",
        help="record a stage's takes on this machine (poses, markers, stations' raw channels)",
        epilog="example:\n  puppet record --stage show1 --out takes/remote/",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _common(r)
    r.add_argument("--out", type=Path, required=True, metavar="DIR", help="the takes folder")
    r.add_argument(
        "--take", metavar="NAME", help="record one take now (default: follow the stage's takes)"
    )
    r.add_argument("--json", action="store_true", help="print the takes written as JSON")
    r.set_defaults(func=_guard(cmd_record))


def _guard(fn: Any) -> Any:
    def run(args: argparse.Namespace) -> int:
        try:
            return int(fn(args))
        except PuppetError as exc:
            print(f"puppet {args.command}: {exc}", file=sys.stderr)
            return 1

    return run


def _stop_event(duration: float | None) -> threading.Event:
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if duration is not None:
        timer = threading.Timer(duration, stop.set)
        timer.daemon = True
        timer.start()
    return stop


def _config_of(description: dict[str, Any]) -> Any:
    """The stage's config from its text, for the viewer's look; None when it does not load
    here (a [rig] file that only the stage machine has)."""
    text = description.get("config")
    if not isinstance(text, str):
        return None
    try:
        from puppet.config.files import parse_toml
        from puppet.config.loader import from_dict

        source = Path(description.get("config_path") or "stage.toml")
        return from_dict(parse_toml(text, f"{source} (the stage's)"), source)
    except Exception:
        return None


# -- view ---------------------------------------------------------------------


class RemoteView:
    """Poses into a mailbox, as the daemon's loop would put its ticks."""

    def __init__(self, description: dict[str, Any]) -> None:
        from puppet.rig.fk import ForwardKinematics
        from puppet.rig.pose import Pose

        self.description = description
        self.skeleton = skeleton_from_dict(description["rig"])
        self.target_names = tuple(description["targets"])
        self.mailbox = Mailbox()
        self.pose = Pose(self.skeleton)
        self.fk = ForwardKinematics(self.skeleton)
        self.latency: list[float] = []
        self.first: PoseFrame | None = None
        self.last: PoseFrame | None = None
        self.gaps = 0
        columns = [self.skeleton.dof_index.get(d) for d in description["dofs"]]
        self._columns = np.array([-1 if c is None else c for c in columns], dtype=np.intp)
        self._lock = threading.Lock()

    def on_pose(self, frame: PoseFrame) -> None:
        with self._lock:
            if len(frame.q) != len(self._columns):
                return
            if self.last is not None and frame.tick > self.last.tick + 1:
                self.gaps += frame.tick - self.last.tick - 1
            self.first = self.first or frame
            self.last = frame
            self.latency.append(frame.received - frame.t)  # same clock on one machine
            del self.latency[:-10_000]
            ok = self._columns >= 0
            self.pose.q[self._columns[ok]] = frame.q[ok]
            self.fk.compute(self.pose)
            empty = np.zeros(0)
            tick = Tick(frame.tick, frame.t, self.pose.q, self.pose.world, frame.targets,
                        empty, np.zeros(0, dtype=bool))  # fmt: skip
            self.mailbox.put(tick)

    def context(self, config: Any) -> SinkContext:
        return SinkContext(
            skeleton=self.skeleton,
            channel_names=lambda: (),
            target_names=self.target_names,
            config=config,
            raw_tap=lambda callback: None,
        )

    def summary(self, received: int, errors: int) -> dict[str, Any]:
        with self._lock:
            lat = np.array(self.latency) * 1e6
            span = (self.last.t - self.first.t) if self.last and self.first else 0.0
            return {
                "stage": self.description.get("stage"),
                "poses": received,
                "bad": errors,
                "missed": self.gaps,
                "rate_hz": (received - 1) / span if span > 0 else 0.0,
                "last_tick": None if self.last is None else self.last.tick,
                "latency_us_p50": float(np.percentile(lat, 50)) if len(lat) else None,
                "latency_us_p99": float(np.percentile(lat, 99)) if len(lat) else None,
            }


def cmd_view(args: argparse.Namespace) -> int:
    from puppet.cli import display_available

    section = _section(args, f"viewer-{id(args) % 10000}")
    session = open_session(section)
    feed = PoseFeed(session, args.stage, args.station)
    try:
        description = feed.description(args.wait)
        view = RemoteView(description)
        config = _config_of(description)
        feed.subscribe(view.on_pose)
        windowed = display_available() and not args.headless and args.out is None
        stop = _stop_event(args.duration)
        if windowed:
            from puppet.view.app import run_window

            run_window(view.mailbox, view.context(config), stop)
        else:
            if args.duration is None and args.out is not None:
                stop.wait(2.0)  # a picture: a moment of poses is enough
            else:
                stop.wait()
    finally:
        feed.close()
        close_session(session)
    summary = view.summary(feed.received, feed.errors)
    if args.out is not None:
        _render_last(view, config, args.out, args.size)
        summary["out"] = str(args.out)
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"stage {args.stage}: {summary['poses']} poses at {summary['rate_hz']:.1f} Hz, "
            f"{summary['missed']} missed" + (f", wrote {args.out}" if args.out is not None else "")
        )
    return 0 if feed.received else 1


def _render_last(view: RemoteView, config: Any, out: Path, size_text: str) -> None:
    from puppet.view.cli import Source, _deform_of, _load_view, _render, _size

    tick = view.mailbox.get()
    if tick is None:
        raise PuppetError("no pose arrived from the stage: nothing to render")
    section = _load_view(config)
    character = (getattr(config, "sections", None) or {}).get("character")
    source = Source(
        view.skeleton, section, "remote", [(0.0, tick.world.copy())], view.target_names,
        [tick.targets.copy()], _deform_of(config) if config is not None else None, character,
    )  # fmt: skip
    options = argparse.Namespace(bones=False, frames=None, out=out, camera="auto")
    _render(source, options, _size(size_text, section))


# -- record -------------------------------------------------------------------


class RemoteRecorder:
    """Takes on this machine from a stage's streams (see the module doc).

    Zenoh calls back on its own threads; everything goes through one queue to
    the writer thread, which owns the take file.
    """

    def __init__(self, session: Any, stage: str, description: dict[str, Any], folder: Path) -> None:
        self.session = session
        self.stage = stage
        self.description = description
        self.folder = folder
        self.clock = MONOTONIC
        self.finished: list[Path] = []
        self.failed: list[str] = []
        self.drops = 0
        self.decode_errors = 0
        self._q: queue.Queue[tuple[Any, ...] | None] = queue.Queue(200_000)
        self._thread = threading.Thread(target=self._run, name="remote-recorder", daemon=True)
        self._entities: list[Any] = []
        self._stage_lag = math.inf  # min over poses of (our clock − stage clock)
        self._decoder: Any = None
        self._codec: Any = None
        self.raw_samples = 0
        self._writer: TakeWriter | None = None
        self._take = ""
        self._following: str | None = None  # the stage's take being recorded (zenoh thread)

    def start(self, take: str | None = None) -> None:
        self._thread.start()
        station = str(self.description.get("station", "stage"))
        feed = PoseFeed(self.session, self.stage, station)
        feed.subscribe(self._on_pose)
        self._feed = feed
        control = keys.every_station(self.stage, "control")
        self._entities.append(self.session.declare_subscriber(control, self._on_control))
        try:
            import importlib

            # net-core's wire codec (puppet.network.codec), where this tree has it
            self._codec = importlib.import_module("puppet.network.codec")
            self._decoder = self._codec.Decoder()
            channels = keys.channels(self.stage, station)  # the stage's own station output
            self._entities.append(self.session.declare_subscriber(channels, self._on_channels))
        except ImportError:  # a tree without the station wire: poses and markers only
            self._codec = None
        if take is not None:
            self._put(("open", take, None), force=True)

    # -- zenoh threads ------------------------------------------------------------

    def _put(self, item: tuple[Any, ...], force: bool = False) -> None:
        try:
            self._q.put(item, block=force, timeout=1.0 if force else None)
        except queue.Full:
            self.drops += 1

    def _on_pose(self, frame: PoseFrame) -> None:
        self._stage_lag = min(self._stage_lag, frame.received - frame.t)
        self._put(("pose", frame))

    def _on_control(self, sample: Any) -> None:
        from puppet.network.control import MARK, START, STOP, parse_command

        data = parse_command(sample.payload.to_bytes())
        if data is None:
            return
        if data["cmd"] == START and data["take"] != self._following:
            self._following = data["take"]  # here, not in the writer: repeats come quickly
            self._put(("open", data["take"], float(data["t"])), force=True)
        elif data["cmd"] == STOP and self._following is not None:
            self._following = None
            self._put(("close", float(data["t"])), force=True)
        elif data["cmd"] == MARK:
            self._put(("event", float(data["t"]), MARK, data.get("data") or {}))

    def _on_channels(self, sample: Any) -> None:
        try:
            batch = self._decoder.decode(sample.payload.to_bytes())
        except self._codec.CodecError:
            self.decode_errors += 1
            return
        self._put(("raw", batch))

    # -- writer thread ------------------------------------------------------------

    def _run(self) -> None:
        while (item := self._q.get()) is not None:
            try:
                self._handle(item)
            except Exception as exc:  # a full disk: this take ends, the next may work
                self.failed.append(f"{self._take}: {exc}")
                if self._writer is not None:
                    self._writer.abort()
                self._writer = None
        if self._writer is not None:
            self._finish()

    def _handle(self, item: tuple[Any, ...]) -> None:
        kind = item[0]
        w = self._writer
        if kind == "open":
            if w is not None:
                self._finish()
            self._open(item[1], item[2])
        elif kind == "close" and w is not None:
            w.event(item[1], "record.stop", {"take": self._take})
            self._finish()
        elif kind == "pose" and w is not None:
            frame: PoseFrame = item[1]
            w.solved(frame.t, frame.q, frame.tick)
            w.targets(frame.t, frame.targets, frame.tick)
        elif kind == "event" and w is not None:
            w.event(item[1], item[2], item[3])
        elif kind == "raw" and w is not None:
            samples = item[1].to_samples()  # named and timed as the stage's pipeline has them
            by_device: dict[str, list[Any]] = {}
            for s in samples:
                by_device.setdefault(s.channel.split("/", 1)[0], []).append(s)
            for device, group in by_device.items():
                w.raw(device, group)
                self.raw_samples += len(group)

    def _open(self, name: str, t: float | None) -> None:
        path = take_path(self.folder, name)
        n = 1
        while path.exists() or path.with_name(path.name + ".partial").exists():
            n += 1
            path = take_path(self.folder, f"{name}-{n}")
        d = self.description
        start = t if t is not None else (self.clock.now() - (self._stage_lag or 0.0))
        header = {
            "software": fmt.software_version(),
            "name": path.stem,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "start_time": start,
            "config": d.get("config"),
            "config_path": d.get("config_path"),
            "rig": d["rig"],
            "dofs": d["dofs"],
            "targets": d["targets"],
            "channels": [],
            "devices": _devices(d.get("config")),
            "extra": {"remote": {"stage": self.stage, "recorded_on": "puppet record --stage"}},
        }
        if isinstance(d.get("log_time_offset_ns"), int):
            header[fmt.LOG_TIME_OFFSET] = d["log_time_offset_ns"]
        self._writer = TakeWriter(path, header, skeleton=skeleton_from_dict(d["rig"]))
        self._writer.event(start, "record.start", {"take": path.stem, "name": path.stem})
        self._take = name

    def _finish(self) -> None:
        assert self._writer is not None
        self.finished.append(self._writer.finish())
        self._writer = None
        self._take = ""

    def close(self) -> None:
        self._feed.close()
        for entity in self._entities:
            with contextlib.suppress(Exception):
                entity.undeclare()
        self._q.put(None)
        self._thread.join(timeout=30)


def _devices(text: Any) -> list[dict[str, Any]]:
    """The stage's devices (name, driver) from its config text, for ``take info``."""
    import tomllib

    try:
        table = tomllib.loads(text) if isinstance(text, str) else {}
    except tomllib.TOMLDecodeError:
        return []
    devices = table.get("devices", [])
    return [
        {"name": str(d.get("name", "")), "driver": str(d.get("driver", "")), "options": {}}
        for d in (devices if isinstance(devices, list) else [])
        if isinstance(d, dict)
    ]


def cmd_record(args: argparse.Namespace) -> int:
    if args.take is not None:
        take_path(args.out, args.take)  # a bad name fails before anything opens
    section = _section(args, f"recorder-{id(args) % 10000}")
    session = open_session(section)
    recorder = None
    try:
        description = PoseFeed(session, args.stage, args.station).description(args.wait)
        recorder = RemoteRecorder(session, args.stage, description, args.out)
        stop = _stop_event(args.duration)
        recorder.start(args.take)
        if args.take is None:
            print(f"following stage {args.stage}: recording whenever it records", file=sys.stderr)
        stop.wait()
    finally:
        if recorder is not None:
            recorder.close()
        close_session(session)
    assert recorder is not None
    if args.json:
        print(json.dumps({"takes": [str(p) for p in recorder.finished],
                          "failed": recorder.failed, "drops": recorder.drops}))  # fmt: skip
    else:
        for p in recorder.finished:
            print(f"wrote {p}")
    for line in recorder.failed:
        print(f"puppet record: take {line}", file=sys.stderr)
    if recorder.failed:
        raise TakeError(f"{len(recorder.failed)} take(s) failed")
    return 0
