"""``puppet take …``: info, import, export, reduce, recover, plot, resolve."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import ConfigError, TakeError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("take", help="inspect, convert, reduce and recover takes")
    sub = p.add_subparsers(dest="take_command", required=True)

    info = sub.add_parser("info", help="summary of a take")
    info.add_argument("take", type=Path)
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=_guard(cmd_info))

    imp = sub.add_parser("import", help="BVH clip → rig + take")
    imp.add_argument("clip", type=Path)
    imp.add_argument("out", type=Path)
    imp.add_argument("--scale", type=float, default=0.01, help="metres per BVH unit (0.01: cm)")
    imp.set_defaults(func=_guard(cmd_import))

    exp = sub.add_parser("export", help="take → .bvh, .gltf, .glb or .csv (raw channels)")
    exp.add_argument("take", type=Path)
    exp.add_argument("out", type=Path)
    exp.add_argument("--scale", type=float, default=None, help="BVH: metres per BVH unit")
    exp.set_defaults(func=_guard(cmd_export))

    red = sub.add_parser("reduce", help="bake into keys under an error bound")
    red.add_argument("take", type=Path)
    red.add_argument("--tolerance-deg", type=float, required=True)
    red.add_argument("--tolerance-m", type=float, default=0.001, help="for translations")
    red.add_argument(
        "--error",
        choices=("angle", "dof"),
        default="angle",
        help="bound each joint's rotation angle (default) or each Euler dof",
    )
    red.add_argument("--out", type=Path, help=".json keys or .mcap take resampled from the keys")
    red.add_argument("--json", action="store_true", help="print the summary as JSON")
    red.set_defaults(func=_guard(cmd_reduce))

    rec = sub.add_parser("recover", help="recover .partial takes left by a crash")
    rec.add_argument("dir", type=Path)
    rec.set_defaults(func=_guard(cmd_recover))

    plot = sub.add_parser("plot", help="plot channels (and their keyframes) to a PNG")
    plot.add_argument("take", type=Path)
    plot.add_argument("channels", nargs="+")
    plot.add_argument("--out", type=Path, required=True)
    plot.add_argument("--tolerance-deg", type=float, default=0.1)
    plot.set_defaults(func=_guard(cmd_plot))

    res = sub.add_parser("resolve", help="run the raw samples through a (changed) config")
    res.add_argument("take", type=Path)
    res.add_argument("--config", type=Path, default=None, help="default: the config in the take")
    res.add_argument("--out", type=Path, default=None, help="default: TAKE-resolved.mcap")
    res.add_argument("--rate", type=float, default=None, help="tick rate (default: the take's)")
    res.set_defaults(func=_guard(cmd_resolve))


def _guard(fn: Any) -> Any:
    def run(args: argparse.Namespace) -> int:
        try:
            return int(fn(args))
        except ConfigError as exc:
            print(f"puppet take: {exc}", file=sys.stderr)
            return 2
        except (TakeError, OSError) as exc:
            print(f"puppet take: {exc}", file=sys.stderr)
            return 1

    return run


def cmd_info(args: argparse.Namespace) -> int:
    from puppet.take.reader import read_take

    take = read_take(args.take)
    h = take.header
    counts = {n: int(np.sum(take.raw.channel == i)) for i, n in enumerate(take.raw.names)}
    markers = [e for e in take.events if e.get("kind") == "marker"]
    info = {
        "name": h.get("name"),
        "path": str(take.path),
        "complete": take.complete,
        "recovered": bool(h.get("recovered", False)),
        "software": h.get("software"),
        "created": h.get("created"),
        "duration_s": take.duration,
        "frames": len(take.times),
        "rate_hz": take.rate_hz(),
        "joints": len(h["rig"]["joints"]),
        "dofs": len(take.dofs),
        "targets": len(take.target_names),
        "raw_channels": counts,
        "raw_samples": len(take.raw.value),
        "devices": [d.get("name") for d in h.get("devices", [])],
        "events": len(take.events),
        "markers": [{"t": m["t"] - take.start, **m.get("data", {})} for m in markers],
        "config": h.get("config_path"),
        "source": h.get("extra", {}).get("bvh", {}).get("source"),
    }
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    print(f"take {info['name']}  ({info['path']}{'' if take.complete else ', PARTIAL'})")
    if info["recovered"]:
        print("  recovered after a crash")
    print(f"  {info['frames']} frames over {info['duration_s']:.3f} s ({info['rate_hz']:.1f} Hz)")
    print(f"  rig: {info['joints']} joints, {info['dofs']} dofs; {info['targets']} targets")
    print(f"  raw: {info['raw_samples']} samples on {len(counts)} channels from {info['devices']}")
    for name, n in counts.items():
        print(f"    {name}: {n}")
    print(f"  events: {info['events']} ({len(markers)} markers)")
    print(f"  software: {info['software']}; created {info['created']}")
    if info["config"]:
        print(f"  config: {info['config']}")
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    from puppet.take.convert import import_bvh

    path = import_bvh(args.clip, args.out, args.scale)
    print(f"imported {args.clip} → {path}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from puppet.take.convert import export_take

    print(export_take(args.take, args.out, args.scale))
    return 0


def cmd_reduce(args: argparse.Namespace) -> int:
    from puppet.take.keys import reduce_take, write_keys
    from puppet.take.reader import read_take

    take = read_take(args.take)
    red = reduce_take(take, args.tolerance_deg, args.tolerance_m, args.error)
    if args.out is not None:
        if args.out.suffix == ".json":
            write_keys(red, args.out)
        elif args.out.suffix == ".mcap":
            from puppet.take.convert import write_solved_take

            q = np.column_stack([red.values_rad(d, take.times) for d in take.dofs])
            extra = {
                "reduced": {
                    **red.summary(),
                    "tolerance_deg": args.tolerance_deg,
                    "error": args.error,
                }
            }
            write_solved_take(
                args.out,
                take.skeleton(),
                take.times,
                q,
                name=args.out.stem,
                extra=extra,
                base_header=take.header,
            )
        else:
            raise TakeError(f"--out {args.out}: use .json (keys) or .mcap (take)")
    summary = red.summary()
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{summary['keys']} keys for {summary['samples']} samples "
            f"(ratio {summary['ratio']:.1f}:1), max error {summary['max_err_deg']:.4f}°, "
            f"RMS {summary['rms_err_deg']:.4f}°"
        )
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    from puppet.take.recovery import recover_dir, recover_file

    target: Path = args.dir
    results = [recover_file(target)] if target.is_file() else recover_dir(target)
    if not target.exists():
        raise TakeError(f"no such folder {target}")
    for r in results:
        if r.path is None:
            print(f"{r.source}: nothing readable (moved aside as .unreadable)")
        else:
            print(f"{r.source} → {r.path} ({r.messages} messages)")
    if not results:
        print(f"nothing to recover in {target}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from puppet.take.plot import plot_channels

    plot_channels(args.take, args.channels, args.out, args.tolerance_deg)
    print(f"wrote {args.out}")
    return 0


def cmd_resolve(args: argparse.Namespace) -> int:
    from puppet.take.resolve import resolve_take

    out = args.out or args.take.with_name(args.take.stem + "-resolved.mcap")
    report = resolve_take(args.take, out, config_path=args.config, rate_hz=args.rate)
    print(report)
    return 0
