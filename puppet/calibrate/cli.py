"""``puppet calibrate CONFIG [--device NAME] [--zero]``: the guided calibration, then write-back."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from puppet.errors import ConfigError

EPILOG = """example:
  puppet calibrate configs/gamepad.toml --device pad0
  puppet calibrate configs/waldo-arm.toml --device waldo --zero"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="capture each bound channel's range (or zero a waldo) and write it into the config",
        description="Guided calibration: move each control through its range (or pose the "
        "waldo); the measured calibrate/deadband/smoothing (or joint zero/direction) are "
        "written back into CONFIG, keeping its comments, after you confirm. A backup goes "
        "beside it (CONFIG.bak). q at any prompt, or Ctrl-C, leaves the file untouched.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("config", type=Path, help="the config file to calibrate")
    p.add_argument("--device", metavar="NAME", help="only the bindings of this device")
    p.add_argument(
        "--target",
        metavar="NAME",
        action="append",
        help="only the bindings of this target (head.y); may be given more than once",
    )
    p.add_argument("--zero", action="store_true", help="zero a Dynamixel waldo (needs --device)")
    p.add_argument("--yes", action="store_true", help="write without asking at the end")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args: argparse.Namespace) -> int:
    from puppet.calibrate.capture import CaptureError
    from puppet.calibrate.session import DeviceLost
    from puppet.calibrate.terminal import Aborted, Terminal
    from puppet.calibrate.writeback import Original
    from puppet.config import load

    term = Terminal()
    path: Path = args.config
    original = Original.read(path)
    config = load(path)
    if args.zero and not args.device:
        print("puppet calibrate: --zero needs --device NAME (the waldo)", file=sys.stderr)
        return 2
    if args.device and args.device not in {d.name for d in config.devices}:
        raise ConfigError(
            str(path), "devices", f"a device named {args.device!r}",
            hint="devices: " + ", ".join(d.name for d in config.devices),
        )  # fmt: skip
    unchanged = f"{path} is unchanged"
    try:
        if args.zero:
            text = _zero(config, args.device, term, original.text, str(path))
        else:
            text = _ranges(config, args.device, args.target, term, original.text, str(path))
        if text is None:
            term.say(f"nothing to write: {unchanged}")
            return 0
        if not args.yes and not term.ask(f"write these into {path}? [y/N] ").startswith("y"):
            term.say(f"not written: {unchanged}")
            return 0
    except KeyboardInterrupt:
        print(f"\ncalibration stopped (Ctrl-C): {unchanged}", file=sys.stderr)
        return 130
    except Aborted:
        print(f"\ncalibration stopped: {unchanged}", file=sys.stderr)
        return 1
    except DeviceLost as exc:
        print(f"\nerror: {exc}: plug it back in and calibrate again; {unchanged}", file=sys.stderr)
        return 1
    except CaptureError as exc:
        print(f"\nerror: {exc}; {unchanged}", file=sys.stderr)
        return 1
    from puppet.calibrate.writeback import write

    backup = write(original, text)
    term.say(f"written {path} (the previous version is in {backup})")
    return 0


def _ranges(
    config: Any, device: str | None, targets: list[str] | None, term: Any, text: str, file: str
) -> str | None:
    from puppet.calibrate.ranges import calibrate_ranges
    from puppet.calibrate.session import Session
    from puppet.calibrate.writeback import apply_binding_edits

    session = Session(config)
    session.start()
    try:
        results = calibrate_ranges(config, session, term, device, targets)
    finally:
        session.stop()
    if not results:
        return None
    term.say("\nto write:")
    for r in results:
        term.say(f"  [[bindings]] {r.binding.target} ({r.binding.channel}): " + ", ".join(r.edits))
    return apply_binding_edits(text, {r.index: r.edits for r in results}, file)


def _zero(config: Any, device: str, term: Any, text: str, file: str) -> str | None:
    from puppet.calibrate.waldo import joint_edits, zero_waldo
    from puppet.calibrate.writeback import apply_joint_edits

    index, results = zero_waldo(config, device, term)
    term.say("\nto write:")
    for r in results:
        sign = "kept" if r.direction is None else f"{r.direction:+d}"
        ratio = "" if r.ratio is None else f", measured gear ratio {r.ratio:g}"
        term.say(f"  [devices.options.joints.{r.dxl_id}] zero = {r.zero}, direction {sign}{ratio}")
        if r.warning:
            term.say(f"  warning: servo {r.dxl_id}: {r.warning}")
    return apply_joint_edits(text, index, joint_edits(results), file)
