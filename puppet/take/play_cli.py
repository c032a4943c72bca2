"""``puppet play TAKE``: a take to the viewer and outputs; with ``--arm``, a layered pass.

Plain playback drops the config's devices and bindings and lets the take
drive every dof; outputs and the viewer follow. ``--arm`` keeps the devices:
the armed joints/dofs/channels are performed live between ``--punch-in`` and
``--punch-out`` (with pre-roll and crossfades) over the take, and
``--record DIR`` records the composite as a new take.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from puppet.errors import ConfigError, PuppetError, TakeError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "play", help="play a take to the viewer and outputs (or layer a pass)"
    )
    p.add_argument("take", type=Path)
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
    p.add_argument("--punch-in", type=float, default=0.0, metavar="S")
    p.add_argument("--punch-out", type=float, default=None, metavar="S")
    p.add_argument("--pre-roll", type=float, default=2.0, metavar="S")
    p.add_argument("--crossfade", type=float, default=0.25, metavar="S")
    p.add_argument("--record", type=Path, default=None, metavar="DIR", help="record the composite")
    p.set_defaults(func=cmd_play)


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


def cmd_play(args: argparse.Namespace) -> int:
    try:
        return _play(args)
    except ConfigError as exc:
        print(f"puppet play: {exc}", file=sys.stderr)
        return 2
    except (PuppetError, OSError) as exc:
        print(f"puppet play: {exc}", file=sys.stderr)
        return 1


def _play(args: argparse.Namespace) -> int:
    from puppet.daemon import Daemon
    from puppet.take.layers import PassLayer, PlaybackLayer
    from puppet.take.reader import read_take
    from puppet.take.recorder import RecorderSink

    take = read_take(args.take)
    config = load_play_config(take.header, args.config)
    layer: PlaybackLayer | PassLayer
    if args.arm:
        daemon = Daemon(config)
        layer = PassLayer(
            take,
            daemon.pipeline.skeleton,
            args.arm,
            punch_in=args.punch_in,
            punch_out=args.punch_out,
            pre_roll=args.pre_roll,
            crossfade=args.crossfade,
            config=config,
        )
    else:
        config = dataclasses.replace(config, devices=(), mocks=(), bindings=())
        daemon = Daemon(config)
        layer = PlaybackLayer(
            take, daemon.pipeline.skeleton, speed=args.speed, start=args.start, loop=args.loop
        )
    daemon.pipeline.add_layer(layer)
    if args.record is not None:
        daemon.add_sink(RecorderSink.for_directory(args.record, config, daemon.clock))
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
    daemon.start()
    try:
        if args.view and not args.headless:
            from puppet.view.app import run_window

            if duration is not None and math.isfinite(duration):
                threading.Timer(duration, stop.set).start()
            run_window(daemon.mailbox, daemon.sink_context(), stop)
        daemon.wait(duration, stop)
    finally:
        daemon.stop()
    s = daemon.summary()["loop"]
    print(
        f"played {args.take} ({take.duration:.2f} s take): {s['ticks']} ticks at {s['achieved_hz']} Hz"
    )
    if daemon.loop.error is not None:
        raise TakeError(f"loop failed: {daemon.loop.error!r}")
    return 0
