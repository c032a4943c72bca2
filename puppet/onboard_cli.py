"""``puppet init`` and ``puppet monitor``: from plugged-in hardware to a moving puppet."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    from puppet.cli import add_detect_arguments

    p = subparsers.add_parser(
        "init",
        help="write a starter config for what is plugged in (or for named mocks)",
        description="Detects devices as `puppet devices` does, listens to them for a moment "
        "and writes DIR/puppet.toml: the devices with their match rules, one binding per "
        "channel onto the demo rig (or --character), smoothing defaults, a takes folder.",
    )
    p.add_argument("dir", nargs="?", default=".", metavar="DIR", help="folder (default: here)")
    p.add_argument("--character", metavar="FILE", help="a character file (.vrm, .glb, .urdf)")
    p.add_argument("--force", action="store_true", help="overwrite an existing puppet.toml")
    add_detect_arguments(p)
    p.set_defaults(func=cmd_init)

    p = subparsers.add_parser(
        "monitor",
        help="every channel of every device live: bar, value, rate, health",
        description="A live view of every channel (like jstest/evtest for all device "
        "families): the channel that moved last is highlighted. Keys: 1-9 or Tab show one "
        "device, 0 all, c copies the highlighted channel's name, q quits. Piped: one snapshot.",
    )
    p.add_argument("config", nargs="?", help="config file (default: the built-in demo)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument(
        "--once", action="store_true", help="print one snapshot after --duration (default 1 s)"
    )
    p.set_defaults(func=cmd_monitor)


def cmd_init(args: argparse.Namespace) -> int:
    from puppet.discover import detect
    from puppet.errors import ConfigError
    from puppet.starter import CONFIG_NAME, write_starter

    directory = Path(args.dir)
    target = directory / CONFIG_NAME
    if target.exists() and not args.force:
        print(f"puppet init: {target} exists; --force overwrites it", file=sys.stderr)
        return 2
    if args.character and not Path(args.character).is_file():
        print(f"puppet init: no character file {args.character}", file=sys.stderr)
        return 2
    if directory.exists() and not directory.is_dir():
        print(f"puppet init: {directory} is not a folder", file=sys.stderr)
        return 2
    found, report, specs = detect(args)
    try:
        path, plan, rig_what = write_starter(directory, found, specs, args.character, args.force)
    except ConfigError as exc:
        print(f"puppet init: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a read-only folder, a full disk: nothing half-written is left
        print(f"puppet init: cannot write {target}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    n_live = sum(1 for chans in plan.channels.values() for c in chans)
    print(f"detected:\n{report}")
    print(f"wrote {path}: {len(plan.devices)} devices, {n_live} channels, rig: {rig_what}")
    for line in plan.skipped:
        print(f"  left out: {line}")
    if not plan.devices:
        print("  no usable device found: the config has none yet (see the hints above)")
    print(f"next: puppet monitor {path}   then   puppet run {path}")
    return 0


def cmd_monitor(args: argparse.Namespace) -> int:
    from puppet.monitor import run_monitor

    return run_monitor(args.config, duration=args.duration, once=args.once)
