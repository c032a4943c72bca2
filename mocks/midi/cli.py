"""``puppet mock midi``: a fader box on the mock MIDI backend; prints what to put in a config.

The box is a port of the mock mido backend (a Unix socket in
``$PUPPET_MIDI_DIR`` or a per-user temp folder), so a daemon in another
process opens it with ``backend = "puppet.mocks.midi.backend"``. It sweeps
its controllers as sines (``--cc`` 7-bit, ``--cc14`` 14-bit MSB/LSB pairs)
and can be unplugged on a schedule to watch the device go offline and back.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from puppet.mocks.midi.backend import port_path
from puppet.mocks.midi.device import BACKEND, MidiDeviceMock, MidiMockOptions
from puppet.mocks.serve import serve_until_stopped


def _controllers(text: str) -> tuple[int, ...]:
    try:
        ccs = tuple(int(c) for c in text.split(",") if c.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad controller list {text!r}: N[,N…]") from None
    if not all(0 <= c <= 127 for c in ccs):
        raise argparse.ArgumentTypeError(f"controllers are 0..127, got {text!r}")
    return ccs


def snippet(port: str, ccs14: Sequence[int]) -> str:
    lines = [
        "[[devices]]",
        'name = "faders"',
        'driver = "midi"',
        "[devices.options]",
        f"port = {json.dumps(port)}",
        f'backend = "{BACKEND}"',
    ]
    if ccs14:
        lines.append(f"cc14 = [{', '.join(map(str, ccs14))}]")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="puppet mock midi",
        description=__doc__.splitlines()[0] if __doc__ else None,
        epilog="example:\n  puppet mock midi --port 'nanoKONTROL2' --cc 0,1,2 --cc14 7 --rate 200",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--port", default="puppet faders", help="the port's name")
    p.add_argument("--cc", type=_controllers, default=(1, 2, 3), metavar="N[,N…]")
    p.add_argument("--cc14", type=_controllers, default=(), metavar="N[,N…]", help="MSBs 0..31")
    p.add_argument("--channel", type=int, default=1, choices=range(1, 17), metavar="1-16")
    p.add_argument("--rate", type=float, default=100.0, help="frames per second; 0: silent")
    p.add_argument("--period", type=float, default=4.0, metavar="S", help="the sweeps' period")
    p.add_argument("--unplug-every", type=float, default=0.0, metavar="S", help="0: never")
    p.add_argument("--unplug-for", type=float, default=0.5, metavar="S")
    p.add_argument("--duration", type=float, default=0.0, help="seconds; 0 runs until Ctrl-C")
    p.add_argument("--json", action="store_true", help="one JSON line: the port and backend")
    return p


def main(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(list(argv))
    if any(c > 31 for c in args.cc14):
        print("puppet mock midi: --cc14 takes MSB controllers 0..31", file=sys.stderr)
        return 2
    if args.rate < 0 or args.period <= 0 or args.unplug_every < 0 or args.unplug_for < 0:
        print("puppet mock midi: --rate, --period and the unplug times are ≥ 0", file=sys.stderr)
        return 2
    mock = MidiDeviceMock(
        "midi",
        MidiMockOptions(
            port=args.port,
            ccs=args.cc,
            ccs14=args.cc14,
            channel=args.channel,
            rate_hz=args.rate,
            period_s=args.period,
            unplug_every_s=args.unplug_every,
            unplug_for_s=args.unplug_for,
        ),
    )
    try:
        mock.start()
    except OSError as exc:
        print(f"puppet mock midi: cannot open {port_path(args.port)}: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(
            json.dumps(
                {"port": args.port, "backend": BACKEND, "socket": str(port_path(args.port))}
            ),
            flush=True,
        )
    else:
        print(f"MIDI fader box {args.port!r} on the mock backend ({port_path(args.port)})")
        print("Put this in a config:\n")
        print(snippet(args.port, args.cc14))
        print("\nCtrl-C to stop.", flush=True)
    return serve_until_stopped(mock, args.duration)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
