"""``puppet take …``: info, import, export, reduce, recover, plot, resolve, retarget,
merge, fill, smooth."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import BvhError, ConfigError, DamagedTake, TakeError


def positive(text: str) -> float:
    """An argparse type: a finite number > 0 (NaN and inf fail the comparison or the check)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, found {text}")
    return value


SALVAGE_HELP = "read what is intact of a damaged take (says how much was dropped)"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("take", help="inspect, convert, reduce and recover takes")
    sub = p.add_subparsers(dest="take_command", required=True)

    info = sub.add_parser("info", help="summary of a take; verifies it (complete: true/false)")
    info.add_argument("take", type=Path)
    info.add_argument("--json", action="store_true")
    info.set_defaults(func=_guard(cmd_info))

    imp = sub.add_parser("import", help="BVH clip → rig + take")
    imp.add_argument("clip", type=Path)
    imp.add_argument("out", type=Path)
    imp.add_argument("--scale", type=positive, default=0.01, help="metres per BVH unit (0.01: cm)")
    imp.set_defaults(func=_guard(cmd_import))

    exp = sub.add_parser("export", help="take → .bvh, .gltf, .glb or .csv")
    exp.add_argument("take", type=Path)
    exp.add_argument("out", type=Path)
    exp.add_argument("--scale", type=positive, default=None, help="BVH: metres per BVH unit")
    exp.add_argument(
        "--what",
        choices=("joints", "raw"),
        default=None,
        help="CSV: solved joints or raw device channels "
        "(default: joints for a take without raw samples, e.g. an imported one; else raw)",
    )
    exp.add_argument("--salvage", action="store_true", help=SALVAGE_HELP)
    exp.set_defaults(func=_guard(cmd_export))

    red = sub.add_parser("reduce", help="bake into keys under an error bound")
    red.add_argument("take", type=Path)
    red.add_argument("--tolerance-deg", type=positive, required=True)
    red.add_argument("--tolerance-m", type=positive, default=0.001, help="for translations")
    red.add_argument(
        "--error",
        choices=("angle", "dof"),
        default="angle",
        help="bound each joint's rotation angle (default) or each Euler dof",
    )
    red.add_argument("--out", type=Path, help=".json keys or .mcap take resampled from the keys")
    red.add_argument("--json", action="store_true", help="print the summary as JSON")
    red.add_argument("--salvage", action="store_true", help=SALVAGE_HELP)
    red.set_defaults(func=_guard(cmd_reduce))

    add_clean_parsers(sub)

    rec = sub.add_parser(
        "recover",
        help="rewrite the intact part of a .partial (crash) or damaged take as a finished take",
    )
    rec.add_argument("path", type=Path, help="a take file, or a folder: its .partial takes")
    rec.add_argument(
        "--out", type=Path, default=None, metavar="DIR", help="write there (e.g. another disk)"
    )
    rec.set_defaults(func=_guard(cmd_recover))

    plot = sub.add_parser("plot", help="plot channels (and their keyframes) to a PNG")
    plot.add_argument("take", type=Path)
    plot.add_argument("channels", nargs="+")
    plot.add_argument("--out", type=Path, required=True)
    plot.add_argument("--tolerance-deg", type=positive, default=0.1)
    plot.set_defaults(func=_guard(cmd_plot))

    res = sub.add_parser("resolve", help="run the raw samples through a (changed) config")
    res.add_argument("take", type=Path)
    res.add_argument("--config", type=Path, default=None, help="default: the config in the take")
    res.add_argument("--out", type=Path, default=None, help="default: TAKE-resolved.mcap")
    res.add_argument("--rate", type=positive, default=None, help="tick rate (default: the take's)")
    res.add_argument("--salvage", action="store_true", help=SALVAGE_HELP)
    res.set_defaults(func=_guard(cmd_resolve))

    from puppet.take.retarget_cli import add_parser as add_retarget

    add_retarget(sub, _guard, positive)

    mrg = sub.add_parser(
        "merge",
        help="combine station takes (and the stage's) into one take the stage config re-solves",
        epilog="example:\n  puppet take merge takes/stage/t1.mcap takes/face/t1.mcap "
        "takes/arms/t1.mcap --out t1-merged.mcap",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    mrg.add_argument(
        "takes", nargs="+", metavar="TAKE", help="a take file, or STATION=PATH to name its station"
    )
    mrg.add_argument("--out", type=Path, required=True, help="the merged take (.mcap)")
    mrg.add_argument(
        "--config", type=Path, default=None, help="the stage config (default: the stage take's)"
    )
    mrg.add_argument(
        "--resolve",
        action="store_true",
        help="re-solve the merged raw samples through the config "
        "(always done when no stage take gives solved poses)",
    )
    mrg.add_argument("--salvage", action="store_true", help=SALVAGE_HELP)
    mrg.set_defaults(func=_guard(cmd_merge))


def _guard(fn: Any) -> Any:
    def run(args: argparse.Namespace) -> int:
        try:
            return int(fn(args))
        except (ConfigError, DamagedTake, BvhError) as exc:  # bad input: exit 2
            print(f"puppet take: {exc}", file=sys.stderr)
            return 2
        except (TakeError, OSError) as exc:
            print(f"puppet take: {exc}", file=sys.stderr)
            return 1

    return run


def add_clean_parsers(sub: Any) -> None:
    """``take fill`` and ``take smooth`` (motion clean-up: puppet/take/fill.py, smooth.py)."""
    raw = argparse.RawDescriptionHelpFormatter
    fill = sub.add_parser(
        "fill",
        help="fill gaps (stale devices, NaN) with splines; refuses gaps over --max-gap",
        epilog="example:\n  puppet take fill takes/take-1.mcap --max-gap 0.5 --out filled.mcap",
        formatter_class=raw,
    )
    fill.add_argument("take", type=Path)
    fill.add_argument("--max-gap", type=positive, required=True, metavar="S")
    fill.add_argument("--out", type=Path, default=None, help="default: TAKE-filled.mcap")
    fill.add_argument("--nan-only", action="store_true", help="ignore stale input, fill NaN only")
    fill.add_argument("--json", action="store_true", help="print the gaps filled as JSON")
    fill.set_defaults(func=_guard(cmd_fill))

    smooth = sub.add_parser(
        "smooth",
        help="zero-phase low-pass of joints (Butterworth or One Euro), rotations as rotations",
        epilog="example:\n  puppet take smooth takes/take-1.mcap --cutoff 6 --channels head neck",
        formatter_class=raw,
    )
    smooth.add_argument("take", type=Path)
    smooth.add_argument("--cutoff", type=positive, required=True, metavar="HZ")
    smooth.add_argument("--method", choices=("butterworth", "one-euro"), default="butterworth")
    smooth.add_argument("--beta", type=float, default=0.0, help="One Euro speed coefficient")
    smooth.add_argument(
        "--channels", nargs="+", default=None, metavar="NAME", help="joints or dofs (default: all)"
    )
    smooth.add_argument("--out", type=Path, default=None, help="default: TAKE-smoothed.mcap")
    smooth.set_defaults(func=_guard(cmd_smooth))


def cmd_fill(args: argparse.Namespace) -> int:
    from puppet.take.fill import GapTooLong, fill_file

    out = args.out or args.take.with_name(args.take.stem + "-filled.mcap")
    try:
        report = fill_file(args.take, out, args.max_gap, stale=not args.nan_only)
    except GapTooLong as exc:
        print(f"puppet take: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report, indent=1) if args.json else report["text"])
    return 0


def cmd_smooth(args: argparse.Namespace) -> int:
    from puppet.take.smooth import smooth_file

    out = args.out or args.take.with_name(args.take.stem + "-smoothed.mcap")
    print(smooth_file(args.take, out, args.cutoff, args.method, args.channels, args.beta))
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from puppet.take.reader import take_from_scan
    from puppet.take.verify import scan_take

    scan = scan_take(args.take)
    verdict: dict[str, Any] = {
        "path": str(scan.path),
        "complete": scan.complete,
        "damage": [d.as_dict() for d in scan.damage],
        "messages": len(scan.messages),
        "messages_expected": scan.expected,
        "messages_lost": scan.dropped,
    }
    try:
        take = take_from_scan(scan)
    except TakeError as exc:
        if scan.complete:
            raise
        # Too damaged to read (no header): the verdict is all there is.
        verdict["error"] = str(exc)
        if args.json:
            print(json.dumps(verdict, indent=1))
        else:
            _print_verdict(verdict)
        return 0
    h = take.header
    counts = {n: int(np.sum(take.raw.channel == i)) for i, n in enumerate(take.raw.names)}
    markers = [e for e in take.events if e.get("kind") == "marker"]
    info = {
        "name": h.get("name"),
        **verdict,
        "recovered": bool(h.get("recovered", False)),
        "software": h.get("software"),
        "created": h.get("created"),
        "duration_s": take.duration,
        "frames": len(take.times),
        "rate_hz": take.rate_hz(),
        "joints": len(h.get("rig", {}).get("joints", [])),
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
    print(f"take {info['name']}  ({info['path']})")
    _print_verdict({**info, "start_time": h.get("start_time")})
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


def _print_verdict(v: dict[str, Any]) -> None:
    if "name" not in v:
        print(f"take {v['path']}")
    print(f"  complete: {'true' if v['complete'] else 'false'}")
    if v["complete"]:
        return
    expected = v["messages_expected"]
    if expected is None:
        print(f"  messages: {v['messages']} intact (no summary: how many were lost is unknown)")
    else:
        print(f"  messages: {v['messages']} intact of {expected} ({v['messages_lost']} lost)")
    start = v.get("start_time")
    for d in v["damage"]:
        lost = [f"{d['messages']} messages lost"] if d["messages"] else []
        if d["log_times_ns"] and start is not None:
            a, b = (t / 1e9 - start for t in d["log_times_ns"])
            if 0 <= a <= b:  # the chunk's own times may be damaged too
                lost.append(f"t {a:.3f}–{b:.3f} s")
        detail = f" ({', '.join(lost)})" if lost else ""
        where = f"bytes {d['start']}–{d['end']}" if d["end"] > d["start"] else f"byte {d['end']}"
        print(f"  damaged: {where}: {d['what']}{detail}")
    if "error" in v:
        print(f"  unreadable: {v['error']}")


def cmd_import(args: argparse.Namespace) -> int:
    from puppet.take.convert import import_bvh

    path = import_bvh(args.clip, args.out, args.scale)
    print(f"imported {args.clip} → {path}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from puppet.take.convert import export_take

    print(export_take(args.take, args.out, args.scale, what=args.what, salvage=args.salvage))
    return 0


def cmd_reduce(args: argparse.Namespace) -> int:
    from puppet.take.keys import reduce_take, write_keys
    from puppet.take.reader import read_take_salvaging

    take = read_take_salvaging(args.take, args.salvage)
    red = reduce_take(take, args.tolerance_deg, args.tolerance_m, args.error)
    if args.out is not None:
        if args.out.suffix == ".json":
            write_keys(red, args.out, take.start)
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
            f"RMS {summary['rms_err_deg']:.4f}°, max position error {summary['max_err_mm']:.2f} mm"
        )
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    from puppet.take.recovery import recover_dir, recover_file

    target: Path = args.path
    if not target.exists():
        raise TakeError(f"no such take or folder {target}")
    if target.is_dir():
        results = recover_dir(target, args.out)
        if not results:
            print(f"nothing to recover in {target} (no .partial takes)")
    else:
        results = [recover_file(target, args.out)]
    for r in results:
        print(r.describe())
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from puppet.take.plot import plot_channels

    plot_channels(args.take, args.channels, args.out, args.tolerance_deg)
    print(f"wrote {args.out}")
    return 0


def cmd_resolve(args: argparse.Namespace) -> int:
    from puppet.take.resolve import resolve_take

    out = args.out or args.take.with_name(args.take.stem + "-resolved.mcap")
    report = resolve_take(
        args.take, out, config_path=args.config, rate_hz=args.rate, salvage=args.salvage
    )
    print(report)
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    from puppet.take.merge import merge_and_resolve

    print(merge_and_resolve(args.takes, args.out, args.config, args.resolve, args.salvage))
    return 0
