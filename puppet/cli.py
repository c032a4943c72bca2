"""The ``puppet`` command line.

Exit codes: 0 done, 2 bad usage or config, 1 runtime failure.
Command groups of other packages (``hid``, ``take``, ``render``, ``play``, ``bench``) are
found through the registry, so each lives beside the code it drives.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

from puppet import __version__, registry
from puppet.errors import ConfigError, PuppetError, RegistryError

log = logging.getLogger("puppet")

NO_DISPLAY = "no display: running headless; use `puppet render` for pictures"

# One example per command, shown at the end of its --help. A command group may
# instead carry its own epilog with an example.
EXAMPLES: dict[str, str] = {
    "run": "puppet run --duration 20\n  puppet run configs/waldo-arm.toml --record takes/ --json",
    "check": "puppet check configs/gamepad.toml",
    "devices": "puppet devices --json\n  puppet devices --mock hid,dynamixel,serial --only-mocks",
    "init": "puppet init my-puppet/\n  puppet init --mock hid,dynamixel --character hero.vrm",
    "monitor": "puppet monitor configs/gamepad.toml",
    "bench": "puppet bench core --quick --json",
    "mock": "puppet mock dynamixel --ids 1-12 --baud 4000000\n  puppet mock can -h",
    "hid": "puppet hid list --all",
    "hid list": "puppet hid list --json",
    "hid describe": "puppet hid describe mocks/hid/recordings/sony-ds4-usb_054c_09cc.rdesc",
    "hid decode": "puppet hid decode mocks/hid/recordings/sony-ps3-controller_054c_0268.hid --json",
    "play": "puppet play takes/take-1.mcap --speed 0.5\n"
    "  puppet play takes/take-1.mcap --arm head --punch-in 2 --record takes/\n"
    "  puppet play blender-walk.bvh --retarget configs/demo.toml --source-up z",
    "render": "puppet render configs/demo.toml --time 2 --out frame.png\n"
    "  puppet render takes/take-1.mcap --frames frames/ --fps 30",
    "rig": "puppet rig show configs/characters/blockman.glb",
    "rig show": "puppet rig show configs/characters/blockman.vrm --json",
    "take": "puppet take info takes/take-1.mcap",
    "take info": "puppet take info takes/take-1.mcap --json",
    "take import": "puppet take import puppet/data/bvh/freebvh-sample.bvh walk.mcap",
    "take export": "puppet take export walk.mcap walk.glb",
    "take reduce": "puppet take reduce walk.mcap --tolerance-deg 0.1 --out walk-keys.json",
    "take recover": "puppet take recover takes/",
    "take plot": "puppet take plot walk.mcap hips.x hips.y --out hips.png",
    "take resolve": "puppet take resolve takes/take-1.mcap --config configs/demo.toml",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="puppet",
        description="Puppetry device bridge daemon: devices in, a moving character, servos and takes out.",
    )
    parser.add_argument("--version", action="version", version=f"puppet {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="run the daemon (the built-in mock demo without CONFIG)")
    p.add_argument("config", nargs="?", help="config file (default: the built-in demo)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--headless", action="store_true", help="never open the viewer")
    p.add_argument("--view", action="store_true", help="open the viewer (needs a display)")
    p.add_argument("--record", metavar="DIR", help="record a take into DIR")
    p.add_argument("--rate", type=float, metavar="HZ", help="override the loop rate")
    p.add_argument("--status", choices=["auto", "tty", "log", "off"], help="status display mode")
    p.add_argument("--json", action="store_true", help="print the final stats as JSON")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("check", help="validate a config without running it (exit 0 / 2)")
    p.add_argument("config", nargs="?")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser(
        "devices",
        help="what is plugged in: HID pads, serial boards, Dynamixel buses, CAN, MIDI, OSC/VMC",
        description="Finds every device family's devices: HID controllers (and the udev rule), "
        "serial ports by id (listened to; silent ones get one harmless Dynamixel PING per "
        "common baud rate), CAN channels, MIDI ports, OSC/VMC senders heard within a second.",
    )
    p.add_argument("config", nargs="?", help="also list the devices this config names")
    add_detect_arguments(p)
    p.add_argument("--json", action="store_true", help="one JSON object: configured and found")
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser(
        "mock",
        help="start a standalone wire-level mock device",
        description="A wire-level mock device on a real OS endpoint; "
        "`puppet mock NAME -h` lists its options.",
    )
    p.add_argument(
        "name", nargs="?", metavar="NAME", help=f"one of {', '.join(registry.names('mock'))}"
    )
    p.add_argument("args", nargs=argparse.REMAINDER, metavar="ARGS", help="the mock's own options")
    p.set_defaults(func=cmd_mock)

    for name in registry.names("command"):
        try:
            module = registry.load("command", name)
        except RegistryError as exc:
            log.debug("command group %s unavailable: %s", name, exc)
            continue
        module.register(sub)
    _add_examples(parser)
    return parser


def subcommands(
    parser: argparse.ArgumentParser, path: str = ""
) -> dict[str, argparse.ArgumentParser]:
    """Every (nested) subcommand parser by its command path, e.g. ``"take info"``."""
    found: dict[str, argparse.ArgumentParser] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                full = f"{path} {name}".strip()
                found[full] = child
                found.update(subcommands(child, full))
    return found


def _add_examples(parser: argparse.ArgumentParser) -> None:
    for path, child in subcommands(parser).items():
        example = EXAMPLES.get(path)
        if example and not child.epilog:
            child.epilog = f"example:\n  {example}"
            if child.formatter_class is argparse.HelpFormatter:
                child.formatter_class = argparse.RawDescriptionHelpFormatter


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        code = int(args.func(args))
        sys.stdout.flush()
        return code
    except BrokenPipeError:  # `| head` left: nothing more to say, and no traceback
        _drop_stdout()
        return 0
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    except (RegistryError, PuppetError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0


def _drop_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


# -- commands -----------------------------------------------------------------


def cmd_check(args: argparse.Namespace) -> int:
    from puppet.config import load

    cfg = load(args.config)
    sk = cfg.skeleton()
    print(
        f"{cfg.source}: ok — rig {cfg.rig.name!r} ({sk.n_joints} joints, {sk.n_dofs} dofs), "
        f"{len(cfg.devices)} devices, {len(cfg.bindings)} bindings, {len(cfg.outputs)} outputs"
        + (f", sections: {', '.join(sorted(cfg.sections))}" if cfg.sections else "")
    )
    return 0


def add_detect_arguments(p: argparse.ArgumentParser) -> None:
    """What ``devices`` and ``init`` share: where detection looks."""
    p.add_argument(
        "--mock",
        metavar="NAMES",
        default="",
        help="start wire-level mocks and detect them too: hid, dynamixel, serial, midi, osc, vmc",
    )
    p.add_argument(
        "--port", action="append", default=[], metavar="PATH", help="also probe this serial port"
    )
    p.add_argument(
        "--listen-s",
        type=float,
        default=1.0,
        metavar="S",
        help="how long to listen for OSC/VMC senders and board lines (default 1)",
    )
    p.add_argument(
        "--only-mocks",
        action="store_true",
        help="look only at the mocks and --port, not at this machine's devices",
    )


def cmd_devices(args: argparse.Namespace) -> int:
    from puppet.config import load
    from puppet.discover import detect

    cfg = load(args.config)  # without CONFIG: the built-in demo's
    configured: list[dict[str, Any]] = [
        {"name": d.name, "driver": d.driver, "enabled": d.enabled} for d in cfg.devices
    ] + [{"name": m.name, "mock": m.kind} for m in cfg.mocks]
    found, report, _ = detect(args)
    if args.json:
        print(json.dumps({"configured": configured, "found": [f.as_dict() for f in found]}))
        return 0
    print(f"configured in {cfg.source}" + ("" if args.config else " (the built-in demo)") + ":")
    for c in configured:
        what = f"mock={c['mock']}" if "mock" in c else f"driver={c['driver']}"
        print(f"  {c['name']:<14} {what}")
    print("detected on this machine:")
    print(report)
    if found:
        print(
            "next: `puppet init` writes a config for these; `puppet monitor` shows their channels"
        )
    return 0


def display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_run(args: argparse.Namespace) -> int:
    from puppet.config import load
    from puppet.daemon import Daemon
    from puppet.status import StatusDisplay

    cfg = load(args.config)
    daemon = Daemon(cfg, rate_hz=args.rate)
    record_dir = _add_recorder(daemon, cfg, args.record)
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    want_view = not args.headless and (args.view or display_available())
    if want_view and not display_available():
        print(NO_DISPLAY, file=sys.stderr)  # decided before anything starts: devices undisturbed
        want_view = False
    view_events = _view_events(daemon) if want_view else None
    status = StatusDisplay(
        daemon,
        args.status or cfg.daemon.status,
        out=sys.stderr if args.json else sys.stdout,  # --json: stdout carries only the JSON
        interval_s=cfg.daemon.log_interval_s,
        on_quit=stop.set,
        record_dir=record_dir,
    )
    daemon.start()
    status.start()
    try:
        if want_view:
            _run_viewer(daemon, stop, args.duration, events=view_events)
        daemon.wait(args.duration, stop)
    finally:
        status.stop()
        daemon.stop()
    summary = daemon.summary()
    if daemon.loop.error is not None:
        print(f"error: loop failed: {daemon.loop.error!r}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(summary))
    else:
        s = summary["loop"]
        print(
            f"stopped: {s['ticks']} ticks at {s['achieved_hz']} Hz, lateness p99 "
            f"{s['lateness_us_p99']} µs, {s['overruns']} overruns; devices: "
            + ", ".join(
                f"{d['name']} {d['health']} ({d['samples']} samples)" for d in summary["devices"]
            )
            + "".join(f"; output {o['name']} {o['health']}" for o in summary["outputs"])
        )
    for take in summary["takes"]:
        if take["state"] == "failed":
            print(f"error: take {take['name']} failed: {take['error']}", file=sys.stderr)
    return daemon.exit_code()  # 1 when a take failed: the show went on, the recording did not


def _add_recorder(daemon: Any, cfg: Any, record: str | None) -> str:
    """The recorder `r` toggles: ``--record DIR`` records from the start; without it,
    one waits for the key, recording into ``[record] dir`` (default ``./takes/``).
    Returns the folder, for the status display."""
    recorder_cls = registry.load("output", "recorder")
    if record:
        sink = recorder_cls.for_directory(record, cfg, daemon.clock)
    elif any(o.kind == "recorder" for o in cfg.outputs):
        return ""  # the config's own recorder answers the key
    else:
        section = cfg.sections.get("record")
        options = section if isinstance(section, recorder_cls.Options) else recorder_cls.Options()
        sink = recorder_cls("record", options, daemon.clock)
    daemon.add_sink(sink)
    folder = str(sink.directory).rstrip("/")
    return f"{folder}/" if folder.startswith(("/", ".")) else f"./{folder}/"


def _view_events(daemon: Any) -> Any:
    """A sink collecting the events the viewer's HUD shows (the mailbox keeps one tick)."""
    try:
        from puppet.view.app import EventCollector
    except ImportError:
        return None
    collector = EventCollector()
    daemon.add_sink(collector)
    return collector.drain


def _run_viewer(
    daemon: Any, stop: threading.Event, duration: float | None, events: Any = None
) -> None:
    """The viewer owns the main thread; the loop keeps running on its own. A viewer
    that cannot start or fails is one line on stderr: the show goes on headless."""
    try:
        from puppet.view.app import run_window
    except ImportError as exc:
        print(f"viewer unavailable ({exc}): running headless", file=sys.stderr)
        return
    if duration is not None:
        threading.Timer(duration, stop.set).start()
    try:
        run_window(
            daemon.mailbox,
            daemon.sink_context(),
            stop,
            stats=daemon.loop.stats.summary,
            events=events,
        )
    except Exception as exc:
        print(f"viewer failed ({exc}): running headless", file=sys.stderr)


def cmd_mock(args: argparse.Namespace) -> int:
    names = registry.names("mock")
    if not args.name:
        print("usage: puppet mock NAME [ARGS…]\nmocks: " + ", ".join(names), file=sys.stderr)
        return 2
    if args.name not in names:
        print(f"puppet mock: no mock {args.name!r} (mocks: {', '.join(names)})", file=sys.stderr)
        return 2
    main_fn = registry.load("mock", args.name)
    return int(main_fn(list(args.args)))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
