"""``puppet play TAKE``: a take to the viewer and outputs; with ``--arm``, a layered pass.

Plain playback drops the config's devices and bindings and lets the take
drive every dof; outputs and the viewer follow. ``--arm`` keeps the devices:
the armed joints/dofs/channels are performed live between ``--punch-in`` and
``--punch-out`` (with pre-roll and crossfades) over the take, and
``--record DIR`` records the composite as a new take.

A pass can also live in the config, ``[record.pass]`` (take, arm, punch_in,
punch_out, pre_roll, crossfade, record): ``puppet play --config CONFIG``
runs it, recording into ``[record] dir``; command-line flags override it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, TextIO

from puppet.errors import BvhError, ConfigError, DamagedTake, PuppetError, TakeError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "play", help="play a take to the viewer and outputs (or layer a pass)"
    )
    p.add_argument(
        "take", type=Path, nargs="?", default=None, help="default: [record.pass] take of --config"
    )
    p.add_argument("--config", type=Path, default=None, help="default: the take's own config")
    p.add_argument("--loop", action="store_true")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--start", type=float, default=0.0, metavar="S", help="start time in the take")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--headless", action="store_true", help="never open the viewer")
    p.add_argument("--view", action="store_true", help="open the viewer (needs a display)")
    p.add_argument(
        "--arm",
        nargs="+",
        default=None,
        metavar="NAME",
        help="layered pass: live joints/dofs/channels",
    )
    # Defaults come from [record.pass], else PASS_DEFAULTS.
    p.add_argument("--punch-in", type=float, default=None, metavar="S", help="default 0")
    p.add_argument("--punch-out", type=float, default=None, metavar="S", help="default: the end")
    p.add_argument("--pre-roll", type=float, default=None, metavar="S", help="default 2")
    p.add_argument("--crossfade", type=float, default=None, metavar="S", help="default 0.25")
    p.add_argument("--record", type=Path, default=None, metavar="DIR", help="record the composite")
    p.add_argument(
        "--retarget",
        type=Path,
        default=None,
        metavar="RIG",
        help="play a take or BVH clip of another skeleton on RIG (a config or character file)",
    )
    from puppet.take.cli import positive
    from puppet.take.retarget_cli import add_options

    add_options(p, positive)
    p.set_defaults(func=cmd_play)


PASS_DEFAULTS = {"punch_in": 0.0, "punch_out": None, "pre_roll": 2.0, "crossfade": 0.25}


def pass_settings(args: argparse.Namespace, section: Any) -> dict[str, Any]:
    """Punch times, pre-roll and crossfade: the flags, else ``[record.pass]``, else defaults."""
    out = {}
    for key, default in PASS_DEFAULTS.items():
        flag = getattr(args, key)
        out[key] = flag if flag is not None else getattr(section, key, default)
    return out


def config_pass(config: Any) -> Any:
    record = getattr(config, "sections", {}).get("record")
    return getattr(record, "pass_", None)


def rig_only_config(take_header: dict[str, Any]) -> Any:
    """A config holding just the take's rig (for takes without one, e.g. BVH imports)."""
    from puppet.config.loader import from_dict

    joints = []
    for j in take_header["rig"]["joints"]:
        entry: dict[str, Any] = {
            "name": j["name"],
            "kind": j["kind"],
            "offset": j["offset"],
            "axis": j["axis"],
            "order": j["order"] if sorted(j["order"]) == ["x", "y", "z"] else "zxy",
        }
        if j.get("parent"):
            entry["parent"] = j["parent"]
        joints.append(entry)
    return from_dict(
        {"rig": {"name": take_header.get("name", "take"), "joints": joints}}, Path("take.toml")
    )


def load_play_config(take_header: dict[str, Any], config_path: Path | None) -> Any:
    from puppet.take.resolve import load_config

    if config_path is None and not take_header.get("config"):
        return rig_only_config(take_header)
    return load_config(take_header, config_path)


class PlayLine:
    """A live status line on a terminal (stderr): take time / take length; quiet when piped."""

    def __init__(self, layer: Any, name: str, stream: TextIO | None = None) -> None:
        self.layer = layer
        self.name = name
        self.out = stream if stream is not None else sys.stderr
        self.enabled = self.out.isatty()

    def text(self) -> str:
        layer = self.layer
        t, length = layer.take_time, layer.sampler.duration
        text = f"{self.name}  {t:7.2f} / {length:.2f} s"
        if hasattr(layer, "punch_in"):  # a layered pass: where the live part is
            if t < layer.punch_in:
                text += f"  pre-roll, punch-in at {layer.punch_in:.2f} s"
            elif t <= layer.punch_out:
                text += f"  LIVE until {layer.punch_out:.2f} s"
        return text

    def run(self, daemon: Any, duration: float | None, stop: threading.Event) -> None:
        """``daemon.wait`` with the line redrawn every 0.1 s."""
        if not self.enabled:
            daemon.wait(duration, stop)
            return
        end = None if duration is None else time.monotonic() + duration
        while daemon.loop.running and not stop.is_set():
            left = 0.1 if end is None else min(0.1, end - time.monotonic())
            if left <= 0:
                break
            daemon.wait(left, stop)
            self.out.write(f"\r{self.text()}\x1b[K")
            self.out.flush()

    def close(self) -> None:
        if self.enabled:
            self.out.write("\r\x1b[K")
            self.out.flush()


def cmd_play(args: argparse.Namespace) -> int:
    try:
        return _play(args)
    except (ConfigError, DamagedTake, BvhError) as exc:  # bad input: exit 2
        print(f"puppet play: {exc}", file=sys.stderr)
        return 2
    except (PuppetError, OSError) as exc:
        print(f"puppet play: {exc}", file=sys.stderr)
        return 1


def _play(args: argparse.Namespace) -> int:
    from puppet.cli import NO_DISPLAY, display_available
    from puppet.daemon import Daemon
    from puppet.take.layers import PassLayer, PlaybackLayer
    from puppet.take.reader import read_take
    from puppet.take.recorder import RecorderSink

    section = None
    if args.take is None:
        if args.config is None:
            print("puppet play: give a TAKE, or a --config with [record.pass]", file=sys.stderr)
            return 2
        from puppet.config import load

        config = load(args.config)
        section = config_pass(config)
        if section is None:
            raise ConfigError(
                str(args.config), "record.pass", "a [record.pass] section, or a TAKE", "none"
            )
        take = read_take(section.take)
    elif args.retarget is not None:
        from puppet.take.retarget_cli import retargeted_take

        take, config = retargeted_take(args.take, args.retarget, args)
        if args.config is not None:
            from puppet.config import load

            config = load(args.config)
            section = config_pass(config)
    else:
        take = read_take(args.take)
        config = load_play_config(take.header, args.config)
        if args.config is not None:
            section = config_pass(config)
    skeleton = config.skeleton()
    if not any(d in skeleton.dof_index for d in take.dofs):
        raise TakeError(
            f"{take.path}: no dof of the take is in the live rig {config.rig.name!r} "
            f"(another skeleton: play it with --retarget {args.config or 'CONFIG'})"
        )
    arm = args.arm or (section.arm if section is not None else None)
    record_dir = args.record
    if record_dir is None and section is not None and section.record and not args.arm:
        record_dir = config.sections["record"].dir
    layer: PlaybackLayer | PassLayer
    if arm:
        daemon = Daemon(config)
        layer = PassLayer(
            take,
            daemon.pipeline.skeleton,
            arm,
            config=config,
            **pass_settings(args, section),
        )
    else:
        # the take's joints already hold its secondary motion: no second simulation on top
        sections = {k: v for k, v in config.sections.items() if k != "dynamics"}
        config = dataclasses.replace(config, devices=(), mocks=(), bindings=(), sections=sections)
        daemon = Daemon(config)
        layer = PlaybackLayer(
            take, daemon.pipeline.skeleton, speed=args.speed, start=args.start, loop=args.loop
        )
    daemon.pipeline.add_layer(layer)
    recorder = None
    if record_dir is not None:
        recorder = RecorderSink.for_directory(record_dir, config, daemon.clock)
        daemon.add_sink(recorder)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if args.duration is None and not args.loop:
        # Until the take (or the pass) is over.
        if isinstance(layer, PassLayer):
            length = max(layer.sampler.duration, layer.punch_out + layer.crossfade) - (
                layer.punch_in - layer.pre_roll
            )
        else:
            length = (layer.sampler.duration - args.start) / args.speed
        duration: float | None = max(length, 0.0) + 0.05
    else:
        duration = args.duration
    view = args.view and not args.headless
    if view and not display_available():
        print(NO_DISPLAY, file=sys.stderr)
        view = False
    line = PlayLine(layer, take.path.name)
    daemon.start()
    try:
        if view:
            from puppet.view.app import run_window

            if duration is not None and math.isfinite(duration):
                threading.Timer(duration, stop.set).start()
            run_window(daemon.mailbox, daemon.sink_context(), stop)
        line.run(daemon, duration, stop)
    finally:
        line.close()
        daemon.stop()
    s = daemon.summary()["loop"]
    print(
        f"played {take.path} ({take.duration:.2f} s take): {s['ticks']} ticks at {s['achieved_hz']} Hz"
    )
    if recorder is not None and recorder.finished:
        print(f"recorded {', '.join(str(p) for p in recorder.finished)}")
    if daemon.loop.error is not None:
        raise TakeError(f"loop failed: {daemon.loop.error!r}")
    return 0
